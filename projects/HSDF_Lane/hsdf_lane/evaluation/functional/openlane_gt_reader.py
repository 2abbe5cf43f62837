# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read the parts of an OpenLane GT JSON that the evaluation uses.

The evaluation needs, per lane, ``category`` and the ``xyz`` columns whose ``visibility`` is
> 0 (the kit drops every other point first), plus ``file_path`` and ``extrinsic``. Two
decoders return the same arrays bit for bit:

* ``'stdlib'``: ``json.loads`` of the whole file, then the selection. It parses, and so
  validates, every value.
* ``'fast'`` (default): an OpenLane file is ~280 KB of numbers of which the evaluation needs
  about a tenth (``uv`` is unused and ~75 % of the ``xyz`` points are invisible), and any
  JSON decoder spends most of its time making Python floats. So the ``xyz`` / ``uv`` /
  ``visibility`` arrays are located with byte searches and cut out; the small remainder is
  decoded and type-checked by ``msgspec``; visibility rows written as ``1.0`` / ``0.0`` are
  read straight from the bytes (others by ``msgspec``); and of every ``xyz`` row only the
  tokens up to the last visible point are decoded, by ``orjson``, which parses plain number
  lists ~20 % faster than ``msgspec`` (both round floats correctly, like ``json``: checked
  bit for bit on 3e5 tokens, halfway cases included). The bracket and comma layout of every
  array is checked, and anything unusual (escapes, nested values, a row shorter than its
  visibility, a value that is not a number ...) falls back to ``'stdlib'``, so errors are
  those of the validating path. Not parsed: the ``uv`` numbers and the ``xyz`` tokens after
  the last visible point of a row, so a row longer than its visibility is only caught there
  when its last point is visible (use ``'stdlib'`` to validate everything).

