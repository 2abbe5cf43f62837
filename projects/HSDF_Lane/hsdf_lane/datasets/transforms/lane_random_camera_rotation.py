# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneRandomCameraRotation``: small pitch / roll of the camera about its centre, exactly."""
import math
from typing import Optional, Tuple

import cv2
import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.camera_frames import check_matrix, check_rigid
from .geometric_aug_utils import (check_placement, hide_points_outside_image, image_shape,
                                  rotate_waymo_extrinsic, rotation_x, rotation_z)
from .lane_random_scale_crop import INTERPOLATIONS

#: Largest accepted pitch / roll range in degrees (the warp stretches the image beyond it).
MAX_ANGLE_DEG = 20.0


def camera_rotation(pitch: float, roll: float) -> np.ndarray:
    """Rotation R of the OpenCV camera frame (x right, y down, z forward), angles in radians.

    ``R = R_z(roll) @ R_x(pitch)``: new camera coordinates of a world point are ``R @ p``.
    Positive pitch tilts the camera down (as Apollo's pitch, docs/frames_and_cameras.md): the
    old optical axis then appears above the image centre. Positive roll turns the image
    content clockwise on screen about the principal point.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    return rotation_z(roll) @ rotation_x(pitch)


@TRANSFORMS.register_module()
class LaneRandomCameraRotation(BaseTransform):
    """Random pitch / roll of the camera about its optical centre, as an exact image warp.

    A camera that only rotates (``p -> R p``, same centre) sees the same rays, so the new
    image is exactly the old one warped by the homography ``H = K R K^-1``
    (``cv2.warpPerspective``, pixel centres; pixels from outside the old image are
    ``pad_val``). The camera follows: ``ground2cam' = [[R, 0], [0, 1]] @ ground2cam``, ``K``
    unchanged, the OpenLane ``extrinsic`` rotated alike (``geometric_aug_utils``). A ground
    point the old camera sees at pixel ``x`` is seen by the new camera at ``H x``. The ground
    frame, lanes and height map are unchanged (its origin stays below the camera). With
    ``update_visibility`` the lane points that leave the image get visibility 0, as in
    :class:`LaneRandomScaleCrop`.

    **Camera height cannot be jittered this way**: moving the camera centre changes which
    points occlude which and moves near points more than far ones (parallax), which no image
    warp reproduces; it would need re-rendering (the synthetic generator's camera-height
    options), so it is not offered here.

    ``ori_intrinsic`` (after :class:`LaneResize`) is kept. That is exact when ``intrinsic`` is
    the pixel-centre resize of ``ori_intrinsic``; with LaneResize's K scaling
    (``K_in = diag(s_x, s_y, 1) K``, docs/frames_and_cameras.md) the 2D targets move by
    ``(J - I) (s - 1) / 2`` input pixels against the content (J the warp's Jacobian): 0.03
    input pixels at 3 degrees on a 480 -> 288 resize. Placed before LaneResize (the demo
    config) it is exact for both.

    Required keys: ``img`` (H, W[, C]), ``intrinsic`` (3, 3), ``ground2cam`` (4, 4).
    Modified keys: ``img`` (same shape and dtype), ``ground2cam``, ``extrinsic`` and
    ``lane_visibility`` when present. Added keys: ``camera_rotation_deg`` ``(pitch, roll)``
    or None.

    Args:
        max_pitch_deg (float): pitch ~ U(-max, max) degrees. Defaults to 2.0.
        max_roll_deg (float): roll ~ U(-max, max) degrees. Defaults to 2.0.
        prob (float): probability of applying it. Defaults to 0.5.
        pad_val (float): value of the uncovered pixels. Defaults to 0.
        interpolation (str): ``'nearest'``, ``'bilinear'`` or ``'bicubic'``. Defaults to
            ``'bilinear'``.
        update_visibility (bool): hide the lane points outside the new image. Defaults to True.
        min_depth (float): minimum camera depth (m) of a visible point. Defaults to 0.1.
    """

    def __init__(self,
                 max_pitch_deg: float = 2.0,
                 max_roll_deg: float = 2.0,
                 prob: float = 0.5,
                 pad_val: float = 0.0,
                 interpolation: str = 'bilinear',
                 update_visibility: bool = True,
                 min_depth: float = 0.1) -> None:
        for field, value in (('max_pitch_deg', max_pitch_deg), ('max_roll_deg', max_roll_deg)):
            if not (math.isfinite(value) and 0.0 <= value <= MAX_ANGLE_DEG):
                raise ValueError(f'LaneRandomCameraRotation: {field} must be in '
                                 f'[0, {MAX_ANGLE_DEG}] degrees, got {value}')
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f'LaneRandomCameraRotation: prob must be in [0, 1], got {prob}')
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f'LaneRandomCameraRotation: interpolation must be one of '
                             f'{sorted(INTERPOLATIONS)}, got {interpolation!r}')
        self.max_pitch_deg = float(max_pitch_deg)
        self.max_roll_deg = float(max_roll_deg)
        self.prob = float(prob)
        self.pad_val = float(pad_val)
        self.interpolation = interpolation
        self.update_visibility = bool(update_visibility)
        self.min_depth = float(min_depth)

    @staticmethod
    def homography(intrinsic: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """``H = K R K^-1``: old pixel -> new pixel of a camera rotated by R; (3, 3) float64."""
        intrinsic = check_matrix(intrinsic, (3, 3), 'results["intrinsic"]')
        return intrinsic @ rotation @ np.linalg.inv(intrinsic)

    def apply(self, results: dict, pitch_deg: float, roll_deg: float) -> dict:
        """Rotate the camera by the given pitch and roll in degrees (no randomness).

        Args:
            results (dict): pipeline results (see the class docstring).
            pitch_deg (float): pitch, positive down.
            roll_deg (float): roll about the optical axis.

        Returns:
            dict: ``results``, modified.
        """
        name = type(self).__name__
        check_placement(results, name, ('img', 'intrinsic', 'ground2cam'))
        height, width = image_shape(results, name)
        rotation = camera_rotation(math.radians(pitch_deg), math.radians(roll_deg))
        warp = self.homography(results['intrinsic'], rotation)
        img = results['img']
        results['img'] = cv2.warpPerspective(img,
                                             warp, (width, height),
                                             flags=INTERPOLATIONS[self.interpolation],
                                             borderMode=cv2.BORDER_CONSTANT,
                                             borderValue=(self.pad_val, ) * 4).reshape(img.shape)
        rotation_4x4 = np.eye(4)
        rotation_4x4[:3, :3] = rotation
        results['ground2cam'] = rotation_4x4 @ check_rigid(results['ground2cam'],
                                                           'results["ground2cam"]')
        if results.get('extrinsic') is not None:
            results['extrinsic'] = rotate_waymo_extrinsic(results['extrinsic'], rotation)
        if self.update_visibility:
            hide_points_outside_image(results, self.min_depth)
        results['camera_rotation_deg'] = (float(pitch_deg), float(roll_deg))
        return results

    def sample_angles(self) -> Tuple[float, float]:
        """(pitch, roll) in degrees, each uniform in its range."""
        return (float(np.random.uniform(-self.max_pitch_deg, self.max_pitch_deg)),
                float(np.random.uniform(-self.max_roll_deg, self.max_roll_deg)))

    def transform(self, results: dict) -> Optional[dict]:
        """Draw the angles with probability ``prob`` and apply them."""
        if np.random.rand() >= self.prob:
            results['camera_rotation_deg'] = None
            return results
        return self.apply(results, *self.sample_angles())

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(max_pitch_deg={self.max_pitch_deg}, '
                f'max_roll_deg={self.max_roll_deg}, prob={self.prob}, pad_val={self.pad_val}, '
                f"interpolation='{self.interpolation}', "
                f'update_visibility={self.update_visibility}, min_depth={self.min_depth})')
