# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .hooks import LaneEpochSeedHook
from .mmengine_compat import LaneDistributedDataParallel, apply_mmengine_compat

__all__ = ['LaneDistributedDataParallel', 'LaneEpochSeedHook', 'apply_mmengine_compat']