Measured per OpenLane-sized frame (290 KB, 4-6 lanes, 2-core machine): ``'fast'`` 0.25 ms
(0.08 ms of it in ``orjson``, for ~4.6k numbers); a ``msgspec`` decode into a typed struct of
every ``xyz`` / ``visibility`` value 0.54 ms, plus 0.54 ms to make NumPy arrays of them;
``json.loads`` alone 1.8 ms.
"""
import json
import re
import struct
from typing import Dict, List, NamedTuple, Optional, Tuple

import msgspec
import orjson
import numpy as np

from .openlane_protocol import OpenLaneInputError

JSON_DECODERS = ('fast', 'stdlib')
_ARRAY_DEPTH = {b'xyz': 2, b'visibility': 1, b'uv': 2}
_PLACEHOLDER = '\u0000'
_ARRAY_KEY = re.compile(rb'"(xyz|visibility|uv)"[ \t\n\r]*:[ \t\n\r]*\[')
_FIRST_ROW = re.compile(rb'[ \t\n\r]*[\[\]]')
_AFTER_ROW = re.compile(rb'[ \t\n\r]*(?:\]|,[ \t\n\r]*\[)')
_ROW_DECODER = msgspec.json.Decoder(List[float])
_OPEN_BRACKET = ord('[')
_DIGIT_ONE = ord('1')
_TEMPLATES: Dict[bytes, Tuple[np.ndarray, np.ndarray]] = {}


class _Lane(msgspec.Struct):
    category: int
    xyz: str
    visibility: str


class _Skeleton(msgspec.Struct):
    file_path: str
    extrinsic: Tuple[Tuple[float, float, float, float], Tuple[float, float, float, float],
                     Tuple[float, float, float, float], Tuple[float, float, float, float]]
    lane_lines: List[_Lane]


_SKELETON_DECODER = msgspec.json.Decoder(_Skeleton)


class _NotFastPath(Exception):
    """The file holds something the fast decoder does not handle; use ``json``."""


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


def _array_rows(data: bytes, start: int, depth: int) -> Tuple[List[Tuple[int, int]], int]:
    """Rows ``(open, close)`` of the number array opening at ``start`` and its end offset."""
    if depth == 1:
        close = data.find(b']', start + 1)
        if close < 0:
            raise _NotFastPath('unterminated array')
        return [(start, close)], close + 1
    if data[start + 1] == _OPEN_BRACKET:  # json.dumps layouts, checked without regular expressions
        pos = start + 1
    else:
        token = _FIRST_ROW.match(data, start + 1)
        if token is None:
            raise _NotFastPath('unexpected array layout')
        pos = token.end() - 1
    rows = []
    while data[pos] == _OPEN_BRACKET:
        close = data.find(b']', pos + 1)
        if close < 0:
            raise _NotFastPath('unterminated array')
        rows.append((pos, close))
        after = data[close + 1:close + 4]
        if after[:2] == b',[':
            pos = close + 2
        elif after == b', [':
            pos = close + 3
        else:
            token = _AFTER_ROW.match(data, close + 1)
            if token is None:
                raise _NotFastPath('unexpected array layout')
            pos = token.end() - 1
    return rows, pos + 1


def _locate_arrays(data: bytes) -> Tuple[bytes, List[List[Tuple[int, int]]]]:
    """The file with every lane array replaced by a placeholder string, and the arrays' rows.

    A key's opening quote cannot be escaped, and a quote inside a string must be, so a match
    of ``"xyz": [`` preceded by a backslash is the only way to match inside a string: such
    files take the ``json`` path. Everything outside the arrays is left to ``msgspec``.
    """
    pieces, arrays = [], []
    copied = pos = 0
    while True:
        key = _ARRAY_KEY.search(data, pos)
        if key is None:
            break
        if data[key.start() - 1:key.start()] == b'\\':
            raise _NotFastPath('escaped quote before a lane array key')
        rows, pos = _array_rows(data, key.end() - 1, _ARRAY_DEPTH[key.group(1)])
        pieces += [data[copied:key.end() - 1], b'"\\u0000%d"' % len(arrays)]
        arrays.append(rows)
        copied = pos
    pieces.append(data[copied:])
    return b''.join(pieces), arrays


def _placeholder_index(value: str) -> int:
    if not value.startswith(_PLACEHOLDER):
        raise _NotFastPath('lane value is not a number array')
    return int(value[1:])


def _visibility_template(separator: bytes, length: int) -> Tuple[np.ndarray, np.ndarray]:
    """``(mask, template)`` of ``length`` bytes: ``cells | mask == template`` holds exactly for
    cells ``0.0`` / ``1.0`` followed by ``separator`` (``'0' | 1 == '1'``)."""
    cached = _TEMPLATES.get(separator)
    if cached is None or cached[0].shape[0] < length:
        cells = max(length // (3 + len(separator)), 4096) * 2
        mask = np.frombuffer(b'\x01' + b'\x00' * (2 + len(separator)), dtype=np.uint8)
        template = np.frombuffer(b'1.0' + separator, dtype=np.uint8)
        cached = _TEMPLATES[separator] = (np.tile(mask, cells), np.tile(template, cells))
    return cached[0][:length], cached[1][:length]


class _Visibility(NamedTuple):
    """Visibility of the lanes of a frame: per lane its number of points, the index of its
    first and one past its last visible point (0, 0 if none) and its number of visible
    points; the (N,) values of all points, or for rows of ``0.0`` / ``1.0`` (``values`` None)
    their (N,) digit bytes."""

    sizes: List[int]
    first: List[int]
    stop: List[int]
    counts: List[int]
    values: Optional[np.ndarray]
    digits: Optional[np.ndarray]

    def all_values(self) -> np.ndarray:
        """(N,) float64 visibility of all points."""
        if self.values is not None:
            return self.values
        return (self.digits == _DIGIT_ONE).astype(np.float64)


def _visible_ranges(values: np.ndarray, sizes: List[int]) -> Tuple[List[int], ...]:
    lane_start = np.cumsum(sizes) - sizes
    selected = np.flatnonzero(values > 0)
    lanes = np.repeat(np.arange(len(sizes)), sizes)[selected]
    counts = np.bincount(lanes, minlength=len(sizes))
    ends = np.cumsum(counts)
    if selected.shape[0] == 0:
        return [0] * len(sizes), [0] * len(sizes), counts.tolist()
    first = np.where(counts > 0,
                     selected[np.minimum(ends - counts, selected.shape[0] - 1)] - lane_start, 0)
    stop = np.where(counts > 0, selected[np.maximum(ends - 1, 0)] - lane_start + 1, 0)
    return first.tolist(), stop.tolist(), counts.tolist()


def _read_visibility(data: bytes, rows: List[Tuple[int, int]]) -> _Visibility:
    """Read the visibility rows of all lanes.

    Rows written as ``0.0`` / ``1.0`` (the OpenLane files) are read from the bytes: all rows
    are joined with their separator (``,`` or ``, ``) and must match ``d.0`` plus the
    separator cell by cell with d in {0, 1}; the visible range of a row is then found with
    byte searches for ``1``. Other rows are decoded by ``msgspec``.
    """
    contents = [data[start + 1:close] for start, close in rows]
    separator = b', ' if any(row[3:5] == b', ' for row in contents) else b','
    stride = 3 + len(separator)
    lengths = [len(row) + len(separator) if row else 0 for row in contents]
    if all(length % stride == 0 for length in lengths):
        cells = np.frombuffer(separator.join([row for row in contents if row]) + separator,
                              dtype=np.uint8)
        mask, template = _visibility_template(separator, cells.shape[0])
        if np.array_equal(cells | mask, template):  # 'd.0' + separator with d '0' or '1'
            first = [row.find(b'1') // stride if row else 0 for row in contents]
            stop = [(row.rfind(b'1') // stride + 1) if row else 0 for row in contents]
            counts = [row.count(b'1') for row in contents]
            first = [start if count else 0 for start, count in zip(first, counts)]
            stop = [end if count else 0 for end, count in zip(stop, counts)]
            return _Visibility([length // stride for length in lengths], first, stop, counts, None,
                               cells[::stride])
    try:
        decoded = [_ROW_DECODER.decode(data[start:close + 1]) for start, close in rows]
    except msgspec.DecodeError as err:
        raise _NotFastPath(str(err)) from None
    values = np.array([value for row in decoded for value in row])
    sizes = [len(row) for row in decoded]
    return _Visibility(sizes, *_visible_ranges(values, sizes), values, None)


def _prefix_end(data: bytes, row: Tuple[int, int], count: int, size: int) -> int:
    """End of a byte prefix of ``row`` that likely holds its first ``count`` of ``size``
    numbers (a guess from the mean token width, cut at a comma so no token is split)."""
    start, close = row[0] + 1, row[1]
    if count == 0 or count >= size:
        return start if count == 0 else close
    guess = start + (close - start) * count // size * 17 // 16 + 32
    comma = data.find(b',', guess, close) if guess < close else -1
    return comma if comma >= 0 else close


def _decode_rows(data: bytes, spans: List[Tuple[int, int]]) -> List[list]:
    """The number lists in the byte spans, decoded by ``orjson`` (untyped: whatever is not a
    number fails later, when the values are packed into doubles)."""
    try:
        return orjson.loads(b'[[' + b'],['.join([data[a:b] for a, b in spans]) + b']]')
    except orjson.JSONDecodeError as err:
        raise _NotFastPath(str(err)) from None


def _xyz_prefixes(data: bytes, xyz_rows: List[List[Tuple[int, int]]], wanted: List[int],
                  sizes: List[int]) -> List[List[float]]:
    """Per lane and row (lane-major), at least the first ``wanted[lane]`` numbers; a row
    decoded to its end must hold exactly ``sizes[lane]`` numbers."""
    rows, spans = [], []
    for lane_idx, (lane_rows, count, size) in enumerate(zip(xyz_rows, wanted, sizes)):
        if len(lane_rows) != 3:
            raise _NotFastPath(f'lane {lane_idx}: xyz does not have 3 rows')
        for row in lane_rows:
            rows.append((row[1], count, size))
            spans.append((row[0] + 1, _prefix_end(data, row, count, size)))
    prefixes = _decode_rows(data, spans)
    for row_idx, ((close, count, size), (start, stop)) in enumerate(zip(rows, spans)):
        if stop != close and len(prefixes[row_idx]) < count:  # a short guess: decode it all
            stop = close
            prefixes[row_idx] = _decode_rows(data, [(start, close)])[0]
        if stop == close and len(prefixes[row_idx]) != size:
            raise _NotFastPath('an xyz row does not have len(visibility) numbers')
    return prefixes


def _read_visible_xyz(data: bytes, xyz_rows: List[List[Tuple[int, int]]],
                      visibility: _Visibility) -> np.ndarray:
    """(3, N) points with visibility > 0 of all lanes, lane after lane.

    Of each row only the numbers up to the lane's last visible point are decoded. When the
    visible points of every lane are consecutive (OpenLane's case) they are sliced from the
    decoded lists, x rows of all lanes first, then y, then z, so that one conversion gives
    the (3, N) array.
    """
    prefixes = _xyz_prefixes(data, xyz_rows, visibility.stop, visibility.sizes)
    ranges = list(zip(visibility.first, visibility.stop))
    if all(end - start == count for (start, end), count in zip(ranges, visibility.counts)):
        flat: List[float] = []
        for axis in range(3):
            for lane, (start, end) in enumerate(ranges):
                flat += prefixes[3 * lane + axis][start:end]
        # struct packs Python numbers into doubles faster than np.array / array.array (and,
        # like np.array, takes true / false as 1 / 0 and rejects anything else).
        return np.frombuffer(struct.pack(f'{len(flat)}d', *flat)).reshape(3, -1)
    parts, lane_start, values = [np.zeros((3, 0))], 0, visibility.all_values()
    for lane, (size, end) in enumerate(zip(visibility.sizes, visibility.stop)):
        block = np.array([prefixes[3 * lane + axis][:end] for axis in range(3)],
                         dtype=np.float64).reshape(3, end)
        parts.append(block[:, np.flatnonzero(values[lane_start:lane_start + end] > 0)])
        lane_start += size
    return np.concatenate(parts, axis=1)


def _decode_fast(data: bytes) -> OpenLaneGTRecord:
    skeleton_bytes, arrays = _locate_arrays(data)
    try:
        skeleton = _SKELETON_DECODER.decode(skeleton_bytes)
    except msgspec.DecodeError as err:
        raise _NotFastPath(str(err)) from None
    lanes = skeleton.lane_lines
    extrinsic = np.array(skeleton.extrinsic)
    categories = np.array([lane.category for lane in lanes], dtype=np.int64)
    if not lanes:
        return OpenLaneGTRecord(skeleton.file_path, extrinsic, np.zeros((3, 0)),
                                np.zeros(0, dtype=np.int64), np.zeros(0), categories)
    visibility = _read_visibility(
        data, [arrays[_placeholder_index(lane.visibility)][0] for lane in lanes])
    xyz = _read_visible_xyz(data, [arrays[_placeholder_index(lane.xyz)] for lane in lanes],
                            visibility)
    if visibility.values is None:  # rows of 0.0 / 1.0: every kept point has visibility 1
        visible_values = np.ones(xyz.shape[1])
    else:
        visible_values = visibility.values[visibility.values > 0]
    return OpenLaneGTRecord(skeleton.file_path, extrinsic, xyz,
                            np.array(visibility.counts, dtype=np.int64), visible_values, categories)


def _decode_stdlib(data: bytes, source: str) -> OpenLaneGTRecord:
    try:
        content = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise OpenLaneInputError(f'{source}: malformed JSON: {err}') from None
    lanes = content.get('lane_lines') if isinstance(content, dict) else None
    if not isinstance(lanes, list):
        raise OpenLaneInputError(f'{source}: missing or non-list field "lane_lines"')
    file_path = content.get('file_path')
    if not isinstance(file_path, str):
        raise OpenLaneInputError(f'{source}: missing or non-string field "file_path"')
    try:
        extrinsic = np.asarray(content['extrinsic'], dtype=np.float64)
    except KeyError:
        raise OpenLaneInputError(f'{source}: missing field "extrinsic"') from None
    except (TypeError, ValueError) as err:
        raise OpenLaneInputError(f'{source}: "extrinsic" is not a number array: {err}') from None
    if extrinsic.shape != (4, 4):
        raise OpenLaneInputError(f'{source}: "extrinsic" must be 4 x 4, got {extrinsic.shape}')
    xyz, visibility, categories = [np.zeros((3, 0))], [np.zeros(0)], []
    for idx, lane in enumerate(lanes):
        if not isinstance(lane, dict):
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] is not an object')
        try:
            vis = np.asarray(lane['visibility'], dtype=np.float64)
            points = np.asarray(lane['xyz'], dtype=np.float64)
        except KeyError as err:
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] has no field {err}') from None
        except (TypeError, ValueError, OverflowError) as err:
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] xyz/visibility is not a '
                                     f'number array: {err}') from None
        if vis.ndim != 1 or points.shape != (3, vis.shape[0]):
            raise OpenLaneInputError(
                f'{source}: lane_lines[{idx}] xyz must be [3, n] with n = len(visibility) = '
                f'{vis.shape[0] if vis.ndim == 1 else vis.shape}, got shape {points.shape}')
        category = lane.get('category')
        if not isinstance(category, int) or isinstance(category, bool):
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] "category" must be an '
                                     f'integer, got {category!r}')
        selection = vis > 0
        xyz.append(points[:, selection])
        visibility.append(vis[selection])
        categories.append(category)
    counts = np.array([vis.shape[0] for vis in visibility[1:]], dtype=np.int64)
    return OpenLaneGTRecord(file_path, extrinsic, np.concatenate(xyz, axis=1), counts,
                            np.concatenate(visibility), np.array(categories, dtype=np.int64))


def read_openlane_gt(data: bytes, source: str, decoder: str = 'fast') -> OpenLaneGTRecord:
    """Decode one OpenLane GT JSON (bytes of the file) into its visible lanes.

    Args:
        data (bytes): the file content.
        source (str): file name used in error messages.
        decoder (str): ``'fast'`` (default) or ``'stdlib'``, see the module docstring.

    Returns:
        OpenLaneGTRecord: ``file_path``, ``extrinsic`` and the visible points of all lanes.

    Raises:
        OpenLaneInputError: malformed JSON, missing fields or wrong shapes, naming ``source``.
    """
    if decoder not in JSON_DECODERS:
        raise ValueError(f'decoder must be one of {JSON_DECODERS}, got {decoder!r}')
    if decoder == 'fast':
        try:
            return _decode_fast(data)
        except (_NotFastPath, ValueError, TypeError, IndexError, OverflowError, struct.error):
            pass
    return _decode_stdlib(data, source)
