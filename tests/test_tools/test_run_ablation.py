# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/analysis_tools/run_ablation.py (rows and runs in hsdf_lane/apis/ablation.py): the rows it
builds, its table, and one real row."""
import importlib.util
import os.path as osp
from pathlib import Path

import pytest
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.apis.ablation import TABLES
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

REPO_ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location(
    'run_ablation', REPO_ROOT / 'tools/analysis_tools/run_ablation.py')
tool = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(tool)


def _collect(table, tmp_path, extra=()):
    """Run the tool with a runner that builds each row's model and records its config."""
    configs = []

    def fake_runner(cfg):
        init_default_scope('mmdet3d')
        model = MODELS.build(cfg.model)
        configs.append((cfg, model))
        return {'openlane/F1': 0.5, 'height_map/MAE': 0.25 + 0.01 * len(configs)}

    results = tool.main(['--table', table, '--data', 'data/none', '--epochs', '2',
                         '--work-dir', str(tmp_path)] + list(extra), runner_fn=fake_runner)
    return results, configs


def test_the_command_line_offers_every_table():
    assert tool.TABLE_NAMES == tuple(sorted(TABLES))


def test_component_rows_build_the_right_models(tmp_path):
    results, configs = _collect('components', tmp_path, ['--num-train-frames', '40'])
    assert [name[0] for name, _ in results] == ['A', 'B', 'C', 'D']
    models = [model for _, model in configs]
    for model in models[:3]:
        assert model.heatmap_head is None and model.lspe.semantic_encoding == 'none'
    assert models[3].heatmap_head is not None and models[3].lspe.semantic_encoding == 'vector'
    views = [model.view_transform for model in models]
    assert views[0].loss_render is None and views[0].loss_field is None
    assert views[0].loss_eikonal is not None
    assert views[1].loss_eikonal is None and views[1].loss_render is not None
    cfg = configs[0][0]
    assert cfg.train_cfg.max_epochs == 2 and cfg.train_cfg.val_interval == 3
    assert cfg.param_scheduler[1].end == 2 and cfg.param_scheduler[1].T_max == 2
    assert cfg.train_dataloader.dataset.indices == 40
    assert cfg.train_dataloader.dataset.data_root == 'data/none/'
    assert cfg.val_evaluator[0].data_root == 'data/none/'
    text = (tmp_path / 'components.md').read_text()
    assert '| A: L_eik only | this run | 50.0 |' in text
    assert '| A: L_eik only | paper (reported) | 71.8 |' in text
    assert '0.512' in text and '0.260' in text  # paper MAE of row A, measured MAE of row A


@pytest.mark.parametrize('table', sorted(TABLES))
def test_rows_carry_the_paper_loss_forms_while_the_demo_keeps_its_own(table, tmp_path):
    from mmengine.config import Config
    demo = Config.fromfile(str(REPO_ROOT / tool.DEFAULT_CONFIG)).model
    assert demo.lane_head.loss_seg.pos_weight == 10.0
    assert demo.lane_head.loss_offset.normalize == 'all_pixels'
    assert (demo.lane_head.loss_embedding.squared, demo.lane_head.loss_embedding.reduction) == (
        False, 'batch')
    assert demo.transformer.query_content == 'embedding+hsdf'
    _, configs = _collect(table, tmp_path)
    for _, model in configs:
        for head in (model.lane_head, model.aux_head_2d):
            assert head.loss_seg.pos_weight == 1.0  # eq. S1
            assert head.loss_embedding.squared is True  # eqs. S5-S6
            assert head.loss_embedding.reduction == 'image'  # eq. S7
        assert model.lane_head.loss_offset.normalize == 'lane_pixels'  # eq. S4
        # the demo's training choice (the height table trains on the height losses only)
        assert model.lane_head.loss_embedding.loss_weight == (0.0 if table == 'height' else 2.0)
        assert model.transformer.query_content == 'embedding'
    # --cfg-options still wins over the forms
    _, overridden = _collect(table, tmp_path, ['--rows', TABLES[table]['rows'][0][0][:1],
                                               '--cfg-options',
                                               'model.lane_head.loss_seg.pos_weight=10.0'])
    assert overridden[0][1].lane_head.loss_seg.pos_weight == 10.0


def test_height_rows_use_height_supervision_only_and_direct_regression(tmp_path):
    _, configs = _collect('height', tmp_path, ['--rows', 'Direct', 'HSDF w/o'])
    (direct_cfg, direct), (_, no_eik) = configs
    assert type(direct.view_transform).__name__ == 'DirectHeightViewTransform'
    assert direct.view_transform.in_channels == 64  # the demo's scale
    assert no_eik.view_transform.loss_eikonal is None
    assert direct_cfg.model.lane_head.loss_seg.loss_weight == 0.0
    assert direct_cfg.model.heatmap_head.loss_heatmap.loss_weight == 0.0
    with pytest.raises(SystemExit, match='matches none'):
        _collect('height', tmp_path, ['--rows', 'X'])


def test_lspe_rows(tmp_path):
    _, configs = _collect('lspe', tmp_path)
    assert [m.lspe.semantic_encoding for _, m in configs] == ['none', 'mlp', 'concat', 'vector']


def test_one_real_row_trains_and_reports(tmp_path, synthetic_set):
    results = tool.main([
        '--table', 'height', '--rows', 'HSDF (ours)', '--data', synthetic_set, '--epochs', '1',
        '--work-dir', str(tmp_path / 'work'), '--cfg-options', 'train_dataloader.batch_size=2',
        'val_dataloader.batch_size=2', 'train_dataloader.num_workers=0',
        'val_dataloader.num_workers=0', 'train_dataloader.persistent_workers=False',
        'val_dataloader.persistent_workers=False'
    ])
    (name, metrics), = results
    assert name == 'HSDF (ours)'
    assert 0.0 <= metrics['height_map/MAE'] < 10.0 and metrics['train_seconds'] > 0
    assert osp.isfile(tmp_path / 'work' / 'height' / 'hsdf-ours' / 'metrics.json')
