# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Inference speed, parameters and MACs of a config with the paper's protocol (batch 1).

The paper (efficiency table of the supplement) times batch-1 inference after 100 warm-up
iterations over 500 timed ones and reports FPS, "FLOPs" (multiply-accumulates) and thop's
parameter count. This tool does the same for any config: ``--warmup`` / ``--iters`` default to
100 / 500 on CUDA and to 2 / 5 on the CPU. It times the network (``predict`` without the
post-processing, the 2D auxiliary head excluded as in ``predict``) and the whole ``predict``
(with the post-processing), and prints FPS, the mean and the 50/90/99th latency percentiles,
the parameter counts of ``get_flops.py`` and the MACs counted by
``tools/benchmarks/model_macs.py``'s ``count_macs`` (mmengine's ``FlopAnalyzer``).

Without CHECKPOINT the weights are random (the network time does not depend on them; the
post-processing time does, through the number of lane pixels). The input is one synthetic
frame at the config's input size (``projects.HSDF_Lane.hsdf_lane.testing.create_lane_inputs``).

Usage:
    python tools/analysis_tools/benchmark.py CONFIG [CHECKPOINT] [--device cpu|cuda] [--fp16]
        [--warmup 100 --iters 500] [--threads N] [--no-macs] [--out result.json]
"""
import argparse
import json
import os.path as osp
import sys
import time
from contextlib import nullcontext
from typing import Callable, Dict, List

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
for _path in (REPO_ROOT, osp.join(REPO_ROOT, 'tools'),
              osp.join(REPO_ROOT, 'tools', 'benchmarks'),
              osp.join(REPO_ROOT, 'tools', 'analysis_tools')):
    if _path not in sys.path:
        sys.path.insert(0, _path)

from lane_tool_common import add_config_args, parse_cfg_options  # noqa: E402

PERCENTILES = (50, 90, 99)


def time_runs(step: Callable[[], object], warmup: int, iters: int, device: str) -> List[float]:
    """Seconds of each of ``iters`` calls of ``step`` after ``warmup`` untimed ones."""
    import torch
    sync = torch.cuda.synchronize if device.startswith('cuda') else (lambda: None)
    for _ in range(warmup):
        step()
    sync()
    times = []
    for _ in range(iters):
        start = time.perf_counter()
        step()
        sync()
        times.append(time.perf_counter() - start)
    return times


def latency_summary(times: List[float]) -> Dict[str, float]:
    """FPS (1 / mean latency), mean and percentile latencies in milliseconds."""
    import numpy as np
    values = np.asarray(times, np.float64)
    summary = dict(fps=float(1.0 / values.mean()), mean_ms=float(1e3 * values.mean()))
    for q in PERCENTILES:
        summary[f'p{q}_ms'] = float(1e3 * np.percentile(values, q))
    return summary


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Benchmark inference (batch 1)')
    parser.add_argument('config', help='config file path')
    parser.add_argument('checkpoint', nargs='?', help='checkpoint (random weights without it)')
    parser.add_argument('--device',
                        help="'cpu' or 'cuda[:N]' (default: cuda when available, else cpu)")
    parser.add_argument('--fp16', action='store_true', help='autocast to float16 (CUDA only)')
    parser.add_argument('--warmup', type=int, help='untimed iterations (100 CUDA / 2 CPU)')
    parser.add_argument('--iters', type=int, help='timed iterations (500 CUDA / 5 CPU)')
    parser.add_argument('--threads', type=int, help='torch CPU threads')
    parser.add_argument('--no-macs', action='store_true', help='skip the MAC count')
    add_config_args(parser, data_root=False)
    parser.add_argument('--out', help='also write the figures to this JSON file')
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    import torch
    if args.device is None:
        args.device = 'cuda' if torch.cuda.is_available() else 'cpu'
    cfg_options = parse_cfg_options(args.cfg_options)
    cuda = args.device.startswith('cuda')
    if cuda and not torch.cuda.is_available():
        raise SystemExit('error: --device cuda but CUDA is not available')
    if args.fp16 and not cuda:
        raise SystemExit('error: --fp16 needs --device cuda (CPU float16 kernels are not the '
                         "paper's setting)")
    if args.threads:
        torch.set_num_threads(args.threads)
    warmup = args.warmup if args.warmup is not None else (100 if cuda else 2)
    iters = args.iters if args.iters is not None else (500 if cuda else 5)
    if iters < 1 or warmup < 0:
        raise SystemExit('error: --iters must be >= 1 and --warmup >= 0')
    from model_macs import count_macs
    from get_flops import parameter_counts

    from projects.HSDF_Lane.hsdf_lane.apis import init_lane_model
    from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs
    model = init_lane_model(args.config, args.checkpoint, args.device, cfg_options)
    images, samples = create_lane_inputs(model.bev_grid, model.input_size, batch_size=1,
                                         image_target_size=None)
    images = images.to(args.device)
    autocast = torch.autocast('cuda', dtype=torch.float16) if args.fp16 else nullcontext()

    def network():
        return model._forward(images, samples)

    def predict():
        return model.predict(images, [s.clone() for s in samples])

    results = dict(config=args.config, checkpoint=args.checkpoint, device=args.device,
                   fp16=args.fp16, warmup=warmup, iters=iters, threads=torch.get_num_threads(),
                   input_size=list(model.input_size))
    with torch.no_grad(), autocast:
        results['network'] = latency_summary(time_runs(network, warmup, iters, args.device))
        results['predict'] = latency_summary(time_runs(predict, warmup, iters, args.device))
    results['params'] = parameter_counts(model)
    if not args.no_macs:
        with torch.no_grad():
            results['macs_inference'] = int(count_macs(model, images, samples, False)[0])
            if model.aux_head_2d is not None:
                results['macs_with_aux_head'] = int(count_macs(model, images, samples, True)[0])
    report(results)
    if args.out:
        with open(args.out, 'w', encoding='utf-8') as handle:
            json.dump(results, handle, indent=2)
    return results


def report(results: dict) -> None:
    """Print the figures as the paper's efficiency table reads them."""
    device = results['device'] + (' fp16' if results['fp16'] else '')
    print(f'config: {results["config"]}\ndevice: {device}, {results["threads"]} CPU threads, '
          f'input 1 x 3 x {results["input_size"][0]} x {results["input_size"][1]}, '
          f'{results["warmup"]} warm-up + {results["iters"]} timed iterations')
    for name in ('network', 'predict'):
        lat = results[name]
        label = 'network (no post-processing)' if name == 'network' else \
            'predict (with post-processing)'
        print(f'{label:<31} FPS {lat["fps"]:8.3f}  mean {lat["mean_ms"]:9.1f} ms  '
              + '  '.join(f'p{q} {lat[f"p{q}_ms"]:9.1f} ms' for q in PERCENTILES))
    params = results['params']
    print(f'params: total {params["total"] / 1e6:.2f} M, without the 2D head '
          f'{params["inference"] / 1e6:.2f} M, without embeddings '
          f'{params["without_embeddings"] / 1e6:.2f} M, thop-style {params["thop"] / 1e6:.2f} M '
          f'(inference {params["thop_inference"] / 1e6:.2f} M)')
    if 'macs_inference' in results:
        text = f'MACs ("FLOPs"): inference {results["macs_inference"] / 1e9:.2f} G'
        if 'macs_with_aux_head' in results:
            text += f', with the 2D head {results["macs_with_aux_head"] / 1e9:.2f} G'
        print(text)


if __name__ == '__main__':
    main()
