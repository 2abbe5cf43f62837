# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Camera and ground frames of OpenLane and Apollo-Sim, written once and tested.

The one implementation of these conversions: the datasets, the synthetic generator and the
evaluation (whose GT reader converts every OpenLane lane with :func:`openlane_lane_to_ground`)
all use it. Frames (``docs/frames_and_cameras.md``):

* **Waymo camera** (OpenLane ``xyz`` and ``extrinsic``): x forward, y left, z up.
* **OpenCV camera** ("standard"): x right, y down, z forward. Intrinsics ``K`` act on it.
* **Ground frame** (OpenLane evaluation, predictions, height maps, our BEV grid): x right,
  y forward, z up, origin straight below the camera at the height of the vehicle-frame origin.

Every model input uses ``ground2cam``: the 4 x 4 rigid transform from the ground frame to the
OpenCV camera frame. Intrinsics ``K`` are 3 x 3 for the image the network sees.
"""
from typing import Optional, Sequence, Tuple

import numpy as np

#: M: OpenCV camera -> Waymo camera (x_w = z_s, y_w = -x_s, z_w = -y_s).
OPENCV_TO_WAYMO_CAM = np.array([[0., 0., 1.], [-1., 0., 0.], [0., -1., 0.]])
#: R_vg and R_gc of the OpenLane/PersFormer conversion.
R_VG = np.array([[0., 1., 0.], [-1., 0., 0.], [0., 0., 1.]])
R_GC = np.array([[1., 0., 0.], [0., 0., 1.], [0., -1., 0.]])
_WAYMO_TO_OPENCV_CAM = np.linalg.inv(OPENCV_TO_WAYMO_CAM)
_R_VG_INV = np.linalg.inv(R_VG)


def check_matrix(value, shape: Tuple[int, ...], name: str) -> np.ndarray:
    """Return ``value`` as a float64 array of ``shape``; ValueError naming ``name`` otherwise."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name} must be a numeric array of shape {shape}: {err}') from None
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} contains NaN or inf values')
    return array


def rigid_problem(rows: Sequence[Sequence[float]], name: str) -> Optional[str]:
    """Why the rows of a finite 4 x 4 matrix are not a homogeneous rigid transform (None if
    they are): the last row must be 0 0 0 1 and the rotation block invertible.

    Cheap enough to run on every evaluated frame (on Python floats): the last row is
    compared exactly before the tolerant test, the determinant is written out.
    """
    (a, b, c, _), (d, e, f, _), (g, h, i, _), last_row = rows
    last_row = list(last_row)
    if last_row != [0.0, 0.0, 0.0, 1.0] and not np.allclose(
            last_row, [0., 0., 0., 1.], atol=1e-6):
        return f'{name} must be homogeneous with last row [0, 0, 0, 1], got {last_row}'
    if abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)) < 1e-6:
        return f'{name} is not invertible (rotation block has determinant ~0)'
    return None


def check_rigid(matrix, name: str) -> np.ndarray:
    """Validate a 4 x 4 homogeneous rigid transform (finite, invertible, last row 0 0 0 1).

    Returns:
        np.ndarray: (4, 4) float64 matrix; ValueError naming ``name`` otherwise
        (:func:`check_matrix`, :func:`rigid_problem`).
    """
    matrix = check_matrix(matrix, (4, 4), name)
    problem = rigid_problem(matrix.tolist(), name)
    if problem is not None:
        raise ValueError(problem)
    return matrix


def _cam_to_ground_rotation(extrinsic: np.ndarray) -> np.ndarray:
    """``inv(R_vg) @ R_E @ R_vg @ R_gc`` of a checked (4, 4) OpenLane extrinsic: (3, 3)."""
    return _R_VG_INV @ extrinsic[:3, :3] @ R_VG @ R_GC


def openlane_opencv_cam_to_ground(extrinsic) -> np.ndarray:
    """E': OpenCV camera -> ground frame, from an OpenLane ``extrinsic`` (Waymo cam -> vehicle).

    The rotation is ``inv(R_vg) @ R_E @ R_vg @ R_gc``; the translation keeps only the camera
    height ``E[2, 3]`` (the ground origin sits straight below the camera).

    Args:
        extrinsic (array-like): (4, 4) Waymo camera -> vehicle transform.

    Returns:
        np.ndarray: (4, 4) float64 transform OpenCV camera -> ground frame.
    """
    extrinsic = check_rigid(extrinsic, 'extrinsic')
    cam_to_ground = np.eye(4)
    cam_to_ground[:3, :3] = _cam_to_ground_rotation(extrinsic)
    cam_to_ground[2, 3] = extrinsic[2, 3]
    return cam_to_ground


