# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The synthetic OpenLane generator end to end: layout, determinism, workers, lists, CLI."""
import glob
import json
import os
import os.path as osp
import runpy
import sys

import cv2
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import load_openlane_json, unpack_lanes
from projects.HSDF_Lane.hsdf_lane_core.bev_grid import BEVGrid
from projects.HSDF_Lane.hsdf_lane_core.camera_frames import openlane_lane_to_ground
from projects.HSDF_Lane.synthetic_openlane import (SyntheticSceneConfig,
                                                   generate_synthetic_openlane, render_frame,
                                                   sample_segment)

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
SMALL = (320, 224)
CASES = ('up_down', 'curve', 'night', 'extreme_weather', 'merge_split')


def _files(root):
    paths = sorted(glob.glob(osp.join(root, '**', '*.*'), recursive=True))
    return {osp.relpath(p, root): open(p, 'rb').read() for p in paths}


def _generate(root, seed, workers=0, num_train=2, num_val=3):
    config = SyntheticSceneConfig(frames_per_segment=2)
    return generate_synthetic_openlane(str(root),
                                       num_train,
                                       num_val,
                                       seed=seed,
                                       image_size=SMALL,
                                       workers=workers,
                                       scene_config=config,
                                       progress=False)


def test_layout_matches_openlane(tmp_path):
    summary = _generate(tmp_path, seed=0)
    assert summary['frames'] == dict(training=2, validation=3)
    files = _files(tmp_path)
    images = [p for p in files if p.endswith('.jpg')]
    assert len(images) == 5 and len([p for p in files if p.endswith('.json')]) == 5 + 1
    assert [p for p in files if os.sep not in p] == ['synthetic_splits.json']  # the split record
    for image in images:
        split, segment, name = image.split(os.sep)[1:]
        stem = name[:-4]
        assert segment.startswith('segment-') and segment.endswith('_with_camera_labels')
        annotation = json.loads(files[osp.join('lane3d_1000', split, segment, stem + '.json')])
        assert annotation['file_path'] == f'{split}/{segment}/{stem}.jpg'
        height_map = np.load(osp.join(tmp_path, f'heightmap_{split}', segment, stem + '.npy'))
        assert height_map.shape == (2, 200, 48) and height_map.dtype == np.float32
        decoded = cv2.imread(osp.join(tmp_path, image))
        assert decoded.shape == (SMALL[1], SMALL[0], 3)
    lists = sorted(p for p in files if p.startswith(osp.join('lane3d_1000', 'test')))
    assert lists == sorted([osp.join('lane3d_1000', 'test', f'1000_{case}.txt') for case in CASES]
                           + [osp.join('lane3d_1000', 'test', 'validation.txt')])


def test_same_seed_same_bytes_across_workers_and_new_seed_differs(tmp_path):
    _generate(tmp_path / 'a', seed=4)
    _generate(tmp_path / 'b', seed=4, workers=2)
    _generate(tmp_path / 'c', seed=5)
    first, second, other = (_files(tmp_path / name) for name in 'abc')
    assert first == second
    json_first = sorted(v for k, v in first.items() if k.endswith('.json'))
    json_other = sorted(v for k, v in other.items() if k.endswith('.json'))
    assert not set(json_first) & set(json_other)
    maps = [
        np.load(osp.join(tmp_path, name, k)) for name, files in (('a', first), ('c', other))
        for k in sorted(files) if k.endswith('.npy')
    ][::5]
    assert not np.array_equal(maps[0], maps[1])


def test_annotations_load_with_the_openlane_parser(tmp_path):
    _generate(tmp_path, seed=2, num_train=2, num_val=0)
    scene = sample_segment(2, 'training', 0, SyntheticSceneConfig(frames_per_segment=2), SMALL)
    frame = render_frame(scene, 1)
    path = osp.join(tmp_path, 'lane3d_1000', 'training', scene.name, frame.timestamp + '.json')
    info = unpack_lanes(load_openlane_json(path, expected_file_path=frame.file_path))
    assert len(info['lanes_3d']) == len(frame.lanes)
    for points, lane in zip(info['lanes_3d'], frame.lanes):
        np.testing.assert_allclose(points, lane.ground, atol=1e-3)
    assert info['height_map_path'] == osp.join('heightmap_training', scene.name,
                                               frame.timestamp + '.npy')


def _chord_deviation(points):
    chord = points[-1] - points[0]
    relative = points - points[0]
    return np.abs(np.cross(chord, relative)).max() / np.linalg.norm(chord)


