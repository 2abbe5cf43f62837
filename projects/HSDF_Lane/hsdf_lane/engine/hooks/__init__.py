# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .epoch_seed_hook import LaneEpochSeedHook
from .lane_checkpoint_hook import LaneCheckpointHook
from .lane_visualization_hook import LaneVisualizationHook
from .numeric_guard_hook import LaneNumericGuardHook
from .skipped_frames_hook import LaneSkippedFramesHook
from .time_budget_hook import TimeBudgetHook

__all__ = [
    'LaneCheckpointHook', 'LaneEpochSeedHook', 'LaneNumericGuardHook', 'LaneSkippedFramesHook',
    'LaneVisualizationHook', 'TimeBudgetHook'
]
