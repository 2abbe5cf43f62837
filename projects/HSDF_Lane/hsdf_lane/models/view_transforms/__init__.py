# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .dense_vertical_sampler import DenseVerticalSampler
from .direct_height_view_transform import DirectHeightViewTransform
from .hsdf_field import HSDFField
from .hsdf_renderer import HSDFRenderer
from .hsdf_view_transform import HSDFViewTransform

__all__ = [
    'DenseVerticalSampler', 'DirectHeightViewTransform', 'HSDFField', 'HSDFRenderer',
    'HSDFViewTransform'
]
