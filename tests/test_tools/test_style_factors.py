# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/analysis_tools/style_factors.py: the factor splits are the shifted style taken apart,
each is generated once into the tool's own root and recorded (another request for the same
split is refused; the data root is only read), and a run of a random demo model on two tiny
factor splits reports the main job's figures per split."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.apis.style_factors import factor_overrides
from projects.HSDF_Lane.synthetic_openlane import SCENE_STYLES, SHIFTED_FACTORS, recorded_splits

REPO_ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location(
    'style_factors', REPO_ROOT / 'tools/analysis_tools/style_factors.py')
tool = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(tool)
DEMO = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'


def test_factor_splits_take_the_shifted_style_apart():
    splits = factor_overrides()
    assert list(splits) == list(tool.ROWS) == [
        'validation', 'surface', 'cross_section', 'lighting', 'camera', 'grades', 'image_size',
        'all']
    assert splits['validation'] is None and splits['image_size'] == {}
    assert splits['all'] == SCENE_STYLES['shifted']
    keys = [key for factor in SHIFTED_FACTORS.values() for key in factor]
    assert len(keys) == len(set(keys)) == len(SCENE_STYLES['shifted'])  # disjoint, complete
    assert SHIFTED_FACTORS['camera']['camera_height_range'] == (1.4, 2.4)


def _maps(root, split):
    paths = sorted((root / f'heightmap_{split}').rglob('*.npy'))
    return [(path.relative_to(root / f'heightmap_{split}'), np.load(path)) for path in paths]


@pytest.mark.slow
def test_run_on_the_validation_split_and_its_camera_split(tmp_path, capsys):
    """About 10 s on 2 cores (in this process): 2 validation frames at 192 x 128, a randomly
    initialised demo model."""
    import torch

    from projects.HSDF_Lane.hsdf_lane.apis import init_lane_model
    from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import OpenLaneDataset
    from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
    root = tmp_path / 'data'
    generate_synthetic_openlane(str(root), 0, 2, seed=0, image_size=(192, 128), progress=False)
    torch.manual_seed(0)
    checkpoint = tmp_path / 'random.pth'
    torch.save(dict(state_dict=init_lane_model(str(REPO_ROOT / DEMO)).state_dict(), meta={}),
               checkpoint)
    out = tmp_path / 'factors.json'
    workers = ['--cfg-options', 'test_dataloader.num_workers=0', 'val_dataloader.num_workers=0']
    argv = [str(REPO_ROOT / DEMO), str(checkpoint), '--data-root', str(root), '--work-dir',
            str(tmp_path / 'work'), '--factors', 'validation', 'camera', '--num-frames', '2',
            '--image-size', '192', '128', '--workers', '0', '--out', str(out)]
    capsys.readouterr()
    before = sorted(path.relative_to(root) for path in root.rglob('*'))
    tool.main(argv + workers)
    assert sorted(path.relative_to(root) for path in root.rglob('*')) == before
    factors = tmp_path / 'data_factors'  # the default --factor-root
    printed = capsys.readouterr().out
    assert printed.count('==> generating factor_') == 1
    table = printed[printed.index('Checkpoint '):].splitlines()
    assert table[1].startswith('split') and 'slopes 3-20 / 20-40' in table[1]
    assert [line.split()[0] for line in table[2:4]] == ['validation', 'camera']
    report = json.loads(out.read_text())
    assert list(report['splits']) == ['validation', 'camera']
    assert report['splits']['validation']['split'] == 'validation'
    for row in report['splits'].values():
        assert row['frames'] == 2
        assert row['height_to_flat_ratio'] == pytest.approx(
            row['height_mae'] / row['flat_ground_height_mae'])
        assert list(row['slopes']) == ['3-20', '20-40', '40-60', '60-80', '80-103']
    assert report['splits']['camera']['split'] == 'factor_camera'
    assert report['factor_root'] == str(factors)
    entry = recorded_splits(str(factors))['factor_camera']
    assert (entry['frames'], entry['image_size'], entry['seed'], entry['seed_split']) == (
        2, [192, 128], 0, 'validation')
    assert entry['configs'][0]['camera_height_range'] == [1.4, 2.4]
    # the validation drives seen by other cameras: the same roads (height maps in the ground
    # frame), camera heights from the shifted range
    validation, camera = _maps(root, 'validation'), _maps(factors, 'factor_camera')
    assert len(camera) == 2 and [p for p, _ in camera] == [p for p, _ in validation]
    for (_, ours), (_, theirs) in zip(camera, validation):
        np.testing.assert_array_equal(ours, theirs)
    heights = {}
    for split, split_root in (('validation', root), ('factor_camera', factors)):
        dataset = OpenLaneDataset(data_root=str(split_root), split='validation', test_mode=True,
                                  scenario_list=f'lane3d_1000/test/{split}.txt')
        heights[split] = [np.asarray(dataset.get_data_info(i)['extrinsic'])[2, 3]
                          for i in range(2)]
    assert all(1.4 <= h <= 2.4 for h in heights['factor_camera'])
    assert all(abs(a - b) > 1e-3 for a, b in zip(heights['validation'], heights['factor_camera']))
    # the split is reused as it is; another frame count for it is refused
    tool.main(argv[:-2] + ['--factors', 'camera'] + workers)
    assert '==> using factor_camera' in capsys.readouterr().out
    with pytest.raises(SystemExit, match='factor_camera: frames 1 asked, 2 there'):
        tool.main(argv[:-2] + ['--factors', 'camera', '--num-frames', '1'])
    with pytest.raises(SystemExit, match='--factor-root must not be the data root'):
        tool.main(argv[:-2] + ['--factors', 'camera', '--factor-root', str(root)])
