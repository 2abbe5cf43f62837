# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The OpenLane-sized evaluation set of ``tools/benchmarks/benchmark_openlane_eval.py``.

About 280 KB of GT JSON per frame: lanes of 500-1800 points in the Waymo camera frame running
far beyond the visible range, 17-29 % of the points visible, ``uv`` sampled separately, plus
official-format predictions (noisy copies of 85 % of the lanes and some false positives).
"""
import json
import os
import os.path as osp

import numpy as np

from projects.HSDF_Lane.hsdf_lane_core.camera_frames import (
    ground_to_openlane_lane, openlane_lane_to_ground)

#: OpenLane category ids the set draws from.
CATEGORIES = (1, 2, 3, 5, 7, 8, 10, 20, 21)


def make_extrinsic(rng: np.random.Generator) -> np.ndarray:
    """A Waymo front-camera -> vehicle transform with a small random attitude."""
    pitch, roll, yaw = rng.normal(0.0, 0.01, 3)
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), \
        np.cos(roll), np.sin(roll)
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ \
        np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ \
        np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    extrinsic[:3, 3] = (1.54 + rng.normal(0, 0.01), -0.02, 2.11 + rng.normal(0, 0.01))
    return extrinsic


def make_frame(rng: np.random.Generator, file_path: str):
    """One GT dict (OpenLane format) and its prediction dict (official format)."""
    extrinsic = make_extrinsic(rng)
    curvature, slope = rng.normal(0, 2e-4), rng.normal(0, 3e-3)
    gt_lanes, pred_lanes = [], []
    for idx in range(int(rng.integers(4, 7))):
        count = int(rng.integers(500, 1800))
        forward = 2.0 + np.cumsum(rng.uniform(0.15, 0.3, count))
        offset = (idx - 2.5) * 3.6 + rng.normal(0, 0.2)
        ground = np.stack([
            offset + curvature * forward**2, forward,
            -2.1 + slope * forward + rng.normal(0, 0.01, count)
        ],
                          axis=1)
        visible = np.zeros(count)
        visible[:int(count * rng.uniform(0.17, 0.29))] = 1.0
        uv_count = int(count * rng.uniform(0.4, 0.6))
        uv = np.stack([rng.uniform(0, 1920, uv_count), np.linspace(1280, 640, uv_count)])
        category = int(rng.choice(CATEGORIES))
        gt_lanes.append(
            dict(category=category,
                 visibility=visible.tolist(),
                 uv=np.round(uv, 6).tolist(),
                 xyz=np.round(ground_to_openlane_lane(ground, extrinsic), 6).tolist(),
                 attribute=0,
                 track_id=idx))
        if rng.random() < 0.85:
            seen = openlane_lane_to_ground(np.array(gt_lanes[-1]['xyz']), extrinsic)
            seen = seen[visible > 0]
            y = np.arange(3.0, seen[-1, 1], rng.uniform(1.5, 4.0))
            noise = rng.normal(0, rng.uniform(0.05, 0.4), y.shape)
            pred = np.stack([
                np.interp(y, seen[:, 1], seen[:, 0]) + noise, y,
                np.interp(y, seen[:, 1], seen[:, 2]) + rng.normal(0, 0.05, y.shape)
            ],
                            axis=1)
            pred_category = category if rng.random() < 0.8 else int(rng.choice(CATEGORIES))
            pred_lanes.append(dict(xyz=np.round(pred, 5).tolist(), category=pred_category))
    if rng.random() < 0.3:
        y = np.arange(3.0, 60.0, 2.0)
        fake = np.stack([np.full_like(y, rng.uniform(-9, 9)), y, np.full_like(y, -2.0)], axis=1)
        pred_lanes.append(dict(xyz=fake.tolist(), category=1))
    gt = dict(file_path=file_path,
              intrinsic=[[2059.0, 0.0, 935.1], [0.0, 2059.0, 635.0], [0.0, 0.0, 1.0]],
              extrinsic=extrinsic.tolist(),
              pose=np.eye(4).tolist(),
              lane_lines=gt_lanes)
    return gt, dict(file_path=file_path, lane_lines=pred_lanes)


def write_set(root: str, num_frames: int, seed: int = 0) -> float:
    """Write ``num_frames`` GT/prediction pairs and a list file; return the GT size in MB."""
    rng = np.random.default_rng(seed)
    lines, total = [], 0
    for idx in range(num_frames):
        segment = f'segment-{1000 + idx // 200}_with_camera_labels'
        rel = f'validation/{segment}/{1500000000000000 + idx * 100000}'
        gt, pred = make_frame(rng, rel + '.jpg')
        for sub, content in (('gt', gt), ('pred', pred)):
            path = osp.join(root, sub, rel + '.json')
            os.makedirs(osp.dirname(path), exist_ok=True)
            with open(path, 'w') as handle:
                handle.write(json.dumps(content))
            total += os.path.getsize(path) if sub == 'gt' else 0
        lines.append(rel + '.jpg')
    with open(osp.join(root, 'test_list.txt'), 'w') as handle:
        handle.write('\n'.join(lines) + '\n')
    return total / 1e6
