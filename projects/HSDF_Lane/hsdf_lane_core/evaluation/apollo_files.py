# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluate Gen-LaneNet JSONL files (Apollo-Sim): read, validate, score, summarise.

Both files hold one JSON object per line, joined by ``raw_file``:

* GT (``test.json``): ``raw_file``, ``cam_height``, ``cam_pitch``, ``laneLines`` ([[x, y, z],
  ...] per lane, ground frame, metres) and ``laneLines_visibility`` (one 0/1 per point);
* predictions: ``raw_file``, ``laneLines`` and ``laneLines_prob`` (one probability per lane).

Centre lines are ignored (the model predicts lane lines only). As the official evaluator,
the predicted frames are scored (every one must have a GT line); a GT frame without a
prediction is an error too, unless ``allow_missing`` is set. Every problem raises
:class:`OpenLaneInputError` naming the file, line and field. See ``docs/evaluation.md``.
"""
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import msgspec
import numpy as np

from .apollo_eval import (APOLLO_PROB_THRESHOLDS, apollo_threshold_curve,
                          evaluate_apollo_frame_thresholds, summarize_apollo)
from .fast_path import merge_counts, take_counts
from .openlane_io import iter_chunks
from .openlane_protocol import OpenLaneFrameResult, OpenLaneInputError
from .openlane_summary import OpenLaneAccumulator

_Point = Tuple[float, float, float]


class ApolloGTLine(msgspec.Struct):
    """One GT line of a Gen-LaneNet JSONL file (other fields are ignored)."""

    raw_file: str
    cam_height: float
    cam_pitch: float
    laneLines: List[List[_Point]]
    laneLines_visibility: List[List[float]]


class ApolloPredLine(msgspec.Struct):
    """One prediction line of a Gen-LaneNet JSONL file (other fields are ignored)."""

    raw_file: str
    laneLines: List[List[_Point]]
    laneLines_prob: List[float]


_DECODERS = {ApolloGTLine: msgspec.json.Decoder(ApolloGTLine),
             ApolloPredLine: msgspec.json.Decoder(ApolloPredLine)}


def read_apollo_jsonl(path: str, line_type: type) -> Dict[str, msgspec.Struct]:
    """Read a Gen-LaneNet JSONL file into ``{raw_file: line}`` in file order.

    Args:
        path (str): the file.
        line_type (type): :class:`ApolloGTLine` or :class:`ApolloPredLine`.

    Returns:
        dict[str, msgspec.Struct]: the decoded lines by ``raw_file``.

    Raises:
        OpenLaneInputError: a missing file, a line that is not valid JSON or lacks a field or
            has a wrong type (``path:line: ... at $.laneLines[0][3]``), a repeated
            ``raw_file``, or per-lane arrays of different lengths.
    """
    decoder = _DECODERS[line_type]
    try:
        with open(path, 'rb') as handle:
            lines = handle.read().splitlines()
    except FileNotFoundError:
        raise OpenLaneInputError(f'{path} does not exist') from None
    frames: Dict[str, msgspec.Struct] = {}
    seen: Dict[str, int] = {}
    for number, data in enumerate(lines, start=1):
        if not data.strip():
            continue
        try:
            line = decoder.decode(data)
        except msgspec.DecodeError as err:
            raise OpenLaneInputError(f'{path}:{number}: {err}') from None
        if line.raw_file in seen:
            raise OpenLaneInputError(f'{path}:{number}: raw_file {line.raw_file!r} already on '
                                     f'line {seen[line.raw_file]}')
        per_lane = line.laneLines_visibility if line_type is ApolloGTLine else line.laneLines_prob
        field = 'laneLines_visibility' if line_type is ApolloGTLine else 'laneLines_prob'
        if len(per_lane) != len(line.laneLines):
            raise OpenLaneInputError(f'{path}:{number}: {len(line.laneLines)} laneLines but '
                                     f'{len(per_lane)} {field}')
        seen[line.raw_file] = number
        frames[line.raw_file] = line
    return frames


class ApolloFrame(NamedTuple):
    """One frame to score: GT lanes, their visibility, predicted lanes and probabilities."""

    name: str
    gt_lanes: List[np.ndarray]
    gt_visibility: List[np.ndarray]
    pred_lanes: List[np.ndarray]
    pred_probs: List[float]


def _lanes(lanes: Sequence[Sequence[_Point]]) -> List[np.ndarray]:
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
        raise OpenLaneInputError(f'{pred_file}: {len(extra)} raw_file values have no GT line in '
                                 f'{gt_file}, e.g. {extra[0]!r}')
    missing = [name for name in gts if name not in preds]
    if missing and not allow_missing:
        raise OpenLaneInputError(f'{pred_file}: predictions are missing for {len(missing)} of '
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


def _score_chunk(job: _ApolloChunk) -> Tuple[List[List[OpenLaneFrameResult]], Tuple[Dict, Dict]]:
    results = [
        evaluate_apollo_frame_thresholds(frame.gt_lanes, frame.gt_visibility, frame.pred_lanes,
                                         frame.pred_probs, job.thresholds, frame_name=frame.name)
        for frame in job.frames
    ]
    return results, take_counts()


def evaluate_apollo_files(gt_file: str,
                          pred_file: str,
                          workers: int = 1,
                          thresholds: Optional[Sequence[float]] = None,
                          allow_missing: bool = False,
                          chunk_size: int = 16) -> Dict:
    """The Gen-LaneNet evaluation of a prediction file (``bench_one_submit_varying_probs``).

    Args:
        gt_file (str): GT JSONL (``test.json``).
        pred_file (str): prediction JSONL.
        workers (int): worker processes; 1 scores in this process.
        thresholds (Sequence[float], optional): lane-probability thresholds; defaults to
            ``linspace(0.05, 0.95, 19)``.
        allow_missing (bool): see :func:`pair_apollo_frames`.
        chunk_size (int): frames per worker task.

    Returns:
        dict: :func:`summarize_apollo` (``AP``, ``F1``, ``recall``, ``precision``,
        ``prob_threshold``, the x/z errors close/far and counts at the best threshold), plus
        ``frames``, ``curve`` (:func:`apollo_threshold_curve`), ``missing_predictions`` and
        the fast-path report (``fallbacks``, ``branches``).
    """
    if workers < 1 or chunk_size < 1:
        raise ValueError(f'workers and chunk_size must be >= 1, got {workers}, {chunk_size}')
    thresholds = list(APOLLO_PROB_THRESHOLDS if thresholds is None else thresholds)
    frames, missing = pair_apollo_frames(gt_file, pred_file, allow_missing)
    jobs = [_ApolloChunk(chunk, thresholds) for chunk in iter_chunks(frames, chunk_size)]
    take_counts()
    counts: Tuple[Dict[str, int], Dict[str, int]] = ({}, {})
    accumulators = [OpenLaneAccumulator() for _ in thresholds]
    pool = None
    if workers > 1:
        import multiprocessing  # only here (~5 ms)

        method = 'fork' if 'fork' in multiprocessing.get_all_start_methods() else 'spawn'
        pool = multiprocessing.get_context(method).Pool(workers)
    try:
        for results, chunk_counts in (pool.imap(_score_chunk, jobs) if pool else map(
                _score_chunk, jobs)):
            merge_counts(counts, chunk_counts)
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
                missing_predictions=len(missing),
                fallbacks=counts[0],
                branches=counts[1])
