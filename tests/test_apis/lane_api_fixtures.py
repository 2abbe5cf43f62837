# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""A tiny HSDF-Lane config file and a synthetic OpenLane frame for the API / demo / tool tests."""
import json
import os.path as osp
from pathlib import Path

from mmengine.config import Config

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.testing import tiny_model_cfg

#: Network input of the tiny model (H, W) and its BEV grid (40 x 16 cells).
TINY_INPUT = (96, 128)


def write_tiny_config(directory) -> str:
    """A config file with the tiny model of ``testing.tiny_model_cfg`` and a test pipeline."""
    model = tiny_model_cfg().to_dict()
    cfg = Config(dict(
        default_scope='mmdet3d',
        custom_imports=dict(imports=['projects.HSDF_Lane.hsdf_lane'],
                            allow_failed_imports=False),
        model=model,
        test_dataloader=dict(dataset=dict(pipeline=[
            dict(type='LoadLaneImageFromFile'),
            dict(type='LoadLaneHeightMap', bev_grid=model['bev_grid']),
            dict(type='LaneResize', size=TINY_INPUT),
            dict(type='PackLaneInputs')
        ]))))
    path = str(Path(directory) / 'tiny_hsdf_lane.py')
    cfg.dump(path)
    return path


def synthetic_frame(root) -> dict:
    """Generate a 1 + 1 frame synthetic set; the validation frame's image, JSON and names."""
    generate_synthetic_openlane(str(root), 1, 1, seed=3, image_size=(320, 224), progress=False)
    val_dir = Path(root) / 'lane3d_1000' / 'validation'
    json_file = sorted(val_dir.rglob('*.json'))[0]
    with open(json_file) as handle:
        file_path = json.load(handle)['file_path']
    return dict(root=str(root), json=str(json_file), file_path=file_path,
                image=osp.join(str(root), 'images', file_path),
                gt_dir=osp.join(str(root), 'lane3d_1000'))
