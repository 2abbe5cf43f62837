# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Global aggregation of per-frame lane results, shared by the OpenLane and Apollo-Sim
evaluations (the kits' ``bench_one_submit``), and the chunks frames are streamed in.

Rates are ratios of sums over all frames, never means of per-frame rates:
recall = sum recall_tp / sum gt_count, precision = sum precision_tp / sum pred_count,
F1 = 2PR / (P + R), category accuracy = sum category_hits / sum match_count. The official
OpenLane kit adds 1e-6 to a denominator only when it would be 0; the ``'bevlanedet'`` variant
always adds it (and 1e-6 to R + P) and reports no category accuracy. The x/z errors are the
mean over all matches of all frames (one value per matched pair), after dropping the -1
sentinels (Apollo-Sim reads the sums and error values and applies its own rules,
:mod:`.apollo_eval`).

The accumulator keeps integer sums and the error values in frame order, so a set evaluated in
shards and merged in order gives exactly the numbers of a single pass.
"""
from array import array
from typing import Dict, Iterator, Optional, Sequence

import numpy as np

from .openlane_protocol import (BEVLANEDET_MODE, COUNT_KEYS, ERROR_KEYS, OFFICIAL_MODE,
                                FrameBatchResult, OpenLaneFrameResult, check_eval_mode)

RATE_KEYS = ('F1', 'recall', 'precision', 'category_accuracy')


def _safe_ratio(numerator: int, denominator: int, mode: str) -> float:
    if mode == BEVLANEDET_MODE or denominator == 0:
        return numerator / (denominator + 1e-6)
    return numerator / denominator


def iter_chunks(items: Sequence, chunk_size: int) -> Iterator[Sequence]:
    """Consecutive slices of ``items`` of at most ``chunk_size`` elements."""
    for start in range(0, len(items), chunk_size):
        yield items[start:start + chunk_size]


class LaneMetricAccumulator:
    """Running sums of :class:`OpenLaneFrameResult` for one frame list.

    Memory grows by 32 bytes per matched pair and nothing per frame otherwise.
    """

    def __init__(self) -> None:
        self.num_frames = 0
        self.counts = dict.fromkeys(COUNT_KEYS, 0)
        self._errors = {key: array('d') for key in ERROR_KEYS}

    def add(self, result: OpenLaneFrameResult) -> None:
        """Add one frame's result."""
        self.num_frames += 1
        for key in COUNT_KEYS:
            self.counts[key] += int(getattr(result, key))
        for key in ERROR_KEYS:
            values = np.ascontiguousarray(getattr(result, key), dtype=np.float64)
            self._errors[key].frombytes(values.tobytes())

    def add_batch(self, batch: FrameBatchResult) -> None:
        """Add the frames of a :class:`FrameBatchResult`, in order."""
        self.num_frames += batch.counts.shape[0]
        for key, total in zip(COUNT_KEYS, batch.counts.sum(axis=0).tolist()):
            self.counts[key] += total
        for key in ERROR_KEYS:
            values = np.ascontiguousarray(getattr(batch, key), dtype=np.float64)
            self._errors[key].frombytes(values.tobytes())

    def merge(self, other: 'LaneMetricAccumulator') -> None:
        """Append another accumulator's frames after this one's."""
        self.num_frames += other.num_frames
        for key in COUNT_KEYS:
            self.counts[key] += other.counts[key]
        for key in ERROR_KEYS:
            self._errors[key].extend(other._errors[key])

    def errors(self, key: str) -> np.ndarray:
        """(match_count,) error values of ``key`` in frame order, -1 sentinels included."""
        return np.frombuffer(self._errors[key], dtype=np.float64) if self._errors[key] else \
            np.zeros(0)

    def summary(self, mode: str = OFFICIAL_MODE) -> Dict[str, Optional[float]]:
        """The metrics of all frames added so far.

        Args:
            mode (str): ``'official'`` or ``'bevlanedet'`` (denominator rule, no category).

        Returns:
            dict: ``F1``, ``recall``, ``precision``, ``category_accuracy`` (None in mode
            ``'bevlanedet'``) as fractions; ``x_error_close``, ``x_error_far``,
            ``z_error_close``, ``z_error_far`` in metres (NaN when no match has a valid
            value, as the kit's ``np.average`` of an empty list); the raw sums
            ``recall_tp`` ... ``match_count`` and ``frames``.
        """
        check_eval_mode(mode)
        counts = self.counts
        recall = _safe_ratio(counts['recall_tp'], counts['gt_count'], mode)
        precision = _safe_ratio(counts['precision_tp'], counts['pred_count'], mode)
        if mode == BEVLANEDET_MODE:
            f1 = 2 * recall * precision / (recall + precision + 1e-6)
            category_accuracy = None
        else:
            denominator = recall + precision
            f1 = 2 * recall * precision / (denominator if denominator != 0 else 1e-6)
            category_accuracy = _safe_ratio(counts['category_hits'], counts['match_count'], mode)
        metrics = dict(F1=f1,
                       recall=recall,
                       precision=precision,
                       category_accuracy=category_accuracy)
        for key in ERROR_KEYS:
            values = self.errors(key)
            values = values[values > -1 + 1e-6]
            metrics[key] = float(np.mean(values)) if values.size else float('nan')
        metrics.update({key: int(value) for key, value in counts.items()})
        metrics['frames'] = self.num_frames
        return metrics
