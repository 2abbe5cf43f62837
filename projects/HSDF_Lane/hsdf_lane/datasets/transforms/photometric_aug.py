# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LanePhotoMetricAug``: the official training's photometric augmentation, in OpenCV/NumPy."""
from typing import Optional, Sequence

import cv2
import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS


def _lookup(img: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Apply a 256-entry float table to a uint8 image (clipped, rounded)."""
    return cv2.LUT(img, np.clip(np.rint(table), 0, 255).astype(np.uint8))


def motion_blur(img: np.ndarray, kernel_size: int, angle: float) -> np.ndarray:
    """Blur along a line of ``kernel_size`` pixels through the centre at ``angle`` radians.

    Args:
        img (np.ndarray): (H, W, 3) uint8.
        kernel_size (int): odd kernel size >= 3.
        angle (float): line direction.

    Returns:
        np.ndarray: (H, W, 3) uint8.
    """
    kernel = np.zeros((kernel_size, kernel_size), np.float32)
    centre = (kernel_size - 1) / 2.0
    dx, dy = np.cos(angle) * centre, np.sin(angle) * centre
    cv2.line(kernel, (int(round(centre - dx)), int(round(centre - dy))),
             (int(round(centre + dx)), int(round(centre + dy))), 1.0, 1)
    return cv2.filter2D(img, -1, kernel / kernel.sum())


def adjust_brightness_contrast(img: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """``img * alpha + beta * 255`` (brightness relative to the maximum value), uint8."""
    return _lookup(img, np.arange(256, dtype=np.float32) * alpha + beta * 255.0)


def blend_gray(img: np.ndarray, factor: float, per_pixel: bool) -> np.ndarray:
    """Blend a BGR image with its grey version (per pixel: saturation) or grey mean (contrast)."""
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if not per_pixel:
        return _lookup(img, (np.arange(256, dtype=np.float32) - gray.mean()) * factor + gray.mean())
    blended = img.astype(np.float32) * factor + gray[..., None].astype(np.float32) * (1 - factor)
    return np.clip(np.rint(blended), 0, 255).astype(np.uint8)


def shift_hue(img: np.ndarray, shift: float) -> np.ndarray:
    """Rotate the hue of a BGR image by ``shift`` turns (in [-0.5, 0.5])."""
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    table = (np.arange(256) + int(round(shift * 180))) % 180
    hsv[..., 0] = cv2.LUT(hsv[..., 0], table.astype(np.uint8))
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


@TRANSFORMS.register_module()
class LanePhotoMetricAug(BaseTransform):
    """Photometric augmentation of the official training (docs/paper_vs_official.md).

    Applied in this order, each with its own probability (no geometry changes, so K and the
    extrinsics stay valid):

    1. motion blur (p ``motion_blur_prob``): a line kernel of random odd size in
       ``motion_blur_limit`` and random direction;
    2. brightness / contrast (p ``brightness_contrast_prob``): ``img * (1 + c) + b * 255`` with
       ``c ~ U(-contrast_limit, contrast_limit)``, ``b ~ U(-brightness_limit, brightness_limit)``;
    3. colour jitter (p ``color_jitter_prob``): brightness, contrast, saturation factors
       ``~ U(1 - v, 1 + v)`` and hue shift ``~ U(-h, h)`` turns, in random order.

    Randomness comes from ``np.random`` (seeded per worker by mmengine). Works on uint8 BGR.

    Required / modified keys: ``img`` (H, W, 3) uint8.

    Args:
        motion_blur_prob (float): Defaults to 0.2.
        motion_blur_limit (tuple[int, int]): kernel size range. Defaults to (3, 7).
        brightness_contrast_prob (float): Defaults to 0.5.
        brightness_limit (float): Defaults to 0.2.
        contrast_limit (float): Defaults to 0.2.
        color_jitter_prob (float): Defaults to 0.1.
        color_jitter (tuple[float, float, float, float]): brightness, contrast, saturation and
            hue strengths. Defaults to (0.2, 0.2, 0.2, 0.2).
    """

    def __init__(
        self,
        motion_blur_prob: float = 0.2,
        motion_blur_limit: Sequence[int] = (3, 7),
        brightness_contrast_prob: float = 0.5,
        brightness_limit: float = 0.2,
        contrast_limit: float = 0.2,
        color_jitter_prob: float = 0.1,
        color_jitter: Sequence[float] = (0.2, 0.2, 0.2, 0.2)) -> None:
        for name, prob in (('motion_blur_prob', motion_blur_prob), ('brightness_contrast_prob',
                                                                    brightness_contrast_prob),
                           ('color_jitter_prob', color_jitter_prob)):
            if not 0.0 <= prob <= 1.0:
                raise ValueError(f'LanePhotoMetricAug: {name} must be in [0, 1], got {prob}')
        low, high = int(motion_blur_limit[0]), int(motion_blur_limit[1])
        if low < 3 or high < low:
            raise ValueError('LanePhotoMetricAug: motion_blur_limit must be (low, high) with '
                             f'3 <= low <= high, got {motion_blur_limit}')
        if len(color_jitter) != 4 or not 0 <= color_jitter[3] <= 0.5:
            raise ValueError('LanePhotoMetricAug: color_jitter must be (brightness, contrast, '
                             f'saturation, hue) with hue in [0, 0.5], got {color_jitter}')
        self.motion_blur_prob = motion_blur_prob
        self.motion_blur_sizes = [k for k in range(low, high + 1) if k % 2 == 1]
        if not self.motion_blur_sizes:
            raise ValueError(f'LanePhotoMetricAug: motion_blur_limit {motion_blur_limit} '
                             'contains no odd kernel size')
        self.motion_blur_limit = (low, high)
        self.brightness_contrast_prob = brightness_contrast_prob
        self.brightness_limit = brightness_limit
        self.contrast_limit = contrast_limit
        self.color_jitter_prob = color_jitter_prob
        self.color_jitter = tuple(float(v) for v in color_jitter)

    def _color_jitter(self, img: np.ndarray) -> np.ndarray:
        """Random-order brightness, contrast, saturation and hue jitter."""
        brightness, contrast, saturation, hue = self.color_jitter
        for operation in np.random.permutation(4):
            if operation == 0:
                img = adjust_brightness_contrast(
                    img, np.random.uniform(max(0.0, 1 - brightness), 1 + brightness), 0.0)
            elif operation == 1:
                img = blend_gray(img,
                                 np.random.uniform(max(0.0, 1 - contrast), 1 + contrast),
                                 per_pixel=False)
            elif operation == 2:
                img = blend_gray(img,
                                 np.random.uniform(max(0.0, 1 - saturation), 1 + saturation),
                                 per_pixel=True)
            else:
                img = shift_hue(img, np.random.uniform(-hue, hue))
        return img

    def transform(self, results: dict) -> Optional[dict]:
        """Augment ``results['img']`` in the official order."""
        img = results.get('img')
        if img is None:
            raise KeyError('LanePhotoMetricAug needs results["img"]')
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f'LanePhotoMetricAug expects an (H, W, 3) uint8 BGR image, got '
                             f'{img.dtype} {img.shape}')
        if np.random.rand() < self.motion_blur_prob:
            img = motion_blur(img, int(np.random.choice(self.motion_blur_sizes)),
                              np.random.uniform(0.0, np.pi))
        if np.random.rand() < self.brightness_contrast_prob:
            img = adjust_brightness_contrast(
                img, 1.0 + np.random.uniform(-self.contrast_limit, self.contrast_limit),
                np.random.uniform(-self.brightness_limit, self.brightness_limit))
        if np.random.rand() < self.color_jitter_prob:
            img = self._color_jitter(img)
        results['img'] = img
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(motion_blur_prob={self.motion_blur_prob}, '
                f'motion_blur_limit={self.motion_blur_limit}, '
                f'brightness_contrast_prob={self.brightness_contrast_prob}, '
                f'brightness_limit={self.brightness_limit}, '
                f'contrast_limit={self.contrast_limit}, '
                f'color_jitter_prob={self.color_jitter_prob}, '
                f'color_jitter={self.color_jitter})')
