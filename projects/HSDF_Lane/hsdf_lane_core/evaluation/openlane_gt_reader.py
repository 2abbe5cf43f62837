# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read the parts of an OpenLane GT JSON that the evaluation uses (one decoder).

The evaluation needs, per lane, ``category`` and the ``xyz`` columns whose ``visibility`` is
> 0 (the kit drops every other point first), plus ``file_path`` and ``extrinsic``. An
OpenLane file is ~280 KB of numbers of which the evaluation needs about a tenth (``uv`` is
unused and ~75 % of the ``xyz`` points are invisible), and a JSON decoder spends most of its
time making Python floats of them. So:

1. ``msgspec`` decodes the file into a typed skeleton and **validates all of it**: the JSON
   syntax of every value, ``file_path`` a string, ``extrinsic`` 4 x 4 numbers, ``category``
   an integer; ``xyz`` and ``visibility`` are kept as raw bytes (:class:`msgspec.Raw`) and
   ``uv`` is skipped, so no float is made for them.
2. ``visibility`` rows written as ``0.0`` / ``1.0`` (the OpenLane files) are read straight
   from the bytes; other rows are decoded as numbers by ``msgspec`` (a counted fallback).
3. ``xyz`` must be three rows of plain numbers (checked on the bytes: no string, literal or
   nested array, each row holding ``len(visibility)`` numbers); of every row only the
   numbers up to the lane's last visible point are decoded, by ``orjson`` (both libraries
   round like ``json``: checked bit for bit on 3e5 tokens, halfway cases included).

Anything else raises :class:`OpenLaneInputError` naming the file and the field; nothing falls
back to another decoder. The one slower branch, non-binary visibility, is counted by
:mod:`.fast_path` (``docs/evaluation.md``, "Fast-path report").

