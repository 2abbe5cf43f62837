# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .lane_post_processor import LanePostProcessor, greedy_row_cluster

__all__ = ['LanePostProcessor', 'greedy_row_cluster']
