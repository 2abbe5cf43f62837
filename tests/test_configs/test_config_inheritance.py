# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Configs that change one value of an inherited list resolve to the full, expected list.

mmengine replaces lists instead of merging them, so ``*_paper-eval.py`` and the Apollo dataset
base build their lists from the base's (``_base_.val_evaluator``, ``_base_.train_pipeline``)
with one value changed. The resolved lists are compared with the values written out here.
"""
from pathlib import Path

import pytest
from mmengine.config import Config

REPO_ROOT = Path(__file__).resolve().parents[2]
CFG = REPO_ROOT / 'configs' / 'hsdf_lane'
BEV_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)
CASES = ('up_down', 'curve', 'extreme_weather', 'night', 'intersection', 'merge_split')
#: version -> the prefix of its scenario list files
VERSIONS = {'lane3d_1000': 'lane3d_1000/test/1000_', 'lane3d_300': 'lane3d_300/test/'}


def _plain(value):
    """ConfigDicts and tuples as plain dicts and lists, for exact comparisons."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def _expected_evaluator(version: str, mode: str) -> list:
    lists = {case: f'{VERSIONS[version]}{case}.txt' for case in CASES}
    return _plain([
        dict(type='OpenLaneMetric', mode=mode, data_root='data/openlane/', scenario_lists=lists),
        dict(type='HeightMapMetric', bev_grid=BEV_GRID)
    ])


@pytest.mark.parametrize('name, version', [
    ('hsdf-lane_r50_8xb4-24e_openlane-1000', 'lane3d_1000'),
    ('hsdf-lane_r50_8xb4-24e_openlane-300', 'lane3d_300'),
    ('hsdf-lane_r50-fpn_8xb4-24e_openlane-1000', 'lane3d_1000'),
    ('hsdf-lane_r50-fpn_8xb4-24e_openlane-300', 'lane3d_300'),
])
def test_paper_eval_evaluators(name, version):
    default = Config.fromfile(str(CFG / f'{name}.py'))
    paper = Config.fromfile(str(CFG / f'{name}_paper-eval.py'))
    assert _plain(default.val_evaluator) == _expected_evaluator(version, 'official')
    for evaluator in (paper.val_evaluator, paper.test_evaluator):
        assert _plain(evaluator) == _expected_evaluator(version, 'bevlanedet')
    # nothing else differs from the base config
    rest = {key: _plain(value) for key, value in paper.items() if not key.endswith('_evaluator')}
    assert rest == {key: _plain(value) for key, value in default.items()
                    if not key.endswith('_evaluator')}


def _expected_train_pipeline(min_lane_length: float) -> list:
    return _plain([
        dict(type='LoadLaneImageFromFile', backend_args=None),
        dict(type='LoadLaneHeightMap', bev_grid=BEV_GRID, backend_args=None),
        dict(type='LaneResize', size=(600, 800)),
        dict(type='LanePhotoMetricAug', motion_blur_prob=0.2, brightness_contrast_prob=0.5,
             color_jitter_prob=0.1),
        dict(type='GenerateBEVLaneTargets', bev_grid=BEV_GRID, heatmap_sigma=2.0,
             heatmap_radius=6, min_lane_length=min_lane_length),
        dict(type='GenerateImageLaneTargets', output_size=(144, 256), thickness=3),
        dict(type='PackLaneInputs')
    ])


@pytest.mark.parametrize('split', ['standard', 'rare-subset', 'illus-chg'])
def test_apollo_train_pipeline_is_openlanes_without_the_length_filter(split):
    apollo = Config.fromfile(str(CFG / f'hsdf-lane_r50_8xb4-100e_apollo-{split}.py'))
    openlane = Config.fromfile(str(CFG / 'hsdf-lane_r50_8xb4-24e_openlane-1000.py'))
    assert _plain(openlane.train_dataloader.dataset.pipeline) == _expected_train_pipeline(3.0)
    for pipeline in (apollo.train_pipeline, apollo.train_dataloader.dataset.pipeline):
        assert _plain(pipeline) == _expected_train_pipeline(0.0)
    assert _plain(apollo.val_dataloader.dataset.pipeline) == _plain(openlane.test_pipeline)
