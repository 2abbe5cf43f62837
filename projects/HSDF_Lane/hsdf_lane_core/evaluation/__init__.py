# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""NumPy + OR-Tools evaluation core (no torch): OpenLane, Apollo-Sim and height maps.

See ``docs/evaluation.md``. Importing this package loads every evaluation module (NumPy,
msgspec, orjson); the CLIs import single modules.
"""
from .apollo_eval import (APOLLO_PROB_THRESHOLDS, ApolloFrameResult, apollo_average_precision,
                          evaluate_apollo_frame, evaluate_apollo_frame_thresholds, summarize_apollo)
from .height_map_eval import (HEIGHT_ACCURACY_THRESHOLDS, height_map_error_sums,
                              summarize_height_map_sums)
from .lane_matching import min_cost_lane_assignment
from .lane_resampling import resample_lanes_in_y
from .openlane_dir_eval import (DirEvalPlan, evaluate_frame_files, evaluate_openlane_dirs,
                                plan_dir_eval)
from .openlane_eval import (BEVLANEDET_MODE, EVAL_MODES, OFFICIAL_MODE, OPENLANE_PROTOCOL,
                            FrameBatchResult, LaneGroups, OpenLaneFrameResult, OpenLaneInputError,
                            OpenLaneProtocol, check_eval_mode, evaluate_frame, evaluate_frame_batch)
from .fast_path import FastPathFallback, format_counts, take_counts
from .openlane_gt_reader import OpenLaneGTRecord, read_openlane_gt
from .openlane_io import (OpenLaneFrame, frame_key, json_path, list_json_files, load_gt_frame,
                          load_pred_frame, parse_pred_frame, pred_frame_to_json, read_frame_list,
                          read_gt_groups, read_pred_groups, write_pred_frame)
from .openlane_summary import COUNT_KEYS, ERROR_KEYS, OpenLaneAccumulator

__all__ = [
    'APOLLO_PROB_THRESHOLDS', 'ApolloFrameResult', 'apollo_average_precision',
    'evaluate_apollo_frame', 'evaluate_apollo_frame_thresholds', 'summarize_apollo',
    'HEIGHT_ACCURACY_THRESHOLDS', 'height_map_error_sums', 'summarize_height_map_sums',
    'min_cost_lane_assignment', 'resample_lanes_in_y', 'DirEvalPlan', 'evaluate_frame_files',
    'evaluate_openlane_dirs', 'plan_dir_eval', 'BEVLANEDET_MODE', 'EVAL_MODES', 'OFFICIAL_MODE',
    'OPENLANE_PROTOCOL', 'FrameBatchResult', 'LaneGroups', 'OpenLaneFrameResult',
    'OpenLaneInputError', 'OpenLaneProtocol', 'check_eval_mode', 'evaluate_frame',
    'evaluate_frame_batch', 'FastPathFallback', 'format_counts', 'take_counts', 'OpenLaneGTRecord',
    'read_openlane_gt', 'OpenLaneFrame', 'frame_key', 'json_path', 'list_json_files',
    'load_gt_frame', 'load_pred_frame', 'parse_pred_frame', 'pred_frame_to_json',
    'read_frame_list', 'read_gt_groups', 'read_pred_groups', 'write_pred_frame', 'COUNT_KEYS',
    'ERROR_KEYS', 'OpenLaneAccumulator'
]
