# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The paper's experiments as configs: what each table-row config actually sets.

Every experiment config loads and builds in ``test_configs.py``; here each row config is checked
for the override that makes it that row, the paper/official loss and init defaults, the
paper-evaluation switch and the Apollo lane filter.
"""
import glob
from pathlib import Path

import pytest
from mmengine.config import Config
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.registry import MODELS

REPO_ROOT = Path(__file__).resolve().parents[2]
CFG = REPO_ROOT / 'configs' / 'hsdf_lane'
ABL = CFG / 'ablations'
P300 = 'hsdf-lane_r50_8xb4-24e_openlane-300'
P1000 = 'hsdf-lane_r50_8xb4-24e_openlane-1000'
REAL_DATA = sorted(p for p in glob.glob(str(CFG / '**' / 'hsdf-lane_r50*.py'), recursive=True))


def _load(path):
    return Config.fromfile(str(path))


def _bev_targets(pipeline):
    return [step for step in pipeline if step['type'] == 'GenerateBEVLaneTargets'][0]


@pytest.mark.parametrize('path', REAL_DATA, ids=lambda p: Path(p).name)
def test_real_data_configs_start_from_imagenet(path):
    backbone = _load(path).model.backbone
    # torchvision's ImageNet ResNet-50 (IMAGENET1K_V1) by URL: no torchvision import needed
    assert backbone.init_cfg == dict(
        type='Pretrained', checkpoint='https://download.pytorch.org/models/resnet50-0676ba61.pth')


def test_demo_trains_from_scratch_with_the_official_loss_details():
    model = _load(CFG / 'hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py').model
    assert model.backbone.init_cfg is None
    assert model.lane_head.loss_seg.pos_weight == 10.0
    assert model.lane_head.loss_embedding.squared is False
    assert model.lane_head.loss_offset.normalize == 'all_pixels'


@pytest.mark.parametrize('official', [False, True], ids=['paper', 'official'])
def test_losses_follow_the_paper_or_the_official_code(official):
    name = f'{P1000}_official.py' if official else f'{P1000}.py'
    model = _load(CFG / name).model
    for head in (model.lane_head, model.aux_head_2d):
        assert head.loss_seg.pos_weight == (10.0 if official else 1.0)
        assert head.loss_embedding.squared is (not official)
        assert head.loss_embedding.reduction == ('batch' if official else 'image')
        assert (head.loss_embedding.pull_margin, head.loss_embedding.push_margin) == (1.0, 10.0)
    assert model.lane_head.loss_offset.normalize == ('all_pixels' if official else 'lane_pixels')
    assert model.lspe.semantic_encoding == 'vector'
    # the paper is ambiguous about the query content: the authors' learned queries in both
    assert model.transformer.query_content == 'embedding'


def test_class_defaults_follow_the_paper():
    """Every class default is the paper's where it is explicit, the authors' code's where the
    paper is ambiguous (the BEV query content)."""
    init_default_scope('mmdet3d')
    grid = dict(forward_range=(3., 13.), lateral_range=(-2., 2.), resolution=0.5)
    lspe = MODELS.build(dict(type='LSPE', bev_grid=grid, embed_dims=8))
    assert (lspe.geo_encoding, lspe.detach_heatmap, lspe.semantic_encoding) == ('height', False,
                                                                                 'vector')
    transformer = MODELS.build(dict(type='HeightGuidedTransformer', bev_grid=grid, embed_dims=8,
                                    num_layers=1, layer_cfg=dict(feedforward_channels=8)))
    assert transformer.query_content == 'embedding'
    assert MODELS.build(dict(type='LaneSegLoss')).pos_weight == 1.0
    assert MODELS.build(dict(type='LaneOffsetLoss')).normalize == 'lane_pixels'
    push_pull = MODELS.build(dict(type='LanePushPullLoss'))
    assert (push_pull.squared, push_pull.reduction) == (True, 'image')
    bev = MODELS.build(dict(type='BEVLaneHead', in_channels=8))
    aux = MODELS.build(dict(type='ImageLaneAuxHead', in_channels=8))
    for head in (bev, aux):
        assert head.loss_seg.pos_weight == 1.0
        assert (head.loss_embedding.squared, head.loss_embedding.reduction) == (True, 'image')
    assert bev.loss_offset.normalize == 'lane_pixels'
    assert (bev.loss_seg.loss_weight, bev.loss_embedding.loss_weight,
            bev.loss_offset.loss_weight) == (5.0, 1.0, 60.0)
    assert (aux.loss_seg.loss_weight, aux.loss_embedding.loss_weight) == (3.0, 0.5)


@pytest.mark.parametrize('base', [f'{P1000}', f'{P300}', 'hsdf-lane_r50-fpn_8xb4-24e_openlane-1000',
                                  'hsdf-lane_r50-fpn_8xb4-24e_openlane-300'])
def test_paper_eval_variants_and_the_one_line_switch(base):
    default = _load(CFG / f'{base}.py')
    paper = _load(CFG / f'{base}_paper-eval.py')
    assert default.val_evaluator[0].mode == 'official'
    for cfg in (paper.val_evaluator, paper.test_evaluator):
        assert cfg[0].type == 'OpenLaneMetric' and cfg[0].mode == 'bevlanedet'
        assert cfg[0].scenario_lists == default.val_evaluator[0].scenario_lists
        assert cfg[1] == default.val_evaluator[1]
    default.merge_from_dict({'val_evaluator.0.mode': 'bevlanedet',
                             'test_evaluator.0.mode': 'bevlanedet'})
    assert default.val_evaluator == paper.val_evaluator
    assert default.test_evaluator[0].mode == 'bevlanedet'


@pytest.mark.parametrize('split', ['standard', 'rare-subset', 'illus-chg'])
def test_apollo_has_no_lane_length_filter(split):
    cfg = _load(CFG / f'hsdf-lane_r50_8xb4-100e_apollo-{split}.py')
    assert _bev_targets(cfg.train_dataloader.dataset.pipeline).min_lane_length == 0.0
    openlane = _load(CFG / f'{P1000}.py')
    assert _bev_targets(openlane.train_dataloader.dataset.pipeline).min_lane_length == 3.0


def test_component_ablation_rows():
    rows = {row: _load(ABL / f'{P300}_abl-{row}.py').model for row in 'abcd'}
    for row in 'abc':
        assert rows[row].heatmap_head is None and rows[row].lspe.semantic_encoding == 'none'
    assert rows['d'].heatmap_head.type == 'LaneHeatmapHead'
    assert rows['d'].lspe.semantic_encoding == 'vector'
    view = {row: rows[row].view_transform for row in 'abcd'}
    assert view['a'].loss_render is None and view['a'].loss_field is None
    assert view['a'].loss_eikonal.type == 'HSDFEikonalLoss'
    assert view['b'].loss_eikonal is None and view['b'].loss_render.type == 'HSDFRenderLoss'
    for row in 'cd':
        assert view[row].loss_render and view[row].loss_field and view[row].loss_eikonal
    data = _load(ABL / f'{P300}_abl-a.py').train_dataloader.dataset
    assert data.version == 'lane3d_300'
    # without LSPE nothing reads the rendered HSDF feature: DDP must allow unused parameters
    no_lspe = [ABL / f'{P300}_abl-{row}.py' for row in 'abc'] + [ABL / f'{P1000}_lspe-a-none.py']
    assert all(_load(path).get('find_unused_parameters') is True for path in no_lspe)
    assert _load(ABL / f'{P300}_abl-d.py').get('find_unused_parameters') is None


def test_theta_and_lspe_rows():
    for theta in (4, 5, 6):
        cfg = _load(ABL / f'{P300}_theta-{theta}.py')
        assert cfg.model.view_transform.sampler.max_slope_deg == float(theta)
    encodings = dict(a='none', b='mlp', c='concat', d='vector')
    names = dict(a='none', b='mlp', c='concat', d='vector')
    for row, encoding in encodings.items():
        model = _load(ABL / f'{P1000}_lspe-{row}-{names[row]}.py').model
        assert model.lspe.semantic_encoding == encoding
        assert (model.heatmap_head is None) == (row == 'a')


def test_height_formulation_rows_train_on_height_supervision_only():
    hsdf = _load(ABL / f'{P1000}_height-only_hsdf.py').model
    no_eik = _load(ABL / f'{P1000}_height-only_hsdf-no-eikonal.py').model
    direct = _load(ABL / f'{P1000}_height-only_direct-regression.py').model
    for model in (hsdf, no_eik, direct):
        assert model.lane_head.loss_seg.loss_weight == 0.0
        assert model.lane_head.loss_embedding.loss_weight == 0.0
        assert model.lane_head.loss_offset.loss_weight == 0.0
        assert model.aux_head_2d.loss_seg.loss_weight == 0.0
        assert model.heatmap_head.loss_heatmap.loss_weight == 0.0
    assert hsdf.view_transform.loss_eikonal.loss_weight == 1.0
    assert no_eik.view_transform.loss_eikonal is None
    assert direct.view_transform.type == 'DirectHeightViewTransform'
    assert direct.view_transform.in_channels == 1024
    assert direct.view_transform.sampler == hsdf.view_transform.sampler
    assert direct.view_transform.loss_render == hsdf.view_transform.loss_render
    assert 'field' not in direct.view_transform and 'loss_eikonal' not in direct.view_transform
    full = _load(ABL / f'{P1000}_no-eikonal.py').model
    assert full.view_transform.loss_eikonal is None and full.lane_head.loss_seg.loss_weight == 5.
    no_lh = _load(ABL / f'{P1000}_no-height-loss.py').model.view_transform
    assert no_lh.loss_render is None and no_lh.loss_field is None and no_lh.loss_eikonal


def test_weak_supervision_rows_read_pseudo_maps_for_training_only():
    for name, folder in (('weak-e-lane-derived', 'lane_derived'),
                         ('weak-f-lidar-lane', 'lidar_lane')):
        cfg = _load(ABL / f'{P1000}_{name}.py')
        prefix = cfg.train_dataloader.dataset.data_prefix
        assert prefix == dict(img='images', height_map=f'pseudo_height_maps/{folder}')
        assert cfg.val_dataloader.dataset.get('data_prefix') is None


def test_paper_default_parameter_counts():
    """Paper-default base and FPN models vs the official switch models (28,349,106 without
    embeddings for the base model; 31,253,778 for FPN).

    The paper defaults differ from the official architecture only in LSPE's p_geo (a
    Linear(39 -> C) encoding of (x, y, H) instead of the learned row/column tables, which are
    nn.Embedding) and the learnable tau0 (+1).
    """
    from projects.HSDF_Lane.hsdf_lane.testing import get_model_cfg
    from torch import nn
    init_default_scope('mmdet3d')
    for base, channels, official_no_emb in (('hsdf-lane_r50.py', 1024, 28_349_106),
                                             ('hsdf-lane_r50-fpn.py', 256, 31_253_778)):
        model = MODELS.build(get_model_cfg(base))
        total = sum(p.numel() for p in model.parameters())
        embedding = sum(p.numel() for m in model.modules() if isinstance(m, nn.Embedding)
                        for p in m.parameters())
        assert total - embedding == official_no_emb + (39 * channels + channels) + 1
