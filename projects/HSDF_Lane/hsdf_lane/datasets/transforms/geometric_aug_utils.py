# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Camera bookkeeping shared by the geometric augmentations (docs/data_preparation.md, "Geometric
augmentation").

Pixel convention: OpenCV centres (pixel ``i`` is centred at ``u = i``), the convention of
``cv2.warpAffine`` / ``cv2.warpPerspective`` and of the network input's K
(docs/frames_and_cameras.md, "Pixel conventions"). An image operation that moves the content at
pixel ``(u, v)`` to ``A @ (u, v, 1)`` (``A`` a 3 x 3 affine pixel map) turns K into ``A @ K``.

``ori_intrinsic`` (set by :class:`LaneResize`, the camera :class:`GenerateImageLaneTargets`
projects with onto an ``ori_shape`` image) is updated with the same operation written in the
pixels of the ``ori_shape`` image: ``P^-1 @ A @ P``, where ``P`` is the pixel-centre resize
``ori_shape -> img_shape`` (``u' = (u + 0.5) * r - 0.5``: how ``mmcv.imresize`` moves the
content and how the 2D targets map the ``ori_shape`` image onto their maps). So the 2D targets
follow the image content exactly.
"""
from typing import List, Sequence, Tuple

import numpy as np

from ...structures.camera_frames import OPENCV_TO_WAYMO_CAM, check_matrix, project_to_image

#: Keys of targets that must be generated after a geometric augmentation.
TARGET_KEYS = ('gt_bev_targets', 'gt_image_targets')


def check_placement(results: dict, name: str, required: Sequence[str]) -> None:
    """KeyError / RuntimeError when a geometric augmentation sits at the wrong pipeline place.

    Args:
        results (dict): the pipeline results.
        name (str): the transform's class name, for the message.
        required (Sequence[str]): keys that must be present (e.g. ``img``, ``intrinsic``).
    """
    for key in required:
        if key not in results:
            raise KeyError(f'{name} needs results["{key}"]')
    present = [key for key in TARGET_KEYS if key in results]
    if present:
        raise RuntimeError(f'{name} must come before the target generators in the pipeline: '
                           f'results already hold {present}, which would not follow the new '
                           'image and camera')


def image_shape(results: dict, name: str) -> Tuple[int, int]:
    """(H, W) of ``results['img']``; KeyError / ValueError when it is not an (H, W[, C]) image."""
    if 'img' not in results:
        raise KeyError(f'{name} needs results["img"]')
    img = results['img']
    if not isinstance(img, np.ndarray) or img.ndim not in (2, 3) or min(img.shape[:2]) < 1:
        raise ValueError(f'{name}: results["img"] must be an (H, W) or (H, W, C) array, got '
                         f'{getattr(img, "shape", type(img).__name__)}')
    return int(img.shape[0]), int(img.shape[1])


def pixel_centre_resize(src_shape: Sequence[int], dst_shape: Sequence[int]) -> np.ndarray:
    """3 x 3 pixel map of a pixel-centre resize ``src_shape -> dst_shape`` ((H, W) each).

    Returns:
        np.ndarray: (3, 3) float64, ``u' = (u + 0.5) * W_dst / W_src - 0.5`` and the same in v.
    """
    ratio_x = float(dst_shape[1]) / float(src_shape[1])
    ratio_y = float(dst_shape[0]) / float(src_shape[0])
    return np.array([[ratio_x, 0., 0.5 * ratio_x - 0.5], [0., ratio_y, 0.5 * ratio_y - 0.5],
                     [0., 0., 1.]])


def update_intrinsics(results: dict, pixel_map: np.ndarray, mirror_x: bool = False) -> None:
    """Apply an affine pixel map of the image to ``intrinsic`` and, if present, ``ori_intrinsic``.

    ``K' = A @ K @ diag(-1, 1, 1)`` with ``mirror_x`` (the camera frame is mirrored too: see
    :class:`LaneRandomFlip`), ``K' = A @ K`` otherwise. ``ori_intrinsic`` gets the map conjugated
    into the pixels of ``ori_shape`` (module docstring).

    Args:
        results (dict): pipeline results with ``intrinsic`` (3, 3) of ``img`` (modified in place).
        pixel_map (np.ndarray): (3, 3) affine map A of ``img`` pixels, last row 0 0 1.
        mirror_x (bool): whether the camera x axis is mirrored. Defaults to False.
    """
    mirror = np.diag([-1.0 if mirror_x else 1.0, 1.0, 1.0])
    intrinsic = check_matrix(results['intrinsic'], (3, 3), 'results["intrinsic"]')
    results['intrinsic'] = pixel_map @ intrinsic @ mirror
    if results.get('ori_intrinsic') is not None:
        ori_intrinsic = check_matrix(results['ori_intrinsic'], (3, 3), 'results["ori_intrinsic"]')
        img_shape = results['img'].shape[:2]
        ori_shape = results.get('ori_shape', img_shape)[:2]
        resize = pixel_centre_resize(ori_shape, img_shape)
        ori_map = np.linalg.inv(resize) @ pixel_map @ resize
        results['ori_intrinsic'] = ori_map @ ori_intrinsic @ mirror


def target_camera(results: dict) -> Tuple[np.ndarray, Tuple[int, int]]:
    """The camera the 2D targets project with: (``ori_intrinsic``, ``ori_shape``) when LaneResize
    has run, (``intrinsic``, ``img_shape``) otherwise (as :class:`GenerateImageLaneTargets`)."""
    if results.get('ori_intrinsic') is not None:
        return (np.asarray(results['ori_intrinsic'],
                           np.float64), tuple(results.get('ori_shape', results['img'].shape)[:2]))
    return np.asarray(results['intrinsic'], np.float64), tuple(results['img'].shape[:2])


def hide_points_outside_image(results: dict, min_depth: float = 0.1) -> int:
    """Set the visibility of lane points outside the (new) image to 0.

    The rule of the synthetic generator and of OpenLane's visibility: a point is visible only
    when it projects inside ``[0, W - 1] x [0, H - 1]`` with depth > ``min_depth``. Points that
    were invisible stay invisible (they are occluded or out of range, which no warp can
    undo). Uses :func:`target_camera`.

    Args:
        results (dict): results with ``lanes_3d``, ``lane_visibility`` and ``ground2cam``.
        min_depth (float): minimum camera depth in metres. Defaults to 0.1.

    Returns:
        int: the number of points hidden.
    """
    if 'lanes_3d' not in results:
        return 0
    lanes, visibility = results['lanes_3d'], results['lane_visibility']
    if len(lanes) != len(visibility):
        raise ValueError(f'{len(lanes)} lanes but {len(visibility)} visibility arrays in results')
    intrinsic, (height, width) = target_camera(results)
    new_visibility: List[np.ndarray] = []
    hidden = 0
    for points, vis in zip(lanes, visibility):
        vis = np.asarray(vis)
        points = np.asarray(points, np.float64).reshape(-1, 3)
        if len(points) == 0:
            new_visibility.append(vis.copy())
            continue
        uv, depth = project_to_image(points, intrinsic, results['ground2cam'])
        with np.errstate(invalid='ignore'):
            inside = ((depth > min_depth) & (uv[:, 0] >= 0) & (uv[:, 0] <= width - 1)
                      & (uv[:, 1] >= 0) & (uv[:, 1] <= height - 1))
        hide = ~inside & (vis.reshape(-1) > 0)
        hidden += int(hide.sum())
        new_visibility.append(np.where(hide.reshape(vis.shape), 0, vis).astype(vis.dtype))
    results['lane_visibility'] = new_visibility
    return hidden


def rotation_x(angle: float) -> np.ndarray:
    """(3, 3) rotation about the x axis by ``angle`` radians."""
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[1., 0., 0.], [0., cos, -sin], [0., sin, cos]])


def rotation_z(angle: float) -> np.ndarray:
    """(3, 3) rotation about the z axis by ``angle`` radians."""
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[cos, -sin, 0.], [sin, cos, 0.], [0., 0., 1.]])


def rotate_waymo_extrinsic(extrinsic: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """OpenLane ``extrinsic`` (Waymo camera -> vehicle) of a camera rotated about its centre.

    The OpenCV camera coordinates of a world point change from ``p`` to ``R @ p``; in the
    Waymo camera frame (``M`` = OpenCV -> Waymo camera) that is ``M R M^T``, so
    ``E' = E @ [[M R^T M^T, 0], [0, 1]]`` (the camera position is unchanged).

    Args:
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle.
        rotation (np.ndarray): (3, 3) rotation R of the OpenCV camera frame.

    Returns:
        np.ndarray: (4, 4) float64.
    """
    extrinsic = check_matrix(extrinsic, (4, 4), 'results["extrinsic"]')
    block = np.eye(4)
    block[:3, :3] = OPENCV_TO_WAYMO_CAM @ rotation.T @ OPENCV_TO_WAYMO_CAM.T
    return extrinsic @ block
