# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Measuring HSDF-Lane's network: MACs, parameter counts, per-stage timing of ``predict``.

* MACs with mmengine's ``FlopAnalyzer`` (one fused multiply-add = one "flop", the convention of
  the paper's efficiency table): :func:`count_macs` of the training graph (``model._forward``,
  with or without the 2D head), :func:`count_exact_macs` of the exact inference path
  (``forward_inference``); neither counts the bilinear sampling (``grid_sample`` / gathers).
* :func:`parameter_counts`: total, without the 2D head, without ``nn.Embedding``, and the
  thop-style counts of the paper's "# of Params".
* :class:`StageTimer` and :func:`time_paths`: wall and process CPU time of ``predict`` per stage
  (backbone, view transform, heatmap + LSPE, transformer, lane head, post-processing) on the
  inference paths, runs interleaved; :func:`latency_summary`: FPS and latency percentiles.

* :func:`benchmark_model` and :func:`profile_model`: all of it for one model, what
  ``tools/benchmarks/benchmark_model.py`` prints (``tools/analysis_tools/get_flops.py`` uses
  the counts).
"""
import contextlib
import statistics
import time
from collections import defaultdict
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmengine.analysis import FlopAnalyzer, get_model_complexity_info
from mmengine.config import Config
from mmengine.registry import init_default_scope
from torch import nn

from ..apis.inference import init_lane_model
from ..models.detectors.fast_inference import fast_mode_description
from ..registry import MODELS
from ..testing import create_lane_inputs, get_model_cfg
from .official_reference import OFFICIAL_STAGES, build_official_model, official_camera

STAGES = dict(backbone='backbone', neck='backbone', view_transform='view transform',
              heatmap_head='heatmap + LSPE', lspe='heatmap + LSPE', transformer='transformer',
              lane_head='lane head')
STAGE_ORDER = ('backbone', 'view transform', 'heatmap + LSPE', 'transformer', 'lane head',
               'post-processing')
#: ``test_cfg`` of each inference path (``HSDFLane``): the training graph, the exact path and
#: the exact path with the fast options.
PATHS = dict(before=dict(inference_path='training_graph', fast=False),
             exact=dict(inference_path='exact', fast=False),
             fast=dict(inference_path='exact', fast=True))
PERCENTILES = (50, 90, 99)


class TensorForward(nn.Module):
    """``model._forward`` as a module of images only, for the FLOP counter.

    Args:
        model (nn.Module): an ``HSDFLane``.
        samples (list[LaneDataSample]): the data samples (cameras) of the images.
        with_aux (bool): also run the 2D auxiliary head (the training graph).
    """

    def __init__(self, model: nn.Module, samples, with_aux: bool) -> None:
        super().__init__()
        self.model, self.samples, self.with_aux = model, samples, with_aux

    def forward(self, images: torch.Tensor):
        """(B, 3, H, W) images -> the BEV maps (and 2D maps with ``with_aux``) as a tuple."""
        out = self.model._forward(images, self.samples, with_aux=self.with_aux)
        keys = ['seg', 'embedding', 'offset', 'height', 'heatmap']
        keys += ['seg_2d', 'embedding_2d'] if self.with_aux else []
        return tuple(out[key] for key in keys)


class InferenceForward(nn.Module):
    """``model.forward_inference`` (the exact path) as a module of images only."""

    def __init__(self, model: nn.Module, samples) -> None:
        super().__init__()
        self.model, self.samples = model, samples

    def forward(self, images: torch.Tensor):
        out = self.model.forward_inference(images, self.samples)
        return tuple(out[key] for key in sorted(out))


def _macs(module: nn.Module, model: nn.Module, images: torch.Tensor):
    analyzer = FlopAnalyzer(module, (images, ))
    analyzer.unsupported_ops_warnings(False)
    analyzer.uncalled_modules_warnings(False)
    by_module = analyzer.by_module()
    return analyzer.total(), {name: by_module.get(f'model.{name}', 0)
                              for name, _ in model.named_children()}


def count_macs(model: nn.Module, images: torch.Tensor, samples,
               with_aux: bool) -> Tuple[int, Dict[str, int]]:
    """MACs of one training-graph forward of (B, 3, H, W) ``images``: total and per child."""
    return _macs(TensorForward(model, samples, with_aux), model, images)


def count_exact_macs(model: nn.Module, images: torch.Tensor,
                     samples) -> Tuple[int, Dict[str, int]]:
    """MACs of ``forward_inference`` (the exact path): total and per child module."""
    return _macs(InferenceForward(model, samples), model, images)


def _is_torch_layer(module: nn.Module) -> bool:
    """A built-in torch layer (``torch.nn.modules``) or a subclass of one (e.g. mmcv's
    ``Linear`` wrapper), other than ``nn.Module`` itself and ``nn.Embedding``."""
    if isinstance(module, nn.Embedding):
        return False
    return any(cls is not nn.Module and cls.__module__.startswith('torch.nn.modules')
               for cls in type(module).__mro__)


def thop_style_parameters(module: nn.Module) -> int:
    """Parameters that ``thop.profile`` counts on the official models: those held directly by
    torch layers (:func:`_is_torch_layer`); ``nn.Embedding`` tables and bare ``nn.Parameter``
    of custom modules (e.g. the LSPE vector, the renderer's tau) are not counted."""
    return sum(p.numel() for child in module.modules() if _is_torch_layer(child)
               for p in child.parameters(recurse=False))


def parameter_counts(model: nn.Module) -> Dict[str, int]:
    """``total``, ``inference`` (without the 2D head), ``without_embeddings`` (no
    ``nn.Embedding``), ``thop`` and ``thop_inference`` (thop-style with / without the 2D head).
    """
    total = sum(p.numel() for p in model.parameters())
    aux_head = getattr(model, 'aux_head_2d', None)
    aux = sum(p.numel() for p in aux_head.parameters()) if aux_head is not None else 0
    embedding = sum(p.numel() for m in model.modules() if isinstance(m, nn.Embedding)
                    for p in m.parameters())
    thop = thop_style_parameters(model)
    thop_aux = thop_style_parameters(aux_head) if aux_head is not None else 0
    return dict(total=total, inference=total - aux, without_embeddings=total - embedding,
                thop=thop, thop_inference=thop - thop_aux)


def build_model_and_inputs(config: str, cfg_options=None, device: str = 'cpu'):
    """The detector of ``config`` (random weights, eval mode) and one synthetic frame."""
    cfg = Config.fromfile(config)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    if 'model' not in cfg:
        raise KeyError(f'{config}: no "model" in the config')
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    model = MODELS.build(cfg.model).to(device).eval()
    for key in ('bev_grid', 'input_size'):
        if not hasattr(model, key):
            raise TypeError(f'{config}: the model ({type(model).__name__}) has no {key}; '
                            'get_flops counts 3D lane detectors built like HSDFLane')
    images, samples = create_lane_inputs(model.bev_grid, model.input_size, batch_size=1,
                                         image_target_size=None)
    return cfg, model, images.to(device), samples


def complexity(model: nn.Module, images: torch.Tensor, samples, with_aux: bool = False,
               show_table: bool = False) -> dict:
    """mmengine's ``get_model_complexity_info`` on the forward (MACs in ``flops``)."""
    with torch.no_grad():
        return get_model_complexity_info(TensorForward(model, samples, with_aux),
                                         inputs=(images, ), show_table=show_table,
                                         show_arch=False)


class StageTimer:
    """Accumulates wall and process CPU time per stage (forward hooks on the children)."""

    def __init__(self, model: nn.Module, sync: bool = False,
                 stages: Dict[str, str] = STAGES) -> None:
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


def _timed(run, timer: StageTimer, cuda: bool) -> dict:
    """One timed call of ``run``: wall and process CPU time, in total and per stage."""
    timer.clear()
    if cuda:
        torch.cuda.synchronize()
    start, cpu_start = time.perf_counter(), time.process_time()
    output = run()
    if cuda:
        torch.cuda.synchronize()
    return dict(wall=time.perf_counter() - start, cpu=time.process_time() - cpu_start,
                stages=dict(timer.times), cpu_stages=dict(timer.cpu_times), output=output)


def latency_summary(times: Sequence[float]) -> Dict[str, float]:
    """FPS (1 / mean latency), mean and percentile latencies in milliseconds."""
    values = np.asarray(times, np.float64)
    summary = dict(fps=float(1.0 / values.mean()), mean_ms=float(1e3 * values.mean()))
    for q in PERCENTILES:
        summary[f'p{q}_ms'] = float(1e3 * np.percentile(values, q))
    return summary


def time_paths(model, images, samples, paths: Sequence[str], repeats: int, warmup: int,
               cuda: bool, official: Optional[tuple] = None) -> Dict[str, dict]:
    """Run ``predict`` on every path (runs interleaved); medians of the totals and stages.

    ``official``: ``(model, (intrinsic, road2cam), stages)`` of the official model, timed in
    the same rounds (forward only; its view transform is what its timed children leave of the
    total). The model's ``test_cfg`` is restored afterwards.
    """
    timer = StageTimer(model, sync=cuda)
    runs: Dict[str, List[dict]] = {path: [] for path in paths}
    calls = {}
    own_cfg = dict(model.test_cfg or {})
    for path in paths:
        def predict(path=path):
            model.test_cfg = dict(own_cfg, **PATHS[path])
            return model.predict(images, [s.clone() for s in samples])
        calls[path] = (predict, timer)
    if official is not None:
        official_model, cameras, official_stages = official
        runs['official'] = []
        calls['official'] = (lambda: official_model(images, *cameras),
                             StageTimer(official_model, sync=cuda, stages=official_stages))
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
    model.test_cfg = own_cfg or None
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
                        for stage in STAGE_ORDER},
            latency=latency_summary([run['wall'] for run in path_runs]),
            network=latency_summary([run['wall'] - run['stages'].get('post-processing', 0.0)
                                     for run in path_runs]))
    return result