Measured per OpenLane-sized frame (290 KB, 4-6 lanes, 2-core machine): 0.25 ms with steps
1-3; ``json.loads`` of the file alone takes 1.8 ms, and a typed ``msgspec`` decode of every
``xyz`` / ``visibility`` value 0.54 ms plus 0.54 ms to make NumPy arrays of them, which is
why the numbers are not all decoded (``tools/benchmarks/benchmark_openlane_eval.py``).
"""
import struct
from typing import List, NamedTuple, Tuple

import msgspec
import numpy as np
import orjson

from .fast_path import record_fallback
from .openlane_protocol import OpenLaneInputError

_Row4 = Tuple[float, float, float, float]
_ROW_DECODER = msgspec.json.Decoder(List[float])
_DIGIT_ONE = ord('1')
_CELL_TAIL = np.frombuffer(b'.0,', dtype=np.uint8)
_WHITESPACE = b' \t\n\r'


class _Lane(msgspec.Struct):
    category: int
    xyz: msgspec.Raw
    visibility: msgspec.Raw


class _Skeleton(msgspec.Struct):
    file_path: str
    extrinsic: Tuple[_Row4, _Row4, _Row4, _Row4]
    lane_lines: List[_Lane]


_SKELETON_DECODER = msgspec.json.Decoder(_Skeleton)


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


class _Visibility(NamedTuple):
    """Visibility of one lane: its number of points, one past its last visible point (0 if
    none) and the (stop,) float64 values of its first ``stop`` points."""

    size: int
    stop: int
    values: np.ndarray


def _read_visibility(raw: bytes, where: str) -> _Visibility:
    """One ``visibility`` row; rows of ``0.0`` / ``1.0`` (any layout) are read from the bytes:
    without whitespace every cell is ``d.0,`` with d in {0, 1} (``'0' | 1 == '1'``)."""
    if raw[:1] != b'[':  # valid JSON (msgspec checked it), so it also ends with ']'
        raise OpenLaneInputError(f'{where}.visibility must be an array of numbers')
    content = raw[1:-1].translate(None, _WHITESPACE)
    if not content:
        return _Visibility(0, 0, np.zeros(0))
    cells = np.frombuffer(content + b',', dtype=np.uint8)
    if cells.shape[0] % 4 == 0:
        cells = cells.reshape(-1, 4)
        if (cells[:, 1:] == _CELL_TAIL).all() and ((cells[:, 0] | 1) == _DIGIT_ONE).all():
            stop = content.rfind(b'1') // 4 + 1 if b'1' in content else 0
            return _Visibility(cells.shape[0], stop,
                               (cells[:stop, 0] == _DIGIT_ONE).astype(np.float64))
    try:
        values = np.array(_ROW_DECODER.decode(raw), dtype=np.float64)
    except msgspec.DecodeError as err:
        raise OpenLaneInputError(f'{where}.visibility: {err}') from None
    record_fallback('gt_visibility_not_binary')
    visible = np.flatnonzero(values > 0)
    stop = int(visible[-1]) + 1 if visible.shape[0] else 0
    return _Visibility(values.shape[0], stop, values[:stop])


def _xyz_rows(raw: bytes, size: int, where: str) -> List[Tuple[int, int]]:
    """Byte spans (after '[', at ']') of the three rows of an ``xyz`` value.

    ``raw`` is valid JSON (``msgspec`` checked it). Without quotes, ``u`` or ``l`` it holds no
    string, object or literal (true/false/null), so it is arrays of numbers; with four '['
    and the layout below it is exactly three rows of them.
    """
    if b'"' in raw or b'u' in raw or b'l' in raw or raw.count(b'[') != 4 or raw[:1] != b'[':
        raise OpenLaneInputError(f'{where}.xyz must be [3, n] plain numbers')
    spans, pos = [], 1
    for _ in range(3):
        start = raw.index(b'[', pos)
        close = raw.index(b']', start)
        spans.append((start + 1, close))
        pos = close + 1
    if raw[pos:-1].strip(_WHITESPACE):
        raise OpenLaneInputError(f'{where}.xyz must be [3, n] plain numbers')
    for start, close in spans:
        row = raw[start:close]
        numbers = row.count(b',') + 1 if row.strip(_WHITESPACE) else 0
        if numbers != size:
            raise OpenLaneInputError(f'{where}.xyz must be [3, n] with n = len(visibility) = '
                                     f'{size}, got a row of {numbers} numbers')
    return spans


def _prefix_end(raw: bytes, span: Tuple[int, int], count: int, size: int) -> int:
    """End of a byte prefix of a row that likely holds its first ``count`` of ``size``
    numbers (a guess from the mean token width, cut at a comma so no token is split)."""
    start, close = span
    if count == 0 or count >= size:
        return start if count == 0 else close
    guess = start + (close - start) * count // size * 17 // 16 + 32
    comma = raw.find(b',', guess, close) if guess < close else -1
    return comma if comma >= 0 else close


def _decode_prefixes(pieces: List[bytes], stops: List[int]) -> List[list]:
    """The number lists of the byte pieces (``orjson``); a piece cut too short is redone."""
    try:
        rows = orjson.loads(b'[[' + b'],['.join(pieces) + b']]')
    except orjson.JSONDecodeError as err:  # e.g. a number out of the double range
        raise OpenLaneInputError(f'xyz: {err}') from None
    if any(len(row) < stop for row, stop in zip(rows, stops)):
        record_fallback('gt_prefix_guess_short')
        return None
    return rows


def _visible_xyz(raws: List[bytes], visibility: List[_Visibility], where: str) -> np.ndarray:
    """(3, N) points with visibility > 0 of all lanes, lane after lane (x rows of all lanes
    first, then y, then z, so that one conversion gives the array)."""
    spans = [_xyz_rows(raw, vis.size, f'{where}[{idx}]')
             for idx, (raw, vis) in enumerate(zip(raws, visibility))]
    stops = [vis.stop for vis in visibility for _ in range(3)]
    pieces = [raw[start:_prefix_end(raw, (start, close), vis.stop, vis.size)]
              for raw, vis, lane_spans in zip(raws, visibility, spans)
              for start, close in lane_spans]
    rows = _decode_prefixes(pieces, stops)
    if rows is None:  # decode whole rows
        rows = _decode_prefixes([raw[start:close] for raw, lane_spans in zip(raws, spans)
                                 for start, close in lane_spans], stops)
    flat: List[float] = []
    for axis in range(3):
        for lane, vis in enumerate(visibility):
            flat += rows[3 * lane + axis][:vis.stop]
    # struct packs Python numbers into doubles faster than np.array / array.array.
    points = np.frombuffer(struct.pack(f'{len(flat)}d', *flat)).reshape(3, -1)
    mask = np.concatenate([vis.values for vis in visibility]) > 0
    return points if mask.all() else points[:, mask]


def read_openlane_gt(data: bytes, source: str) -> OpenLaneGTRecord:
    """Decode and validate one OpenLane GT JSON (bytes of the file) into its visible lanes.

    Args:
        data (bytes): the file content.
        source (str): file name used in error messages.

    Returns:
        OpenLaneGTRecord: ``file_path``, ``extrinsic`` and the visible points of all lanes.

    Raises:
        OpenLaneInputError: malformed JSON, missing fields, wrong types or shapes, naming
            ``source`` and the field (e.g. ``$.lane_lines[2].category``).
    """
    try:
        skeleton = _SKELETON_DECODER.decode(data)
    except msgspec.DecodeError as err:
        raise OpenLaneInputError(f'{source}: {err}') from None
    lanes = skeleton.lane_lines
    extrinsic = np.array(skeleton.extrinsic, dtype=np.float64)
    try:
        categories = np.array([lane.category for lane in lanes], dtype=np.int64)
    except OverflowError:
        raise OpenLaneInputError(f'{source}: a lane_lines category is out of range') from None
    if not lanes:
        return OpenLaneGTRecord(skeleton.file_path, extrinsic, np.zeros((3, 0)),
                                np.zeros(0, dtype=np.int64), np.zeros(0), categories)
    where = f'{source}: lane_lines'
    visibility = [_read_visibility(bytes(lane.visibility), f'{where}[{idx}]')
                  for idx, lane in enumerate(lanes)]
    xyz = _visible_xyz([bytes(lane.xyz) for lane in lanes], visibility, where)
    values = np.concatenate([vis.values for vis in visibility])
    counts = np.array([np.count_nonzero(vis.values > 0) for vis in visibility], dtype=np.int64)
    return OpenLaneGTRecord(skeleton.file_path, extrinsic, xyz, counts, values[values > 0],
                            categories)
