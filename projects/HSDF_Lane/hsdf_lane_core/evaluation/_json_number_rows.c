/* Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
 *
 * The compiled number decoder: rows of JSON numbers (the bodies of "[n, n, ...]" arrays)
 * decoded straight into doubles.
 *
 * Module _json_number_rows, used by openlane_gt_numbers.py and openlane_io.py to read the
 * "visibility" and "xyz" rows of OpenLane GT files (decode_visible_lanes, decode_rows) and the
 * points of prediction files (decode_number_grid) without making a Python float per number,
 * and to locate the lane arrays of a GT file (locate_arrays, json_array_locator.c);
 * docs/evaluation.md, "The compiled number decoder". The parser is json_number_parse.h. Every
 * token must follow the JSON number grammar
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
#include "json_number_parse.h"
#include "json_array_locator.h"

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
