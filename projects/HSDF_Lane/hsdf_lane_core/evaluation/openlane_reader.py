# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The reader of OpenLane GT and prediction JSON files (``simdjson``).

A file is parsed by ``simdjson`` (a validating JSON parser: a syntax error, ``NaN``,
``Infinity`` or an out-of-range number such as ``1e999`` fails the parse), and every number
row the evaluation reads is copied straight into a float64 buffer (``Array.as_buffer``),
which fails on any element that is not a number (a string, ``null``, ``true`` / ``false``):
the three ``xyz`` rows and the ``visibility`` row of every GT lane (every point, visible or
not), the ``xyz`` of every predicted lane. ``as_buffer`` flattens nested arrays, so the reader
also checks that every ``[`` of the file opens an array it has seen (the matrices, the lane
list, the rows it reads, and short arrays such as ``uv`` and ``pose`` with their rows): a
number written ``[2.5]`` inside a row, or a ``[`` inside a string, makes the counts differ.

GT (:func:`read_openlane_gt`): ``file_path``, ``extrinsic`` and, per lane, ``category`` and
the ``xyz`` columns whose ``visibility`` is > 0 (the kit drops every other point first). The
field rules of :mod:`..openlane_annotation` (the datasets' rules) are applied to what was
read. Whatever this reading does not accept goes to :func:`~..openlane_annotation.
validate_openlane_annotation` on the ``json`` decoding of the file, which raises the
:class:`~..input_errors.LaneDataError` the datasets raise for the same file (file and field in
the message, e.g. ``field "lane_lines[0].xyz" contains NaN or inf values``) or, for a file
that is valid after all (``true`` read as 1, a category written ``3.0``, a repeated key),
gives the same record.

Predictions (:func:`decode_pred_lanes`): the lanes of a plain, valid file, or None; the
caller then gets the verdict and the message from the validating reader
(:func:`.openlane_io.parse_pred_frame`).
"""
from typing import Any, NamedTuple, Optional

import numpy as np
import simdjson

from ..camera_frames import rigid_problem
from ..openlane_annotation import (VALID_CATEGORY_IDS, OpenLaneAnnotation, decode_openlane_json,
                                   intrinsic_problem, validate_openlane_annotation)
from .openlane_protocol import LaneGroups

#: One parser per process, reused for every file (it keeps its buffers); see :func:`_fast_read`.
_PARSER = simdjson.Parser()
#: Arrays of at most this many elements are searched for arrays inside (``uv``, ``pose``).
_SHORT_ARRAY = 8
#: The Python types of JSON numbers in ``as_list`` output (``bool`` is not one of them).
_NUMBER = (int, float)


class OpenLaneGTRecord(NamedTuple):
    """Visible GT of one frame, still in the Waymo camera frame of the file.

    Attributes:
        file_path (str): the JSON's ``file_path`` (join key).
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle.
        xyz (np.ndarray): (3, N) float64 points with visibility > 0, lane after lane.
        counts (np.ndarray): (L,) int64 number of those points per lane.
        visibility (np.ndarray): (N,) float64 their visibility values.
        categories (np.ndarray): (L,) int64 category id per lane.
    """

    file_path: str
    extrinsic: np.ndarray
    xyz: np.ndarray
    counts: np.ndarray
    visibility: np.ndarray
    categories: np.ndarray


def _arrays_in(value: Any) -> int:
    """The arrays of a field value that the reader has seen: the value itself and, if it is
    short, the arrays among its elements (0 for a value that is not an array)."""
    if not isinstance(value, simdjson.Array):
        return 0
    if len(value) > _SHORT_ARRAY:
        return 1
    return 1 + sum(isinstance(item, simdjson.Array) for item in value)


def _fields(obj: Any) -> Optional[dict]:
    """The fields of a JSON object as a dict; None for another value or a repeated key."""
    if not isinstance(obj, simdjson.Object):
        return None
    keys = list(obj)  # not items(): that converts every value to Python objects
    return {key: obj[key] for key in keys} if len(set(keys)) == len(keys) else None


def _all_arrays_seen(data: bytes, arrays: int) -> bool:
    """Whether the file holds exactly ``arrays`` ``[`` bytes (see the module docstring)."""
    return int(np.count_nonzero(np.frombuffer(data, np.uint8) == ord('['))) == arrays


def _matrix(value: Any, rows: int, columns: int) -> Optional[list]:
    """A ``rows`` x ``columns`` matrix of numbers as lists (None for any other value)."""
    if not isinstance(value, simdjson.Array) or len(value) != rows:
        return None
    matrix = value.as_list()
    if all(type(row) is list and len(row) == columns and all(type(item) in _NUMBER
                                                               for item in row)
           for row in matrix):
        return matrix
    return None


def _fast_read(data: bytes) -> Optional[OpenLaneGTRecord]:
    """The record of a file that follows the rules with a plain layout; None for any other
    file (the caller then validates it). Raises what ``simdjson`` raises on a malformed value.

    Every ``simdjson`` proxy lives in this function's frame only, so that the parser can be
    reused for the next file once it returns (or once the caller has handled what it raised:
    ``simdjson`` refuses to parse while proxies of the last document exist).
    """
    root = _fields(_PARSER.parse(data))
    if root is None or not isinstance(root.get('file_path'), str):
        return None
    intrinsic = _matrix(root.get('intrinsic'), 3, 3)
    extrinsic = _matrix(root.get('extrinsic'), 4, 4)
    lanes = root.get('lane_lines')
    if (intrinsic is None or extrinsic is None or not isinstance(lanes, simdjson.Array)
            or intrinsic_problem(intrinsic) is not None
            or rigid_problem(extrinsic, 'extrinsic') is not None):
        return None
    arrays = 1 + sum(_arrays_in(value) for key, value in root.items() if key != 'lane_lines')
    categories, xyz_rows, visibility_rows = [], [], []
    for lane in lanes:
        fields = _fields(lane)
        if fields is None:
            return None
        category, xyz, visibility = (fields.get(key) for key in ('category', 'xyz',
                                                                 'visibility'))
        if (type(category) is not int or category not in VALID_CATEGORY_IDS
                or not isinstance(xyz, simdjson.Array) or len(xyz) != 3
                or not isinstance(visibility, simdjson.Array)):
            return None
        rows = list(xyz)
        if not all(isinstance(row, simdjson.Array) for row in rows):
            return None
        rows = [row.as_buffer(of_type='d') for row in rows]
        visibility_rows.append(np.frombuffer(visibility.as_buffer(of_type='d')))
        if any(row.size != visibility_rows[-1].nbytes for row in rows):
            return None
        categories.append(category)
        xyz_rows.append(rows)
        # The four rows read and the xyz array; no array inside them is counted.
        arrays += 5 + sum(_arrays_in(value) for key, value in fields.items()
                          if key not in ('xyz', 'visibility'))
    if not _all_arrays_seen(data, arrays):  # a row holding an array, or '[' in a string
        return None
    visibility = np.concatenate([np.zeros(0)] + visibility_rows)
    if ((visibility < 0) | (visibility > 1)).any():
        return None
    masks = [row > 0 for row in visibility_rows]
    points = [np.frombuffer(b''.join(rows)).reshape(3, -1)[:, mask]
              for rows, mask in zip(xyz_rows, masks)]
    return OpenLaneGTRecord(root['file_path'], np.array(extrinsic, dtype=np.float64),
                            np.concatenate([np.zeros((3, 0))] + points, axis=1),
                            np.array([np.count_nonzero(mask) for mask in masks], dtype=np.int64),
                            visibility[visibility > 0], np.array(categories, dtype=np.int64))


def _validated_record(annotation: OpenLaneAnnotation) -> OpenLaneGTRecord:
    """The record of an annotation that the field rules accepted."""
    masks = [visibility > 0 for visibility in annotation.visibility]
    xyz = [points[:, mask] for points, mask in zip(annotation.xyz, masks)]
    return OpenLaneGTRecord(
        annotation.file_path, annotation.extrinsic,
        np.concatenate([np.zeros((3, 0))] + xyz, axis=1),
        np.array([int(mask.sum()) for mask in masks], dtype=np.int64),
        np.concatenate([np.zeros(0)] + [vis[mask] for vis, mask in
                                        zip(annotation.visibility, masks)]),
        np.array(annotation.categories, dtype=np.int64))


def read_openlane_gt(data: bytes, source: str) -> OpenLaneGTRecord:
    """Decode and validate one OpenLane GT JSON (bytes of the file) into its visible lanes.

    Args:
        data (bytes): the file content.
        source (str): file name used in error messages.

    Returns:
        OpenLaneGTRecord: ``file_path``, ``extrinsic`` and the visible points of all lanes.

    Raises:
        LaneDataError: malformed JSON or a broken field rule of
            :mod:`..openlane_annotation`, with the message the datasets give for the file
            (e.g. ``<source>: field "lane_lines[2].category" has unknown category 13 ...``).
    """
    try:
        record = _fast_read(data)
    except Exception:  # what simdjson raises on a malformed value (bad token, wrong type ...)
        record = None  # the exception, and the proxies its frames hold, end here
    if record is not None:
        return record
    annotation = validate_openlane_annotation(decode_openlane_json(data, source), source)
    return _validated_record(annotation)


def _fast_pred(data: bytes) -> Optional[LaneGroups]:
    """:func:`decode_pred_lanes` without catching what ``simdjson`` raises."""
    root = _fields(_PARSER.parse(data))
    if root is None:
        return None
    file_path, lanes = root.get('file_path', ''), root.get('lane_lines')
    if not isinstance(file_path, str) or not isinstance(lanes, simdjson.Array):
        return None
    arrays = 1 + sum(_arrays_in(value) for key, value in root.items() if key != 'lane_lines')
    categories, points, counts = [], [], []
    for lane in lanes:
        fields = _fields(lane)
        if fields is None:
            return None
        category, xyz = fields.get('category'), fields.get('xyz')
        if type(category) is not int or not isinstance(xyz, simdjson.Array) or len(xyz) == 0:
            return None
        buffer = xyz.as_buffer(of_type='d')
        if buffer.size != 24 * len(xyz) or any(len(row) != 3 for row in xyz):
            return None
        categories.append(category)
        points.append(buffer)
        counts.append(len(xyz))
        arrays += 1 + len(xyz) + sum(_arrays_in(value) for key, value in fields.items()
                                     if key != 'xyz')
    if not _all_arrays_seen(data, arrays):
        return None
    points = np.frombuffer(bytearray().join(points)).reshape(-1, 3)  # one copy, writeable
    return LaneGroups(file_path, points, np.array(counts, dtype=np.int64),
                      np.ones(points.shape[0]), np.array(categories, dtype=np.int64))


def decode_pred_lanes(data: bytes) -> Optional[LaneGroups]:
    """The lanes of a prediction file (official format) that is plain and valid.

    Args:
        data (bytes): the file content.

    Returns:
        LaneGroups, optional: the predicted points of all lanes (M, 3), all-ones visibility and
        the categories; None for anything else (a syntax error, a missing field, an empty lane,
        a row that is not three numbers ...): the caller validates that file.
    """
    try:
        return _fast_pred(data)
    except Exception:  # as in read_openlane_gt
        return None
