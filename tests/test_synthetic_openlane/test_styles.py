# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Scene styles and extra validation splits of the synthetic generator: the ``shifted`` style
differs in the documented ways, a split written under another name lands beside the default
set without touching it, loads through OpenLaneDataset via its frame list, and the CLI exposes
both (``--style``, ``--split-name``)."""
import glob
import json
import math
import os
import os.path as osp
import subprocess
import sys

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import OpenLaneDataset
from projects.HSDF_Lane.synthetic_openlane import (SCENE_STYLES, SPLIT_RECORD,
                                                   SyntheticSceneConfig,
                                                   generate_synthetic_openlane, sample_segment,
                                                   split_code, style_config)
from projects.HSDF_Lane.synthetic_openlane.styles import SAMPLER_GRADE_LIMIT

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
SPLIT = 'validation_shifted'
SIZE = (128, 96)


def _files(root):
    paths = sorted(glob.glob(osp.join(root, '**', '*.*'), recursive=True))
    return {osp.relpath(p, root): open(p, 'rb').read() for p in paths}


def test_style_configs():
    assert style_config('default') == SyntheticSceneConfig()
    shifted = style_config('shifted')
    assert shifted.camera_height_range == (1.4, 2.4)
    assert shifted.camera_pitch_range == pytest.approx((-math.radians(3), math.radians(3)))
    assert shifted.max_grade == pytest.approx(0.0875, abs=1e-4) == SAMPLER_GRADE_LIMIT
    assert shifted.verge_colour != SyntheticSceneConfig().verge_colour
    assert shifted.weather_ranges['day']['ambient'] == (0.75, 1.3)
    assert shifted.weather_ranges['night'] == SyntheticSceneConfig().weather_ranges['night']
    with pytest.raises(ValueError, match="unknown scene style 'foggy'"):
        style_config('foggy')
    with pytest.raises(ValueError, match='verge_colour'):
        SyntheticSceneConfig(verge_colour=(0.2, 0.4, 1.5))


def test_split_codes():
    assert split_code('training') == 0 and split_code('validation') == 1
    assert split_code(SPLIT) == split_code(SPLIT) >= 2
    assert split_code(SPLIT) != split_code('validation_other')
    for bad in ('test', 'Validation', 'val-shifted', '', '1split'):
        with pytest.raises(ValueError, match='split must be'):
            split_code(bad)


def test_shifted_scenes_differ_in_the_documented_ways():
    default, shifted = SyntheticSceneConfig(frames_per_segment=1), style_config('shifted')
    heights, pitches, focals, grades, default_grades = [], [], [], [], []
    for index in range(40):
        scene = sample_segment(3, SPLIT, index, shifted, SIZE)
        heights.append(scene.extrinsic[2, 3])
        pitches.append(math.asin(-scene.extrinsic[2, 0]))
        focals.append(scene.intrinsic[0, 0] / SIZE[0])
        grades.append(np.abs(scene.road.profile.grade).max())
        default_grades.append(
            np.abs(sample_segment(3, 'validation', index, default, SIZE).road.profile.grade).max())
    assert 1.4 <= min(heights) and max(heights) <= 2.4
    assert min(heights) < 1.9 and max(heights) > 2.3  # beyond the default 2.0-2.2 m
    assert max(abs(p) for p in pitches) <= math.radians(3) + 1e-9
    assert min(pitches) < -math.radians(1.5)  # the default pitch stays above -1.15 deg
    assert 0.9 * 0.85 - 1e-6 <= min(focals) and max(focals) <= 0.9 * 1.15 + 1e-6
    assert max(focals) < 1.072 * 0.97  # every focal below the default's
    assert max(grades) <= SAMPLER_GRADE_LIMIT + 1e-12 and max(grades) > 0.07
    assert max(default_grades) <= 0.07 + 1e-12


def test_shifted_split_beside_the_default_set(tmp_path):
    root = str(tmp_path)
    generate_synthetic_openlane(root, 2, 2, seed=0, image_size=SIZE, progress=False,
                                scene_config=SyntheticSceneConfig(frames_per_segment=2))
    before = _files(root)
    summary = generate_synthetic_openlane(root, 0, 4, seed=0, image_size=(144, 96),
                                          scene_config=style_config('shifted'), progress=False,
                                          val_split=SPLIT)
    assert summary['frames'] == {'training': 0, SPLIT: 4}
    after = _files(root)
    record = json.loads(after.pop(SPLIT_RECORD))
    assert record['training'] == json.loads(before.pop(SPLIT_RECORD))['training']
    assert sorted(record) == ['training', 'validation', SPLIT]  # the new split's entry added
    assert {path: after[path] for path in before} == before  # nothing of the set changed
    new = sorted(set(after) - set(before))
    assert all(path.startswith((f'images/{SPLIT}/', f'lane3d_1000/{SPLIT}/',
                                f'heightmap_{SPLIT}/', f'lane3d_1000/test/{SPLIT}'))
               for path in new)
    listed = after[f'lane3d_1000/test/{SPLIT}.txt'].decode().splitlines()
    assert len(listed) == 4 and all(frame.startswith(f'{SPLIT}/') for frame in listed)
    for case in ('up_down', 'curve', 'night', 'extreme_weather', 'merge_split'):
        assert f'lane3d_1000/test/{SPLIT}/1000_{case}.txt' in after
    dataset = OpenLaneDataset(data_root=root, split='validation',
                              scenario_list=f'lane3d_1000/test/{SPLIT}.txt',
                              test_mode=True)
    assert len(dataset) == 4
    info = dataset.get_data_info(0)
    assert info['file_path'] in listed
    assert osp.isfile(info['img_path']) and osp.isfile(info['height_map_path'])
    assert f'heightmap_{SPLIT}' in info['height_map_path']
    for index in range(len(dataset)):
        height = np.asarray(dataset.get_data_info(index)['extrinsic'])[2, 3]
        assert 1.4 <= height <= 2.4
    annotation = json.loads(after[f'lane3d_1000/{listed[0][:-4]}.json'])
    assert annotation['intrinsic'][0][2] == pytest.approx(72, rel=0.05)  # its own image size
    with pytest.raises(ValueError, match='val_split must not be "training"'):
        generate_synthetic_openlane(root, 0, 1, image_size=SIZE, progress=False,
                                    val_split='training')


def _tool(*args):
    tool = osp.join(REPO_ROOT, 'tools', 'create_synthetic_openlane.py')
    env = dict(os.environ, PYTHONPATH=REPO_ROOT, OMP_NUM_THREADS='1')
    return subprocess.run([sys.executable, tool, *args], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=120, env=env)


def test_cli_style_and_split_name(tmp_path):
    shown = _tool('--style', 'shifted', '--set', 'camera_height_range=(1.5,2.0)', '--show-config')
    assert shown.returncode == 0, shown.stderr[-2000:]
    lines = shown.stdout.splitlines()  # the JSON follows any log lines of the imports
    config = json.loads('\n'.join(lines[lines.index('{'):]))
    assert config['camera_height_range'] == [1.5, 2.0]  # --set after the style
    assert config['max_grade'] == pytest.approx(SAMPLER_GRADE_LIMIT)
    refused = _tool('--out-dir', str(tmp_path), '--num-train', '2', '--num-val', '1',
                    '--split-name', SPLIT)
    assert refused.returncode == 2 and '--num-train 0' in refused.stderr
    help_text = _tool('--help').stdout
    assert '{' + ','.join(SCENE_STYLES) + '}' in help_text
    made = _tool('--out-dir', str(tmp_path), '--num-val', '1', '--style', 'shifted',
                 '--split-name', SPLIT, '--image-size', '96', '64')
    assert made.returncode == 0, made.stderr[-2000:]
    assert osp.isfile(osp.join(str(tmp_path), 'lane3d_1000', 'test', f'{SPLIT}.txt'))
    assert not osp.exists(osp.join(str(tmp_path), 'lane3d_1000', 'validation'))
