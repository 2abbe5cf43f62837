# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/analysis_tools/swap_gt_outputs.py (hsdf_lane/evaluation/gt_swap.py): GT maps swapped in
give the expected scores."""
import json
import os
import runpy
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import save_checkpoint
from mmengine.structures import PixelData

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.evaluation import gt_swap
from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.structures import LaneDataSample

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG = REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'


def _load_tool():
    """The scoring module with the command line's ``main``."""
    main = runpy.run_path(str(REPO_ROOT / 'tools/analysis_tools/swap_gt_outputs.py'),
                          run_name='swap_gt_outputs')['main']
    return SimpleNamespace(**vars(gt_swap), main=main)


def test_swapped_outputs_replace_only_the_named_maps():
    tool = _load_tool()
    sample = LaneDataSample()
    instance = torch.zeros(1, 3, 4, dtype=torch.long)
    instance[0, :, 1] = 1
    instance[0, :, 3] = 2
    sample.gt_bev_targets = PixelData(seg=(instance > 0).float(), instance=instance,
                                      offset=torch.full((1, 3, 4), 0.25))
    sample.gt_height_map = PixelData(height=torch.full((1, 3, 4), 0.7))
    outputs = dict(seg=torch.zeros(1, 1, 3, 4), embedding=torch.zeros(1, 2, 3, 4),
                   offset=torch.zeros(1, 1, 3, 4), height=torch.zeros(1, 1, 3, 4))
    pred = tool.swapped_outputs(outputs, [sample], 'pred')
    assert all(pred[key] is outputs[key] for key in outputs)
    emb = tool.swapped_outputs(outputs, [sample], 'gt_embedding')
    assert emb['seg'] is outputs['seg'] and emb['embedding'].shape == (1, 3, 3, 4)
    assert torch.equal(emb['embedding'][0, :, 0, 3], torch.tensor([0.0, 0.0, 20.0]))
    seg = tool.swapped_outputs(outputs, [sample], 'gt_seg')
    assert torch.equal(seg['seg'][0, 0, 0], torch.tensor([-10.0, 10.0, -10.0, 10.0]))
    assert seg['offset'][0, 0, 0, 1].sigmoid().item() == pytest.approx(0.25)
    assert seg['offset'][0, 0, 0, 0].item() == 0.0 and seg['embedding'] is outputs['embedding']
    height = tool.swapped_outputs(outputs, [sample], 'gt_height')
    assert torch.all(height['height'] == 0.7) and height['seg'] is outputs['seg']


@pytest.fixture(scope='module')
def untrained(tmp_path_factory):
    """(data root, checkpoint of an untrained demo model)."""
    tmp_path = tmp_path_factory.mktemp('swap')
    root = str(tmp_path / 'data')
    generate_synthetic_openlane(root, 2, 3, seed=3, image_size=(320, 224), progress=False)
    init_default_scope('mmdet3d')
    model = MODELS.build(Config.fromfile(str(CONFIG)).model)
    checkpoint = str(tmp_path / 'untrained.pth')
    save_checkpoint(dict(state_dict=model.state_dict()), checkpoint)
    return root, checkpoint


def test_all_gt_maps_score_near_one_with_an_untrained_model(tmp_path, untrained, monkeypatch):
    """The CLI with --data-root, --work-dir and in-process loaders (num_workers=0 alone)."""
    tool = _load_tool()
    root, checkpoint = untrained
    out, work_dir = tmp_path / 'table.json', tmp_path / 'work'
    monkeypatch.setattr(sys, 'argv', [
        'swap_gt_outputs.py', str(CONFIG), checkpoint, '--data-root', root, '--work-dir',
        str(work_dir), '--out', str(out), '--cfg-options', 'train_dataloader.num_workers=0',
        'val_dataloader.num_workers=0', 'test_dataloader.num_workers=0'
    ])
    tool.main()
    table = json.loads(out.read_text())
    assert set(table) == set(tool.VARIANTS)
    assert table['gt_all']['F1'] >= 0.9 and table['gt_all']['x_error_close'] < 0.05
    assert table['gt_all']['z_error_close'] < 0.05
    assert table['pred']['F1'] < table['gt_all']['F1']
    assert list(work_dir.glob('*/*.log')), 'the Runner log goes to --work-dir'


def test_without_work_dir_nothing_is_written(tmp_path, untrained, monkeypatch):
    tool = _load_tool()
    root, checkpoint = untrained
    cfg = Config.fromfile(str(CONFIG))
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        cfg[loader].dataset.data_root = root
        cfg[loader].num_workers = 0
        cfg[loader].persistent_workers = False
    cfg.val_evaluator[0].data_root = root
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    table = tool.swap_gt_outputs(cfg, checkpoint, num_frames=1)
    assert table['gt_all']['F1'] >= 0.9
    assert os.listdir(cwd) == []
