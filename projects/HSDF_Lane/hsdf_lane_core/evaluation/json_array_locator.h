/* Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
 *
 * locate_arrays (json_array_locator.c), a function of the _json_number_rows module.
 */
#ifndef HSDF_LANE_JSON_ARRAY_LOCATOR_H
#define HSDF_LANE_JSON_ARRAY_LOCATOR_H

#include <Python.h>

extern const char locate_arrays_doc[];
PyObject *locate_arrays(PyObject *self, PyObject *args);

#endif /* HSDF_LANE_JSON_ARRAY_LOCATOR_H */
