/* Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
 *
 * The JSON number parser of the compiled number decoder (see _json_number_rows.c): the
 * grammar, the exact conversion and the comma count of a row's undecoded rest. Static inline
 * functions, included by the module's source files.
 */
#ifndef HSDF_LANE_JSON_NUMBER_PARSE_H
#define HSDF_LANE_JSON_NUMBER_PARSE_H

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
static inline int convert_slowly(const unsigned char *token, const unsigned char *end, double *value) {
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
static inline const unsigned char *parse_number(const unsigned char *p, const unsigned char *end,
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
static inline Py_ssize_t count_commas(const unsigned char *p, const unsigned char *end) {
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

#endif /* HSDF_LANE_JSON_NUMBER_PARSE_H */
