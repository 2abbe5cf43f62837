# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .hsdf_lane import HSDFLane

__all__ = ['HSDFLane']
