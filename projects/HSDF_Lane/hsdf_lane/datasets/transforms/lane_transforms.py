# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneResize``: resize the image to the network input and keep K in sync."""
from typing import Optional, Sequence

import mmcv
import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.camera_frames import scale_intrinsic


@TRANSFORMS.register_module()
class LaneResize(BaseTransform):
    """Resize the image to a fixed (h, w), without keeping the aspect ratio (official training).

    The intrinsics follow the official convention (docs/frames_and_cameras.md, "K of the network
    input"): row 0 of K
    is multiplied by ``w / W`` and row 1 by ``h / H`` (``u' = s * u``, what the released models
    were trained with). The original K is kept as ``ori_intrinsic`` (the 2D targets project with
    it). Extrinsics are unchanged.

    Required keys: ``img`` (H, W, C), ``intrinsic`` (3, 3) of that image.
    Modified keys: ``img`` (h, w, C), ``img_shape`` (h, w), ``intrinsic`` (3, 3) float64.
    Added keys: ``ori_intrinsic`` (first resize only), ``scale_factor`` (w / W, h / H).

    Args:
        size (tuple[int, int]): (h, w) of the network input. Defaults to (600, 800).
        interpolation (str): ``mmcv.imresize`` interpolation. Defaults to ``'bilinear'``.
    """

    def __init__(self, size: Sequence[int] = (600, 800), interpolation: str = 'bilinear') -> None:
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f'LaneResize: size must be (h, w) > 0, got {size}')
        self.size = (int(size[0]), int(size[1]))
        self.interpolation = interpolation

    def transform(self, results: dict) -> Optional[dict]:
        """Resize ``img`` and update ``intrinsic``, ``img_shape`` and ``scale_factor``."""
        for key in ('img', 'intrinsic'):
            if key not in results:
                raise KeyError(f'LaneResize needs results["{key}"]')
        img = results['img']
        height, width = img.shape[:2]
        scale_x, scale_y = self.size[1] / width, self.size[0] / height
        if (height, width) != self.size:
            img = mmcv.imresize(img, (self.size[1], self.size[0]), interpolation=self.interpolation)
        intrinsic = np.asarray(results['intrinsic'], np.float64)
        results.setdefault('ori_intrinsic', intrinsic.copy())
        results['intrinsic'] = scale_intrinsic(intrinsic, scale_x, scale_y)
        results['img'] = img
        results['img_shape'] = img.shape[:2]
        results['scale_factor'] = (scale_x, scale_y)
        return results

    def __repr__(self) -> str:
        return f"{type(self).__name__}(size={self.size}, interpolation='{self.interpolation}')"
