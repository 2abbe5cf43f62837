# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.structures import (apollo_ground2cam, ground_to_openlane_lane,
                                                     openlane_ground2cam,
                                                     openlane_lane_to_ground,
                                                     project_to_image, scale_intrinsic)


def _extrinsic(pitch_deg=0.0, height=2.115):
    """Waymo camera -> vehicle with a pitch (camera nose down) and t = (1.544, -0.023, h)."""
    pitch = np.radians(pitch_deg)
    rot_y = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0],
                      [-np.sin(pitch), 0, np.cos(pitch)]])
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rot_y
    extrinsic[:3, 3] = [1.544, -0.023, height]
    return extrinsic


def test_identity_rotation_lane_to_ground_by_hand():
    # Waymo camera point (forward 10, left 1, up -2.115) with the camera 2.115 m above the
    # vehicle origin: ground frame x right = -1, y forward = 10, z = 0 (x/y translation dropped).
    xyz = np.array([[10.0, 20.0], [1.0, -2.0], [-2.115, -2.0]])
    ground = openlane_lane_to_ground(xyz, _extrinsic())
    np.testing.assert_allclose(ground, [[-1.0, 10.0, 0.0], [2.0, 20.0, 0.115]], atol=1e-12)
    np.testing.assert_allclose(ground_to_openlane_lane(ground, _extrinsic()), xyz, atol=1e-12)


def test_pitched_camera_rotates_points_into_vehicle_orientation():
    # A camera pitched down by 90 deg looks at the ground: its forward axis is the vehicle's -z.
    extrinsic = _extrinsic(pitch_deg=90.0)
    ground = openlane_lane_to_ground(np.array([[2.0], [0.0], [0.0]]), extrinsic)
    np.testing.assert_allclose(ground[0], [0.0, 0.0, 2.115 - 2.0], atol=1e-12)


def test_projection_by_hand():
    intrinsic = np.array([[1000.0, 0, 480], [0, 1000.0, 320], [0, 0, 1]])
    ground2cam = openlane_ground2cam(_extrinsic(height=2.0))
    uv, depth = project_to_image(np.array([[1.0, 10.0, 0.0], [0.0, -5.0, 0.0]]), intrinsic,
                                 ground2cam)
    np.testing.assert_allclose(uv[0], [480 + 100.0, 320 + 200.0])
    assert depth[0] == pytest.approx(10.0) and depth[1] < 0


def test_apollo_ground2cam_by_hand():
    matrix = apollo_ground2cam(1.5, 0.0)
    cam = matrix @ np.array([0.0, 10.0, 0.0, 1.0])
    np.testing.assert_allclose(cam[:3], [0.0, 1.5, 10.0], atol=1e-12)


def test_scale_intrinsic():
    scaled = scale_intrinsic(np.array([[2000.0, 0, 960], [0, 2000.0, 640], [0, 0, 1]]),
                             800 / 1920, 600 / 1280)
    np.testing.assert_allclose(scaled[0], [2000 * 800 / 1920, 0, 400])
    np.testing.assert_allclose(scaled[1], [0, 2000 * 600 / 1280, 300])


@pytest.mark.parametrize('matrix, message', [
    (np.zeros((4, 4)), 'last row'),
    (np.diag([1.0, 1.0, 0.0, 1.0]), 'not invertible'),
    (np.full((4, 4), np.nan), 'NaN'),
    (np.eye(3), 'shape'),
])
def test_bad_extrinsic_names_the_argument(matrix, message):
    with pytest.raises(ValueError, match=f'extrinsic.*{message}|{message}.*extrinsic'):
        openlane_ground2cam(matrix)
