# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Benchmark ``tools/eval_openlane.py`` against the official kit's quoted cost.

Writes an OpenLane-sized synthetic set (DATA_AND_EVALUATION.md 1.2: about 280 KB of GT JSON
per frame, lanes of 500-1800 points in the Waymo camera frame running far beyond the visible
range, 17-29 % of the points visible, ``uv`` sampled separately) plus official-format
predictions, then runs the CLI end to end (a fresh process, JSON files on disk) with 1 and 2
workers, ``--repeats`` times each, and reports the best and the median wall time, the median
CPU time of all its processes (less sensitive than wall time to other load on the machine),
the speed-up over the official kit and the peak resident memory of the process tree (from
one more run, sampled every 5 ms so that the sampling does not slow the timed runs). Every
setting must give the same metrics.

The official kit could not be run here; its figures are quoted from DATA_AND_EVALUATION.md
3.1 (2-core machine, single process) and labelled as such.

Example::

    python tools/benchmarks/benchmark_openlane_eval.py --frames 200 1000 --workers 1 2 \\
        --repeats 5
"""
import argparse
import json
import os
import os.path as osp
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Tuple

import numpy as np

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
sys.path.insert(0, REPO_ROOT)

from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import (  # noqa: E402
    ground_to_openlane_lane, openlane_lane_to_ground)

#: Official kit, QUOTED from DATA_AND_EVALUATION.md 3.1 (not measured by this script).
KIT_QUOTED = {
    200: dict(seconds=(2.6, 2.9), gt_mb=55),
    1000: dict(seconds=(14.0, 17.0), gt_mb=279, peak_rss_mb=818)
}
CATEGORIES = (1, 2, 3, 5, 7, 8, 10, 20, 21)


def make_extrinsic(rng: np.random.Generator) -> np.ndarray:
    """A Waymo front-camera -> vehicle transform with a small random attitude."""
    pitch, roll, yaw = rng.normal(0.0, 0.01, 3)
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), \
        np.cos(roll), np.sin(roll)
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ \
        np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ \
        np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    extrinsic[:3, 3] = (1.54 + rng.normal(0, 0.01), -0.02, 2.11 + rng.normal(0, 0.01))
    return extrinsic


def make_frame(rng: np.random.Generator, file_path: str):
    """One GT dict (OpenLane format) and its prediction dict (official format)."""
    extrinsic = make_extrinsic(rng)
    curvature, slope = rng.normal(0, 2e-4), rng.normal(0, 3e-3)
    gt_lanes, pred_lanes = [], []
    for idx in range(int(rng.integers(4, 7))):
        count = int(rng.integers(500, 1800))
        forward = 2.0 + np.cumsum(rng.uniform(0.15, 0.3, count))
        offset = (idx - 2.5) * 3.6 + rng.normal(0, 0.2)
        ground = np.stack([
            offset + curvature * forward**2, forward,
            -2.1 + slope * forward + rng.normal(0, 0.01, count)
        ],
                          axis=1)
        visible = np.zeros(count)
        visible[:int(count * rng.uniform(0.17, 0.29))] = 1.0
        uv_count = int(count * rng.uniform(0.4, 0.6))
        uv = np.stack([rng.uniform(0, 1920, uv_count), np.linspace(1280, 640, uv_count)])
        category = int(rng.choice(CATEGORIES))
        gt_lanes.append(
            dict(category=category,
                 visibility=visible.tolist(),
                 uv=np.round(uv, 6).tolist(),
                 xyz=np.round(ground_to_openlane_lane(ground, extrinsic), 6).tolist(),
                 attribute=0,
                 track_id=idx))
        if rng.random() < 0.85:
            seen = openlane_lane_to_ground(np.array(gt_lanes[-1]['xyz']), extrinsic)
            seen = seen[visible > 0]
            y = np.arange(3.0, seen[-1, 1], rng.uniform(1.5, 4.0))
            noise = rng.normal(0, rng.uniform(0.05, 0.4), y.shape)
            pred = np.stack([
                np.interp(y, seen[:, 1], seen[:, 0]) + noise, y,
                np.interp(y, seen[:, 1], seen[:, 2]) + rng.normal(0, 0.05, y.shape)
            ],
                            axis=1)
            pred_category = category if rng.random() < 0.8 else int(rng.choice(CATEGORIES))
            pred_lanes.append(dict(xyz=np.round(pred, 5).tolist(), category=pred_category))
    if rng.random() < 0.3:
        y = np.arange(3.0, 60.0, 2.0)
        fake = np.stack([np.full_like(y, rng.uniform(-9, 9)), y, np.full_like(y, -2.0)], axis=1)
        pred_lanes.append(dict(xyz=fake.tolist(), category=1))
    gt = dict(file_path=file_path,
              intrinsic=[[2059.0, 0.0, 935.1], [0.0, 2059.0, 635.0], [0.0, 0.0, 1.0]],
              extrinsic=extrinsic.tolist(),
              pose=np.eye(4).tolist(),
              lane_lines=gt_lanes)
    return gt, dict(file_path=file_path, lane_lines=pred_lanes)


def write_set(root: str, num_frames: int, seed: int = 0) -> float:
    """Write ``num_frames`` GT/prediction pairs and a list file; return the GT size in MB."""
    rng = np.random.default_rng(seed)
    lines, total = [], 0
    for idx in range(num_frames):
        segment = f'segment-{1000 + idx // 200}_with_camera_labels'
        rel = f'validation/{segment}/{1500000000000000 + idx * 100000}'
        gt, pred = make_frame(rng, rel + '.jpg')
        for sub, content in (('gt', gt), ('pred', pred)):
            path = osp.join(root, sub, rel + '.json')
            os.makedirs(osp.dirname(path), exist_ok=True)
            with open(path, 'w') as handle:
                handle.write(json.dumps(content))
            total += os.path.getsize(path) if sub == 'gt' else 0
        lines.append(rel + '.jpg')
    with open(osp.join(root, 'test_list.txt'), 'w') as handle:
        handle.write('\n'.join(lines) + '\n')
    return total / 1e6


def _tree_rss_kb(pid: int) -> int:
    """Resident memory of ``pid`` and all its descendants (Linux /proc)."""
    total, stack = 0, [pid]
    while stack:
        current = stack.pop()
        try:
            with open(f'/proc/{current}/status') as handle:
                total += next(int(line.split()[1]) for line in handle if line.startswith('VmRSS:'))
            with open(f'/proc/{current}/task/{current}/children') as handle:
                stack += [int(child) for child in handle.read().split()]
        except (OSError, StopIteration):
            continue
    return total


def cli_command(root: str, workers: int, decoder: str, out: str) -> list:
    """The CLI call that evaluates the set under ``root``."""
    return [
        sys.executable,
        osp.join(REPO_ROOT, 'tools', 'eval_openlane.py'), '--gt-dir',
        osp.join(root, 'gt'), '--pred-dir',
        osp.join(root, 'pred'), '--test-list',
        osp.join(root, 'test_list.txt'), '--workers',
        str(workers), '--json-decoder', decoder, '--no-progress', '--out', out
    ]


def time_cli(command: list) -> Tuple[float, float]:
    """Wall time and CPU time (user + system, all processes of the run) of one CLI run in
    seconds; a fresh process, nothing else measured."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, stdout=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


