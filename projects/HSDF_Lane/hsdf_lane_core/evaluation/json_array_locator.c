/* Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
 *
 * The byte locator of OpenLane GT files in C: locate_arrays of the _json_number_rows module,
 * the same rules as openlane_gt_scan.locate_arrays_in_python (tested against it).
 */
#include "json_number_parse.h"
#include "json_array_locator.h"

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

const char locate_arrays_doc[] =
"locate_arrays(data) -> (skeleton, arrays) or None\n\n"
"What openlane_gt_scan.locate_arrays returns for data (the same rules, in C), or None where\n"
"it raises ScanDeclined.";

PyObject *locate_arrays(PyObject *self, PyObject *args) {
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
