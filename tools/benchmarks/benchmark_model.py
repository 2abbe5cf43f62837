# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Latency, MACs and parameters of HSDF-Lane ``predict`` on its inference paths (batch 1).

For the base and FPN models (600 x 800, random weights) or, with ``--config CONFIG
[--checkpoint CKPT]``, the model of any config, times ``predict`` on up to three paths in the
same process, the runs of the paths interleaved (docs/deployment.md "Inference paths"):

* ``before``: the training graph (``test_cfg.inference_path='training_graph'``), what
  ``predict`` ran before the exact inference path existed;
* ``exact``: ``HSDFLane.forward_inference`` (the default), equal to it up to float rounding;
* ``fast``: the exact path plus ``test_cfg.fast=True``.

Each path's median wall time and process CPU time are split into backbone (+ neck), view
transform, heatmap head + LSPE, transformer, BEV lane head and post-processing; the ratios
exact / before and fast / before come from the same process. Per path, "network" is the same
``predict`` runs less their post-processing, so ``predict`` minus ``network`` is the
post-processing of the path a user runs; both are given as FPS, mean and 50/90/99th latency
percentiles (the paper's efficiency table times batch 1 after 100 warm-up over 500 timed runs:
``--warmup 100 --repeats 500``). The parameters are counted in full and thop-style (the paper's
"# of Params"). The multiply-accumulates are
counted by mmengine's ``FlopAnalyzer`` (one fused multiply-add = one "flop", the convention of
the paper's Table S-eff) for the training graph (with and without the 2D head) and the exact
path; neither count includes the bilinear sampling (``grid_sample`` / the tap gathers).

