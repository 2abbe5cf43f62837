# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneRandomScaleCrop``: zoom the image in or out at a random offset, K updated exactly."""
import math
from typing import Optional, Sequence, Tuple

import cv2
import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from .geometric_aug_utils import (check_placement, hide_points_outside_image, image_shape,
                                  update_intrinsics)

#: ``cv2.warpAffine`` interpolation flags by name.
INTERPOLATIONS = dict(nearest=cv2.INTER_NEAREST, bilinear=cv2.INTER_LINEAR, bicubic=cv2.INTER_CUBIC)


def scale_crop_map(scale: float, offset: Tuple[float, float]) -> np.ndarray:
    """Pixel map of "resize by ``scale`` about pixel centres, then crop at ``offset``".

    Args:
        scale (float): zoom factor s (> 1 zooms in).
        offset (tuple[float, float]): (o_x, o_y), the top-left of the crop in the scaled
            image's pixels (negative: the scaled image is padded on that side).

    Returns:
        np.ndarray: (3, 3) float64, ``u' = s * u + (s - 1) / 2 - o_x`` and the same in v.
    """
    shift = 0.5 * (scale - 1.0)
    return np.array([[scale, 0., shift - offset[0]], [0., scale, shift - offset[1]], [0., 0., 1.]])


@TRANSFORMS.register_module()
class LaneRandomScaleCrop(BaseTransform):
    """Random scale of the image and a crop (or pad) back to its size, with the camera updated.

    With probability ``prob`` a scale ``s ~ U(scale_range)`` and an integer offset are drawn;
    the image is resized by ``s`` (pixel centres: ``u_s = s * u + (s - 1) / 2``) and the
    (H, W) window at ``(o_x, o_y)`` of the scaled image is kept, in one ``cv2.warpAffine``:
    ``u' = s * u + (s - 1) / 2 - o_x``. For ``s >= 1`` the offset lies in
    ``[0, s * W - W]`` (the window stays inside the scaled image); for ``s < 1`` in
    ``[s * W - W, 0]`` and the uncovered border is ``pad_val``. The camera follows exactly:
    ``K' = A @ K``, i.e. ``fx' = s * fx``, ``cx' = s * cx + (s - 1) / 2 - o_x`` (the same in y),
    ``ground2cam`` unchanged; ``ori_intrinsic`` (after :class:`LaneResize`) gets the same map
    in the pixels of ``ori_shape`` (``geometric_aug_utils``), so the 2D targets, which project
    with it, follow the new image.

    Lanes and the height map live in the ground frame and do not change. With
    ``update_visibility`` the lane points that the new image no longer shows (outside
    ``[0, W - 1] x [0, H - 1]``) get visibility 0, the rule the data's visibility follows:
    the BEV and 2D targets then supervise only what the image shows, as on unaugmented frames.

    Place it before the target generators (checked); before :class:`LaneResize` it works on
    the file image and LaneResize then records the augmented K as ``ori_intrinsic``.

    Required keys: ``img`` (H, W[, C]), ``intrinsic`` (3, 3), ``ground2cam`` (4, 4).
    Modified keys: ``img`` (same shape and dtype), ``intrinsic``, ``ori_intrinsic`` and
    ``lane_visibility`` when present. Added keys: ``scale_crop`` ``(s, o_x, o_y)`` or None.

    Args:
        scale_range (tuple[float, float]): (min, max) of s, 0 < min <= max. Defaults to
            (0.9, 1.2).
        prob (float): probability of applying it. Defaults to 0.5.
        pad_val (float): value of the padded border. Defaults to 0.
        interpolation (str): ``'nearest'``, ``'bilinear'`` or ``'bicubic'``. Defaults to
            ``'bilinear'``.
        update_visibility (bool): hide the lane points outside the new image. Defaults to True.
        min_depth (float): minimum camera depth (m) of a visible point. Defaults to 0.1.
    """

    def __init__(self,
                 scale_range: Sequence[float] = (0.9, 1.2),
                 prob: float = 0.5,
                 pad_val: float = 0.0,
                 interpolation: str = 'bilinear',
                 update_visibility: bool = True,
                 min_depth: float = 0.1) -> None:
        if (len(scale_range) != 2 or not all(math.isfinite(v) for v in scale_range)
                or not 0 < scale_range[0] <= scale_range[1]):
            raise ValueError('LaneRandomScaleCrop: scale_range must be (min, max) with '
                             f'0 < min <= max, got {scale_range}')
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f'LaneRandomScaleCrop: prob must be in [0, 1], got {prob}')
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f'LaneRandomScaleCrop: interpolation must be one of '
                             f'{sorted(INTERPOLATIONS)}, got {interpolation!r}')
        self.scale_range = (float(scale_range[0]), float(scale_range[1]))
        self.prob = float(prob)
        self.pad_val = float(pad_val)
        self.interpolation = interpolation
        self.update_visibility = bool(update_visibility)
        self.min_depth = float(min_depth)

    @staticmethod
    def offset_range(scale: float, size: int) -> Tuple[int, int]:
        """Integer (min, max) crop offset along an axis of ``size`` pixels at ``scale``."""
        extra = scale * size - size
        if extra >= 0:
            return 0, int(math.floor(extra + 1e-9))
        return int(math.ceil(extra - 1e-9)), 0

    def apply(self, results: dict, scale: float, offset: Tuple[float, float]) -> dict:
        """Scale by ``scale`` and crop at ``offset`` = (o_x, o_y) (no randomness).

        Args:
            results (dict): pipeline results (see the class docstring).
            scale (float): s > 0.
            offset (tuple[float, float]): (o_x, o_y) in the scaled image's pixels.

        Returns:
            dict: ``results``, modified.
        """
        name = type(self).__name__
        check_placement(results, name, ('img', 'intrinsic', 'ground2cam'))
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f'{name}: scale must be > 0, got {scale}')
        height, width = image_shape(results, name)
        pixel_map = scale_crop_map(scale, offset)
        img = results['img']
        results['img'] = cv2.warpAffine(img,
                                        pixel_map[:2], (width, height),
                                        flags=INTERPOLATIONS[self.interpolation],
                                        borderMode=cv2.BORDER_CONSTANT,
                                        borderValue=(self.pad_val, ) * 4).reshape(img.shape)
        update_intrinsics(results, pixel_map)
        if self.update_visibility:
            hide_points_outside_image(results, self.min_depth)
        results['scale_crop'] = (float(scale), float(offset[0]), float(offset[1]))
        return results

    def transform(self, results: dict) -> Optional[dict]:
        """Draw s and the offset with probability ``prob`` and apply them."""
        if np.random.rand() >= self.prob:
            results['scale_crop'] = None
            return results
        height, width = image_shape(results, type(self).__name__)
        scale = float(np.random.uniform(*self.scale_range))
        offset = []
        for size in (width, height):
            low, high = self.offset_range(scale, size)
            offset.append(float(np.random.randint(low, high + 1)))
        return self.apply(results, scale, (offset[0], offset[1]))

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(scale_range={self.scale_range}, prob={self.prob}, '
                f"pad_val={self.pad_val}, interpolation='{self.interpolation}', "
                f'update_visibility={self.update_visibility}, min_depth={self.min_depth})')
