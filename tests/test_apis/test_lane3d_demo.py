# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""demo/lane3d_demo.py on a synthetic frame: figure, and a prediction JSON the CLI accepts."""
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from lane_api_fixtures import synthetic_frame, write_tiny_config

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'demo'))
import lane3d_demo  # noqa: E402


@pytest.fixture(scope='module')
def setup(tmp_path_factory):
    frame = synthetic_frame(tmp_path_factory.mktemp('synthetic'))
    frame['config'] = write_tiny_config(tmp_path_factory.mktemp('config'))
    return frame


def test_demo_with_openlane_json_is_scored_by_the_cli(setup, tmp_path):
    out_dir = tmp_path / 'demo'
    result = lane3d_demo.main([setup['image'], setup['json'], setup['config'], '--out-dir',
                               str(out_dir)])
    figure = cv2.imread(result['figure'])
    assert figure.shape[0] == 720 and figure.shape[2] == 3
    expected_json = out_dir / 'predictions' / (os.path.splitext(setup['file_path'])[0] + '.json')
    assert Path(result['prediction']) == expected_json
    with open(expected_json) as handle:
        content = json.load(handle)
    assert content['file_path'] == setup['file_path']
    assert len(content['lane_lines']) == len(result['sample'].pred_lanes_3d.points)
    # the GT of the annotation JSON is attached (and drawn)
    assert len(result['sample'].gt_lanes_3d.points) > 0
    scores, frame_list = tmp_path / 'scores.json', tmp_path / 'list.txt'
    frame_list.write_text(setup['file_path'] + '\n')
    proc = subprocess.run([
        sys.executable, 'tools/eval_openlane.py', '--gt-dir', setup['gt_dir'], '--pred-dir',
        str(out_dir / 'predictions'), '--test-list', str(frame_list), '--no-progress', '--out',
        str(scores)
    ], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(scores) as handle:
        metrics = json.load(handle)
    assert metrics['frames'] == 1
    assert metrics['pred_count'] == len(content['lane_lines'])


def test_demo_with_a_small_camera_file(setup, tmp_path):
    with open(setup['json']) as handle:
        annotation = json.load(handle)
    camera = tmp_path / 'camera.json'
    camera.write_text(json.dumps(dict(intrinsic=annotation['intrinsic'],
                                      extrinsic=annotation['extrinsic'])))
    result = lane3d_demo.main([setup['image'], str(camera), setup['config'], '--out-dir',
                               str(tmp_path / 'out'), '--color-by', 'category'])
    name = os.path.basename(setup['image'])
    assert Path(result['prediction']) == tmp_path / 'out' / 'predictions' / (
        os.path.splitext(name)[0] + '.json')
    assert 'gt_lanes_3d' not in result['sample']
    assert np.asarray(cv2.imread(result['figure'])).any()
    # --no-gt with the annotation JSON: its camera only, so the same prediction and figure
    only_camera = lane3d_demo.main([setup['image'], setup['json'], setup['config'], '--out-dir',
                                    str(tmp_path / 'no_gt'), '--color-by', 'category',
                                    '--no-gt'])
    assert 'gt_lanes_3d' not in only_camera['sample']
    np.testing.assert_array_equal(cv2.imread(only_camera['figure']), cv2.imread(result['figure']))


def test_demo_with_a_gt_height_map_adds_its_panels(setup, tmp_path):
    """--height-map attaches the GT map on the model grid: GT and error panels appear and the
    figure is drawn without a matplotlib layout warning."""
    from mmengine.config import Config

    from projects.HSDF_Lane.hsdf_lane.structures.bev_grid import BEVGrid
    grid = BEVGrid.from_cfg(Config.fromfile(setup['config']).model.bev_grid)
    rows, cols = grid.shape
    height = np.linspace(-1.0, 1.0, rows * cols, dtype=np.float32).reshape(rows, cols)
    mask = np.ones((rows, cols), np.float32)
    mask[0] = 0.0
    path = tmp_path / 'height.npy'
    np.save(path, np.stack([height, mask]))
    with_map = tmp_path / 'with_map'
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        result = lane3d_demo.main([setup['image'], setup['json'], setup['config'], '--out-dir',
                                   str(with_map), '--height-map', str(path)])
    gt_map = result['sample'].gt_height_map
    np.testing.assert_allclose(np.asarray(gt_map.height)[0, 1:], height[1:])
    assert np.asarray(gt_map.mask)[0, 0].max() == 0
    without = lane3d_demo.main([setup['image'], setup['json'], setup['config'], '--out-dir',
                                str(tmp_path / 'without')])
    # two more columns (GT map, error map) make the figure wider
    assert cv2.imread(result['figure']).shape[1] > cv2.imread(without['figure']).shape[1]
    with pytest.raises(Exception, match='nope.npy'):
        lane3d_demo.main([setup['image'], setup['json'], setup['config'], '--out-dir',
                          str(tmp_path), '--height-map', str(tmp_path / 'nope.npy')])


def test_demo_bad_camera_file(setup, tmp_path):
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps(dict(intrinsic=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])))
    with pytest.raises(ValueError, match='extrinsic'):
        lane3d_demo.main([setup['image'], str(bad), setup['config'], '--out-dir', str(tmp_path)])
    with pytest.raises(FileNotFoundError, match='nope.json'):
        lane3d_demo.main([setup['image'], str(tmp_path / 'nope.json'), setup['config'],
                          '--out-dir', str(tmp_path)])
