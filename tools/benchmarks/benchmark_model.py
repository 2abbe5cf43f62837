# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Latency and MACs of HSDF-Lane ``predict`` on its inference paths (600 x 800, batch 1).

For the base and FPN models, times ``predict`` on up to three paths in the same process, the
runs of the paths interleaved (docs/deployment.md "Inference paths"):

* ``before``: the training graph (``test_cfg.inference_path='training_graph'``), what
  ``predict`` ran before the exact inference path existed;
* ``exact``: ``HSDFLane.forward_inference`` (the default), equal to it up to float rounding;
* ``fast``: the exact path plus ``test_cfg.fast=True``.

Each path's median wall time and process CPU time are split into backbone (+ neck), view
transform, heatmap head + LSPE, transformer, BEV lane head and post-processing; the ratios
exact / before and fast / before come from the same process. The multiply-accumulates are
counted by mmengine's ``FlopAnalyzer`` (one fused multiply-add = one "flop", the convention of
the paper's Table S-eff) for the training graph (with and without the 2D head) and the exact
path; neither count includes the bilinear sampling (``grid_sample`` / the tap gathers).

With ``--official-source DIR`` (a clone of the official HSDF-Lane code) the official model is
built from that source (``tools/benchmarks/official_reference.py``: a pure-PyTorch stand-in for
its CUDA deformable-attention op, mmdet's ResNet-50 where torchvision cannot be imported,
``train=False`` so its 2D head is not run) and timed in the same rounds as our paths on the same
image and camera: its forward, split into backbone, heatmap head, transformer and lane head (the
children it calls), the rest of its forward counted as view transform. Without it, the figures
printed next to ours are the ones of docs/benchmarks.md "Model" (``QUOTED``: the official
model and ours before this path, with the paper and the official switches) and labelled as
such, with the exact and fast latencies they imply at the wall-time ratios of this run.

On a GPU (``--device cuda``) every stage boundary synchronises the device, and ``--fp16``
runs every path under ``torch.autocast(float16)``; ``tools/benchmarks/gpu_check.sh`` uses the
paper's protocol, ``--warmup 100 --repeats 500``.

Usage:
    python tools/benchmarks/benchmark_model.py [--models base fpn] [--repeats 3] [--threads 2]
        [--paths before exact fast] [--official] [--device cpu|cuda] [--warmup 1] [--fp16]
        [--no-macs] [--official-source DIR [--official-checkpoint base=PATH fpn=PATH]]

