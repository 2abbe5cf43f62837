# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""CPU latency and FLOPs of HSDF-Lane ``predict`` (600 x 800, batch 1).

Prints, for the base and FPN models, the median latency of ``predict`` split into backbone
(+ neck), view transform (sampling, HSDF MLP, rendering), heatmap head + LSPE, transformer,
BEV lane head and post-processing, and the multiply-accumulates counted by mmengine's
complexity analysis (``FlopAnalyzer``, one fused multiply-add = one "flop", the convention of
the paper's Table S-eff), with and without the 2D auxiliary head.

Reference (docs/paper_vs_official.md "Architecture size"; quoted, not measured here): the
official base model needs 269.55 G MACs per image with its 2D head (backbone 31.9 G, transformer 109.6 G,
lane head 37.4 G, HSDF MLP 37.4 G, heatmap head 22.7 G, 2D head 20.4 G, BEV smoothing 10.2 G)
and takes a median 7.4 s per image on 2 CPU cores.

On a GPU (``--device cuda``) every stage boundary synchronises the device, and ``--fp16``
runs ``predict`` under ``torch.autocast(float16)``; ``tools/benchmarks/gpu_check.sh`` uses the
paper's protocol, ``--warmup 100 --repeats 500``.

Usage:
    python tools/benchmarks/benchmark_model.py [--models base fpn] [--repeats 3] [--threads 2]
        [--official] [--device cpu|cuda] [--warmup 1] [--fp16]

torch, mmengine and the plugin are imported after the arguments are parsed; the MAC counter is
``tools/benchmarks/model_macs.py``.
"""
from __future__ import annotations

import argparse
import contextlib
import os.path as osp
import statistics
import sys
import time
from collections import defaultdict
from typing import TYPE_CHECKING, Dict, List

if osp.dirname(osp.abspath(__file__)) not in sys.path:
    sys.path.insert(0, osp.dirname(osp.abspath(__file__)))

if TYPE_CHECKING:
    from torch import nn

MODEL_BASES = dict(base='hsdf-lane_r50.py', fpn='hsdf-lane_r50-fpn.py')
STAGES = dict(backbone='backbone', neck='backbone', view_transform='view transform',
              heatmap_head='heatmap + LSPE', lspe='heatmap + LSPE', transformer='transformer',
              lane_head='lane head')


class StageTimer:
    """Accumulates wall time per stage with forward hooks on the detector's children."""

    def __init__(self, model: nn.Module, sync: bool = False) -> None:
        import torch
        self.times: Dict[str, float] = defaultdict(float)
        self._sync = torch.cuda.synchronize if sync else (lambda: None)
        self._start: Dict[str, float] = {}
        for name, child in model.named_children():
            if name in STAGES:
                child.register_forward_pre_hook(self._pre_hook(name))
                child.register_forward_hook(self._post_hook(name))
        post = model.post_processor
        original = post.__call__.__func__

        def timed_call(processor, outputs):
            start = time.perf_counter()
            result = original(processor, outputs)
            self.times['post-processing'] += time.perf_counter() - start
            return result

        type(post).__call__ = timed_call

    def _pre_hook(self, name):
        def hook(module, args):
            self._sync()
            self._start[name] = time.perf_counter()
        return hook

    def _post_hook(self, name):
        def hook(module, args, output):
            self._sync()
            self.times[STAGES[name]] += time.perf_counter() - self._start[name]
        return hook


def benchmark(name: str, repeats: int, official: bool, device: str = 'cpu', warmup: int = 1,
              fp16: bool = False) -> None:
    """Time ``predict`` of one model base per stage and count its MACs; print the table."""
    import torch
    from model_macs import count_macs

    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
    from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs, get_model_cfg
    cfg = get_model_cfg(MODEL_BASES[name], official=official)
    model = MODELS.build(cfg).eval().to(device)
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=1)
    images = images.to(device)
    cuda = torch.device(device).type == 'cuda'
    timer = StageTimer(model, sync=cuda)
    totals: List[float] = []
    stage_runs: List[Dict[str, float]] = []
    autocast = (torch.autocast(device_type=torch.device(device).type, dtype=torch.float16)
                if fp16 else contextlib.nullcontext())
    with torch.no_grad():
        with autocast:
            for _ in range(warmup):
                model.predict(images, [s.clone() for s in samples])
            for _ in range(repeats):
                timer.times.clear()
                if cuda:
                    torch.cuda.synchronize()
                start = time.perf_counter()
                model.predict(images, [s.clone() for s in samples])
                totals.append(time.perf_counter() - start)
                stage_runs.append(dict(timer.times))
        macs_aux, per_module = count_macs(model, images, samples, with_aux=True)
        macs_predict, _ = count_macs(model, images, samples, with_aux=False)
    switches = 'official switches' if official else 'paper switches'
    where = (f'{torch.cuda.get_device_name(device)}, {"fp16 autocast" if fp16 else "fp32"}'
             if cuda else f'{torch.get_num_threads()} threads')
    print(f'\n== {name} ({MODEL_BASES[name]}, {switches}), 1 x 3 x {cfg.input_size[0]} x '
          f'{cfg.input_size[1]}, {where}')
    median = statistics.median(totals)
    print(f'predict latency: median {median:.3f} s ({1 / median:.2f} FPS) over {repeats} runs '
          f'after {warmup} warm-up')
    for stage in ['backbone', 'view transform', 'heatmap + LSPE', 'transformer', 'lane head',
                  'post-processing']:
        median = statistics.median(run.get(stage, 0.0) for run in stage_runs)
        print(f'  {stage:<16} {median:7.3f} s')
    print(f'MACs with the 2D head (train graph): {macs_aux / 1e9:.2f} G; '
          f'predict (no 2D head): {macs_predict / 1e9:.2f} G')
    for module, macs in per_module.items():
        if macs:
            print(f'  {module:<16} {macs / 1e9:8.2f} G')


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--models', nargs='+', default=['base', 'fpn'], choices=MODEL_BASES)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--official', action='store_true',
                        help='apply the official-code switches (as the reference numbers)')
    parser.add_argument('--device', default='cpu', help='cpu or cuda[:N]')
    parser.add_argument('--warmup', type=int, default=1, help='untimed runs first')
    parser.add_argument('--fp16', action='store_true', help='predict under float16 autocast')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    import torch
    from mmengine.registry import init_default_scope

    import projects.HSDF_Lane.hsdf_lane  # noqa: F401  (registers the modules)
    torch.set_num_threads(args.threads)
    init_default_scope('mmdet3d')
    for name in args.models:
        benchmark(name, args.repeats, args.official, args.device, args.warmup, args.fp16)


if __name__ == '__main__':
    main()
