# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Data preprocessor for lane samples packed by ``PackLaneInputs``."""
from typing import Any, Dict, Sequence

import torch
from mmengine.model import ImgDataPreprocessor

from ...registry import MODELS


@MODELS.register_module()
class LaneDataPreprocessor(ImgDataPreprocessor):
    """Collate, move to the device, convert BGR -> RGB and normalise the images.

    ``PackLaneInputs`` packs ``inputs=dict(img=(3, H, W) uint8 BGR tensor)``; this unwraps the
    ``img`` key and applies mmengine's :class:`ImgDataPreprocessor` (ImageNet mean/std by
    default, RGB order). All images of a batch already have the network input size, so no
    padding is needed (``pad_size_divisor=1``); the batch shape is recorded in each sample's
    metainfo as ``batch_input_shape``.

    Args:
        mean (Sequence[float]): per-channel mean (RGB, 0-255). Defaults to ImageNet.
        std (Sequence[float]): per-channel std (RGB, 0-255). Defaults to ImageNet.
        bgr_to_rgb (bool): convert the packed BGR images to RGB. Defaults to True.
    """

    def __init__(self,
                 mean: Sequence[float] = (123.675, 116.28, 103.53),
                 std: Sequence[float] = (58.395, 57.12, 57.375),
                 bgr_to_rgb: bool = True) -> None:
        super().__init__(mean=mean, std=std, pad_size_divisor=1, bgr_to_rgb=bgr_to_rgb)

    def forward(self, data: Dict[str, Any], training: bool = False) -> Dict[str, Any]:
        """Preprocess a collated batch.

        Args:
            data (dict): ``inputs`` (dict with ``img``: list of (3, H, W) tensors, or a
                (B, 3, H, W) tensor) and ``data_samples`` (list of ``LaneDataSample``).
            training (bool): unused, kept for the mmengine interface.

        Returns:
            dict: ``inputs`` (B, 3, H, W) float tensor and ``data_samples``.
        """
        inputs = data['inputs']
        if isinstance(inputs, dict):
            if 'img' not in inputs:
                raise ValueError(f'LaneDataPreprocessor: inputs has no "img" key '
                                 f'(keys: {sorted(inputs)})')
            inputs = inputs['img']
        images = inputs if isinstance(inputs, torch.Tensor) else list(inputs)
        shapes = {tuple(img.shape) for img in images}
        if len(shapes) > 1:
            raise ValueError(f'LaneDataPreprocessor: images of a batch must share one size '
                             f'(resize them to the network input), got {sorted(shapes)}')
        out = super().forward(dict(inputs=images, data_samples=data.get('data_samples')),
                              training)
        samples = out.get('data_samples')
        if samples is not None:
            batch_shape = tuple(out['inputs'].shape[-2:])
            for sample in samples:
                sample.set_metainfo(dict(batch_input_shape=batch_shape))
        return out
