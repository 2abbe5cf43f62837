# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .hsdf_eikonal_loss import HSDFEikonalLoss
from .hsdf_field_loss import HSDFFieldLoss
from .hsdf_render_loss import HSDFRenderLoss

__all__ = ['HSDFEikonalLoss', 'HSDFFieldLoss', 'HSDFRenderLoss']
