# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Benchmark ``tools/eval_openlane.py`` against the official OpenLane kit, side by side.

Writes an OpenLane-sized synthetic set (``synthetic_openlane/eval_benchmark_set.py``: about
280 KB of GT JSON per frame) plus official-format predictions, then runs the CLI end to end (a fresh process,
JSON files on disk) for every ``--workers`` value, once untimed and then ``--repeats`` times,
and reports the best and
the median wall time, the median CPU time of all its processes (less sensitive than wall
time to other load on the machine) and the peak resident memory of the process tree (from
one more run, sampled every 5 ms so that the sampling does not slow the timed runs). Every
setting must give the same metrics. The first line names the machine (date, cores and CPU
model, load average, versions); the last repeats the load average at the end.

Timed processes run as Python runs on a user's machine: bytecode caching allowed and the
caches of our evaluation package, the kit and a ``--baseline`` checkout written before the
timing (a ``PYTHONDONTWRITEBYTECODE`` of the calling shell is dropped for them; with it, every
run would compile the sources again).

The speed-up is over the official kit **measured in the same run** when ``--kit DIR`` names a
checkout of the kit's ``lane3d`` folder (``eval_3D_lane.py`` and ``utils/``; it is run
unmodified in a fresh process, ``LaneEval.bench_one_submit`` on the same files, and its
metrics must equal ours). Without ``--kit`` the kit's figures quoted in ``docs/evaluation.md``
are used and every line says "quoted". ortools >= 9.8 dropped the ``pywrapgraph`` module the
kit imports; the runner then registers one whose ``SimpleMinCostFlow`` is the current class
with the old method names bound to the same C++ methods (no extra Python call per arc), and
NumPy >= 1.24 dropped ``np.int``, which the runner restores as ``int``.

``--baseline PATH`` also times another checkout's ``tools/eval_openlane.py`` (before / after
a change). ``--gt-cache`` adds every ``--workers`` setting reading the decoded GT from
``eval_openlane.py --gt-cache`` (written by one run before, timed as "writes cache"). The
settings of a set are timed round-robin (one run of each, ``--repeats`` times), so
that load from other processes spreads over all of them.

Example::

    python tools/benchmarks/benchmark_openlane_eval.py --frames 200 1000 --workers 0 2 \\
        --repeats 5 --kit <OpenLane checkout>/eval/LANE_evaluation/lane3d
"""
import argparse
import json
import os
import os.path as osp
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Callable, NamedTuple, Sequence, Tuple

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))

#: Official kit, QUOTED (docs/evaluation.md, 2-core machine); used only without --kit.
KIT_QUOTED = {
    200: dict(seconds=(2.6, 2.9), gt_mb=55),
    1000: dict(seconds=(14.0, 17.0), gt_mb=279, peak_rss_mb=818)
}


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


#: Runs the official kit in a fresh process: argv = kit dir, GT root, prediction root, list.
KIT_RUNNER = r"""
import argparse, json, site, sys, types
import numpy as np
kit, gt_dir, pred_dir, test_list = sys.argv[1:5]
site.addsitedir(kit)  # the kit's folder: eval_3D_lane.py and its sibling modules
if not hasattr(np, 'int'):  # removed in NumPy 1.24; the kit's MinCostFlow.py uses it
    np.int = int
try:
    from ortools.graph import pywrapgraph
except ImportError:  # ortools >= 9.8: the same solver under its current names
    import ortools.graph
    from ortools.graph.python.min_cost_flow import SimpleMinCostFlow as Current
    class SimpleMinCostFlow(Current):
        AddArcWithCapacityAndUnitCost = Current.add_arc_with_capacity_and_unit_cost
        SetNodeSupply = Current.set_node_supply
        Solve = Current.solve
        NumArcs = Current.num_arcs
        Tail = Current.tail
        Head = Current.head
        Flow = Current.flow
        UnitCost = Current.unit_cost
        OptimalCost = Current.optimal_cost
    pywrapgraph = types.ModuleType('ortools.graph.pywrapgraph')
    pywrapgraph.SimpleMinCostFlow = SimpleMinCostFlow
    sys.modules['ortools.graph.pywrapgraph'] = ortools.graph.pywrapgraph = pywrapgraph
from eval_3D_lane import LaneEval
evaluator = LaneEval(argparse.Namespace(dataset_dir=gt_dir, pred_dir=pred_dir,
                                        test_list=test_list))
