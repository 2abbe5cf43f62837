# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The BEV grid (see ``docs/frames_and_cameras.md``, "The BEV grid").

The implementation lives in the torch-free :mod:`projects.HSDF_Lane.hsdf_lane_core.bev_grid`
(shared with the synthetic generator); this module re-exports it for the plugin.
"""
from ...hsdf_lane_core.bev_grid import ArrayLike, BEVGrid  # noqa: F401

__all__ = ['ArrayLike', 'BEVGrid']
