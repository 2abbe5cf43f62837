# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Per-frame time of ``LanePostProcessor`` on synthetic, random and model maps: what
``tools/benchmarks/benchmark_post_processing.py`` runs (its docstring describes the sources)."""
import tempfile
import time
from typing import Dict, List

import numpy as np
import torch
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from ..registry import DATASETS, MODELS, TASK_UTILS, TRANSFORMS
from ..testing import create_lane_inputs, get_model_cfg

Maps = Dict[str, np.ndarray]


def synthetic_maps(bev_grid: dict, frames: int, seed: int) -> List[Maps]:
    """Model-like maps from the GT of ``frames`` synthetic frames (see the module doc)."""
    rng = np.random.default_rng(seed)
    targets = TRANSFORMS.build(dict(type='GenerateBEVLaneTargets', bev_grid=bev_grid))
    load_height = TRANSFORMS.build(dict(type='LoadLaneHeightMap', bev_grid=bev_grid))
    maps = []
    with tempfile.TemporaryDirectory() as root:
        generate_synthetic_openlane(root, 0, frames, seed=seed, image_size=(192, 128),
                                    bev_grid=bev_grid, progress=False)
        dataset = DATASETS.build(dict(type='OpenLaneDataset', data_root=root,
                                      split='validation', bev_grid=bev_grid))
        for index in range(len(dataset)):
            results = load_height(targets(dataset.get_data_info(index)))
            instance = np.asarray(results['gt_bev_targets']['instance'][0])
            offset = np.asarray(results['gt_bev_targets']['offset'][0])
            height = np.asarray(results['gt_height_map']['height']).reshape(instance.shape)
            maps.append(_noisy(instance, offset, height, rng))
    return maps


def _noisy(instance: np.ndarray, offset: np.ndarray, height: np.ndarray,
           rng: np.random.Generator) -> Maps:
    """(H, W) GT instance ids, offsets and heights -> noisy model-like maps."""
    lanes = instance > 0
    neighbours = np.zeros_like(lanes)
    neighbours[:, 1:] |= lanes[:, :-1]
    neighbours[:, :-1] |= lanes[:, 1:]
    seg = np.where(lanes, 3.0, np.where(neighbours, 0.0, -4.0)) + rng.normal(0, 1, lanes.shape)
    # every cell takes the id of its lane or of the lane beside it (the blur's identity)
    ids = instance.copy()
    ids[:, 1:] = np.where(ids[:, 1:] == 0, instance[:, :-1], ids[:, 1:])
    ids[:, :-1] = np.where(ids[:, :-1] == 0, instance[:, 1:], ids[:, :-1])
    angle = 2 * np.pi * ids / max(int(instance.max()), 1)
    centres = 10.0 * np.stack([np.cos(angle), np.sin(angle)])
    embedding = np.where(ids > 0, centres + rng.normal(0, 1, centres.shape),
                         rng.normal(0, 5, centres.shape))
    offset = np.clip(offset, 0.05, 0.95)
    offset_logit = np.log(offset / (1.0 - offset)) + rng.normal(0, 0.3, offset.shape)
    return dict(seg=seg[None], embedding=embedding, offset=offset_logit[None],
                height=(np.nan_to_num(height) + rng.normal(0, 0.05, height.shape))[None])


def random_maps(shape, frames: int, seed: int, embedding_channels: int = 2) -> List[Maps]:
    """N(0, 1) maps."""
    rng = np.random.default_rng(seed)
    return [dict(seg=rng.normal(size=(1, ) + shape),
                 embedding=rng.normal(size=(embedding_channels, ) + shape),
                 offset=rng.normal(size=(1, ) + shape), height=rng.normal(size=(1, ) + shape))
            for _ in range(frames)]


def model_maps(model_cfg, seed: int) -> List[Maps]:
    """The maps of the model with random weights (seeded) on one random image."""
    torch.manual_seed(seed)
    model = MODELS.build(model_cfg).eval()
    images, samples = create_lane_inputs(model_cfg.bev_grid, model_cfg.input_size, batch_size=1)
    with torch.no_grad():
        outputs = model._forward(images, samples)
    return [{key: outputs[key][0].double().numpy() for key in ('seg', 'embedding', 'offset',
                                                               'height')}]


def time_source(name: str, processor, maps: List[Maps], repeats: int) -> None:
    for frame in maps:  # untimed pass (imports, caches)
        processor.process_single(**frame)
    times, pixels, clusters, lanes = [], [], [], []
    for frame in maps:
        for _ in range(repeats):
            start = time.perf_counter()
            result = processor.process_single(**frame)
            times.append((time.perf_counter() - start) * 1e3)
        pixels.append(int((frame['seg'] >= processor.seg_threshold).sum()))
        lanes.append(len(result.points))
    times = np.asarray(times)
    print(f'{name:<10} {len(maps):>6} {np.mean(pixels):>9.0f} {np.mean(lanes):>6.1f} '
          f'{times.mean():>9.2f} {np.median(times):>10.2f} {times.max():>8.2f}')


def benchmark_post_processing(args) -> None:
    """Print the table of ``tools/benchmarks/benchmark_post_processing.py`` for its arguments."""
    torch.set_num_threads(1)
    init_default_scope('mmdet3d')
    model_cfg = get_model_cfg(args.model_base)
    post_cfg = dict(model_cfg.post_processor, bev_grid=model_cfg.bev_grid)
    if args.cluster_order:
        post_cfg['cluster_order'] = args.cluster_order
    processor = TASK_UTILS.build(post_cfg)
    print(f'{args.model_base}: grid {processor.bev_grid.shape}, threshold '
          f'{processor.seg_threshold}, margin {processor.embedding_margin}, '
          f'{processor.cluster_order}; ms per frame, 1 thread')
    print(f'{"source":<10} {"frames":>6} {"pixels":>9} {"lanes":>6} {"mean ms":>9} '
          f'{"median ms":>10} {"max ms":>8}')
    for source in args.sources:
        if source == 'synthetic':
            maps = synthetic_maps(model_cfg.bev_grid, args.frames, args.seed)
        elif source == 'random':
            maps = random_maps(processor.bev_grid.shape, args.frames, args.seed,
                               model_cfg.lane_head.get('embedding_channels', 2))
        else:
            maps = model_maps(model_cfg, args.seed)
        time_source(source, processor, maps, args.repeats)

