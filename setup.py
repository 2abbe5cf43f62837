# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Package metadata lives in setup.cfg; this file only declares the compiled number decoder.

The extension is optional: without a C compiler the install still succeeds and the
evaluation reads the GT numbers with its pure-Python decoder (same results, slower; see
docs/evaluation.md, "The compiled number decoder").
"""
from setuptools import Extension, setup

setup(ext_modules=[
    Extension('projects.HSDF_Lane.hsdf_lane_core.evaluation._json_number_rows',
              sources=['projects/HSDF_Lane/hsdf_lane_core/evaluation/_json_number_rows.c',
                       'projects/HSDF_Lane/hsdf_lane_core/evaluation/json_array_locator.c'],
              depends=['projects/HSDF_Lane/hsdf_lane_core/evaluation/json_number_parse.h',
                       'projects/HSDF_Lane/hsdf_lane_core/evaluation/json_array_locator.h'],
              optional=True)
])
