# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Parse many frames with a progress bar, optionally in worker processes, skipping invalid ones.

Used by the datasets when they scan raw annotations and by the info-file converters.
"""
import logging
from typing import Any, Callable, Dict, List, Sequence, Tuple

from mmengine.fileio import dump
from mmengine.logging import print_log
from .lane_parsing import INFO_VERSION, LaneDataError
from .progress import track_progress

#: (frame, reason) of every skipped frame.
SkippedFrames = List[Tuple[str, str]]


class _GuardedParse:
    """Picklable wrapper that turns a :class:`LaneDataError` into a returned message."""

    def __init__(self, parse_fn: Callable[[Any], Dict[str, Any]]) -> None:
        self.parse_fn = parse_fn

    def __call__(self, task: Any) -> Tuple[bool, Any]:
        try:
            return True, self.parse_fn(task)
        except LaneDataError as err:
            return False, str(err)


def record_invalid_frame(message: str, frame: str, skip_invalid: bool,
                         skipped: SkippedFrames) -> None:
    """Raise for an invalid frame, or log it and append it to ``skipped``.

    Args:
        message (str): the error, naming the file and field.
        frame (str): the frame (file) the error belongs to.
        skip_invalid (bool): skip and log instead of raising.
        skipped (list): collects ``(frame, message)`` of skipped frames.
    """
    if not skip_invalid:
        raise LaneDataError(message)
    skipped.append((frame, message))
    print_log(f'skipping invalid frame: {message}', logger='current', level=logging.WARNING)


def collect_infos(tasks: Sequence[Any],
                  parse_fn: Callable[[Any], Dict[str, Any]],
                  task_names: Sequence[str],
                  skip_invalid: bool = False,
                  workers: int = 0,
                  progress: bool = True) -> Tuple[List[Dict[str, Any]], SkippedFrames]:
    """Parse every task, keeping the input order.

    Args:
        tasks (Sequence): one item per frame, passed to ``parse_fn``.
        parse_fn (Callable): task -> raw info; raises :class:`LaneDataError` on bad data.
            Must be picklable when ``workers > 0``.
        task_names (Sequence[str]): one name (file) per task, for the skip records.
        skip_invalid (bool): skip invalid frames (logged and returned) instead of raising.
        workers (int): worker processes; 0 parses in this process. Defaults to 0.
        progress (bool): show progress (a bar on a terminal, log lines otherwise).
            Defaults to True.

    Returns:
        tuple[list[dict], list[tuple[str, str]]]: the raw infos of the valid frames and the
        ``(frame, reason)`` of each skipped frame.
    """
    guarded = _GuardedParse(parse_fn)
    outcomes = track_progress(tasks, guarded, workers, chunksize=16, name='parsed frames',
                              show=progress)
    infos: List[Dict[str, Any]] = []
    skipped: SkippedFrames = []
    for name, (valid, value) in zip(task_names, outcomes):
        if valid:
            infos.append(value)
        else:
            record_invalid_frame(value, name, skip_invalid, skipped)
    return infos, skipped


def report_skipped(dataset_name: str, num_loaded: int, skipped: SkippedFrames,
                   skip_invalid: bool) -> None:
    """Log how many frames were loaded and skipped (at the end of loading).

    Args:
        dataset_name (str): e.g. ``'OpenLaneDataset(training)'``.
        num_loaded (int): frames kept.
        skipped (list): the skipped ``(frame, reason)`` pairs.
        skip_invalid (bool): whether skipping was enabled.
    """
    if skipped:
        print_log(
            f'{dataset_name}: loaded {num_loaded} frames, skipped {len(skipped)} invalid '
            f'frame(s) (skip_invalid=True); first: {skipped[0][1]}',
            logger='current',
            level=logging.WARNING)
    else:
        print_log(
            f'{dataset_name}: loaded {num_loaded} frames, skipped 0 invalid frames '
            f'(skip_invalid={skip_invalid})',
            logger='current',
            level=logging.INFO)


def write_info_file(out_file: str, infos: List[Dict[str, Any]], skipped: SkippedFrames,
                    metainfo: Dict[str, Any], name: str, skip_invalid: bool) -> str:
    """Write an mmengine info file and report what was skipped.

    The file is ``dict(metainfo=..., data_list=infos)`` (pickle protocol 4); ``metainfo`` gets
    ``info_version`` and ``num_skipped`` added.

    Args:
        out_file (str): the ``.pkl`` path.
        infos (list[dict]): one info dict per kept frame.
        skipped (list): ``(frame, reason)`` of the skipped frames.
        metainfo (dict): dataset, split, ... of the file.
        name (str): what the log lines call this file, e.g. ``'create_openlane_infos(...)'``.
        skip_invalid (bool): whether skipping was enabled.

    Returns:
        str: ``out_file``.
    """
    metainfo = dict(metainfo, info_version=INFO_VERSION, num_skipped=len(skipped))
    dump(dict(metainfo=metainfo, data_list=infos), out_file, protocol=4)
    report_skipped(name, len(infos), skipped, skip_invalid)
    print_log(f'wrote {out_file}', logger='current', level=logging.INFO)
    return out_file
