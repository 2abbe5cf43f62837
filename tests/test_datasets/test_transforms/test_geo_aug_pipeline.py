# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The geometric augmentations on rendered synthetic frames: after flip, scale/crop and camera
rotation the lanes projected with the updated camera still lie on the painted markings."""
import cv2
import numpy as np
import pytest
from mmcv.transforms import Compose

from projects.HSDF_Lane.hsdf_lane.datasets import OpenLaneDataset
from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.registry import TRANSFORMS
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import project_to_image

GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
SOLID_LABELS = (2, 8)  # white-solid, yellow-solid
IMAGE = (320, 480)


@pytest.fixture(scope='module')
def dataset(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synthetic_openlane'))
    generate_synthetic_openlane(root,
                                num_train=3,
                                num_val=1,
                                seed=5,
                                image_size=IMAGE[::-1],
                                progress=False)
    return OpenLaneDataset(data_root=root, split='training', bev_grid=GRID)


def _pipeline(augment: bool):
    steps = [dict(type='LoadLaneImageFromFile'), dict(type='LoadLaneHeightMap', bev_grid=GRID)]
    if augment:
        steps += [
            dict(type='LaneRandomFlip', bev_grid=GRID, prob=1.0),
            dict(type='LaneRandomScaleCrop', scale_range=(1.15, 1.15), prob=1.0),
            dict(type='LaneRandomCameraRotation', max_pitch_deg=3.0, max_roll_deg=3.0, prob=1.0)
        ]
    # the full-size "resize" keeps 1 px lines on the painted markings
    steps += [
        dict(type='LaneResize', size=IMAGE),
        dict(type='GenerateImageLaneTargets', output_size=IMAGE, thickness=1)
    ]
    return Compose([TRANSFORMS.build(step) for step in steps])


def _contrast(gray, mask):
    """Mean brightness on the mask minus 6 px beside it."""
    v, u = np.nonzero(mask)
    width = gray.shape[1]
    beside = np.mean([gray[v, np.clip(u + shift, 0, width - 1)].mean() for shift in (-6, 6)])
    return gray[v, u].mean() - beside


def _solid_lane_mask(results, intrinsic, ground2cam):
    """1 px polylines of the visible solid lanes, projected with the given camera."""
    mask = np.zeros(IMAGE, np.uint8)
    for points, vis, label in zip(results['lanes_3d'], results['lane_visibility'],
                                  results['lane_labels']):
        points = np.asarray(points, np.float64)[np.asarray(vis) > 0.5]
        if label not in SOLID_LABELS or len(points) < 2:
            continue
        uv, depth = project_to_image(points, intrinsic, ground2cam)
        uv = uv[depth > 0.1]
        cv2.polylines(mask, [np.rint(uv).astype(np.int32)], False, 1, 1)
    return mask


def test_augmented_camera_matches_the_augmented_image(dataset):
    np.random.seed(0)
    plain, augmented = _pipeline(False), _pipeline(True)
    contrasts = dict(plain=[], augmented=[], stale=[], image_targets=[])
    for index in range(len(dataset)):
        base = plain(dataset.get_data_info(index))
        out = augmented(dataset.get_data_info(index))
        assert out['flip'] and out['scale_crop'][0] == 1.15
        assert max(abs(angle) for angle in out['camera_rotation_deg']) > 0
        gray = cv2.cvtColor(out['img'], cv2.COLOR_BGR2GRAY).astype(np.float64)
        gray_plain = cv2.cvtColor(base['img'], cv2.COLOR_BGR2GRAY).astype(np.float64)
        mask = _solid_lane_mask(out, out['intrinsic'], out['ground2cam'])
        if mask.sum() < 100:
            continue
        contrasts['augmented'].append(_contrast(gray, mask))
        for shift in (-1.0, 1.0):  # the updated camera is the best aligned one
            moved = np.array(out['intrinsic'], np.float64)
            moved[0, 2] += shift
            shifted = _contrast(gray, _solid_lane_mask(out, moved, out['ground2cam']))
            assert shifted < contrasts['augmented'][-1], (index, shift)
        contrasts['plain'].append(
            _contrast(gray_plain, _solid_lane_mask(base, base['intrinsic'], base['ground2cam'])))
        # the unaugmented camera on the augmented image misses the paint
        contrasts['stale'].append(
            _contrast(gray, _solid_lane_mask(out, base['intrinsic'], base['ground2cam'])))
        # the 2D targets (projected with ori_intrinsic) lie on the paint too
        instance = out['gt_image_targets']['instance'][0]
        solid_ids = [i + 1 for i, label in enumerate(out['lane_labels']) if label in SOLID_LABELS]
        contrasts['image_targets'].append(_contrast(gray, np.isin(instance, solid_ids)))
    assert len(contrasts['augmented']) >= 2, contrasts
    # paint is much brighter than the asphalt beside it, as on the unaugmented frames
    assert min(contrasts['augmented']) > 20 and min(contrasts['image_targets']) > 20, contrasts
    # (interpolation blurs the 1-2 px markings: about 0.7 of the unaugmented contrast)
    assert min(contrasts['augmented']) > 0.5 * min(contrasts['plain']), contrasts
    assert max(contrasts['stale']) < 0.5 * min(contrasts['augmented']), contrasts
