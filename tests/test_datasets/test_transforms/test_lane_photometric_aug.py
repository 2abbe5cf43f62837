# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import LanePhotoMetricAug
from projects.HSDF_Lane.hsdf_lane.datasets.transforms.photometric_aug import (
    adjust_brightness_contrast, blend_gray, motion_blur, shift_hue)


def _image():
    return np.random.RandomState(3).randint(0, 256, (40, 60, 3)).astype(np.uint8)


def test_zero_probabilities_are_identity():
    img = _image()
    aug = LanePhotoMetricAug(motion_blur_prob=0., brightness_contrast_prob=0., color_jitter_prob=0.)
    np.testing.assert_array_equal(aug(dict(img=img.copy()))['img'], img)


def test_brightness_contrast_formula():
    img = np.array([[[0, 100, 200]]], np.uint8)
    out = adjust_brightness_contrast(img, alpha=1.2, beta=0.1)
    # 0 * 1.2 + 25.5 -> 26 (rounded), 100 * 1.2 + 25.5 = 145.5 -> 146, 200 * 1.2 + 25.5 -> 255
    assert out[0, 0].tolist() == [26, 146, 255]


def test_motion_blur_keeps_flat_images_and_blurs_edges():
    flat = np.full((20, 20, 3), 77, np.uint8)
    np.testing.assert_array_equal(motion_blur(flat, 5, 0.3), flat)
    edge = np.zeros((21, 21, 3), np.uint8)
    edge[:, 10:] = 255
    blurred = motion_blur(edge, 5, 0.0)  # horizontal line kernel of 5 pixels
    assert blurred[10, 8, 0] == round(255 * 1 / 5) and blurred[10, 11, 0] == round(255 * 4 / 5)
    assert blurred[10, 0, 0] == 0 and blurred[10, 20, 0] == 255


def test_saturation_zero_gives_grey_and_hue_shift_rotates_colour():
    img = _image()
    grey = blend_gray(img, 0.0, per_pixel=True)
    assert np.abs(grey[..., 0].astype(int) - grey[..., 2]).max() == 0
    blue = np.zeros((1, 1, 3), np.uint8)
    blue[..., 0] = 255
    # hue of pure blue is 240 deg; + 1/3 turn -> 360 deg = red
    assert shift_hue(blue, 1 / 3)[0, 0].tolist() == [0, 0, 255]


def test_always_on_augmentation_is_seeded_and_keeps_dtype():
    aug = LanePhotoMetricAug(motion_blur_prob=1., brightness_contrast_prob=1., color_jitter_prob=1.)
    np.random.seed(0)
    first = aug(dict(img=_image()))['img']
    np.random.seed(0)
    second = aug(dict(img=_image()))['img']
    np.testing.assert_array_equal(first, second)
    assert first.dtype == np.uint8 and first.shape == (40, 60, 3)
    assert not np.array_equal(first, _image())


def test_invalid_arguments_and_inputs():
    with pytest.raises(ValueError, match='motion_blur_prob'):
        LanePhotoMetricAug(motion_blur_prob=1.5)
    with pytest.raises(ValueError, match='motion_blur_limit'):
        LanePhotoMetricAug(motion_blur_limit=(1, 7))
    with pytest.raises(ValueError, match='uint8 BGR'):
        LanePhotoMetricAug()(dict(img=np.zeros((4, 4, 3), np.float32)))
