# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluate a directory of OpenLane predictions against a GT directory, streaming.

Frames are read and scored a chunk at a time (one NumPy batch, see
:func:`.evaluate_frame_batch`), optionally by a pool of worker processes fed in ordered
chunks, and dropped, so memory stays bounded whatever the number of frames: only the global
sums and one error value per matched pair are kept. Results are accumulated in list order,
so any worker count and chunk size give exactly the numbers of a single frame-by-frame pass.
"""
import math
import os.path as osp
import sys
from typing import TYPE_CHECKING, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

from .lane_summary import LaneMetricAccumulator, iter_chunks
from .openlane_eval import (OFFICIAL_MODE, FrameBatchResult, LaneGroups, LaneInputError,
                            OpenLaneFrameResult, check_eval_mode, evaluate_frame_batch)
from .openlane_gt_cache import GTCacheState, load_gt_cache, save_gt_cache
from .openlane_io import (check_frame_join, frame_key, json_path, list_json_files, read_frame_list,
                          read_gt_groups, read_pred_groups)

if TYPE_CHECKING:
    from multiprocessing.pool import Pool

_MAX_LISTED = 10
_CHUNKS_PER_WORKER = 4


class DirEvalPlan(NamedTuple):
    """What will be evaluated: frames (root-relative) and prediction files left out; after
    the run, what was done with the GT cache."""

    frames: List[str]
    ignored_predictions: List[str]
    gt_cache: Optional[GTCacheState] = None


def _name_some(items: Sequence[str]) -> str:
    shown = ', '.join(items[:_MAX_LISTED])
    return shown + (f' ... ({len(items)} in total)' if len(items) > _MAX_LISTED else '')


def _selection_hint(gt_dir: str, pred_dir: str, pred_files: Sequence[str]) -> str:
    """How to evaluate one split of a GT root that holds several (e.g. training and validation):
    a list file (the synthetic generator writes ``<root>/lane3d_1000/test/<split>.txt``) or the
    split folders as the roots."""
    splits = sorted({path.split('/')[0] for path in pred_files if '/' in path})
    split = splits[0] if len(splits) == 1 else 'validation'
    split_list = osp.join(gt_dir, 'test', f'{split}.txt')
    listed = split_list if osp.isfile(split_list) else \
        f'LIST (one {split}/<segment>/<timestamp>.jpg per line)'
    return (f' (without --test-list every GT JSON under {gt_dir} is evaluated; to evaluate the '
            f'{split} frames only pass --test-list {listed}, or the split folders as the roots: '
            f'--gt-dir {osp.join(gt_dir, split)} --pred-dir {osp.join(pred_dir, split)})')


def plan_dir_eval(gt_dir: str, pred_dir: str, test_list: Optional[str] = None) -> DirEvalPlan:
    """Check that GT and predictions cover the frames to evaluate.

    Without ``test_list`` every GT JSON under ``gt_dir`` is evaluated and every prediction
    must have a GT. With it, the listed frames are evaluated and other prediction files are
    ignored (reported in ``ignored_predictions``).

    Args:
        gt_dir (str): GT root (``<gt_dir>/validation/segment-.../<ts>.json``).
        pred_dir (str): prediction root with the same relative paths.
        test_list (str, optional): OpenLane list file, lines relative to both roots.

    Returns:
        DirEvalPlan: the frames (``.json`` paths relative to the roots) and ignored files.

    Raises:
        LaneInputError: naming the frames whose GT or prediction is missing, or the
            prediction files without GT.
    """
    pred_files = list_json_files(pred_dir)
    if test_list is not None:
        frames = [frame_key(line) + '.json' for line in read_frame_list(test_list)]
        missing_gt = [f for f in frames if not osp.isfile(osp.join(gt_dir, f))]
        if missing_gt:
            raise LaneInputError(f'{len(missing_gt)} frames of {test_list} have no GT '
                                     f'JSON under {gt_dir}: {_name_some(missing_gt)}')
    else:
        frames = list_json_files(gt_dir)
    wanted = set(frames)
    present = set(pred_files)
    missing = [f for f in frames if f not in present]
    if missing:
        hint = '' if test_list is not None else _selection_hint(gt_dir, pred_dir, pred_files)
        raise LaneInputError(f'predictions are missing for {len(missing)} of '
                                 f'{len(frames)} frames under {pred_dir}{hint}: '
                                 f'{_name_some(missing)}')
    extra = [f for f in pred_files if f not in wanted]
    if extra and test_list is None:
        raise LaneInputError(f'{len(extra)} prediction files under {pred_dir} have no GT '
                                 f'JSON under {gt_dir}: {_name_some(extra)}')
    return DirEvalPlan(frames, extra)


def _read_frame(gt_path: str, pred_path: str,
                gt: Optional[LaneGroups] = None) -> Tuple[LaneGroups, LaneGroups]:
    """GT (read from ``gt_path`` unless given, e.g. from the GT cache) and prediction."""
    gt = read_gt_groups(gt_path) if gt is None else gt
    pred = read_pred_groups(pred_path)
    mismatch = check_frame_join(gt, pred, pred_path)
    if mismatch:
        raise LaneInputError(mismatch)
    return gt, pred


def evaluate_frame_files(gt_path: str,
                         pred_path: str,
                         mode: str = OFFICIAL_MODE) -> OpenLaneFrameResult:
    """Read one GT and one prediction JSON and score the frame.

    Args:
        gt_path (str): GT JSON.
        pred_path (str): prediction JSON.
        mode (str): ``'official'`` or ``'bevlanedet'``.

    Returns:
        OpenLaneFrameResult: the frame's counts and per-match errors.
    """
    batch = evaluate_frame_batch([_read_frame(gt_path, pred_path)],
                                 mode,
                                 frame_names=[pred_path])
    return batch.frame_results()[0]


class _ChunkJob(NamedTuple):
    gt_dir: str
    pred_dir: str
    frames: Sequence[str]
    mode: str
    cached_gt: Optional[Sequence[LaneGroups]] = None  # the GT of the frames, from the cache
    return_gt: bool = False  # send the decoded GT back (to write the cache)


def _evaluate_chunk(job: _ChunkJob) -> Tuple[FrameBatchResult, Optional[List[LaneGroups]]]:
    """Read the frames of a chunk and score them as one batch (errors name the first bad
    frame, as a frame-by-frame pass would); also return the decoded GT when asked."""
    pred_paths = [json_path(job.pred_dir, frame) for frame in job.frames]
    cached = job.cached_gt if job.cached_gt is not None else [None] * len(job.frames)
    frames = []
    try:
        for frame, pred_path, gt in zip(job.frames, pred_paths, cached):
            frames.append(_read_frame(json_path(job.gt_dir, frame), pred_path, gt))
    except LaneInputError:
        evaluate_frame_batch(frames, job.mode, frame_names=pred_paths)  # earlier errors first
        raise
    return (evaluate_frame_batch(frames, job.mode, frame_names=pred_paths),
            [gt for gt, _ in frames] if job.return_gt else None)


def _start_pool(workers: int) -> 'Pool':
    """A pool of ``workers`` processes, forked where the platform allows (fast, and the
    workers inherit the imported modules). ``multiprocessing`` is imported only here."""
    import multiprocessing

    method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
    return multiprocessing.get_context(method).Pool(workers)


def evaluate_openlane_dirs(
    gt_dir: str,
    pred_dir: str,
    test_list: Optional[str] = None,
    mode: str = OFFICIAL_MODE,
    workers: int = 0,
    chunk_size: int = 32,
    progress: bool = True,
    on_frame: Optional[Callable[[str, OpenLaneFrameResult], None]] = None,
    gt_cache: Optional[str] = None) -> Tuple[Dict, DirEvalPlan]:
    """Evaluate predictions in ``pred_dir`` against ``gt_dir`` (the official kit's
    ``bench_one_submit``), streaming frames through ``workers`` processes.

    With workers the pool is forked first, so that the workers start while this
    process plans the evaluation; they read, decode and score whole chunks and send back the
    chunk's compact :class:`FrameBatchResult`, which this process adds in list order.

    Args:
        gt_dir (str): GT root.
        pred_dir (str): prediction root.
        test_list (str, optional): OpenLane list file; all GT files when None.
        mode (str): ``'official'`` (default) or ``'bevlanedet'``.
        workers (int): worker processes; 0 (the default) evaluates in this process, N >= 1
            starts N worker processes (the rule of every tool, docs/evaluation.md).
        chunk_size (int): frames read and scored together (a task of a worker); with
            workers at most 1 / (4 x workers) of the frames.
        progress (bool): show a progress bar (``tqdm``) on stderr.
        on_frame (callable, optional): called as ``on_frame(frame, result)`` in list order.
        gt_cache (str, optional): a ``.npz`` of the decoded GT (:mod:`.openlane_gt_cache`):
            read instead of the GT JSON when it holds exactly these frames and files, written
            (or rewritten) after an evaluation that decoded them.

    Returns:
        tuple[dict, DirEvalPlan]: the metrics of :meth:`LaneMetricAccumulator.summary` and the
        evaluation plan (frames, ignored prediction files, what was done with the GT cache).
    """
    check_eval_mode(mode)
    if workers < 0 or chunk_size < 1:
        raise ValueError(f'workers must be >= 0 (0: in this process) and chunk_size >= 1, got '
                         f'{workers}, {chunk_size}')
    pool = _start_pool(workers) if workers > 0 else None
    bar = None
    try:
        plan = plan_dir_eval(gt_dir, pred_dir, test_list)
        if workers > 0:  # a few chunks per worker, so that the workers finish together
            balanced = math.ceil(len(plan.frames) / (workers * _CHUNKS_PER_WORKER))
            chunk_size = max(1, min(chunk_size, balanced))
        chunks = list(iter_chunks(plan.frames, chunk_size))
        cached, reason = (load_gt_cache(gt_cache, gt_dir, plan.frames) if gt_cache is not None
                          else (None, ''))
        decoded: Optional[List[LaneGroups]] = [] if gt_cache is not None and cached is None \
            else None
        starts = range(0, len(plan.frames), chunk_size)
        jobs = [_ChunkJob(gt_dir, pred_dir, chunk, mode,
                          cached[start:start + len(chunk)] if cached is not None else None,
                          decoded is not None) for start, chunk in zip(starts, chunks)]
        if progress and plan.frames:
            from tqdm import tqdm  # imported only when shown
            bar = tqdm(total=len(plan.frames), file=sys.stderr, unit='frame')
        accumulator = LaneMetricAccumulator()
        outputs = pool.imap(_evaluate_chunk, jobs) if pool else map(_evaluate_chunk, jobs)
        for chunk, (batch, chunk_gt) in zip(chunks, outputs):
            accumulator.add_batch(batch)
            if decoded is not None:
                decoded.extend(chunk_gt)
            if on_frame is not None:
                for frame, result in zip(chunk, batch.frame_results()):
                    on_frame(frame, result)
            if bar is not None:
                bar.update(len(chunk))
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        if bar is not None:
            bar.close()
    cache_state = None
    if gt_cache is not None:
        if decoded is None:
            cache_state = GTCacheState('reused')
        else:
            save_gt_cache(gt_cache, gt_dir, plan.frames, decoded)
            cache_state = (GTCacheState('written') if reason == 'no cache file' else
                           GTCacheState('rebuilt', reason))
    return accumulator.summary(mode), plan._replace(gt_cache=cache_state)