def openlane_ground2cam(extrinsic) -> np.ndarray:
    """Ground -> OpenCV camera transform (the model's ``ground2cam``) for an OpenLane frame.

    Args:
        extrinsic (array-like): (4, 4) Waymo camera -> vehicle transform.

    Returns:
        np.ndarray: (4, 4) float64, the inverse of :func:`openlane_opencv_cam_to_ground`.
    """
    return np.linalg.inv(openlane_opencv_cam_to_ground(extrinsic))


def openlane_lane_to_ground(xyz, extrinsic) -> np.ndarray:
    """Convert an OpenLane lane from the Waymo camera frame to the ground frame.

    ``p_g = E' @ inv(M) @ [xyz; 1]``.

    Args:
        xyz (array-like): (3, n) lane points in the Waymo camera frame (the JSON layout).
        extrinsic (array-like): (4, 4) Waymo camera -> vehicle transform.

    Returns:
        np.ndarray: (n, 3) float64 points (x right, y forward, z up).
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[0] != 3:
        raise ValueError(f'xyz must have shape (3, n), got {xyz.shape}')
    return openlane_lane_to_ground_unchecked(xyz, check_rigid(extrinsic, 'extrinsic'))


def openlane_lane_to_ground_unchecked(xyz: np.ndarray, extrinsic: np.ndarray) -> np.ndarray:
    """:func:`openlane_lane_to_ground` without the checks (the same arithmetic, the same
    numbers), for callers that validated both arrays already (the evaluation's GT reader).

    Args:
        xyz (np.ndarray): (3, n) float64 lane points in the Waymo camera frame.
        extrinsic (np.ndarray): (4, 4) float64 rigid Waymo camera -> vehicle transform.

    Returns:
        np.ndarray: (n, 3) float64 points in the ground frame.
    """
    height = np.array([[0.0], [0.0], [extrinsic[2, 3]]])  # E' translation (see above)
    return (_cam_to_ground_rotation(extrinsic) @ (_WAYMO_TO_OPENCV_CAM @ xyz) + height).T


def ground_to_openlane_lane(points, extrinsic) -> np.ndarray:
    """Inverse of :func:`openlane_lane_to_ground`: (n, 3) ground points -> (3, n) Waymo camera."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (n, 3), got {points.shape}')
    ground2cam = openlane_ground2cam(extrinsic)
    opencv_points = ground2cam[:3, :3] @ points.T + ground2cam[:3, 3:4]
    return OPENCV_TO_WAYMO_CAM @ opencv_points


def apollo_ground2cam(cam_height: float, cam_pitch: float) -> np.ndarray:
    """Apollo-Sim ground -> OpenCV camera: rotation about x by (pi/2 + pitch), t = (0, h, 0).

    Args:
        cam_height (float): camera height above the ground in metres.
        cam_pitch (float): camera pitch in radians (positive looks down).

    Returns:
        np.ndarray: (4, 4) float64 transform.
    """
    if not (np.isfinite(cam_height) and np.isfinite(cam_pitch)):
        raise ValueError(f'cam_height/cam_pitch must be finite, got {cam_height}, {cam_pitch}')
    angle = np.pi / 2 + cam_pitch
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[1., 0., 0., 0.], [0., cos, -sin, cam_height], [0., sin, cos, 0.],
                     [0., 0., 0., 1.]])


def project_to_image(points, intrinsic, ground2cam) -> Tuple[np.ndarray, np.ndarray]:
    """Project ground-frame points to pixels.

    Args:
        points (array-like): (n, 3) ground-frame points.
        intrinsic (array-like): (3, 3) camera matrix K.
        ground2cam (array-like): (4, 4) ground -> OpenCV camera.

    Returns:
        tuple[np.ndarray, np.ndarray]: ``uv`` (n, 2) pixel coordinates and ``depth`` (n,)
        camera z. Points with depth <= 0 are behind the camera; their uv is meaningless.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    intrinsic = check_matrix(intrinsic, (3, 3), 'intrinsic')
    ground2cam = check_rigid(ground2cam, 'ground2cam')
    cam = ground2cam[:3, :3] @ points.T + ground2cam[:3, 3:4]
    depth = cam[2]
    pix = intrinsic @ cam
    safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
    return (pix[:2] / safe).T, depth


def scale_intrinsic(intrinsic, scale_x: float, scale_y: float) -> np.ndarray:
    """K for an image resized by (scale_x, scale_y): rows 0 and 1 scaled."""
    intrinsic = check_matrix(intrinsic, (3, 3), 'intrinsic').copy()
    intrinsic[0] *= scale_x
    intrinsic[1] *= scale_y
    return intrinsic
