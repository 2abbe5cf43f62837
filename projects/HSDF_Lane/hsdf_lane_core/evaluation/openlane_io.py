# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane evaluation I/O: frame lists, GT and prediction JSON, prediction writing.

Paths: a frame is named by its OpenLane ``file_path`` (``validation/segment-.../<ts>.jpg``);
its GT and prediction files are ``<root>/<file_path with .json>``. :func:`frame_key` gives
the extension-free form used to join lists, GT, predictions and data samples.

Prediction JSON (the official format): ``{"file_path": ..., "lane_lines": [{"xyz": [[x, y, z],
...], "category": int}, ...]}`` with ``xyz`` as [n, 3] ground-frame rows (x right, y forward,
z up) in increasing y.

:func:`read_gt_groups` / :func:`read_pred_groups` return the lanes back to back
(:class:`LaneGroups`, what the evaluation core works on); :func:`load_gt_frame` /
:func:`load_pred_frame` the same as per-lane lists. Both files are read by
:mod:`.openlane_reader`; a prediction file it does not accept is decoded by ``json`` and
validated by :func:`parse_pred_frame`, whose messages name the file, lane and field that is
wrong.
"""
import json
import os
import os.path as osp
from typing import List, NamedTuple, Optional, Sequence, Union

import numpy as np

from ..camera_frames import openlane_lane_to_ground_unchecked
from .openlane_protocol import LaneGroups, LaneInputError
from .openlane_reader import decode_pred_lanes, read_openlane_gt


class OpenLaneFrame(NamedTuple):
    """Lanes of one frame in the ground frame, ready for :func:`evaluate_frame`.

    Attributes:
        file_path (str): OpenLane ``file_path`` of the frame.
        lanes (list[np.ndarray]): per lane (n_i, 3) ground-frame points.
        visibility (list[np.ndarray]): per lane (n_i,) visibility (all ones for predictions).
        categories (list[int]): per lane category id.
    """

    file_path: str
    lanes: List[np.ndarray]
    visibility: List[np.ndarray]
    categories: List[int]


def _to_frame(groups: LaneGroups) -> OpenLaneFrame:
    """The lanes of ``groups`` as per-lane lists."""
    cuts = np.cumsum(groups.counts)[:-1]
    lanes = np.split(groups.points, cuts) if groups.counts.shape[0] else []
    visibility = np.split(groups.visibility, cuts) if groups.counts.shape[0] else []
    return OpenLaneFrame(groups.file_path, lanes, visibility, groups.categories.tolist())


def frame_key(path: str) -> str:
    """Join key of a frame: posix path without leading ``./`` and without extension."""
    key = path.replace('\\', '/')
    while key.startswith('./'):
        key = key[2:]
    return osp.splitext(key)[0]


def json_path(root: str, file_path: str) -> str:
    """``<root>/<file_path>`` with the image extension replaced by ``.json``."""
    return osp.join(root, frame_key(file_path) + '.json')


def read_frame_list(list_file: str) -> List[str]:
    """Read an OpenLane list file (one ``<split>/<segment>/<ts>.jpg`` per line).

    The one reader of OpenLane list files: the evaluation's ``--test-list``, the metric's
    scenario lists and the dataset's ``scenario_list`` all use it (``docs/evaluation.md``).

    Args:
        list_file (str): path of the list.

    Returns:
        list[str]: the non-empty lines, stripped, in file order.

    Raises:
        LaneInputError: if the file is missing, or a line is absolute, is not of the form
            ``<split>/<segment>/<ts>.jpg`` or repeats a frame (``file:line`` in the message).
    """
    if not osp.isfile(list_file):
        raise LaneInputError(f'frame list {list_file} does not exist '
                                 f'(resolved: {osp.abspath(list_file)})')
    with open(list_file, encoding='utf-8') as handle:
        lines = [line.strip() for line in handle]
    frames, seen = [], {}
    for number, line in enumerate(lines, start=1):
        if not line:
            continue
        if osp.isabs(line):
            raise LaneInputError(f'{list_file}:{number}: frame paths must be relative to '
                                     f'the GT/prediction roots, got {line!r}')
        if not line.endswith('.jpg') or line.replace('\\', '/').count('/') < 2:
            raise LaneInputError(f'{list_file}:{number}: expected '
                                     f'"<split>/<segment>/<ts>.jpg", got {line!r}')
        key = frame_key(line)
        if key in seen:
            raise LaneInputError(f'{list_file}:{number}: frame {line!r} already listed on '
                                     f'line {seen[key]}')
        seen[key] = number
        frames.append(line)
    return frames


def list_json_files(root: str) -> List[str]:
    """All ``*.json`` under ``root`` as sorted root-relative posix paths."""
    if not osp.isdir(root):
        raise LaneInputError(f'directory {root} does not exist')
    found = []
    for directory, subdirs, files in os.walk(root):
        subdirs.sort()
        rel_dir = osp.relpath(directory, root)
        for name in sorted(files):
            if name.endswith('.json'):
                found.append(osp.normpath(osp.join(rel_dir, name)).replace(os.sep, '/'))
    return sorted(found)


def _read_bytes(path: str, what: str) -> bytes:
    try:
        with open(path, 'rb', buffering=0) as handle:
            return handle.readall()
    except FileNotFoundError:
        raise LaneInputError(f'{what} file {path} does not exist') from None


def read_gt_groups(path: str) -> LaneGroups:
    """Read an OpenLane GT JSON and convert its visible points to the ground frame.

    Only points with visibility > 0 are kept (the first step of the official evaluation),
    converted as :func:`openlane_lane_to_ground` does (E' inv(M), ``docs/frames_and_cameras.md``).

    Args:
        path (str): GT JSON file.

    Returns:
        LaneGroups: the visible GT points of all lanes (N, 3), their visibility values and
        the categories.

    Raises:
        LaneInputError: a missing file; :class:`~..input_errors.LaneDataError` for a file
            that breaks the annotation rules (:mod:`..openlane_annotation`), with the message
            the datasets give for it.
    """
    record = read_openlane_gt(_read_bytes(path, 'GT'), path)  # extrinsic checked there
    return LaneGroups(record.file_path,
                      openlane_lane_to_ground_unchecked(record.xyz, record.extrinsic),
                      record.counts, record.visibility, record.categories)


def load_gt_frame(path: str) -> OpenLaneFrame:
    """:func:`read_gt_groups` as per-lane lists (:class:`OpenLaneFrame`)."""
    return _to_frame(read_gt_groups(path))


def _field(container: dict, name: str, source: str):
    if name not in container:
        raise LaneInputError(f'{source}: missing field "{name}"')
    return container[name]


def parse_pred_frame(content, source: str) -> OpenLaneFrame:
    """Validate a decoded prediction JSON object.

    Args:
        content: the decoded JSON value.
        source (str): name used in error messages.

    Returns:
        OpenLaneFrame: predicted lanes (m_j, 3) with all-ones visibility.

    Raises:
        LaneInputError: naming the file, lane and field that is wrong.
    """
    if not isinstance(content, dict):
        raise LaneInputError(f'{source}: top level must be a JSON object')
    lanes_json = _field(content, 'lane_lines', source)
    if not isinstance(lanes_json, list):
        raise LaneInputError(f'{source}: "lane_lines" must be a list')
    file_path = content.get('file_path', '')
    if not isinstance(file_path, str):
        raise LaneInputError(f'{source}: "file_path" must be a string')
    lanes, categories = [], []
    for idx, lane in enumerate(lanes_json):
        where = f'{source}: lane_lines[{idx}]'
        if not isinstance(lane, dict):
            raise LaneInputError(f'{where} is not an object')
        try:
            points = np.asarray(_field(lane, 'xyz', where))
        except ValueError as err:  # ragged rows
            raise LaneInputError(f'{where}.xyz is not a number array: {err}') from None
        if points.size and points.dtype.kind not in 'biuf':  # strings, null, objects
            raise LaneInputError(f'{where}.xyz is not a number array (it holds '
                                 f'{points.dtype.name} values)')
        points = points.astype(np.float64, copy=False)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise LaneInputError(f'{where}.xyz must be a non-empty [n, 3] list of '
                                     f'[x, y, z] ground-frame rows, got shape {points.shape}')
        if not np.isfinite(points).all():
            raise LaneInputError(f'{where}.xyz has NaN/inf coordinates')
        category = _field(lane, 'category', where)
        if not isinstance(category, int) or isinstance(category, bool):
            raise LaneInputError(f'{where}.category must be an integer, got {category!r}')
        lanes.append(points)
        categories.append(category)
    return OpenLaneFrame(file_path, lanes, [np.ones(len(lane)) for lane in lanes], categories)


def read_pred_groups(path: str) -> LaneGroups:
    """Read one prediction JSON (:func:`.openlane_reader.decode_pred_lanes`); a file that it
    does not accept is validated by :func:`parse_pred_frame` (which names what is wrong).

    Args:
        path (str): prediction JSON file.

    Returns:
        LaneGroups: the predicted points of all lanes (M, 3), all-ones visibility and the
        categories.

    Raises:
        LaneInputError: unreadable file, malformed JSON, missing fields, wrong shapes.
    """
    data = _read_bytes(path, 'prediction')
    groups = decode_pred_lanes(data)
    if groups is not None:
        return groups
    try:
        content = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LaneInputError(f'{path}: malformed JSON: {err}') from None
    frame = parse_pred_frame(content, path)
    counts = np.array([lane.shape[0] for lane in frame.lanes], dtype=np.int64)
    points = np.concatenate(frame.lanes) if frame.lanes else np.zeros((0, 3))
    return LaneGroups(frame.file_path, points, counts, np.ones(points.shape[0]),
                      np.array(frame.categories, dtype=np.int64))


def load_pred_frame(path: str) -> OpenLaneFrame:
    """Read and validate one prediction JSON (see :func:`parse_pred_frame`)."""
    return _to_frame(read_pred_groups(path))


def pred_frame_to_json(file_path: str, lanes: Sequence[np.ndarray],
                       categories: Sequence[int]) -> dict:
    """Official prediction JSON object for one frame.

    Args:
        file_path (str): OpenLane ``file_path`` of the frame.
        lanes (Sequence[np.ndarray]): per lane (m_j, 3) ground-frame points; written sorted
            by increasing y (stable), as the official format requires.
        categories (Sequence[int]): per lane category id.

    Returns:
        dict: ``{'file_path', 'lane_lines': [{'xyz': [[x, y, z], ...], 'category'}]}``.
    """
    lane_lines = []
    for lane, category in zip(lanes, categories):
        lane = np.asarray(lane, dtype=np.float64).reshape(-1, 3)
        lane = lane[np.argsort(lane[:, 1], kind='stable')]
        lane_lines.append(dict(xyz=lane.tolist(), category=int(category)))
    return dict(file_path=file_path, lane_lines=lane_lines)


def write_pred_frame(pred_dir: str, file_path: str, lanes: Sequence[np.ndarray],
                     categories: Sequence[int]) -> str:
    """Write one official prediction JSON at ``<pred_dir>/<file_path>.json``; return its path."""
    path = json_path(pred_dir, file_path)
    os.makedirs(osp.dirname(path), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(pred_frame_to_json(file_path, lanes, categories), handle, separators=(',', ':'))
    return path


def check_frame_join(gt_frame: Union[OpenLaneFrame, LaneGroups],
                     pred_frame: Union[OpenLaneFrame, LaneGroups], pred_path: str) -> Optional[str]:
    """The error message if a prediction's ``file_path`` names another frame, else None."""
    if pred_frame.file_path and frame_key(pred_frame.file_path) != frame_key(gt_frame.file_path):
        return (f'{pred_path}: file_path {pred_frame.file_path!r} does not match the GT '
                f'file_path {gt_frame.file_path!r} of the same relative path')
    return None
