# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every config under configs/ loads, and its model, datasets and evaluators build.

Datasets are pointed at tiny data made here: a synthetic OpenLane-format set (also laid out as
lane3d_300, with every scenario list the configs name) and an Apollo-format fixture.
"""
import glob
import os
import os.path as osp
import shutil
import sys
from pathlib import Path

import pytest
from mmengine.config import Config
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.registry import DATASETS, METRICS, MODELS

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tests' / 'test_datasets'))
from lane_fixture_writer import apollo_record, write_apollo_frame, write_jsonl  # noqa: E402

CONFIGS = sorted(glob.glob(str(REPO_ROOT / 'configs' / '**' / '*.py'), recursive=True))
EXPERIMENTS = sorted(glob.glob(str(REPO_ROOT / 'configs' / 'hsdf_lane' / '**' / '*.py'),
                             recursive=True))
APOLLO_FRAMES = ['images/00/0000001.jpg', 'images/06/0000002.jpg']


@pytest.fixture(scope='module')
def data_roots(tmp_path_factory):
    """(openlane_root, apollo_root) with every file the configs reference."""
    root = str(tmp_path_factory.mktemp('openlane'))
    generate_synthetic_openlane(root, 2, 2, seed=1, image_size=(320, 224), progress=False)
    for name in ('intersection', ):  # the synthetic roads have none: an empty list
        open(osp.join(root, 'lane3d_1000', 'test', f'1000_{name}.txt'), 'w').close()
    shutil.copytree(osp.join(root, 'lane3d_1000'), osp.join(root, 'lane3d_300'))
    for pseudo in ('lane_derived', 'lidar_lane'):  # the weak-supervision configs' height maps
        shutil.copytree(osp.join(root, 'heightmap_training'),
                        osp.join(root, 'pseudo_height_maps', pseudo, 'heightmap_training'))
    for path in glob.glob(osp.join(root, 'lane3d_300', 'test', '1000_*.txt')):
        os.rename(path, path.replace('1000_', ''))
    apollo = str(tmp_path_factory.mktemp('apollo'))
    for frame in APOLLO_FRAMES:
        write_apollo_frame(apollo, frame)
    for splits_dir in ('data_splits', 'authors_splits'):  # Gen-LaneNet's; the authors' own
        for split in ('standard', 'rare_subset', 'illus_chg'):
            for subset in ('train', 'test'):
                write_jsonl(osp.join(apollo, splits_dir, split, f'{subset}.json'),
                            [apollo_record(frame) for frame in APOLLO_FRAMES])
    return root, apollo


#: What each kind of config must define (model bases: one of MODEL_KEYS).
MODEL_KEYS = ('model', 'view_transform', 'official_switches')
REQUIRED_KEYS = {
    'datasets': ('train_dataloader', 'val_dataloader', 'test_dataloader', 'val_evaluator',
                 'bev_grid', 'input_size'),
    'schedules': ('optim_wrapper', 'param_scheduler', 'train_cfg'),
    'hsdf_lane': ('default_scope', 'custom_imports'),
}


def _kind(path):
    parts = Path(path).relative_to(REPO_ROOT / 'configs').parts
    return parts[1] if parts[0] == '_base_' and len(parts) > 2 else parts[0]


def _pipeline_steps(cfg):
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        for step in cfg[loader].dataset.get('pipeline', []):
            yield loader, step


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: osp.relpath(p, REPO_ROOT))
def test_config_loads_with_the_keys_of_its_kind(path):
    cfg = Config.fromfile(path)
    kind = _kind(path)
    missing = [key for key in REQUIRED_KEYS.get(kind, ()) if key not in cfg]
    if kind == 'hsdf_lane' and 'model' not in cfg:  # the geometry-core configs
        missing = [key for key in ('view_transform', 'custom_imports') if key not in cfg]
    if kind == 'models':
        assert set(MODEL_KEYS) & set(cfg.keys()), f'none of {MODEL_KEYS}'
    assert missing == []
    if kind == 'schedules':  # epoch-based schedulers end with the training
        for scheduler in cfg.param_scheduler:
            if scheduler.get('by_epoch', True):
                assert scheduler.end == cfg.train_cfg.max_epochs


@pytest.mark.parametrize('path', [p for p in EXPERIMENTS if 'geometry' not in osp.basename(p)],
                         ids=lambda p: osp.basename(p))
def test_model_data_and_metrics_share_one_geometry(path):
    """Targets, height maps, resizing, 2D targets and metrics use the model's grid and sizes."""
    cfg = Config.fromfile(path)
    model = cfg.model
    for loader, step in _pipeline_steps(cfg):
        if step.type in ('GenerateBEVLaneTargets', 'LoadLaneHeightMap'):
            assert step.bev_grid == model.bev_grid, (loader, step.type)
        if step.type == 'LoadLaneHeightMap':  # the files are on the dataset's grid
            assert step.get('file_bev_grid', step.bev_grid) == cfg[loader].dataset.bev_grid
        if step.type == 'LaneResize':
            assert tuple(step.size) == tuple(model.input_size), loader
        if step.type == 'GenerateImageLaneTargets':
            assert tuple(step.output_size) == tuple(model.aux_head_2d.output_size), loader
    for metric in cfg.val_evaluator:
        if metric.type == 'HeightMapMetric':
            assert metric.bev_grid == model.bev_grid
    for scheduler in cfg.param_scheduler:
        if scheduler.get('by_epoch', True):
            assert scheduler.end == cfg.train_cfg.max_epochs


def _point_at(dataset_cfg, root):
    dataset_cfg.data_root = root
    dataset_cfg.ann_file = dataset_cfg.get('ann_file', '')


@pytest.mark.parametrize('path', EXPERIMENTS, ids=lambda p: osp.basename(p))
def test_experiment_builds(path, data_roots):
    cfg = Config.fromfile(path)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    if 'model' not in cfg:  # the geometry-core configs
        assert type(MODELS.build(cfg.view_transform)).__name__ == cfg.view_transform.type
        return
    if cfg.model.backbone.get('init_cfg'):  # ImageNet weights: never downloaded in tests
        cfg.model.backbone.init_cfg = None
    model = MODELS.build(cfg.model)
    model.init_weights()
    assert type(model).__name__ == 'HSDFLane'
    openlane_root, apollo_root = data_roots
    is_apollo = cfg.train_dataloader.dataset.type == 'ApolloLaneDataset'
    root = apollo_root if is_apollo else openlane_root
    for loader in ('train_dataloader', 'val_dataloader'):
        dataset_cfg = cfg[loader].dataset
        _point_at(dataset_cfg, root)
        dataset = DATASETS.build(dataset_cfg)
        assert len(dataset) > 0
        packed = dataset[0]
        assert tuple(packed['inputs']['img'].shape[-2:]) == tuple(cfg.model.input_size)
    for metric_cfg in cfg.val_evaluator:
        if 'data_root' in metric_cfg:
            metric_cfg.data_root = root
        assert type(METRICS.build(metric_cfg)).__name__ == metric_cfg.type
