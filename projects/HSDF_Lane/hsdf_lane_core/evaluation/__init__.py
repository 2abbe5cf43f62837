# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""NumPy + OR-Tools evaluation core (no torch): OpenLane, Apollo-Sim and height maps.

See ``docs/evaluation.md``. Importing this package loads every evaluation module (NumPy,
simdjson, msgspec); the CLIs import single modules.
"""
from .apollo_eval import (APOLLO_PROB_THRESHOLDS, ApolloFrameResult, apollo_average_precision,
                          evaluate_apollo_frame, evaluate_apollo_frame_thresholds, summarize_apollo)
from .height_map_eval import (HEIGHT_ACCURACY_THRESHOLDS, height_map_error_sums,
                              summarize_height_map_sums)
from .lane_matching import min_cost_lane_assignment
from .lane_resampling import resample_lanes_in_y
from .lane_summary import COUNT_KEYS, ERROR_KEYS, LaneMetricAccumulator, iter_chunks
from .openlane_dir_eval import (DirEvalPlan, evaluate_frame_files, evaluate_openlane_dirs,
                                plan_dir_eval)
from .openlane_eval import (BEVLANEDET_MODE, EVAL_MODES, OFFICIAL_MODE, OPENLANE_PROTOCOL,
                            FrameBatchResult, LaneGroups, LaneInputError, OpenLaneFrameResult,
                            OpenLaneProtocol, check_eval_mode, evaluate_frame, evaluate_frame_batch)
from .openlane_io import (OpenLaneFrame, frame_key, json_path, list_json_files, load_gt_frame,
                          load_pred_frame, parse_pred_frame, pred_frame_to_json, read_frame_list,
                          read_gt_groups, read_pred_groups, write_pred_frame)
from .openlane_reader import OpenLaneGTRecord, decode_pred_lanes, read_openlane_gt

__all__ = [
    'APOLLO_PROB_THRESHOLDS', 'ApolloFrameResult', 'apollo_average_precision',
    'evaluate_apollo_frame', 'evaluate_apollo_frame_thresholds', 'summarize_apollo',
    'HEIGHT_ACCURACY_THRESHOLDS', 'height_map_error_sums', 'summarize_height_map_sums',
    'min_cost_lane_assignment', 'resample_lanes_in_y', 'DirEvalPlan', 'evaluate_frame_files',
    'evaluate_openlane_dirs', 'plan_dir_eval', 'BEVLANEDET_MODE', 'EVAL_MODES', 'OFFICIAL_MODE',
    'OPENLANE_PROTOCOL', 'FrameBatchResult', 'LaneGroups', 'OpenLaneFrameResult',
    'LaneInputError', 'OpenLaneProtocol', 'check_eval_mode', 'evaluate_frame',
    'evaluate_frame_batch', 'OpenLaneGTRecord', 'decode_pred_lanes', 'read_openlane_gt',
    'OpenLaneFrame', 'frame_key', 'json_path', 'list_json_files',
    'load_gt_frame', 'load_pred_frame', 'parse_pred_frame', 'pred_frame_to_json',
    'read_frame_list', 'read_gt_groups', 'read_pred_groups', 'write_pred_frame', 'COUNT_KEYS',
    'ERROR_KEYS', 'LaneMetricAccumulator', 'iter_chunks'
]