With ``--official-source DIR`` (a clone of the official HSDF-Lane code) the official model is
built from that source (``hsdf_lane/utils/official_reference.py``: a pure-PyTorch stand-in for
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
        [--out result.json]
    python tools/benchmarks/benchmark_model.py --config CONFIG [--checkpoint CKPT]
        [--paths exact] [--cfg-options ...] [...]

torch, mmengine and the plugin are imported after the arguments are parsed; the measuring is
``hsdf_lane/utils/model_profiling.py``.
"""
import argparse
import json

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, parse_cfg_options

MODEL_BASES = dict(base='hsdf-lane_r50.py', fpn='hsdf-lane_r50-fpn.py')
PATHS = ('before', 'exact', 'fast')
PATH_LABELS = dict(before='before (training graph)', exact='exact path', fast='fast path',
                   official='official model')
# Quoted, not measured by this tool (docs/benchmarks.md "Model"): CPU, batch 1, 600 x 800,
# 2 threads, one quiet 2-core machine; the official model from its unmodified source with a
# pure-PyTorch deformable attention, eval-mode forward without the 2D head; ours = this
# repository's predict before the exact inference path, paper switches.
QUOTED = {('base', False): dict(official=8.93, before=12.10),
          ('base', True): dict(official=8.93, before=10.94),
          ('fpn', False): dict(official=4.15, before=4.64)}
#: Column headers of the stages (``model_profiling.STAGE_ORDER``).
STAGE_HEADERS = dict(zip(('backbone', 'view transform', 'heatmap + LSPE', 'transformer',
                          'lane head', 'post-processing'),
                         ('backbone', 'view tr.', 'heatmap+LSPE', 'transformer', 'lane head',
                          'post-proc.')))
PERCENTILES = (50, 90, 99)


def report(label: str, result: dict, repeats: int, warmup: int, quoted=None) -> None:
    """Print the stage tables, the path ratios, the latencies, parameters and MACs."""
    paths = result['paths']
    print(f'\n== {label}, 1 x 3 x {result["input_size"][0]} x {result["input_size"][1]}, '
          f'{result["where"]}; median of {repeats} run(s) per path after {warmup} warm-up, '
          'paths interleaved')
    if 'fast' in paths:
        print(f'fast path here: {result["fast_description"]}')
    if result['official_notes']:
        print('official model: built with train=False (no 2D head), forward only; ' +
              '; '.join(f'{key}: {value}' for key, value in result['official_notes'].items()))
    header = ''.join(f'{text:>15}' for text in STAGE_HEADERS.values())
    for clock, total_key, stage_key in (('wall', 'wall', 'stages'),
                                        ('CPU', 'cpu', 'cpu_stages')):
        print(f'{clock + " time (s)":<26}{"total":>8}{header}')
        for path, row in paths.items():
            stages = ''.join(f'{row[stage_key][stage]:15.3f}' for stage in STAGE_HEADERS)
            print(f'  {PATH_LABELS[path]:<24}{row[total_key]:8.3f}{stages}')
    for path, row in paths.items():
        if path == 'official':
            continue
        for name, key in (('predict (with post-processing)', 'latency'),
                          ('network (no post-processing)', 'network')):
            lat = row[key]
            print(f'{PATH_LABELS[path] + ", " + name:<46} FPS {lat["fps"]:8.3f}  mean '
                  f'{lat["mean_ms"]:9.1f} ms  ' +
                  '  '.join(f'p{q} {lat[f"p{q}_ms"]:9.1f} ms' for q in PERCENTILES))
    for path in [p for p in paths if p not in ('before', 'official') and 'before' in paths]:
        wall = paths[path]['wall'] / paths['before']['wall']
        cpu = paths[path]['cpu'] / paths['before']['cpu']
        print(f'{path} / before, same process: wall {wall:.3f}, CPU {cpu:.3f}; max '
              f'|height - before| {paths[path]["height_diff_before"]:.2e} m')
        if quoted is not None and 'official' not in paths:
            implied = quoted['before'] * wall
            print(f'  official model: {quoted["official"]:.2f} s (quoted, not measured in '
                  f'this run: quiet 2-core machine, 2 threads, where ours before took '
                  f'{quoted["before"]:.2f} s); {path} at this wall ratio there: '
                  f'{implied:.2f} s = {implied / quoted["official"]:.2f} x official')
    if 'official' in paths:
        measured = paths['official']['wall']
        for path, row in paths.items():
            if path == 'official':
                continue
            forward = row['wall'] - row['stages']['post-processing']
            print(f'{path} / official model, same process (measured): predict '
                  f'{row["wall"] / measured:.3f}x, forward without post-processing '
                  f'{forward / measured:.3f}x ({forward:.3f} s vs {measured:.3f} s)')
    if 'fast' in paths and 'exact' in paths:
        print(f'fast vs exact: max |height difference| {paths["fast"]["height_diff_exact"]:.2e} '
              'm')
    params = result['params']
    print(f'params: total {params["total"] / 1e6:.2f} M, without the 2D head '
          f'{params["inference"] / 1e6:.2f} M, without embeddings '
          f'{params["without_embeddings"] / 1e6:.2f} M, thop-style {params["thop"] / 1e6:.2f} M '
          f'(inference {params["thop_inference"] / 1e6:.2f} M)')
    if 'macs_exact' in result:
        print(f'MACs: training graph with the 2D head {result["macs_with_aux_head"] / 1e9:.2f} '
              f'G, without it (before) {result["macs_training_graph"] / 1e9:.2f} G, exact path '
              f'{result["macs_exact"] / 1e9:.2f} G (sampling / gathers not counted)')
        print(f'  {"module":<16}{"before":>10}{"exact":>10}')
        for module, count in result['macs_per_module'].items():
            exact = result['macs_per_module_exact'].get(module, 0)
            if count or exact:
                print(f'  {module:<16}{count / 1e9:9.2f}G{exact / 1e9:9.2f}G')


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--models', nargs='+', default=['base', 'fpn'], choices=MODEL_BASES)
    parser.add_argument('--config', help='time the model of this config instead of --models')
    parser.add_argument('--checkpoint', help='weights of --config (default: random; the '
                        'network time does not depend on them, the post-processing does)')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--official', action='store_true',
                        help='apply the official-code switches (as the reference numbers)')
    parser.add_argument('--device', default='cpu', help='cpu or cuda[:N]')
    parser.add_argument('--warmup', type=int, default=1, help='untimed runs first')
    parser.add_argument('--fp16', action='store_true', help='predict under float16 autocast')
    parser.add_argument('--paths', nargs='+', choices=PATHS,
                        help='inference paths to time side by side (default: all; with '
                        '--config: exact, the path predict runs by default)')
    parser.add_argument('--no-macs', action='store_true', help='skip the MAC counts')
    parser.add_argument('--official-source', metavar='DIR',
                        help='a clone of the official HSDF-Lane code: time its model in the '
                        'same rounds (hsdf_lane/utils/official_reference.py)')
    parser.add_argument('--official-checkpoint', nargs='+', default=[], metavar='ARCH=PATH',
                        help='official weights per model, e.g. base=ckpt.pth (default: random '
                        'weights; timing does not depend on them)')
    parser.add_argument('--out', help='also write the figures to this JSON file')
    add_config_args(parser, data_root=False)
    args = parser.parse_args(argv)
    if args.paths is None:
        args.paths = ['exact'] if args.config else list(PATHS)
    if args.repeats < 1 or args.warmup < 0:
        parser.error('--repeats must be >= 1 and --warmup >= 0')
    if args.config and args.official_source:
        parser.error('--official-source times the official base / FPN beside --models')
    return args


def main(argv=None) -> dict:
    args = parse_args(argv)
    # torch, mmengine and the plugin load here, after the arguments
    from projects.HSDF_Lane.hsdf_lane.utils.model_profiling import (benchmark_model,
                                                                    profile_model)
    results = {}
    weights = dict(item.split('=', 1) for item in args.official_checkpoint)
    runs = ([(args.config, dict(config=args.config, checkpoint=args.checkpoint,
                                cfg_options=parse_cfg_options(args.cfg_options)))]
            if args.config else [(name, dict(model_base=MODEL_BASES[name],
                                             official_switches=args.official))
                                 for name in args.models])
    for name, build in runs:
        model, images, samples = benchmark_model(device=args.device, threads=args.threads,
                                                 **build)
        official = ((args.official_source, name, weights.get(name))
                    if args.official_source else None)
        result = profile_model(model, images, samples, args.paths, args.repeats, args.warmup,
                               args.fp16, not args.no_macs, official)
        if args.config:
            label = f'{args.config} ({args.checkpoint or "random weights"})'
            quoted = None
        else:
            label = (f'{name} ({MODEL_BASES[name]}, '
                     f'{"official" if args.official else "paper"} switches)')
            quoted = QUOTED.get((name, args.official)) if args.device == 'cpu' else None
        report(label, result, args.repeats, args.warmup, quoted)
        results[name] = result
    if args.out:
        with open(args.out, 'w', encoding='utf-8') as handle:
            json.dump(results, handle, indent=2)
    return results


if __name__ == '__main__':
    main()
