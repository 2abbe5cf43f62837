/* Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
 *
 * Decode rows of JSON numbers (the bodies of "[n, n, ...]" arrays) straight into doubles.
 *
 * Used by openlane_gt_numbers.py to read the "xyz" and "visibility" rows of OpenLane GT
 * files without making a Python float per number (docs/evaluation.md, "The compiled number
 * decoder"). Every token must follow the JSON number grammar
 *     -? (0 | [1-9][0-9]*) (. [0-9]+)? ([eE] [+-]? [0-9]+)?
 * with JSON whitespace around it and commas between tokens. A token gives the float64 that
 * json.loads + NumPy give for it (float() of the token; an integer token such as "-0" is
 * read as a Python int, so it gives 0.0, not -0.0): a token whose significant digits fit in
 * 2^53 and whose decimal exponent is within +-22 is one exact IEEE multiplication or division
 * of two exactly representable doubles, so it is correctly rounded (Clinger's fast path);
 * every other token goes to PyOS_string_to_double, the correctly rounded conversion that
 * float() itself uses. Non-finite results (e.g. 1e400) are refused, as orjson and msgspec
 * refuse them.
 *
 * The functions return False (not an exception) for input they refuse, so that the caller
 * can hand the file to its validating path, which names the file and the field.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <stdint.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#if defined(FLT_EVAL_METHOD) && FLT_EVAL_METHOD == 0
#define FAST_PATH_EXACT 1 /* double arithmetic is done in double precision */
#else
#define FAST_PATH_EXACT 0 /* e.g. x87 extended precision: always use PyOS_string_to_double */
#endif

#define MAX_DIGITS 19 /* decimal digits that always fit in a uint64 */