def test_scenario_lists_name_exactly_the_frames_that_satisfy_them(tmp_path):
    config = SyntheticSceneConfig(frames_per_segment=2,
                                  tight_curve_probability=0.6,
                                  vertical_curve_probability=0.6,
                                  merge_split_probability=1.0,
                                  weather_probabilities=dict(day=0.3, night=0.3, fog=0.2, rain=0.2))
    summary = generate_synthetic_openlane(str(tmp_path),
                                          0,
                                          16,
                                          seed=11,
                                          image_size=SMALL,
                                          scene_config=config,
                                          progress=False)
    weather = {
        sample_segment(11, 'validation', i, config, SMALL).name:
        sample_segment(11, 'validation', i, config, SMALL).weather.kind
        for i in range(8)
    }
    x, y = BEVGrid().cell_centers()
    expected = {case: [] for case in CASES}
    brightness = {True: [], False: []}
    for path in sorted(glob.glob(osp.join(tmp_path, 'lane3d_1000', 'validation', '*', '*'))):
        annotation = json.load(open(path))
        segment, stem = annotation['file_path'].split('/')[1], path[-23:-5]
        height_map = np.load(osp.join(tmp_path, 'heightmap_validation', segment, stem + '.npy'))
        near = (y <= 60.0) & (np.abs(x) <= 4.0) & (height_map[1] > 0.5)
        flags = dict(up_down=np.abs(height_map[0][near]).max() >= 1.0,
                     curve=False,
                     night=weather[segment] == 'night',
                     extreme_weather=weather[segment] in ('fog', 'rain'),
                     merge_split=False)
        for lane in annotation['lane_lines']:
            ground = openlane_lane_to_ground(lane['xyz'], annotation['extrinsic'])
            if lane['category'] not in (20, 21):
                ends = ground[:, 1].min(), ground[:, 1].max()
                flags['merge_split'] |= any(3.0 < end < 80.0 for end in ends)
            window = ground[(ground[:, 1] >= 3.0) & (ground[:, 1] <= 60.0), :2]
            if lane['attribute'] in (2, 3) and len(window) and np.ptp(window[:, 1]) >= 40.0:
                flags['curve'] |= _chord_deviation(window) >= 1.5
        for case in CASES:
            if flags[case]:
                expected[case].append(annotation['file_path'])
        image = cv2.imread(osp.join(tmp_path, 'images', annotation['file_path']))
        brightness[flags['night']].append(image.mean())
    for case in CASES:
        listed = open(osp.join(tmp_path, 'lane3d_1000', 'test', f'1000_{case}.txt')).read()
        assert listed.splitlines() == sorted(expected[case]), case
        assert summary['scenarios'][case] == len(expected[case]) > 0, case
    assert max(brightness[True]) < 60.0 < min(brightness[False])


def test_command_line_tool(tmp_path, monkeypatch):
    out_dir = str(tmp_path / 'data')
    monkeypatch.setattr(sys, 'argv', [
        'create_synthetic_openlane.py', '--out-dir', out_dir, '--num-train', '1', '--num-val', '1',
        '--seed', '3', '--image-size', '256', '192', '--frames-per-segment', '1'
    ])
    runpy.run_path(osp.join(REPO_ROOT, 'tools', 'create_synthetic_openlane.py'),
                   run_name='__main__')
    images = glob.glob(osp.join(out_dir, 'images', '*', '*', '*.jpg'))
    assert len(images) == 2 and cv2.imread(images[0]).shape == (192, 256, 3)
    assert len(glob.glob(osp.join(out_dir, 'heightmap_*', '*', '*.npy'))) == 2


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match='workers'):
        generate_synthetic_openlane(str(tmp_path), 1, 1, workers=-1, progress=False)
    with pytest.raises(ValueError, match='image_size'):
        generate_synthetic_openlane(str(tmp_path), 1, 1, image_size=(32, 32), progress=False)
    with pytest.raises(ValueError, match='num_train and num_val'):
        generate_synthetic_openlane(str(tmp_path), -1, 1, progress=False)
    with pytest.raises(ValueError, match='split'):
        sample_segment(0, 'test', 0, SyntheticSceneConfig(), SMALL)
    with pytest.raises(ValueError, match='weather_probabilities'):
        sample_segment(0, 'training', 0, SyntheticSceneConfig(weather_probabilities=dict(snow=1.0)),
                       SMALL)