def benchmark_model(model_base: Optional[str] = None, official_switches: bool = False,
                    config: Optional[str] = None, checkpoint: Optional[str] = None,
                    cfg_options: Optional[dict] = None, device: str = 'cpu',
                    threads: Optional[int] = None):
    """The model to time, in eval mode, and one synthetic frame at its input size.

    Either ``model_base`` (a model base of ``configs/_base_/models``, random weights seeded 0,
    ``official_switches`` for the official code's switches, 600 x 800 input) or ``config``
    (any config, with ``checkpoint`` or random weights, ``cfg_options`` merged). Returns
    ``(model, images, samples)``. ``threads``: torch CPU threads (None: as they are).
    """
    if threads:
        torch.set_num_threads(threads)
    init_default_scope('mmdet3d')
    if config is None:
        torch.manual_seed(0)
        model = MODELS.build(get_model_cfg(model_base, official=official_switches))
    else:
        model = init_lane_model(config, checkpoint, device, cfg_options)
    model.eval().to(device)
    images, samples = create_lane_inputs(model.bev_grid, model.input_size, batch_size=1,
                                         image_target_size=None)
    return model, images.to(device), samples


def profile_model(model: nn.Module, images: torch.Tensor, samples,
                  paths: Sequence[str] = tuple(PATHS), repeats: int = 3, warmup: int = 1,
                  fp16: bool = False, macs: bool = True, official: Optional[tuple] = None
                  ) -> dict:
    """Time ``predict`` on ``paths`` (and the official model), count MACs and parameters.

    Args:
        model: an ``HSDFLane`` in eval mode on the images' device.
        images: (1, 3, H, W) input; ``samples`` its data samples.
        paths: keys of :data:`PATHS`, timed in interleaved rounds.
        repeats, warmup: timed and untimed rounds.
        fp16: run every path under float16 autocast.
        macs: count the MACs of the training graph (with and without the 2D head) and of the
            exact path.
        official: ``(source_dir, arch, checkpoint)`` of the official model to time beside.

    Returns:
        dict: ``paths`` (per path: median ``wall`` / ``cpu`` seconds, per-stage medians
        ``stages`` / ``cpu_stages``, ``latency`` of ``predict`` and ``network`` (``predict``
        less its post-processing, the same runs) as :func:`latency_summary`, ``height_diff``
        against ``before`` and ``exact`` where timed), ``where``, ``threads``, ``input_size``,
        ``fast_description``, ``official_notes``, ``params`` and the ``macs_*`` counts.
    """
    device = images.device
    cuda = device.type == 'cuda'
    reference, notes = None, {}
    if official is not None:
        official_model, notes = build_official_model(*official)
        cameras = official_camera(samples[0].intrinsic, samples[0].ground2cam)
        reference = (official_model.to(device), tuple(camera.to(device) for camera in cameras),
                     OFFICIAL_STAGES)
    autocast = (torch.autocast(device_type=device.type, dtype=torch.float16) if fp16 else
                contextlib.nullcontext())
    result = dict(where=(f'{torch.cuda.get_device_name(device)}, '
                         f'{"fp16 autocast" if fp16 else "fp32"}' if cuda else
                         f'CPU, {torch.get_num_threads()} threads'),
                  threads=torch.get_num_threads(), input_size=list(model.input_size),
                  fast_description=fast_mode_description(device), official_notes=notes,
                  params=parameter_counts(model))
    with torch.no_grad():
        with autocast:
            timed = time_paths(model, images, samples, paths, repeats, warmup, cuda, reference)
        if macs:
            result['macs_with_aux_head'], result['macs_per_module'] = count_macs(
                model, images, samples, with_aux=True)
            result['macs_training_graph'], _ = count_macs(model, images, samples, False)
            result['macs_exact'], result['macs_per_module_exact'] = count_exact_macs(
                model, images, samples)
    for path, row in timed.items():
        for other in ('before', 'exact'):
            if other in timed and other != path and path != 'official':
                row[f'height_diff_{other}'] = float((row['height'] - timed[other]['height'])
                                                    .abs().max())
    for row in timed.values():
        del row['height']
    result['paths'] = timed
    return result
