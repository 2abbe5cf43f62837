# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluation tests run in strict mode: a fast-path fallback is an error, not a slowdown."""
import os

from projects.HSDF_Lane.hsdf_lane_core.evaluation.fast_path import STRICT_ENV

os.environ[STRICT_ENV] = '1'  # also inherited by the CLI subprocesses of the tests
