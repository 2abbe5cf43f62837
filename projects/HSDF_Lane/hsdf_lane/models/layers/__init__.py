# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from ._gradient_scale import scale_gradient
from .height_guided_transformer import HeightGuidedTransformer
from .height_guided_transformer_layer import HeightGuidedTransformerLayer
from .lspe import LSPE

__all__ = ['HeightGuidedTransformer', 'HeightGuidedTransformerLayer', 'LSPE', 'scale_gradient']