evaluator.dataset_name = 'openlane'  # read by bench() but never set by the kit
stats = evaluator.bench_one_submit(pred_dir + '/', gt_dir + '/', test_list)
print('KIT_STATS ' + json.dumps([float(value) for value in stats]))
"""
KIT_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close', 'x_error_far',
            'z_error_close', 'z_error_far', 'recall_tp', 'precision_tp', 'category_hits',
            'gt_count', 'pred_count', 'match_count')
def cli_command(root: str, workers: int, out: str,
                script: str = osp.join(REPO_ROOT, 'tools', 'eval_openlane.py'),
                gt_cache: bool = False) -> list:
    """The CLI call (``script``: this checkout's or a baseline's) that evaluates ``root``;
    ``gt_cache``: with ``--gt-cache <root>/gt_cache.npz``."""
    return [sys.executable, script] + [
        '--gt-dir', osp.join(root, 'gt'), '--pred-dir', osp.join(root, 'pred'), '--test-list',
        osp.join(root, 'test_list.txt'), '--workers', str(workers), '--no-progress', '--out', out
    ] + (['--gt-cache', gt_cache_path(root)] if gt_cache else [])


def gt_cache_path(root: str) -> str:
    """The GT cache file of the set under ``root``."""
    return osp.join(root, 'gt_cache.npz')


def kit_command(kit_dir: str, root: str) -> list:
    """The official kit's evaluation of the set under ``root`` (see :data:`KIT_RUNNER`)."""
    return [sys.executable, '-c', KIT_RUNNER, osp.abspath(kit_dir), osp.join(root, 'gt'),
            osp.join(root, 'pred'), osp.join(root, 'test_list.txt')]


def run_env() -> dict:
    """The environment of every timed process: this one's, with the repository on the path
    and bytecode caching allowed (``PYTHONDONTWRITEBYTECODE`` removed), as Python runs on a
    user's machine; :func:`precompile` writes the caches before the timing."""
    env = dict(os.environ, PYTHONPATH=REPO_ROOT)
    env.pop('PYTHONDONTWRITEBYTECODE', None)
    return env


def precompile(folders: Sequence[str]) -> None:
    """Write the bytecode caches of the Python sources under ``folders`` (our evaluation
    package, the kit, a baseline checkout), so that no timed run compiles them: a program's
    first run on a machine does that once, every later run reads the caches (installed
    packages have theirs from pip). Folders that cannot be written are left as they are."""
    import compileall  # here, not at the top: it would slow --help
    for folder in folders:
        compileall.compile_dir(folder, quiet=2)


def time_cli(command: list) -> Tuple[float, float, str]:
    """Wall time and CPU time (user + system, all processes of the run) of one run in
    seconds, and its stdout; a fresh process, nothing else measured."""
    env = run_env()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          env=env)
    wall = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f'{" ".join(command)} exited with {done.returncode}:\n{done.stderr}')
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), \
        done.stdout


#: What every run of the CLI pays before reading a file: the interpreter and the libraries the
#: evaluation imports (NumPy dominates: its 1.26 import loads OpenBLAS and most submodules).
STARTUP_FLOOR = 'import argparse, json, numpy, simdjson'


def startup_floor_seconds(repeats: int) -> Tuple[float, float]:
    """Best wall time (of ``repeats`` fresh processes) of a bare interpreter and of one that
    imports the CLI's libraries with the CLI's one-thread BLAS setting."""
    env = dict(run_env(), OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1', MKL_NUM_THREADS='1')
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
    """Peak resident memory of the process tree (sampled every 5 ms) in MB."""
    env = run_env()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, env=env)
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


class KitFigure(NamedTuple):
    """The kit's time for a set (seconds; low/high of a quoted range), memory and origin."""

    seconds: Tuple[float, float]
    peak_mb: float
    label: str


def measure_kit(kit_dir: str, root: str, repeats: int, ours: dict) -> KitFigure:
    """Time the official kit on the set (best of ``repeats``) and check its metrics = ours."""
    runs = [time_cli(kit_command(kit_dir, root)) for _ in range(repeats)]
    line = next(line for line in runs[0][2].splitlines() if line.startswith('KIT_STATS '))
    stats = dict(zip(KIT_KEYS, json.loads(line[len('KIT_STATS '):])))
    for key, value in stats.items():
        if abs(value - ours[key]) > 1e-9:
            raise RuntimeError(f'{root}: kit {key} {value} != ours {ours[key]}')
    best = min(run[0] for run in runs)
    return KitFigure((best, best), peak_rss_mb(kit_command(kit_dir, root)),
                     f'measured here, best of {repeats}')