torch, mmengine and the plugin are imported after the arguments are parsed; the MAC counter of
the training graph is ``tools/benchmarks/model_macs.py``.
"""
from __future__ import annotations

import argparse
import contextlib
import os.path as osp
import statistics
import sys
import time
from collections import defaultdict
from typing import TYPE_CHECKING, Dict, List, Optional, Sequence

if osp.dirname(osp.abspath(__file__)) not in sys.path:
    sys.path.insert(0, osp.dirname(osp.abspath(__file__)))

from official_reference import (OFFICIAL_STAGES, build_official_model,  # noqa: E402
                                official_camera)

if TYPE_CHECKING:
    from torch import nn

MODEL_BASES = dict(base='hsdf-lane_r50.py', fpn='hsdf-lane_r50-fpn.py')
STAGES = dict(backbone='backbone', neck='backbone', view_transform='view transform',
              heatmap_head='heatmap + LSPE', lspe='heatmap + LSPE', transformer='transformer',
              lane_head='lane head')
STAGE_ORDER = ('backbone', 'view transform', 'heatmap + LSPE', 'transformer', 'lane head',
               'post-processing')
PATHS = dict(before=dict(inference_path='training_graph'), exact=dict(),
             fast=dict(fast=True))
PATH_LABELS = dict(before='before (training graph)', exact='exact path', fast='fast path',
                   official='official model')
# Quoted, not measured by this tool (docs/benchmarks.md "Model"): CPU, batch 1, 600 x 800,
# 2 threads, one quiet 2-core machine; the official model from its unmodified source with a
# pure-PyTorch deformable attention, eval-mode forward without the 2D head; ours = this
# repository's predict before the exact inference path, paper switches.
QUOTED = {('base', False): dict(official=8.93, before=12.10),
          ('base', True): dict(official=8.93, before=10.94),
          ('fpn', False): dict(official=4.15, before=4.64)}
STAGE_HEADERS = dict(zip(STAGE_ORDER, ('backbone', 'view tr.', 'heatmap+LSPE', 'transformer',
                                       'lane head', 'post-proc.')))


class StageTimer:
    """Accumulates wall and process CPU time per stage (forward hooks on the children)."""

    def __init__(self, model: nn.Module, sync: bool = False,
                 stages: Dict[str, str] = STAGES) -> None:
        import torch
        from torch import nn
        self.times: Dict[str, float] = defaultdict(float)
        self.cpu_times: Dict[str, float] = defaultdict(float)
        self._sync = torch.cuda.synchronize if sync else (lambda: None)
        self._start: Dict[str, tuple] = {}
        self._stages = stages
        for name, child in model.named_children():
            if name in stages:  # a ModuleList is never called: time its members
                members = list(child) if isinstance(child, nn.ModuleList) else [child]
                for member in members:
                    member.register_forward_pre_hook(self._pre_hook(name))
                    member.register_forward_hook(self._post_hook(name))
        post = getattr(model, 'post_processor', None)
        if post is None:  # the official model: no post-processing in its forward
            return
        original = post.__call__.__func__

        def timed_call(processor, outputs):
            start, cpu_start = time.perf_counter(), time.process_time()
            result = original(processor, outputs)
            self.times['post-processing'] += time.perf_counter() - start
            self.cpu_times['post-processing'] += time.process_time() - cpu_start
            return result

        type(post).__call__ = timed_call

    def clear(self) -> None:
        self.times.clear()
        self.cpu_times.clear()

    def _pre_hook(self, name):
        def hook(module, args):
            self._sync()
            self._start[name] = (time.perf_counter(), time.process_time())
        return hook

    def _post_hook(self, name):
        def hook(module, args, output):
            self._sync()
            start, cpu_start = self._start[name]
            self.times[self._stages[name]] += time.perf_counter() - start
            self.cpu_times[self._stages[name]] += time.process_time() - cpu_start
        return hook


def count_exact_macs(model: nn.Module, images, samples):
    """MACs of ``forward_inference`` (the exact path): total and per child module."""
    from mmengine.analysis import FlopAnalyzer
    from torch import nn

    class InferenceForward(nn.Module):
        """``model.forward_inference`` as a module of images only, for the FLOP counter."""

        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def forward(self, images):
            out = self.model.forward_inference(images, samples)
            return tuple(out[key] for key in sorted(out))

    analyzer = FlopAnalyzer(InferenceForward(), (images, ))
    analyzer.unsupported_ops_warnings(False)
    analyzer.uncalled_modules_warnings(False)
    by_module = analyzer.by_module()
    return analyzer.total(), {name: by_module.get(f'model.{name}', 0)
                              for name, _ in model.named_children()}


def _timed(run, timer: StageTimer, cuda: bool) -> dict:
    """One timed call of ``run``: wall and process CPU time, in total and per stage."""
    import torch
    timer.clear()
    if cuda:
        torch.cuda.synchronize()
    start, cpu_start = time.perf_counter(), time.process_time()
    output = run()
    if cuda:
        torch.cuda.synchronize()
    return dict(wall=time.perf_counter() - start, cpu=time.process_time() - cpu_start,
                stages=dict(timer.times), cpu_stages=dict(timer.cpu_times), output=output)


def time_paths(model, images, samples, paths: Sequence[str], repeats: int, warmup: int,
               cuda: bool, official: Optional[tuple] = None) -> Dict[str, dict]:
    """Run ``predict`` on every path (runs interleaved); medians of the totals and stages.

    ``official``: ``(model, (intrinsic, road2cam))`` of the official model, timed in the same
    rounds (forward only; its view transform is what its timed children leave of the total).
    """
    timer = StageTimer(model, sync=cuda)
    runs: Dict[str, List[dict]] = {path: [] for path in paths}
    calls = {}
    for path in paths:
        def predict(path=path):
            model.test_cfg = dict(PATHS[path])
            return model.predict(images, [s.clone() for s in samples])
        calls[path] = (predict, timer)
    if official is not None:
        official_model, cameras = official
        runs['official'] = []
        calls['official'] = (lambda: official_model(images, *cameras),
                             StageTimer(official_model, sync=cuda, stages=OFFICIAL_STAGES))
    for _ in range(warmup):
        for run, _timer in calls.values():
            run()
    for _ in range(repeats):
        for path, (run, path_timer) in calls.items():
            record = _timed(run, path_timer, cuda)
            output = record.pop('output')
            if path == 'official':
                for key, total in (('stages', 'wall'), ('cpu_stages', 'cpu')):
                    record[key]['view transform'] = record[total] - sum(record[key].values())
                record['height'] = output[1].float().cpu()
            else:
                record['height'] = output[0].pred_height_map.height.float().cpu()
            runs[path].append(record)
    model.test_cfg = None
    result = {}
    for path, path_runs in runs.items():
        result[path] = dict(
            height=path_runs[-1]['height'],
            wall=statistics.median(run['wall'] for run in path_runs),
            cpu=statistics.median(run['cpu'] for run in path_runs),
            stages={stage: statistics.median(run['stages'].get(stage, 0.0)
                                             for run in path_runs) for stage in STAGE_ORDER},
            cpu_stages={stage: statistics.median(run['cpu_stages'].get(stage, 0.0)
                                                 for run in path_runs)
                        for stage in STAGE_ORDER})
    return result


def benchmark(name: str, repeats: int, official: bool, device: str = 'cpu', warmup: int = 1,
              fp16: bool = False, paths: Sequence[str] = tuple(PATHS),
              macs: bool = True, official_source: Optional[str] = None,
              official_weights: Optional[str] = None) -> None:
    """Time ``predict`` of one model base on each path per stage, count MACs; print tables."""
    import torch
    from model_macs import count_macs

    from projects.HSDF_Lane.hsdf_lane.models.detectors.fast_inference import \
        fast_mode_description
    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
    from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs, get_model_cfg
    torch.manual_seed(0)
    cfg = get_model_cfg(MODEL_BASES[name], official=official)
    model = MODELS.build(cfg)
    model.eval()
    model.to(device)
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=1)
    images = images.to(device)
    cuda = torch.device(device).type == 'cuda'
    reference, notes = None, {}
    if official_source is not None:
        official_model, notes = build_official_model(official_source, name, official_weights)
        cameras = official_camera(samples[0].intrinsic, samples[0].ground2cam)
        reference = (official_model.to(device), tuple(camera.to(device) for camera in cameras))
    autocast = (torch.autocast(device_type=torch.device(device).type, dtype=torch.float16)
                if fp16 else contextlib.nullcontext())
    with torch.no_grad():
        with autocast:
            results = time_paths(model, images, samples, paths, repeats, warmup, cuda,
                                 reference)
        if macs:
            macs_aux, per_module = count_macs(model, images, samples, with_aux=True)
            macs_before, _ = count_macs(model, images, samples, with_aux=False)
            macs_exact, per_module_exact = count_exact_macs(model, images, samples)
    switches = 'official switches' if official else 'paper switches'
    where = (f'{torch.cuda.get_device_name(device)}, {"fp16 autocast" if fp16 else "fp32"}'
             if cuda else f'CPU, {torch.get_num_threads()} threads')
    print(f'\n== {name} ({MODEL_BASES[name]}, {switches}), 1 x 3 x {cfg.input_size[0]} x '
          f'{cfg.input_size[1]}, {where}; median of {repeats} run(s) per path after {warmup} '
          f'warm-up, paths interleaved')
    if 'fast' in paths:
        print(f'fast path here: {fast_mode_description(images.device)}')
    if reference is not None:
        print(f'official model: {official_source} built with train=False (no 2D head), '
              f'forward only; ' + '; '.join(f'{key}: {value}' for key, value in notes.items()))
    header = ''.join(f'{STAGE_HEADERS[stage]:>15}' for stage in STAGE_ORDER)
    for clock, total_key, stage_key in (('wall', 'wall', 'stages'),
                                        ('CPU', 'cpu', 'cpu_stages')):
        print(f'{clock + " time (s)":<26}{"total":>8}{header}')
        for path in results:
            row = results[path]
            stages = ''.join(f'{row[stage_key][stage]:15.3f}' for stage in STAGE_ORDER)
            print(f'  {PATH_LABELS[path]:<24}{row[total_key]:8.3f}{stages}')
    if 'before' in paths:
        for path in [p for p in paths if p != 'before']:
            wall = results[path]['wall'] / results['before']['wall']
            cpu = results[path]['cpu'] / results['before']['cpu']
            height_diff = float((results[path]['height'] - results['before']['height']).abs()
                                .max())
            print(f'{path} / before, same process: wall {wall:.3f}, CPU {cpu:.3f}; max '
                  f'|height - before| {height_diff:.2e} m (random weights)')
            if reference is None and device == 'cpu' and (name, official) in QUOTED:
                quoted = QUOTED[(name, official)]
                implied = quoted['before'] * wall
                print(f'  official model: {quoted["official"]:.2f} s (quoted, not measured in '
                      f'this run: quiet 2-core machine, 2 threads, where ours before took '
                      f'{quoted["before"]:.2f} s); {path} at this wall ratio there: '
                      f'{implied:.2f} s = {implied / quoted["official"]:.2f} x official')
    if reference is not None:
        measured = results['official']['wall']
        for path in paths:
            forward = results[path]['wall'] - results[path]['stages']['post-processing']
            print(f'{path} / official model, same process (measured): predict '
                  f'{results[path]["wall"] / measured:.3f}x, forward without post-processing '
                  f'{forward / measured:.3f}x ({forward:.3f} s vs {measured:.3f} s)')
    if 'fast' in paths and 'exact' in paths:
        height_diff = float((results['fast']['height'] - results['exact']['height']).abs().max())
        print(f'fast vs exact: max |height difference| {height_diff:.2e} m (random weights)')
    if macs:
        print(f'MACs: training graph with the 2D head {macs_aux / 1e9:.2f} G, without it '
              f'(before) {macs_before / 1e9:.2f} G, exact path {macs_exact / 1e9:.2f} G '
              f'(sampling / gathers not counted)')
        print(f'  {"module":<16}{"before":>10}{"exact":>10}')
        for module, count in per_module.items():
            if count or per_module_exact.get(module):
                exact_count = per_module_exact.get(module, 0)
                print(f'  {module:<16}{count / 1e9:9.2f}G{exact_count / 1e9:9.2f}G')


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
    parser.add_argument('--paths', nargs='+', default=list(PATHS), choices=list(PATHS),
                        help='inference paths to time side by side (default: all)')
    parser.add_argument('--no-macs', action='store_true', help='skip the MAC counts')
    parser.add_argument('--official-source', metavar='DIR',
                        help='a clone of the official HSDF-Lane code: time its model in the '
                        'same rounds (tools/benchmarks/official_reference.py)')
    parser.add_argument('--official-checkpoint', nargs='+', default=[], metavar='ARCH=PATH',
                        help='official weights per model, e.g. base=ckpt.pth (default: random '
                        'weights; timing does not depend on them)')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    import torch
    from mmengine.registry import init_default_scope

    import projects.HSDF_Lane.hsdf_lane  # noqa: F401  (registers the modules)
    torch.set_num_threads(args.threads)
    init_default_scope('mmdet3d')
    weights = dict(item.split('=', 1) for item in args.official_checkpoint)
    for name in args.models:
        benchmark(name, args.repeats, args.official, args.device, args.warmup, args.fp16,
                  args.paths, not args.no_macs, args.official_source, weights.get(name))


if __name__ == '__main__':
    main()
