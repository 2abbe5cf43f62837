# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluate Gen-LaneNet JSONL files (Apollo-Sim): read, validate, score, summarise.

Both files hold one JSON object per line, joined by ``raw_file``:

* GT (``test.json``): ``raw_file``, ``cam_height``, ``cam_pitch``, ``laneLines`` ([[x, y, z],
  ...] per lane, ground frame, metres) and ``laneLines_visibility`` (one 0/1 per point);
* predictions: ``raw_file``, ``laneLines`` and ``laneLines_prob`` (one probability per lane).

Centre lines are ignored (the model predicts lane lines only). Both files are read by
:func:`..apollo_jsonl.read_apollo_jsonl`, the reader the datasets use for the label files, so
a GT line is rejected with the message the datasets give. As the official evaluator, the
predicted frames are scored (every one must have a GT line); a GT frame without a prediction
is an error too, unless ``allow_missing`` is set. Every problem raises
:class:`LaneInputError` (a :class:`~..input_errors.LaneDataError` for a line) naming the
file, line and field. See ``docs/evaluation.md``.
"""
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from ..apollo_jsonl import ApolloGTLine, ApolloPredLine, read_apollo_jsonl
from .apollo_eval import (APOLLO_PROB_THRESHOLDS, apollo_threshold_curve,
                          evaluate_apollo_frame_thresholds, summarize_apollo)
from .lane_summary import LaneMetricAccumulator, iter_chunks
from .openlane_protocol import LaneInputError, OpenLaneFrameResult

__all__ = [
    'ApolloFrame', 'ApolloGTLine', 'ApolloPredLine', 'evaluate_apollo_files',
    'pair_apollo_frames', 'read_apollo_jsonl'
]


class ApolloFrame(NamedTuple):
    """One frame to score: GT lanes, their visibility, predicted lanes and probabilities."""

    name: str
    gt_lanes: List[np.ndarray]
    gt_visibility: List[np.ndarray]
    pred_lanes: List[np.ndarray]
    pred_probs: List[float]


def _lanes(lanes: Sequence[Sequence[Tuple[float, float, float]]]) -> List[np.ndarray]:
    return [np.array(lane, dtype=np.float64).reshape(-1, 3) for lane in lanes]


def pair_apollo_frames(gt_file: str,
                       pred_file: str,
                       allow_missing: bool = False) -> Tuple[List[ApolloFrame], List[str]]:
    """Read both files and join them by ``raw_file`` in prediction-file order.

    Args:
        gt_file (str): GT JSONL.
        pred_file (str): prediction JSONL.
        allow_missing (bool): score only the predicted frames when some GT frames have no
            prediction (the official evaluator's behaviour) instead of raising.

    Returns:
        tuple[list[ApolloFrame], list[str]]: the frames and the GT ``raw_file`` without a
        prediction (empty unless ``allow_missing``).
    """
    gts = read_apollo_jsonl(gt_file, ApolloGTLine)
    preds = read_apollo_jsonl(pred_file, ApolloPredLine)
    extra = [name for name in preds if name not in gts]
    if extra:
        raise LaneInputError(f'{pred_file}: {len(extra)} raw_file values have no GT line in '
                                 f'{gt_file}, e.g. {extra[0]!r}')
    missing = [name for name in gts if name not in preds]
    if missing and not allow_missing:
        raise LaneInputError(f'{pred_file}: predictions are missing for {len(missing)} of '
                                 f'{len(gts)} GT frames of {gt_file}, e.g. {missing[0]!r}')
    frames = []
    for name, pred in preds.items():
        gt = gts[name]
        frames.append(
            ApolloFrame(f'{pred_file}: raw_file {name!r}', _lanes(gt.laneLines),
                        [np.asarray(vis, dtype=np.float64) for vis in gt.laneLines_visibility],
                        _lanes(pred.laneLines), list(pred.laneLines_prob)))
    return frames, missing


class _ApolloChunk(NamedTuple):
    frames: Sequence[ApolloFrame]
    thresholds: Sequence[float]


def _score_chunk(job: _ApolloChunk) -> List[List[OpenLaneFrameResult]]:
    return [
        evaluate_apollo_frame_thresholds(frame.gt_lanes, frame.gt_visibility, frame.pred_lanes,
                                         frame.pred_probs, job.thresholds, frame_name=frame.name)
        for frame in job.frames
    ]


def evaluate_apollo_files(gt_file: str,
                          pred_file: str,
                          workers: int = 0,
                          thresholds: Optional[Sequence[float]] = None,
                          allow_missing: bool = False,
                          chunk_size: int = 16) -> Dict:
    """The Gen-LaneNet evaluation of a prediction file (``bench_one_submit_varying_probs``).

    Args:
        gt_file (str): GT JSONL (``test.json``).
        pred_file (str): prediction JSONL.
        workers (int): worker processes; 0 (the default) scores in this process, N >= 1
            starts N worker processes (the rule of every tool, docs/evaluation.md).
        thresholds (Sequence[float], optional): lane-probability thresholds; defaults to
            ``linspace(0.05, 0.95, 19)``.
        allow_missing (bool): see :func:`pair_apollo_frames`.
        chunk_size (int): frames per worker task.

    Returns:
        dict: :func:`summarize_apollo` (``AP``, ``F1``, ``recall``, ``precision``,
        ``prob_threshold``, the x/z errors close/far and counts at the best threshold), plus
        ``frames``, ``curve`` (:func:`apollo_threshold_curve`) and ``missing_predictions``.
    """
    if workers < 0 or chunk_size < 1:
        raise ValueError(f'workers must be >= 0 (0: in this process) and chunk_size >= 1, got '
                         f'{workers}, {chunk_size}')
    thresholds = list(APOLLO_PROB_THRESHOLDS if thresholds is None else thresholds)
    frames, missing = pair_apollo_frames(gt_file, pred_file, allow_missing)
    jobs = [_ApolloChunk(chunk, thresholds) for chunk in iter_chunks(frames, chunk_size)]
    accumulators = [LaneMetricAccumulator() for _ in thresholds]
    pool = None
    if workers > 0:
        import multiprocessing  # only here

        method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
        pool = multiprocessing.get_context(method).Pool(workers)
    try:
        for results in (pool.imap(_score_chunk, jobs) if pool else map(_score_chunk, jobs)):
            for per_threshold in results:
                for accumulator, result in zip(accumulators, per_threshold):
                    accumulator.add(result)
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
    metrics = summarize_apollo(accumulators, thresholds)
    return dict(metrics,
                frames=len(frames),
                curve=apollo_threshold_curve(accumulators, thresholds),
                missing_predictions=len(missing))
