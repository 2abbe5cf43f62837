# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .lane_data_preprocessor import LaneDataPreprocessor

__all__ = ['LaneDataPreprocessor']
