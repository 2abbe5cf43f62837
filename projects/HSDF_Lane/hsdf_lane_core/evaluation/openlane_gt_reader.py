# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read the parts of an OpenLane GT JSON that the evaluation uses (one decoder).

The evaluation needs, per lane, ``category`` and the ``xyz`` columns whose ``visibility`` is
> 0 (the kit drops every other point first), plus ``file_path`` and ``extrinsic``. An
OpenLane file is ~280 KB of numbers of which the evaluation needs about a tenth (``uv`` is
unused and ~75 % of the ``xyz`` points are invisible), and a JSON decoder spends most of its
time making Python floats of them. So the file is read in two steps:

1. **Locate** the ``xyz`` rows and the ``visibility`` row of every lane and decode the rest
   (the skeleton: ``file_path`` a string, ``intrinsic`` 3 x 3 and ``extrinsic`` 4 x 4
   numbers, ``category`` an integer) with a typed ``msgspec`` decoder. The arrays are found
   by byte searches (:mod:`.openlane_gt_scan`); a file the byte locator declines (escapes
   before a lane-array key, an unexpected layout, a lane value that is not an array) is
   located by ``msgspec`` itself, which validates the JSON syntax of the whole file
   (``xyz`` / ``visibility`` kept as raw bytes, ``uv`` skipped), and a fallback is counted
   (:mod:`.fast_path`).
2. **Decode** the numbers, the same code for both locators (:mod:`.openlane_gt_numbers`):
   every ``visibility`` row, and of every ``xyz`` row only the numbers up to the lane's last
   visible point, by the compiled decoder (straight from the bytes to float64) or, where it
   is not built, by the pure-Python one (``orjson``); both give the doubles ``json`` gives,
   bit for bit (tested on random bit patterns, exponents and halfway cases).

