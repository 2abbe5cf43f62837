# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Figures of a dataset split's GT through the config's pipeline, no model (what
``tools/misc/browse_dataset.py`` writes)."""
import os
import os.path as osp

from mmengine.registry import init_default_scope
from mmengine.utils import ProgressBar

from ...hsdf_lane_core.evaluation.openlane_io import frame_key
from ..registry import DATASETS
from .lane3d_local_visualizer import Lane3DLocalVisualizer


def browse_dataset(cfg, split: str, output_dir: str, num_frames: int = 20,
                   interval: int = 1) -> list:
    """Draw every ``interval``-th frame of ``<split>_dataloader`` (at most ``num_frames``, 0:
    all) into ``output_dir/<segment>/<timestamp>.png``; returns the files written."""
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    dataset = DATASETS.build(cfg[f'{split}_dataloader'].dataset)
    visualizer = Lane3DLocalVisualizer(name='browse_dataset', bev_grid=cfg.model.bev_grid)
    indices = list(range(0, len(dataset), max(1, interval)))
    if num_frames > 0:
        indices = indices[:num_frames]
    written = []
    progress = ProgressBar(len(indices))
    for index in indices:
        item = dataset[index]
        sample = item['data_samples']
        image = item['inputs']['img'].numpy().transpose(1, 2, 0)[..., ::-1].copy()  # BGR->RGB
        name = frame_key(str(sample.metainfo.get('file_path', f'{index:06d}')))
        out_file = osp.join(output_dir, name + '.png')
        os.makedirs(osp.dirname(out_file), exist_ok=True)
        visualizer.add_datasample(name, image, sample, draw_pred=False, out_file=out_file)
        written.append(out_file)
        progress.update()
    print(f'\nwrote {len(written)} figures to {output_dir}')
    return written
