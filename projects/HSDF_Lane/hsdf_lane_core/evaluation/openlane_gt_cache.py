# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""A cache of decoded OpenLane GT for repeated evaluations (``eval_openlane.py --gt-cache``).

Decoding the GT JSON is most of an evaluation's time (OpenLane GT is about 290 KB of JSON per
frame, most of it numbers the evaluation keeps only in part). Users evaluate many checkpoints
against the same GT, so the decoded frames (:class:`LaneGroups`: visible ground-frame points,
their visibility, lane sizes and categories) can be kept in one ``.npz`` file, like the info
files mmdet3d datasets are converted to once.

The cache is written after an evaluation that decoded every frame without an error, and read
instead of the JSON only while it is exact: it holds the frames of the evaluation in order and,
per GT file, its size and modification time (ns); any difference (a frame added, removed or
touched, another format version) means the JSON is decoded again and the cache rewritten. The
numbers are those of the reader (float64, ``allow_pickle=False``), so an evaluation from the
cache gives the metrics of one from the JSON exactly (tested).
"""
import os
import os.path as osp
from typing import List, NamedTuple, Optional, Sequence

import numpy as np

from .openlane_io import json_path
from .openlane_protocol import LaneGroups

#: Bumped whenever the reader's output for a file could change.
CACHE_FORMAT = 1


class GTCacheState(NamedTuple):
    """What an evaluation did with its cache: ``'reused'``, ``'written'`` (none was there) or
    ``'rebuilt'`` (there was one, not exact: ``reason`` says why)."""

    action: str
    reason: str = ''


def file_stamps(gt_dir: str, frames: Sequence[str]) -> np.ndarray:
    """(F, 2) int64 size and modification time (ns) of each frame's GT JSON."""
    stamps = np.empty((len(frames), 2), dtype=np.int64)
    for index, frame in enumerate(frames):
        stat = os.stat(json_path(gt_dir, frame))
        stamps[index] = stat.st_size, stat.st_mtime_ns
    return stamps


def load_gt_cache(path: str, gt_dir: str,
                  frames: Sequence[str]) -> 'tuple[Optional[List[LaneGroups]], str]':
    """The cached GT of ``frames`` (in order), or None and why it cannot be used.

    Args:
        path (str): the cache file (``.npz``).
        gt_dir (str): GT root the frames are read from.
        frames (Sequence[str]): the frames of the evaluation (GT JSON paths relative to
            ``gt_dir``, as :class:`DirEvalPlan` lists them).

    Returns:
        tuple: the frames' :class:`LaneGroups` or None, and the reason ('' when usable).
    """
    if not osp.isfile(path):
        return None, 'no cache file'
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError) as error:
        return None, f'unreadable ({type(error).__name__}: {error})'
    if int(arrays.get('format', np.array(-1))) != CACHE_FORMAT:
        return None, 'another cache format'
    if arrays['frames'].tolist() != list(frames):
        return None, 'other frames'
    changed = np.flatnonzero((arrays['stamps'] != file_stamps(gt_dir, frames)).any(1))
    if changed.size:
        return None, (f'{changed.size} GT file(s) changed since it was written, e.g. '
                      f'{json_path(gt_dir, frames[changed[0]])}')
    lane_bounds = np.cumsum(np.concatenate(([0], arrays['lanes_per_frame'])))
    point_bounds = np.cumsum(np.concatenate(([0], arrays['counts'])))
    groups = []
    for index, file_path in enumerate(arrays['file_paths'].tolist()):
        first_lane, stop_lane = lane_bounds[index], lane_bounds[index + 1]
        first, stop = point_bounds[first_lane], point_bounds[stop_lane]
        groups.append(LaneGroups(file_path, arrays['points'][first:stop],
                                 arrays['counts'][first_lane:stop_lane],
                                 arrays['visibility'][first:stop],
                                 arrays['categories'][first_lane:stop_lane]))
    return groups, ''


def save_gt_cache(path: str, gt_dir: str, frames: Sequence[str],
                  groups: Sequence[LaneGroups]) -> None:
    """Write the decoded GT of ``frames`` (atomically: a temporary file, then a rename).

    Args:
        path (str): the cache file (``.npz``); its folder is created.
        gt_dir (str): GT root the frames were read from.
        frames (Sequence[str]): the frames (GT JSON paths relative to ``gt_dir``), in
            evaluation order.
        groups (Sequence[LaneGroups]): their decoded GT, same order.
    """
    directory = osp.dirname(osp.abspath(path))
    os.makedirs(directory, exist_ok=True)
    arrays = dict(
        format=np.array(CACHE_FORMAT),
        frames=np.array(list(frames), dtype=str),
        stamps=file_stamps(gt_dir, frames),
        file_paths=np.array([group.file_path for group in groups], dtype=str),
        lanes_per_frame=np.array([len(group.counts) for group in groups], dtype=np.int64),
        counts=np.concatenate([np.zeros(0, np.int64)] + [group.counts for group in groups]),
        points=np.concatenate([np.zeros((0, 3))] + [group.points for group in groups]),
        visibility=np.concatenate([np.zeros(0)] + [group.visibility for group in groups]),
        categories=np.concatenate([np.zeros(0, np.int64)] +
                                  [group.categories for group in groups]))
    import tempfile  # only when a cache is written
    handle, temporary = tempfile.mkstemp(suffix='.npz', dir=directory)
    try:
        with os.fdopen(handle, 'wb') as file:
            np.savez(file, **arrays)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp made it private
        os.replace(temporary, path)
    except BaseException:
        if osp.exists(temporary):
            os.remove(temporary)
        raise
