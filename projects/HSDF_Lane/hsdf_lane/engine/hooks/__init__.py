# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .epoch_seed_hook import LaneEpochSeedHook

__all__ = ['LaneEpochSeedHook']
