# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The geometric-augmentation variants of the CPU demo: the demo's training pipeline with the
three transforms before LaneResize, and nothing else changed."""
from pathlib import Path

from mmengine.config import Config

REPO_ROOT = Path(__file__).resolve().parents[2]
DEMO = REPO_ROOT / 'configs' / 'hsdf_lane' / 'hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
DEMO_GEO = DEMO.with_name(DEMO.stem + '_geo-aug.py')
DATASET = REPO_ROOT / 'configs' / '_base_' / 'datasets' / 'synthetic-openlane_demo.py'
DATASET_GEO = DATASET.with_name(DATASET.stem + '_geo-aug.py')
GRID_1M = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=1.0)
GEO_AUG = [
    dict(type='LaneRandomFlip', bev_grid=GRID_1M, prob=0.5),
    dict(type='LaneRandomScaleCrop', scale_range=(0.9, 1.2), prob=0.5),
    dict(type='LaneRandomCameraRotation', max_pitch_deg=3.0, max_roll_deg=1.5, prob=0.5)
]


def _plain(value):
    """ConfigDicts and tuples as plain dicts and lists, for exact comparisons."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def _without_train_pipeline(cfg: Config) -> dict:
    plain = {
        key: _plain(value)
        for key, value in cfg.items() if key not in ('train_pipeline', 'geo_aug_transforms')
    }
    plain['train_dataloader']['dataset'].pop('pipeline')
    return plain


def test_geo_aug_pipelines():
    demo = Config.fromfile(str(DEMO))
    assert _plain(demo.model.bev_grid) == _plain(GRID_1M)  # the flip mirrors the model's height maps
    base = _plain(demo.train_dataloader.dataset.pipeline)
    types = [step['type'] for step in base]
    at = types.index('LaneResize')
    assert types[at - 1] == 'LoadLaneHeightMap'  # the flip must see the loaded height map
    expected = base[:at] + _plain(GEO_AUG) + base[at:]
    for path in (DEMO_GEO, DATASET_GEO):
        cfg = Config.fromfile(str(path))
        assert _plain(cfg.train_dataloader.dataset.pipeline) == expected, path.name
        assert _plain(cfg.train_pipeline) == expected, path.name
        # validation and test pipelines are the demo's
        assert _plain(cfg.val_dataloader.dataset.pipeline) == _plain(
            demo.val_dataloader.dataset.pipeline)
        assert _plain(cfg.test_dataloader.dataset.pipeline) == _plain(
            demo.test_dataloader.dataset.pipeline)


def test_nothing_else_changes():
    assert _without_train_pipeline(Config.fromfile(str(DEMO_GEO))) == _without_train_pipeline(
        Config.fromfile(str(DEMO)))
    assert _without_train_pipeline(Config.fromfile(str(DATASET_GEO))) == _without_train_pipeline(
        Config.fromfile(str(DATASET)))