#: What every run of the CLI pays before reading a file: the interpreter and the libraries the
#: evaluation imports (NumPy dominates: its 1.26 import loads OpenBLAS and most submodules).
STARTUP_FLOOR = 'import argparse, json, msgspec, numpy, orjson'


def startup_floor_seconds(repeats: int) -> Tuple[float, float]:
    """Best wall time (of ``repeats`` fresh processes) of a bare interpreter and of one that
    imports the CLI's libraries with the CLI's one-thread BLAS setting."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1', MKL_NUM_THREADS='1')
    figures = []
    for code in ('pass', STARTUP_FLOOR):
        runs = []
        for _ in range(repeats):
            start = time.perf_counter()
            subprocess.run([sys.executable, '-c', code], env=env, check=True)
            runs.append(time.perf_counter() - start)
        figures.append(min(runs))
    return figures[0], figures[1]


def peak_rss_mb(command: list) -> float:
    """Peak resident memory of the CLI's process tree (sampled every 5 ms) in MB."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    peak = 0
    while process.poll() is None:
        peak = max(peak, _tree_rss_kb(process.pid))
        time.sleep(0.005)
    if process.returncode != 0:
        raise RuntimeError(f'{" ".join(command)} failed with {process.returncode}')
    return peak / 1024


def _gt_megabytes(root: str) -> float:
    return sum(
        osp.getsize(osp.join(d, f)) for d, _, files in os.walk(osp.join(root, 'gt'))
        for f in files) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, nargs='+', default=[200, 1000])
    parser.add_argument('--workers', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--decoders', nargs='+', default=['fast'], help="'fast' and/or 'stdlib'")
    parser.add_argument('--repeats', type=int, default=5, help='timed runs per setting')
    parser.add_argument('--work-dir', help='where to write the sets (default: a temp dir)')
    args = parser.parse_args()
    work_dir = args.work_dir or tempfile.mkdtemp(prefix='openlane_bench_')
    print(f'work dir: {work_dir}')
    print('official kit figures are QUOTED from DATA_AND_EVALUATION.md 3.1 (2-core machine, '
          'single process), not measured here; speed-up = quoted kit time / our time')
    header = (f'{"frames":>6} {"GT MB":>6} {"decoder":>7} {"workers":>7} {"best s":>7} '
              f'{"median s":>8} {"CPU s":>6} {"speed-up best":>13} {"speed-up median":>15} '
              f'{"peak RSS MB":>11} {"RSS / kit":>9}')
    bare, floor = startup_floor_seconds(max(args.repeats, 5))
    fastest_kit = KIT_QUOTED[200]['seconds'][0]
    print(f'start-up floor (best of {max(args.repeats, 5)}): bare interpreter {bare:.3f} s, '
          f'interpreter + "{STARTUP_FLOOR}" {floor:.3f} s; a 20x goal on the kit\'s '
          f'{fastest_kit} s for 200 frames allows {fastest_kit / 20:.3f} s in all')
    rows = []
    print(header)
    for num_frames in args.frames:
        root = osp.join(work_dir, f'frames_{num_frames}')
        if not osp.isfile(osp.join(root, 'test_list.txt')):
            write_set(root, num_frames)
        size = _gt_megabytes(root)
        quoted = KIT_QUOTED.get(num_frames, {})
        reference = None
        for decoder in args.decoders:
            for workers in args.workers:
                out = osp.join(root, f'metrics_{workers}_{decoder}.json')
                command = cli_command(root, workers, decoder, out)
                runs = [time_cli(command) for _ in range(args.repeats)]
                best, median = min(run[0] for run in runs), statistics.median(run[0]
                                                                              for run in runs)
                cpu = statistics.median(run[1] for run in runs)
                peak = peak_rss_mb(command)
                with open(out) as handle:
                    metrics = json.load(handle)
                reference = reference or metrics
                if metrics != reference:
                    raise RuntimeError(f'{num_frames} frames, decoder {decoder}, {workers} '
                                       'workers: metrics differ from the first setting')
                fast_kit, slow_kit = quoted.get('seconds', (float('nan'), ) * 2)
                kit_rss = quoted.get('peak_rss_mb', float('nan'))
                rows.append(f'{num_frames:>6} {size:>6.0f} {decoder:>7} {workers:>7} '
                            f'{best:>7.3f} {median:>8.3f} {cpu:>6.3f} '
                            f'{fast_kit / best:>6.1f}-{slow_kit / best:<5.1f}x '
                            f'{fast_kit / median:>7.1f}-{slow_kit / median:<5.1f}x '
                            f'{peak:>11.0f} {peak / kit_rss:>9.2f}')
                print(rows[-1], flush=True)
        if quoted:
            memory = f', peak {quoted["peak_rss_mb"]} MB' if 'peak_rss_mb' in quoted else ''
            low, high = quoted['seconds']
            print(
                f'{"":>6} official kit (quoted): {low}-{high} s on {quoted["gt_mb"]} MB{memory}; '
                f'F1 of this set {reference["F1"]:.4f}',
                flush=True)
    print(f'\n{header}\n' + '\n'.join(rows))
    print(f'start-up floor: {floor:.3f} s (bare interpreter {bare:.3f} s)')


if __name__ == '__main__':
    main()