static const double POWERS_OF_TEN[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                         1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                         1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static inline int is_space(unsigned char c) {
    return c == ' ' || c == '\t' || c == '\n' || c == '\r';
}

static inline int is_digit(unsigned char c) { return c >= '0' && c <= '9'; }

static inline const unsigned char *skip_space(const unsigned char *p, const unsigned char *end) {
    while (p < end && is_space(*p)) p++;
    return p;
}

/* The double of the token [token, end) (grammar already checked) by PyOS_string_to_double;
 * 0 on success, -1 if it is not finite or the conversion failed. */
static int convert_slowly(const unsigned char *token, const unsigned char *end, double *value) {
    char local[64];
    Py_ssize_t length = end - token;
    char *copy = local, *stop = NULL;
    double result;
    if (length >= (Py_ssize_t)sizeof(local)) {
        copy = PyMem_Malloc((size_t)length + 1);
        if (copy == NULL) return -1;
    }
    memcpy(copy, token, (size_t)length);
    copy[length] = '\0';
    result = PyOS_string_to_double(copy, &stop, NULL);
    if (result == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        stop = NULL;
    }
    if (stop != copy + length || !isfinite(result)) {
        if (copy != local) PyMem_Free(copy);
        return -1;
    }
    if (copy != local) PyMem_Free(copy);
    *value = result;
    return 0;
}

#if defined(__GNUC__) && defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
#define EIGHT_DIGITS_AT_ONCE 1 /* digit runs read 8 bytes at a time (SWAR) */
#else
#define EIGHT_DIGITS_AT_ONCE 0
#endif

#if EIGHT_DIGITS_AT_ONCE
static const uint64_t INTEGER_POWERS_OF_TEN[9] = {1,       10,       100,       1000,     10000,
                                                  100000, 1000000, 10000000, 100000000};

/* How many of the 8 bytes of word (the first byte in the lowest bits) are ASCII digits
 * before the first other byte. A byte is a digit when its high nibble is 3 and its low
 * nibble + 6 does not carry into the high nibble; neither test carries across bytes. */
static inline int leading_digit_count(uint64_t word) {
    uint64_t high = (word & UINT64_C(0xF0F0F0F0F0F0F0F0)) ^ UINT64_C(0x3030303030303030);
    uint64_t low = ((word & UINT64_C(0x0F0F0F0F0F0F0F0F)) + UINT64_C(0x0606060606060606)) &
                   UINT64_C(0xF0F0F0F0F0F0F0F0);
    uint64_t other = high | low; /* nonzero bytes: not digits */
    return other ? __builtin_ctzll(other) >> 3 : 8;
}

/* The value of the first count (1..8) digits of word: shifted so that they are its last
 * bytes (the zeros before them read as leading zeros), then pairs, quads and the eight
 * combined by three multiplications. */
static inline uint64_t digits_value(uint64_t word, int count) {
    uint64_t v = (word << (8 * (8 - count))) & UINT64_C(0x0F0F0F0F0F0F0F0F);
    v = v * 10 + (v >> 8);
    v = (((v & UINT64_C(0x000000FF000000FF)) * (100 + (UINT64_C(1000000) << 32))) +
         (((v >> 16) & UINT64_C(0x000000FF000000FF)) * (1 + (UINT64_C(10000) << 32)))) >> 32;
    return (uint32_t)v;
}
#endif

/* Read the run of digits at p (not past end) into *mantissa while it has at most MAX_DIGITS
 * digits (else *exact = 0). Bytes up to readable_end may be loaded (never used past end).
 * Returns the byte after the run. */
static inline const unsigned char *read_digits(const unsigned char *p, const unsigned char *end,
                                               const unsigned char *readable_end,
                                               uint64_t *mantissa, int *digits, int *exact) {
#if EIGHT_DIGITS_AT_ONCE
    while (readable_end - p >= 8) {
        uint64_t word;
        int count;
        memcpy(&word, p, 8);
        count = leading_digit_count(word);
        if (count > end - p) count = (int)(end - p);
        if (count == 0) return p;
        if (*digits + count <= MAX_DIGITS) {
            *mantissa = *mantissa * INTEGER_POWERS_OF_TEN[count] + digits_value(word, count);
            *digits += count;
        } else {
            *exact = 0;
        }
        p += count;
        if (count < 8) return p;
    }
#else
    (void)readable_end;
#endif
    for (; p < end && is_digit(*p); p++) {
        if (*digits < MAX_DIGITS) {
            *mantissa = *mantissa * 10 + (uint64_t)(*p - '0');
            (*digits)++;
        } else {
            *exact = 0;
        }
    }
    return p;
}

/* Parse one JSON number starting at p (< end; bytes up to readable_end may be loaded).
 * Returns the byte after it, or NULL when the bytes there are not a JSON number or its value
 * is not finite. */
static const unsigned char *parse_number(const unsigned char *p, const unsigned char *end,
                                         const unsigned char *readable_end, double *value) {
    const unsigned char *token = p;
    int negative = 0, digits = 0, exponent = 0, exact = 1, integer;
    uint64_t mantissa = 0; /* the digits read (leading zeros add nothing) */
    if (p < end && *p == '-') {
        negative = 1;
        p++;
    }
    if (p >= end) return NULL;
#if EIGHT_DIGITS_AT_ONCE && FAST_PATH_EXACT
    /* The usual token, read without a loop: 1-7 integer digits (a leading zero only alone),
     * '.', 1-7 fraction digits, no exponent; at most 14 digits, so exact as below. */
    if (readable_end - p >= 16) {
        uint64_t head, tail;
        int whole, fraction;
        memcpy(&head, p, 8);
        whole = leading_digit_count(head);
        if (whole >= 1 && whole < 8 && p[whole] == '.' && (p[0] != '0' || whole == 1)) {
            memcpy(&tail, p + whole + 1, 8);
            fraction = leading_digit_count(tail);
            if (fraction >= 1 && fraction < 8) {
                const unsigned char *after = p + whole + 1 + fraction;
                if (after <= end && (after == end || (*after != 'e' && *after != 'E'))) {
                    uint64_t digits_read =
                        digits_value(head, whole) * INTEGER_POWERS_OF_TEN[fraction] +
                        digits_value(tail, fraction);
                    double magnitude = (double)(int64_t)digits_read / POWERS_OF_TEN[fraction];
                    *value = negative ? -magnitude : magnitude;
                    return after;
                }
            }
        }
    }
#endif
    if (*p == '0') {
        p++;
    } else if (*p >= '1' && *p <= '9') {
        p = read_digits(p, end, readable_end, &mantissa, &digits, &exact);
    } else {
        return NULL;
    }
    integer = !(p < end && (*p == '.' || *p == 'e' || *p == 'E'));
    if (p < end && *p == '.') {
        const unsigned char *fraction = ++p;
        p = read_digits(p, end, readable_end, &mantissa, &digits, &exact);
        if (p == fraction) return NULL;
        exponent -= (int)(p - fraction);
    }
    if (p < end && (*p == 'e' || *p == 'E')) {
        int exponent_negative = 0, written = 0;
        p++;
        if (p < end && (*p == '+' || *p == '-')) {
            exponent_negative = *p == '-';
            p++;
        }
        if (p >= end || !is_digit(*p)) return NULL;
        for (; p < end && is_digit(*p); p++) {
            if (written < 100000) written = written * 10 + (*p - '0');
        }
        if (written >= 100000) {
            exact = 0; /* far outside +-22: leave it to the slow conversion */
        } else {
            exponent += exponent_negative ? -written : written;
        }
    }
    if (FAST_PATH_EXACT && exact && mantissa <= (UINT64_C(1) << 53) && exponent >= -22 &&
        exponent <= 22) {
        double magnitude = (double)(int64_t)mantissa; /* <= 2^53: one exact conversion */
        magnitude = exponent < 0 ? magnitude / POWERS_OF_TEN[-exponent]
                                 : magnitude * POWERS_OF_TEN[exponent];
        /* json.loads reads an integer token as an int, which has no negative zero: "-0"
         * is 0.0 (as in NumPy's float64 of it), while "-0.0" and "-0e0" are -0.0. */
        *value = negative && !(integer && mantissa == 0) ? -magnitude : magnitude;
        return p;
    }
    if (convert_slowly(token, p, value) != 0) return NULL;
    if (integer && *value == 0.0) *value = 0.0;
    return p;
}

/* The commas in [p, end). With SSE2, 16 bytes per step: matches are added up in 8-bit lanes
 * (at most 255 steps) and the lanes summed with a sum of absolute differences. */
static Py_ssize_t count_commas(const unsigned char *p, const unsigned char *end) {
    Py_ssize_t commas = 0;
#if defined(__SSE2__)
    const __m128i comma = _mm_set1_epi8(','), zero = _mm_setzero_si128();
    while (end - p >= 16) {
        __m128i lanes = zero, sums;
        int steps;
        for (steps = 0; steps < 255 && end - p >= 16; steps++, p += 16)
            lanes = _mm_sub_epi8(lanes, _mm_cmpeq_epi8(_mm_loadu_si128((const __m128i *)p), comma));
        sums = _mm_sad_epu8(lanes, zero);
        commas += _mm_cvtsi128_si32(sums) + _mm_cvtsi128_si32(_mm_srli_si128(sums, 8));
    }
#endif
    for (; p < end; p++) commas += *p == ',';
    return commas;
}

/* Read the first `limit` numbers of the row body [p, end), storing numbers first_stored ..
 * first_stored + store_count - 1 into values. Returns how many numbers the row holds, or -1
 * on a grammar error in the numbers read. When the row goes on after `limit` numbers, the
 * rest is not decoded: its numbers are counted as 1 + its commas (tokens not checked). */
static Py_ssize_t walk_row(const unsigned char *p, const unsigned char *end,
                           const unsigned char *readable_end, Py_ssize_t limit, double *values,
                           Py_ssize_t first_stored, Py_ssize_t store_count) {
    Py_ssize_t count = 0;
    p = skip_space(p, end);
    if (p == end) return 0;
    for (;;) {
        double value;
        if (count == limit) return count + 1 + count_commas(p, end); /* the rest */
        p = parse_number(p, end, readable_end, &value);
        if (p == NULL) return -1;
        if (count >= first_stored && count < first_stored + store_count)
            values[count - first_stored] = value;
        count++;
        p = skip_space(p, end);
        if (p == end) return count;
        if (*p != ',') return -1;
        p = skip_space(p + 1, end);
    }
}

static int check_span(int64_t start, int64_t stop, Py_ssize_t length) {
    return start >= 0 && stop >= start && stop <= length;
}

PyDoc_STRVAR(decode_rows_doc,
"decode_rows(data, spans, out) -> bool\n\n"
"spans: int64 buffer of rows (start, stop, skip, take, size) into data. For every row, read\n"
"the first skip + take numbers of data[start:stop] and store numbers skip .. skip + take - 1\n"
"into out, row after row. The row must hold size numbers (those after skip + take are\n"
"counted by their commas, not decoded). False (nothing raised) when a row breaks this or\n"
"out is too small.");

static PyObject *decode_rows(PyObject *self, PyObject *args) {
    Py_buffer data, spans, out;
    int ok = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*y*w*", &data, &spans, &out)) return NULL;
    if (spans.len % (5 * (Py_ssize_t)sizeof(int64_t)) == 0 &&
        out.len % (Py_ssize_t)sizeof(double) == 0) {
        const unsigned char *base = data.buf;
        const int64_t *rows = spans.buf;
        Py_ssize_t row_count = spans.len / (5 * (Py_ssize_t)sizeof(int64_t));
        Py_ssize_t capacity = out.len / (Py_ssize_t)sizeof(double), written = 0, r;
        double *values = out.buf;
        ok = 1;
        for (r = 0; r < row_count && ok; r++) {
            const int64_t *row = rows + 5 * r;
            int64_t skip = row[2], take = row[3], size = row[4];
            Py_ssize_t numbers;
            if (!check_span(row[0], row[1], data.len) || skip < 0 || take < 0 ||
                skip + take > size || take > capacity - written) {
                ok = 0;
                break;
            }
            numbers = walk_row(base + row[0], base + row[1], base + data.len,
                               (Py_ssize_t)(skip + take), values + written, (Py_ssize_t)skip,
                               (Py_ssize_t)take);
            ok = numbers == size;
            written += (Py_ssize_t)take;
        }
    }
    PyBuffer_Release(&data);
    PyBuffer_Release(&spans);
    PyBuffer_Release(&out);
    return PyBool_FromLong(ok);
}

/* The visibility row [p, end) (first token at p, no whitespace after the last) when it is
 * "d.0" cells (d = 0 or 1) joined by "," or ", " (json.dumps' layouts): stats as in
 * row_visibility, checked cell by cell without branches. 0 if the row is laid out otherwise
 * (the caller reads it token by token). */
static int binary_cells(const unsigned char *p, const unsigned char *end, int64_t *stats) {
    Py_ssize_t length = end - p, stride, cells, i;
    int64_t first = 0, stop = 0, count = 0;
    int ok = 1;
    if (length < 3) return 0;
    stride = length >= 5 && p[3] == ',' && p[4] == ' ' ? 5 : 4;
    if ((length - 3) % stride != 0) return 0;
    cells = (length - 3) / stride + 1;
    for (i = 0; i < cells; i++) {
        const unsigned char *cell = p + i * stride;
        int one = cell[0] == '1';
        ok &= (one | (cell[0] == '0')) & (cell[1] == '.') & (cell[2] == '0');
        if (i + 1 < cells) ok &= (cell[3] == ',') & ((stride == 4) | (cell[4] == ' '));
        first = one && count == 0 ? i : first;
        stop = one ? i + 1 : stop;
        count += one;
    }
    if (!ok) return 0;
    stats[0] = cells;
    stats[1] = first;
    stats[2] = stop;
    stats[3] = count;
    stats[4] = 1;
    return 1;
}

/* Read the visibility row body [p, end): every number must lie in [0, 1]. stats gets
 * (size, first, stop, count, binary): its numbers, the index of the first value > 0 and one
 * past the last (0, 0 if none), the values > 0, and 1 if every value is 0 or 1. Returns 0, or
 * -1 on a grammar error or a value outside [0, 1]. */
static int row_visibility(const unsigned char *p, const unsigned char *end,
                          const unsigned char *readable_end, int64_t *stats) {
    int64_t size = 0, first = 0, stop = 0, count = 0, binary = 1;
    const unsigned char *last = end;
    p = skip_space(p, end);
    while (last > p && is_space(last[-1])) last--;
    if (binary_cells(p, last, stats)) return 0;
    while (p < end) {
        double value;
        if (end - p >= 3 && (p[0] == '0' || p[0] == '1') && p[1] == '.' && p[2] == '0' &&
            (end - p == 3 || p[3] == ',' || is_space(p[3]))) {
            value = p[0] == '1' ? 1.0 : 0.0; /* "0.0" / "1.0", the OpenLane tokens */
            p += 3;
        } else {
            p = parse_number(p, end, readable_end, &value);
            if (p == NULL || !(value >= 0.0 && value <= 1.0)) return -1;
            if (value != 0.0 && value != 1.0) binary = 0;
        }
        if (value > 0.0) {
            if (count == 0) first = size;
            stop = size + 1;
            count++;
        }
        size++;
        p = skip_space(p, end);
        if (p == end) break;
        if (*p != ',') return -1;
        p = skip_space(p + 1, end);
        if (p == end) return -1; /* a trailing comma */
    }
    stats[0] = size;
    stats[1] = first;
    stats[2] = stop;
    stats[3] = count;
    stats[4] = binary;
    return 0;
}

PyDoc_STRVAR(decode_visible_lanes_doc,
"decode_visible_lanes(data, spans) -> None or (stats, points)\n\n"
"spans: int64 buffer of lanes (visibility start, stop, then start, stop of the x, y and z\n"
"rows) into data. Reads every visibility number (all in [0, 1]) into stats, int64 bytes of\n"
"(size, first, stop, count, binary) per lane (see row_visibility). When every lane is binary\n"
"and its values > 0 are contiguous (first .. stop), points is a bytearray of the (3, N)\n"
"float64 visible points (x of all lanes, then y, then z), read from each row up to its\n"
"lane's stop; every row must hold size numbers (those after stop counted by their commas,\n"
"not decoded). Otherwise points is None (the caller decodes the general case). None\n"
"(nothing raised) when a row breaks these rules.");

static PyObject *decode_visible_lanes(PyObject *self, PyObject *args) {
    Py_buffer data, spans;
    PyObject *stats_bytes = NULL, *points = NULL, *result = NULL;
    int general = 0, rejected = 0;
    Py_ssize_t lanes, lane, total = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*y*", &data, &spans)) return NULL;
    if (spans.len % (8 * (Py_ssize_t)sizeof(int64_t)) != 0) {
        rejected = 1;
        goto done;
    }
    lanes = spans.len / (8 * (Py_ssize_t)sizeof(int64_t));
    stats_bytes = PyBytes_FromStringAndSize(NULL, lanes * 5 * (Py_ssize_t)sizeof(int64_t));
    if (stats_bytes == NULL) goto done;
    {
        const unsigned char *base = data.buf, *readable_end = base + data.len;
        const int64_t *rows = spans.buf;
        int64_t *stats = (int64_t *)PyBytes_AS_STRING(stats_bytes);
        double *values;
        int axis;
        for (lane = 0; lane < lanes; lane++) {
            const int64_t *row = rows + 8 * lane;
            int64_t *lane_stats = stats + 5 * lane;
            int k;
            for (k = 0; k < 8; k += 2) {
                if (!check_span(row[k], row[k + 1], data.len)) {
                    rejected = 1;
                    goto done;
                }
            }
            if (row_visibility(base + row[0], base + row[1], readable_end, lane_stats) != 0) {
                rejected = 1;
                goto done;
            }
            if (!lane_stats[4] || lane_stats[2] - lane_stats[1] != lane_stats[3]) general = 1;
            total += (Py_ssize_t)lane_stats[3];
        }
        if (general) goto done;
        points = PyByteArray_FromStringAndSize(NULL, 3 * total * (Py_ssize_t)sizeof(double));
        if (points == NULL) goto done;
        values = (double *)PyByteArray_AS_STRING(points);
        for (axis = 0; axis < 3; axis++) {
            for (lane = 0; lane < lanes; lane++) {
                const int64_t *row = rows + 8 * lane;
                const int64_t *lane_stats = stats + 5 * lane;
                Py_ssize_t size = (Py_ssize_t)lane_stats[0], first = (Py_ssize_t)lane_stats[1];
                Py_ssize_t stop = (Py_ssize_t)lane_stats[2];
                if (walk_row(base + row[2 + 2 * axis], base + row[3 + 2 * axis], readable_end,
                             stop, values, first, stop - first) != size) {
                    rejected = 1;
                    goto done;
                }
                values += stop - first;
            }
        }
    }
done:
    PyBuffer_Release(&data);
    PyBuffer_Release(&spans);
    if (PyErr_Occurred()) {
        Py_XDECREF(stats_bytes);
        Py_XDECREF(points);
        return NULL;
    }
    if (rejected) {
        Py_XDECREF(stats_bytes);
        Py_XDECREF(points);
        Py_RETURN_NONE;
    }
    if (general) {
        points = Py_None;
        Py_INCREF(points);
    }
    result = PyTuple_Pack(2, stats_bytes, points);
    Py_DECREF(stats_bytes);
    Py_DECREF(points);
    return result;
}

PyDoc_STRVAR(decode_number_grid_doc,
"decode_number_grid(data, width) -> bytes or None\n\n"
"data: a JSON array of rows of exactly width numbers, e.g. [[x, y, z], ...] (JSON whitespace\n"
"allowed). Returns the float64 numbers, row after row, as bytes; None (nothing raised) for\n"
"anything else (another layout, a row of another length, a token that is not a finite JSON\n"
"number, bytes after the array).");

static PyObject *decode_number_grid(PyObject *self, PyObject *args) {
    Py_buffer view;
    Py_ssize_t width, rows = 0, capacity;
    PyObject *result = NULL;
    const unsigned char *p, *end, *readable_end;
    double *values;
    int ok = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*n", &view, &width)) return NULL;
    p = view.buf;
    end = readable_end = p + view.len;
    /* at most one row per 2 * width + 1 bytes ("[n]" is 3 bytes for width 1) */
    capacity = width > 0 ? view.len / (2 * width + 1) + 1 : 0;
    result = PyBytes_FromStringAndSize(NULL, capacity * width * (Py_ssize_t)sizeof(double));
    if (result == NULL || width <= 0) goto done;
    values = (double *)PyBytes_AS_STRING(result);
    p = skip_space(p, end);
    if (p == end || *p != '[') goto done;
    p = skip_space(p + 1, end);
    if (p < end && *p == ']') {
        ok = 1;
        p++;
    }
    while (!ok) {
        Py_ssize_t k;
        if (p == end || *p != '[' || rows == capacity) goto done;
        p++;
        for (k = 0; k < width; k++) {
            p = skip_space(p, end);
            p = parse_number(p, end, readable_end, values + rows * width + k);
            if (p == NULL) goto done;
            p = skip_space(p, end);
            if (p == end || *p != (k + 1 < width ? ',' : ']')) goto done;
            p++;
        }
        rows++;
        p = skip_space(p, end);
        if (p == end) goto done;
        if (*p == ']') {
            ok = 1;
            p++;
        } else if (*p == ',') {
            p = skip_space(p + 1, end);
        } else {
            goto done;
        }
    }
    ok = skip_space(p, end) == end;
done:
    PyBuffer_Release(&view);
    if (result == NULL) return NULL;
    if (!ok) {
        Py_DECREF(result);
        Py_RETURN_NONE;
    }
    if (_PyBytes_Resize(&result, rows * width * (Py_ssize_t)sizeof(double)) != 0) return NULL;
    return result;
}

/* Lane-array keys and the depth of their arrays (openlane_gt_scan.py has the same table). */
static const struct {
    const char *quoted; /* the key with its closing quote */
    Py_ssize_t length;
    int depth;
} ARRAY_KEYS[3] = {{"xyz\"", 4, 2}, {"visibility\"", 11, 1}, {"uv\"", 3, 2}};

/* Index of the '[' after `"key"<ws>:<ws>` when a lane-array key starts at data[i] == '"',
 * else -1; *depth gets the key's array depth. */
static Py_ssize_t match_array_key(const unsigned char *data, Py_ssize_t length, Py_ssize_t i,
                                  int *depth) {
    int k;
    for (k = 0; k < 3; k++) {
        Py_ssize_t p = i + 1 + ARRAY_KEYS[k].length;
        if (p > length || memcmp(data + i + 1, ARRAY_KEYS[k].quoted, ARRAY_KEYS[k].length) != 0)
            continue;
        while (p < length && is_space(data[p])) p++;
        if (p >= length || data[p] != ':') return -1;
        p++;
        while (p < length && is_space(data[p])) p++;
        if (p >= length || data[p] != '[') return -1;
        *depth = ARRAY_KEYS[k].depth;
        return p;
    }
    return -1;
}

/* Append (start, stop) to rows; 0 on success. */
static int append_span(PyObject *rows, Py_ssize_t start, Py_ssize_t stop) {
    PyObject *span = Py_BuildValue("(nn)", start, stop);
    int failed;
    if (span == NULL) return -1;
    failed = PyList_Append(rows, span);
    Py_DECREF(span);
    return failed;
}

/* The rows of the array whose '[' is at data[start] (see openlane_gt_scan._array_rows).
 * Returns the index after the array, -1 if the layout is declined, -2 on a Python error. */
static Py_ssize_t array_rows(const unsigned char *data, Py_ssize_t length, Py_ssize_t start,
                             int depth, PyObject *rows) {
    const unsigned char *close;
    Py_ssize_t pos = start + 1;
    if (depth == 1) {
        close = memchr(data + pos, ']', (size_t)(length - pos));
        if (close == NULL) return -1;
        if (append_span(rows, pos, close - data) != 0) return -2;
        return close - data + 1;
    }
    while (pos < length && is_space(data[pos])) pos++;
    if (pos >= length || (data[pos] != '[' && data[pos] != ']')) return -1;
    while (data[pos] == '[') {
        Py_ssize_t after;
        close = memchr(data + pos + 1, ']', (size_t)(length - pos - 1));
        if (close == NULL) return -1;
        if (append_span(rows, pos + 1, close - data) != 0) return -2;
        after = close - data + 1;
        while (after < length && is_space(data[after])) after++;
        if (after < length && data[after] == ']') {
            pos = after;
        } else if (after < length && data[after] == ',') {
            after++;
            while (after < length && is_space(data[after])) after++;
            if (after >= length || data[after] != '[') return -1;
            pos = after;
        } else {
            return -1;
        }
    }
    return pos + 1;
}

PyDoc_STRVAR(locate_arrays_doc,
"locate_arrays(data) -> (skeleton, arrays) or None\n\n"
"What openlane_gt_scan.locate_arrays returns for data (the same rules, in C), or None where\n"
"it raises ScanDeclined.");

static PyObject *locate_arrays(PyObject *self, PyObject *args) {
    Py_buffer view;
    PyObject *arrays = NULL, *pieces = NULL, *result = NULL;
    const unsigned char *data;
    Py_ssize_t length, pos = 0, copied = 0;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*", &view)) return NULL;
    data = view.buf;
    length = view.len;
    arrays = PyList_New(0);
    pieces = PyList_New(0);
    if (arrays == NULL || pieces == NULL) goto error;
    for (;;) {
        const unsigned char *quote;
        Py_ssize_t open, end;
        int depth = 0;
        PyObject *rows, *piece;
        quote = pos < length ? memchr(data + pos, '"', (size_t)(length - pos)) : NULL;
        if (quote == NULL) break;
        open = match_array_key(data, length, quote - data, &depth);
        if (open < 0) {
            pos = quote - data + 1;
            continue;
        }
        if (quote > data && quote[-1] == '\\') goto declined; /* a key inside a string */
        rows = PyList_New(0);
        if (rows == NULL) goto error;
        end = array_rows(data, length, open, depth, rows);
        if (end < 0 || PyList_Append(arrays, rows) != 0) {
            Py_DECREF(rows);
            if (end == -1) goto declined;
            goto error;
        }
        Py_DECREF(rows);
        piece = PyBytes_FromStringAndSize((const char *)data + copied, open - copied);
        if (piece == NULL || PyList_Append(pieces, piece) != 0) {
            Py_XDECREF(piece);
            goto error;
        }
        Py_DECREF(piece);
        piece = PyBytes_FromFormat("\"\\u0000%zd\"", PyList_GET_SIZE(arrays) - 1);
        if (piece == NULL || PyList_Append(pieces, piece) != 0) {
            Py_XDECREF(piece);
            goto error;
        }
        Py_DECREF(piece);
        copied = pos = end;
    }
    {
        PyObject *tail = PyBytes_FromStringAndSize((const char *)data + copied, length - copied);
        PyObject *empty = NULL, *skeleton = NULL;
        if (tail == NULL || PyList_Append(pieces, tail) != 0) {
            Py_XDECREF(tail);
            goto error;
        }
        Py_DECREF(tail);
        empty = PyBytes_FromStringAndSize(NULL, 0);
        if (empty == NULL) goto error;
        skeleton = PyObject_CallMethod(empty, "join", "O", pieces);
        Py_DECREF(empty);
        if (skeleton == NULL) goto error;
        result = Py_BuildValue("(NO)", skeleton, arrays);
    }
    goto done;
declined:
    result = Py_None;
    Py_INCREF(result);
    goto done;
error:
    result = NULL;
done:
    Py_XDECREF(arrays);
    Py_XDECREF(pieces);
    PyBuffer_Release(&view);
    return result;
}

static PyMethodDef methods[] = {
    {"decode_rows", decode_rows, METH_VARARGS, decode_rows_doc},
    {"decode_visible_lanes", decode_visible_lanes, METH_VARARGS, decode_visible_lanes_doc},
    {"locate_arrays", locate_arrays, METH_VARARGS, locate_arrays_doc},
    {"decode_number_grid", decode_number_grid, METH_VARARGS, decode_number_grid_doc},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_json_number_rows",
    "Rows of JSON numbers decoded straight into doubles (see openlane_gt_numbers.py).", -1,
    methods, NULL, NULL, NULL, NULL};

/* Raised with every change of what a function accepts or returns; openlane_gt_numbers.py
 * refuses a build of another version (a stale build after an update of this file). */
#define INTERFACE_VERSION 1

PyMODINIT_FUNC PyInit__json_number_rows(void) {
    PyObject *created = PyModule_Create(&module);
    if (created != NULL && PyModule_AddIntConstant(created, "INTERFACE_VERSION",
                                                   INTERFACE_VERSION) != 0) {
        Py_DECREF(created);
        return NULL;
    }
    return created;
}
