# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .hsdf_eikonal_loss import HSDFEikonalLoss
from .hsdf_field_loss import HSDFFieldLoss
from .hsdf_render_loss import HSDFRenderLoss
from .lane_offset_loss import LaneOffsetLoss
from .lane_push_pull_loss import LanePushPullLoss
from .lane_seg_loss import LaneSegLoss

__all__ = [
    'HSDFEikonalLoss', 'HSDFFieldLoss', 'HSDFRenderLoss', 'LaneOffsetLoss', 'LanePushPullLoss',
    'LaneSegLoss'
]