def quoted_kit(num_frames: int) -> KitFigure:
    quoted = KIT_QUOTED.get(num_frames)
    if quoted is None:
        return KitFigure((float('nan'), ) * 2, float('nan'), 'no kit figure')
    return KitFigure(quoted['seconds'], quoted.get('peak_rss_mb', float('nan')),
                     'QUOTED (docs/evaluation.md), not measured')


def time_settings(root: str, settings: list, repeats: int) -> list:
    """Best / median wall, median CPU, peak memory and metrics of each CLI setting
    ``(workers, script, gt_cache)``, timed round-robin after one untimed run of each (the GT
    cache written before)."""
    commands = [
        cli_command(root, workers, osp.join(root, f'metrics_{idx}.json'), script, cached)
        for idx, (workers, script, cached) in enumerate(settings)
    ]
    runs = [[] for _ in settings]
    for command in commands:  # the first run of each setting is not counted
        time_cli(command)
    for _ in range(repeats):
        for command, setting_runs in zip(commands, runs):
            setting_runs.append(time_cli(command))
    timings = []
    for idx, (command, setting_runs) in enumerate(zip(commands, runs)):
        with open(osp.join(root, f'metrics_{idx}.json')) as handle:
            metrics = json.load(handle)
        timings.append(dict(best=min(run[0] for run in setting_runs),
                            median=statistics.median(run[0] for run in setting_runs),
                            cpu=statistics.median(run[1] for run in setting_runs),
                            peak=peak_rss_mb(command),
                            metrics=metrics))
    return timings


def workers_label(workers: int, baseline: bool = False) -> str:
    """``in-process`` for ``--workers 0`` (this checkout's rule), else ``N worker(s)``; a
    baseline's value is printed as given (``--baseline-workers``)."""
    if workers == 0 and not baseline:
        return 'in-process'
    return f'{workers} worker{"s" * (workers != 1)}'


def _row(num_frames: int, size: float, label: str, timing: dict, kit: KitFigure) -> str:
    low, high = kit.seconds
    speed = (f'{low / timing["best"]:>6.1f}x' if low == high else
             f'{low / timing["best"]:.1f}-{high / timing["best"]:.1f}x')
    return (f'{num_frames:>6} {size:>6.0f} {label:>16} {timing["best"]:>7.3f} '
            f'{timing["median"]:>8.3f} {timing["cpu"]:>6.3f} {speed:>12} '
            f'{timing["peak"]:>8.0f} {timing["peak"] / kit.peak_mb:>9.2f}')


def bench_set(args, work_dir: str, num_frames: int, write_set: Callable[[str, int], None]) -> list:
    """All rows of one set size (written by ``write_set(root, frames)`` unless it is there):
    our settings, then the kit."""
    root = osp.join(work_dir, f'frames_{num_frames}')
    if not osp.isfile(osp.join(root, 'test_list.txt')):
        write_set(root, num_frames)
    size = _gt_megabytes(root)
    ours = osp.join(REPO_ROOT, 'tools', 'eval_openlane.py')
    settings = [(workers, ours, False) for workers in args.workers]
    if args.gt_cache:
        settings += [(workers, ours, True) for workers in args.workers]
    if args.baseline:
        settings += [(w, args.baseline, False) for w in (args.baseline_workers or args.workers)]
    timings, reference, write = {}, None, None
    if args.gt_cache:  # the first run decodes the JSON and writes the cache: timed once
        if osp.exists(gt_cache_path(root)):
            os.remove(gt_cache_path(root))
        command = cli_command(root, 0, osp.join(root, 'metrics_write.json'), ours, True)
        wall, cpu, _ = time_cli(command)
        write = dict(best=wall, median=wall, cpu=cpu, peak=float('nan'))
    for setting, timing in zip(settings, time_settings(root, settings, args.repeats)):
        metrics = {key: timing['metrics'][key] for key in KIT_KEYS + ('frames', )}
        reference = reference or metrics
        if metrics != reference:
            raise RuntimeError(f'{num_frames} frames, setting {setting}: metrics differ from '
                               'the first setting')
        timings[setting] = timing
    kit = (measure_kit(args.kit, root, args.kit_repeats, reference)
           if args.kit else quoted_kit(num_frames))
    rows = [
        _row(num_frames, size, ('baseline ' if script != ours else '') +
             workers_label(workers, script != ours) + ('+cache' if cached else ''), timing, kit)
        for (workers, script, cached), timing in timings.items()
    ]
    if write is not None:
        rows.append(_row(num_frames, size, 'writes cache', write, kit))
    rows.append(f'{"":>6} official kit ({kit.label}): {kit.seconds[0]:.2f}'
                f'{"" if kit.seconds[0] == kit.seconds[1] else f"-{kit.seconds[1]:.2f}"} s, '
                f'peak {kit.peak_mb:.0f} MB; F1 of this set {reference["F1"]:.4f}')
    return rows


