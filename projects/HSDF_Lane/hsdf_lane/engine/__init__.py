# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .hooks import (LaneCheckpointHook, LaneEpochSeedHook, LaneNumericGuardHook,
                    LaneSkippedFramesHook)
from .mmengine_compat import LaneDistributedDataParallel, apply_mmengine_compat

__all__ = [
    'LaneCheckpointHook', 'LaneDistributedDataParallel', 'LaneEpochSeedHook',
    'LaneNumericGuardHook', 'LaneSkippedFramesHook', 'apply_mmengine_compat'
]
