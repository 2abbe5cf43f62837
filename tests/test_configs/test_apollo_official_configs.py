# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The Apollo-Sim ``*_official`` configs: the authors' tools/hsdflane_apollo_config.py.

The same network as the OpenLane base ``*_official`` config (600 x 800 input, x 3-103 m,
y +-12 m, 0.5 m cells, min spacing 1.5 m, tau 0.3, +-5 deg), the official switches, the Apollo
post-processing (-1.7 / 6.0 / 15), 100 epochs, 4 images per GPU, the authors' split files.
"""
import copy
from pathlib import Path

import pytest
from mmengine.config import Config

from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import (
    OFFICIAL_CONFIGS, RELEASED_FILES, official_switch_differences)

REPO_ROOT = Path(__file__).resolve().parents[2]
SPLITS = {'standard': 'standard', 'rare-subset': 'rare_subset', 'illus-chg': 'illus_chg'}


def _load(path):
    return Config.fromfile(str(REPO_ROOT / path))


@pytest.mark.parametrize('name', sorted(SPLITS))
def test_apollo_official_config(name):
    cfg = _load(f'configs/hsdf_lane/hsdf-lane_r50_8xb4-100e_apollo-{name}_official.py')
    switches = _load('configs/_base_/models/hsdf-lane_official-switches.py').official_switches
    assert official_switch_differences(cfg.model, switches) == []
    openlane = _load(OFFICIAL_CONFIGS['base'])
    # the network is the OpenLane base model's; only the post-processing differs
    model, reference = copy.deepcopy(cfg.model), copy.deepcopy(openlane.model)
    post = model.pop('post_processor')
    reference.pop('post_processor')
    assert model.to_dict() == reference.to_dict()
    assert (post.seg_threshold, post.embedding_margin, post.min_cluster_size,
            post.row_coordinate) == (-1.7, 6.0, 15, 'top_edge')
    assert tuple(cfg.model.input_size) == (600, 800)
    grid = cfg.model.bev_grid
    assert (tuple(grid.forward_range), tuple(grid.lateral_range), grid.resolution) == (
        (3.0, 103.0), (-12.0, 12.0), 0.5)
    view_transform = cfg.model.view_transform
    sampler = view_transform.sampler
    assert (sampler.max_slope_deg, sampler.z_resolution) == (5.0, 1.5)
    assert (view_transform.renderer.tau0, view_transform.renderer.learnable_tau) == (0.3, False)
    assert cfg.train_cfg.max_epochs == 100 and cfg.train_dataloader.batch_size == 4
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        dataset = cfg[loader].dataset
        assert dataset.type == 'ApolloLaneDataset' and dataset.split == SPLITS[name]
        assert dataset.splits_dir == 'authors_splits'
    assert cfg.val_dataloader.dataset.subset == 'test'
    assert sampler.placement == 'fixed_spacing'


def test_released_files_name_existing_official_configs():
    for arch, config in RELEASED_FILES.values():
        assert arch in OFFICIAL_CONFIGS and (REPO_ROOT / config).is_file(), config
        assert config.endswith('_official.py')