def machine_line() -> str:
    """Date, cores and CPU model, load average and the versions the timings depend on."""
    # here, not at the top: importlib.metadata is the slowest import of this tool's --help
    from importlib.metadata import PackageNotFoundError, version
    cpu = platform.processor() or 'unknown CPU'
    if osp.isfile('/proc/cpuinfo'):
        with open('/proc/cpuinfo') as handle:
            cpu = next((line.split(':', 1)[1].strip() for line in handle
                        if line.startswith('model name')), cpu)
    packages = []
    for name in ('numpy', 'pysimdjson', 'msgspec', 'ortools'):
        try:
            packages.append(f'{name} {version(name)}')
        except PackageNotFoundError:
            packages.append(f'{name} -')
    load = ' '.join(f'{value:.2f}' for value in os.getloadavg())
    return (f'{time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}; {os.cpu_count()} cores, '
            f'{cpu}; load average {load}; Python {platform.python_version()}, '
            + ', '.join(packages))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, nargs='+', default=[200, 1000])
    parser.add_argument('--workers', type=int, nargs='+', default=[0, 2],
                        help='eval_openlane.py --workers values: 0 = in one process, '
                        'N >= 1 = N worker processes')
    parser.add_argument('--baseline-workers', type=int, nargs='+',
                        help='--workers values for the --baseline checkout (default: those of '
                        '--workers; checkouts before the one-rule change ran in-process at 1)')
    parser.add_argument('--repeats', type=int, default=5, help='timed runs per setting')
    parser.add_argument('--kit', help="the official kit's lane3d folder (eval_3D_lane.py)")
    parser.add_argument('--kit-repeats', type=int, default=1, help='timed runs of the kit')
    parser.add_argument('--baseline',
                        help="another checkout's tools/eval_openlane.py, timed alongside")
    parser.add_argument('--work-dir', help='where to write the sets (default: a temp dir)')
    parser.add_argument('--gt-cache', action='store_true',
                        help='also time --gt-cache (settings "+cache": the decoded GT read from '
                        'the cache; "writes cache": the one run that decoded the JSON and wrote '
                        'it, timed once, peak memory not measured)')
    args = parser.parse_args()
    # the generator package loads OpenCV: imported after the arguments are read, not for --help
    from projects.HSDF_Lane.synthetic_openlane.eval_benchmark_set import write_set
    work_dir = args.work_dir or tempfile.mkdtemp(prefix='openlane_bench_')
    print(f'work dir: {work_dir}')
    print(f'machine: {machine_line()}')
    print('speed-up = kit time / our best time; kit ' +
          ('measured in this run on the same files' if args.kit else
           'figures QUOTED from docs/evaluation.md (no --kit given), not measured'))
    header = (f'{"frames":>6} {"GT MB":>6} {"setting":>16} {"best s":>7} {"median s":>8} '
              f'{"CPU s":>6} {"speed-up":>12} {"peak MB":>8} {"RSS / kit":>9}')
    compiled = [osp.join(REPO_ROOT, 'projects', 'HSDF_Lane', 'hsdf_lane_core')]
    compiled += [args.kit] if args.kit else []
    compiled += [osp.join(osp.dirname(osp.dirname(osp.abspath(args.baseline))), 'projects')
                 ] if args.baseline else []
    precompile(compiled)
    print('bytecode caches written before the timing (compileall) for: ' + ', '.join(compiled) +
          ('; PYTHONDONTWRITEBYTECODE of this shell dropped for the timed runs'
           if 'PYTHONDONTWRITEBYTECODE' in os.environ else ''))
    bare, floor = startup_floor_seconds(max(args.repeats, 5))
    rows = []
    print(header)
    for num_frames in args.frames:
        for row in bench_set(args, work_dir, num_frames, write_set):
            rows.append(row)
            print(row, flush=True)
    print(f'\n{header}\n' + '\n'.join(rows))
    print(f'start-up floor (best of {max(args.repeats, 5)}): interpreter + "{STARTUP_FLOOR}" '
          f'{floor:.3f} s (bare interpreter {bare:.3f} s)')
    print(f'machine at the end: {machine_line()}')


if __name__ == '__main__':
    main()