The reader applies the field rules of :mod:`..openlane_annotation` (the datasets' rules) on
what it decodes: ``intrinsic``, ``extrinsic``, the categories, the visibility values and row
lengths, the visible points. Whatever the fast path does not accept (a rule broken, or a
layout it does not decode, e.g. a category written ``3.0``) goes to the *validating path*:
``json`` and :func:`~..openlane_annotation.validate_openlane_annotation`, which raises the
:class:`~..input_errors.LaneDataError` that the datasets raise for the same file (same
message: file and field) or, for a valid file, gives the record (a counted fallback). Fallbacks
are counted only for files that are read. Not checked by the byte locator: the ``uv`` numbers
and the syntax of the ``xyz`` tokens after the last visible point of a row, which are counted
(every row must hold as many numbers as its visibility row) but never decoded (the
``msgspec`` locator checks their JSON syntax).
"""
from typing import List, NamedTuple, Tuple

import msgspec
import numpy as np

from ..camera_frames import rigid_problem
from ..openlane_annotation import (VALID_CATEGORY_IDS, OpenLaneAnnotation, decode_openlane_json,
                                   intrinsic_problem, validate_openlane_annotation)
from .fast_path import record_fallback
from .openlane_gt_numbers import WHITESPACE, decode_lanes
from .openlane_gt_numbers import RowsRejected as _Rejected
from .openlane_gt_scan import ScanDeclined, Span, locate_arrays, placeholder_index

_Row3 = Tuple[float, float, float]
_Row4 = Tuple[float, float, float, float]


class _ScannedLane(msgspec.Struct):
    category: int
    xyz: str
    visibility: str


class _ScannedSkeleton(msgspec.Struct):
    file_path: str
    intrinsic: Tuple[_Row3, _Row3, _Row3]
    extrinsic: Tuple[_Row4, _Row4, _Row4, _Row4]
    lane_lines: List[_ScannedLane]


class _RawLane(msgspec.Struct):
    category: int
    xyz: msgspec.Raw
    visibility: msgspec.Raw


class _RawSkeleton(msgspec.Struct):
    file_path: str
    intrinsic: Tuple[_Row3, _Row3, _Row3]
    extrinsic: Tuple[_Row4, _Row4, _Row4, _Row4]
    lane_lines: List[_RawLane]


_SCANNED_DECODER = msgspec.json.Decoder(_ScannedSkeleton)
_RAW_DECODER = msgspec.json.Decoder(_RawSkeleton)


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


class _Located(NamedTuple):
    """Step 1's output: the skeleton fields and, per lane, the buffer holding its arrays with
    the spans ``(after '[', at ']')`` of its three ``xyz`` rows and of its visibility row."""

    file_path: str
    intrinsic: tuple
    extrinsic: tuple
    categories: List[int]
    buffers: List[bytes]
    xyz_rows: List[List[Span]]
    visibility_rows: List[Span]


def _locate_by_scan(data: bytes) -> _Located:
    skeleton_bytes, arrays = locate_arrays(data)
    if skeleton_bytes.count(b'\\u0000') != len(arrays):  # the placeholders must be ours
        raise ScanDeclined('the file holds the placeholder escape')
    try:
        skeleton = _SCANNED_DECODER.decode(skeleton_bytes)
    except msgspec.DecodeError as err:
        raise ScanDeclined(str(err)) from None
    lanes = skeleton.lane_lines
    try:
        xyz_rows = [arrays[placeholder_index(lane.xyz)] for lane in lanes]
        visibility_rows = [arrays[placeholder_index(lane.visibility)] for lane in lanes]
    except IndexError:
        raise ScanDeclined('a placeholder names no array') from None
    if any(len(rows) != 3 for rows in xyz_rows) or any(len(row) != 1 for row in visibility_rows):
        raise ScanDeclined('xyz must have 3 rows and visibility 1')
    return _Located(skeleton.file_path, skeleton.intrinsic, skeleton.extrinsic,
                    [lane.category for lane in lanes], [data] * len(lanes), xyz_rows,
                    [rows[0] for rows in visibility_rows])


def _raw_xyz_rows(raw: bytes) -> List[Span]:
    """Spans of the three rows of a raw ``xyz`` value (valid JSON: ``msgspec`` checked it).

    Without quotes, ``u`` or ``l`` it holds no string, object or literal (true/false/null),
    so it is arrays of numbers; with four '[' and this layout, exactly three rows of them.
    """
    if b'"' in raw or b'u' in raw or b'l' in raw or raw.count(b'[') != 4 or raw[:1] != b'[':
        raise _Rejected
    spans, pos = [], 1
    for _ in range(3):
        start = raw.index(b'[', pos) + 1
        pos = raw.index(b']', start)
        spans.append((start, pos))
        pos += 1
    if raw[pos:-1].strip(WHITESPACE):
        raise _Rejected
    return spans


def _locate_by_msgspec(data: bytes) -> _Located:
    try:
        skeleton = _RAW_DECODER.decode(data)
    except msgspec.DecodeError:
        raise _Rejected from None
    buffers, xyz_rows, visibility_rows = [], [], []
    for lane in skeleton.lane_lines:
        xyz, visibility = bytes(lane.xyz), bytes(lane.visibility)
        if visibility[:1] != b'[':  # valid JSON, so it also ends with ']'
            raise _Rejected
        # One buffer per lane: xyz, then the visibility row after it.
        buffers.append(xyz + visibility)
        xyz_rows.append(_raw_xyz_rows(xyz))
        visibility_rows.append((len(xyz) + 1, len(xyz) + len(visibility) - 1))
    return _Located(skeleton.file_path, skeleton.intrinsic, skeleton.extrinsic,
                    [lane.category for lane in skeleton.lane_lines], buffers, xyz_rows,
                    visibility_rows)


def _decode(located: _Located, fallbacks: List[str]) -> OpenLaneGTRecord:
    """Step 2: the field rules on the skeleton, then the numbers of the located lanes. The
    typed decoders gave finite numbers of the right shapes (JSON has no NaN / inf; ``msgspec``
    and the number decoders refuse out-of-range numbers), so the rest of the rules is
    checked here."""
    if (intrinsic_problem(located.intrinsic) is not None
            or rigid_problem(located.extrinsic, 'extrinsic') is not None
            or not VALID_CATEGORY_IDS.issuperset(located.categories)):
        raise _Rejected
    extrinsic = np.array(located.extrinsic, dtype=np.float64)
    categories = np.array(located.categories, dtype=np.int64)
    if not located.categories:
        return OpenLaneGTRecord(located.file_path, extrinsic, np.zeros((3, 0)),
                                np.zeros(0, dtype=np.int64), np.zeros(0), categories)
    visibility, points = decode_lanes(located.buffers, located.visibility_rows,
                                      located.xyz_rows, fallbacks)
    return OpenLaneGTRecord(located.file_path, extrinsic, points,
                            np.array(visibility.counts, dtype=np.int64), visibility.values,
                            categories)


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
    fallbacks: List[str] = []
    try:
        try:
            located = _locate_by_scan(data)
        except ScanDeclined:
            located = _locate_by_msgspec(data)
            fallbacks.append('gt_scanner_declined')
        record = _decode(located, fallbacks)
    except _Rejected:
        annotation = validate_openlane_annotation(decode_openlane_json(data, source), source)
        record, fallbacks = _validated_record(annotation), ['gt_validating_path']
    for name in fallbacks:  # only files that are read count a fallback
        record_fallback(name)
    return record
