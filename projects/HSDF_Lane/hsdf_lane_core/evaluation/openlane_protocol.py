# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Constants, input and result types of the OpenLane 3D-lane evaluation (no computation).

:mod:`.openlane_eval` implements the protocol; this module holds what every part of the
evaluation (readers, aggregation, Apollo-Sim) shares: the modes, the protocol constants, the
input error, the back-to-back lane layout and the per-frame result.
"""
from dataclasses import dataclass, field
from functools import cached_property
from typing import List, NamedTuple, Tuple

import numpy as np

from ..input_errors import LaneInputError  # noqa: F401 (re-exported)

OFFICIAL_MODE = 'official'
BEVLANEDET_MODE = 'bevlanedet'
EVAL_MODES = (OFFICIAL_MODE, BEVLANEDET_MODE)

#: Per-frame counts, in the order of :attr:`FrameBatchResult.counts` columns.
COUNT_KEYS = ('recall_tp', 'precision_tp', 'category_hits', 'gt_count', 'pred_count', 'match_count')
#: Per-match errors.
ERROR_KEYS = ('x_error_close', 'x_error_far', 'z_error_close', 'z_error_far')


@dataclass(frozen=True)
class OpenLaneProtocol:
    """Constants of the official OpenLane protocol (the kit's, independent of any BEV grid).

    Args:
        y_start (float): first forward sample in metres. Defaults to 3.
        y_stop (float): end of the sample range (exclusive). Defaults to 103.
        num_samples (int): number of forward samples. Defaults to 100 (1 m steps).
        x_range (tuple[float, float]): lateral evaluation window in metres.
        prune_y_range (tuple[float, float]): points outside (min, max) forward are dropped.
        dist_threshold (float): per-sample match distance in metres. Defaults to 1.5.
        ratio_threshold (float): matched-sample ratio for a TP. Defaults to 0.75.
        close_range (float): close/far split in metres (close = y <= it). Defaults to 40.
        bevlanedet_min_gt_length (float): GT lanes whose end points are at most this far
            apart are dropped in mode ``'bevlanedet'``. Defaults to 3.
    """

    y_start: float = 3.0
    y_stop: float = 103.0
    num_samples: int = 100
    x_range: Tuple[float, float] = (-10.0, 10.0)
    prune_y_range: Tuple[float, float] = (0.0, 200.0)
    dist_threshold: float = 1.5
    ratio_threshold: float = 0.75
    close_range: float = 40.0
    bevlanedet_min_gt_length: float = 3.0

    @cached_property
    def y_samples(self) -> np.ndarray:
        """(S,) forward sample positions, ``linspace(y_start, y_stop, S, endpoint=False)``."""
        samples = np.linspace(self.y_start, self.y_stop, self.num_samples, endpoint=False)
        samples.flags.writeable = False
        return samples

    @cached_property
    def close_index(self) -> int:
        """Index of the first sample beyond ``close_range`` (38 for the official constants)."""
        return int(np.flatnonzero(self.y_samples > self.close_range)[0])


OPENLANE_PROTOCOL = OpenLaneProtocol()


@dataclass
class OpenLaneFrameResult:
    """What one frame contributes to the global sums (the kit's ``bench()`` return values).

    The four error arrays have one entry per match (``match_count``), -1 where the range had
    no both-visible sample.
    """

    recall_tp: int = 0
    precision_tp: int = 0
    category_hits: int = 0
    gt_count: int = 0
    pred_count: int = 0
    match_count: int = 0
    x_error_close: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_error_far: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z_error_close: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z_error_far: np.ndarray = field(default_factory=lambda: np.zeros(0))


def check_eval_mode(mode: str) -> str:
    """Return ``mode`` if it names an evaluation mode, else raise ValueError."""
    if mode not in EVAL_MODES:
        raise ValueError(f'mode must be one of {EVAL_MODES}, got {mode!r}')
    return mode


class FrameBatchResult(NamedTuple):
    """Results of consecutive frames in a compact form (what a worker sends back).

    Attributes:
        counts (np.ndarray): (F, 6) int64 per-frame counts in :data:`COUNT_KEYS` order.
        x_error_close (np.ndarray): (M,) per-match errors of all frames in frame order
            (M = total ``match_count``), -1 where a range had no both-visible sample.
        x_error_far (np.ndarray): (M,) likewise.
        z_error_close (np.ndarray): (M,) likewise.
        z_error_far (np.ndarray): (M,) likewise.
    """

    counts: np.ndarray
    x_error_close: np.ndarray
    x_error_far: np.ndarray
    z_error_close: np.ndarray
    z_error_far: np.ndarray

    def frame_results(self) -> List[OpenLaneFrameResult]:
        """One :class:`OpenLaneFrameResult` per frame."""
        cuts = np.cumsum(self.counts[:, COUNT_KEYS.index('match_count')])[:-1]
        errors = [np.split(getattr(self, key), cuts) for key in ERROR_KEYS]
        results = []
        for frame_counts, *frame_errors in zip(self.counts.tolist(), *errors):
            results.append(OpenLaneFrameResult(*frame_counts, **dict(zip(ERROR_KEYS,
                                                                         frame_errors))))
        return results


class LaneGroups(NamedTuple):
    """Lanes of one frame stored back to back (the layout the evaluation core works on).

    Attributes:
        file_path (str): OpenLane ``file_path`` of the frame ('' when unknown).
        points (np.ndarray): (N, 3) float64 ground-frame points of all lanes, lane after lane.
        counts (np.ndarray): (L,) int64 points per lane, summing to N.
        visibility (np.ndarray): (N,) float64 visibility per point (ones for predictions).
        categories (np.ndarray): (L,) int64 category id per lane.
    """

    file_path: str
    points: np.ndarray
    counts: np.ndarray
    visibility: np.ndarray
    categories: np.ndarray
