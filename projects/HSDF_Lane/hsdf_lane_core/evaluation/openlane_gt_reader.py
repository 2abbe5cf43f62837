# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read the parts of an OpenLane GT JSON that the evaluation uses (one decoder).

The evaluation needs, per lane, ``category`` and the ``xyz`` columns whose ``visibility`` is
> 0 (the kit drops every other point first), plus ``file_path`` and ``extrinsic``. An
OpenLane file is ~280 KB of numbers of which the evaluation needs about a tenth (``uv`` is
unused and ~75 % of the ``xyz`` points are invisible), and a JSON decoder spends most of its
time making Python floats of them. So the file is read in two steps:

1. **Locate** the ``xyz`` rows and the ``visibility`` row of every lane and decode the rest
   (the skeleton: ``file_path`` a string, ``extrinsic`` 4 x 4 numbers, ``category`` an
   integer) with a typed ``msgspec`` decoder. The arrays are found by byte searches
   (:mod:`.openlane_gt_scan`); a file the byte locator declines (escapes before a lane-array
   key, an unexpected layout, a lane value that is not an array) is located by ``msgspec``
   itself, which validates the JSON syntax of the whole file (``xyz`` / ``visibility`` kept
   as raw bytes, ``uv`` skipped), and a fallback is counted (:mod:`.fast_path`).
2. **Decode** the numbers, the same code for both locators: ``visibility`` rows written as
   ``0.0`` / ``1.0`` (the OpenLane files) are read straight from the bytes (other rows are
   decoded by ``msgspec``, a counted fallback); of every ``xyz`` row only the numbers up to
   the lane's last visible point are decoded, by ``orjson`` (both libraries round like
   ``json``: checked bit for bit on 3e5 tokens, halfway cases included).

Errors raise :class:`OpenLaneInputError` naming the file and the field; invalid files never
count a fallback. Not parsed by the byte locator: the ``uv`` numbers and the ``xyz`` tokens
after the last visible point of a row, so a row longer than its visibility is only caught
there when its last point is visible (the ``msgspec`` locator checks every row).
"""
import struct
from typing import List, NamedTuple, Optional, Tuple

import msgspec
import numpy as np
import orjson

from .fast_path import record_fallback
from .openlane_gt_scan import ScanDeclined, Span, locate_arrays, placeholder_index
from .openlane_protocol import OpenLaneInputError

_Row4 = Tuple[float, float, float, float]
_ROW_DECODER = msgspec.json.Decoder(List[float])
_DIGIT_ONE = ord('1')
_TEMPLATES = [np.zeros(0, dtype=np.uint8)] * 2
_WHITESPACE = b' \t\n\r'


class _ScannedLane(msgspec.Struct):
    category: int
    xyz: str
    visibility: str


class _ScannedSkeleton(msgspec.Struct):
    file_path: str
    extrinsic: Tuple[_Row4, _Row4, _Row4, _Row4]
    lane_lines: List[_ScannedLane]


class _RawLane(msgspec.Struct):
    category: int
    xyz: msgspec.Raw
    visibility: msgspec.Raw


class _RawSkeleton(msgspec.Struct):
    file_path: str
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
    extrinsic: tuple
    categories: List[int]
    buffers: List[bytes]
    xyz_rows: List[List[Span]]
    visibility_rows: List[Span]
    checked_rows: bool  # the row lengths were checked while locating


class _Visibility(NamedTuple):
    """Per lane: number of points, index of its first visible point and one past its last
    (0, 0 if none) and number of visible points; ``mask`` (sum(stop - first),) bool over the
    points first..stop of every lane (None when they are all visible, OpenLane's usual case)
    and ``values`` (N,) float64, the visibility of the visible points."""

    sizes: List[int]
    firsts: List[int]
    stops: List[int]
    counts: List[int]
    mask: Optional[np.ndarray]
    values: np.ndarray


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
    return _Located(skeleton.file_path, skeleton.extrinsic, [lane.category for lane in lanes],
                    [data] * len(lanes), xyz_rows, [rows[0] for rows in visibility_rows], False)


def _raw_xyz_rows(raw: bytes, where: str) -> List[Span]:
    """Spans of the three rows of a raw ``xyz`` value (valid JSON: ``msgspec`` checked it).

    Without quotes, ``u`` or ``l`` it holds no string, object or literal (true/false/null),
    so it is arrays of numbers; with four '[' and this layout, exactly three rows of them.
    """
    if b'"' in raw or b'u' in raw or b'l' in raw or raw.count(b'[') != 4 or raw[:1] != b'[':
        raise OpenLaneInputError(f'{where}.xyz must be [3, n] plain numbers')
    spans, pos = [], 1
    for _ in range(3):
        start = raw.index(b'[', pos) + 1
        pos = raw.index(b']', start)
        spans.append((start, pos))
        pos += 1
    if raw[pos:-1].strip(_WHITESPACE):
        raise OpenLaneInputError(f'{where}.xyz must be [3, n] plain numbers')
    return spans


def _locate_by_msgspec(data: bytes, source: str) -> _Located:
    try:
        skeleton = _RAW_DECODER.decode(data)
    except msgspec.DecodeError as err:
        raise OpenLaneInputError(f'{source}: {err}') from None
    buffers, xyz_rows, visibility_rows = [], [], []
    for idx, lane in enumerate(skeleton.lane_lines):
        where = f'{source}: lane_lines[{idx}]'
        xyz, visibility = bytes(lane.xyz), bytes(lane.visibility)
        if visibility[:1] != b'[':  # valid JSON, so it also ends with ']'
            raise OpenLaneInputError(f'{where}.visibility must be an array of numbers')
        # One buffer per lane: xyz, then the visibility row after it.
        buffers.append(xyz + visibility)
        xyz_rows.append(_raw_xyz_rows(xyz, where))
        visibility_rows.append((len(xyz) + 1, len(xyz) + len(visibility) - 1))
    return _Located(skeleton.file_path, skeleton.extrinsic,
                    [lane.category for lane in skeleton.lane_lines], buffers, xyz_rows,
                    visibility_rows, True)


def _general_visibility(located: _Located, source: str) -> _Visibility:
    """Visibility rows that are not all ``0.0`` / ``1.0``, decoded as numbers."""
    sizes, firsts, stops, masks, values = [], [], [], [], []
    for idx, (buffer, (start, close)) in enumerate(zip(located.buffers,
                                                       located.visibility_rows)):
        try:
            row = np.array(_ROW_DECODER.decode(buffer[start - 1:close + 1]), dtype=np.float64)
        except msgspec.DecodeError as err:
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}].visibility: {err}') from None
        visible = np.flatnonzero(row > 0)
        first, stop = (int(visible[0]), int(visible[-1]) + 1) if visible.shape[0] else (0, 0)
        sizes.append(row.shape[0])
        firsts.append(first)
        stops.append(stop)
        masks.append(row[first:stop] > 0)
        values.append(row[visible])
    record_fallback('gt_visibility_not_binary')
    return _Visibility(sizes, firsts, stops, [int(mask.sum()) for mask in masks],
                       np.concatenate(masks), np.concatenate(values))


def _cell_template(length: int) -> Tuple[np.ndarray, np.ndarray]:
    """``(mask, template)`` of ``length`` bytes with ``cells | mask == template`` exactly for
    cells ``0.0,`` / ``1.0,`` (cached, grown on demand)."""
    if _TEMPLATES[0].shape[0] < length:
        cells = max(length // 4, 4096) * 2
        _TEMPLATES[:] = [np.tile(np.frombuffer(b'\x01\x00\x00\x00', dtype=np.uint8), cells),
                         np.tile(np.frombuffer(b'1.0,', dtype=np.uint8), cells)]
    return _TEMPLATES[0][:length], _TEMPLATES[1][:length]


def _read_visibility(located: _Located, source: str) -> _Visibility:
    """All visibility rows. Rows of ``0.0`` / ``1.0`` (any whitespace) are read from the
    bytes: without whitespace, joined by commas, every 4-byte cell is ``d.0,`` with d in
    {0, 1} (``'0' | 1 == '1'``), checked for all lanes at once; the visible range of a row
    is then found with byte searches for ``1``."""
    contents = [buffer[start:close].translate(None, _WHITESPACE)
                for buffer, (start, close) in zip(located.buffers, located.visibility_rows)]
    cells = np.frombuffer(b','.join([row for row in contents if row]) + b',', dtype=np.uint8)
    if cells.shape[0] % 4 or any((len(row) + 1) % 4 for row in contents if row):
        return _general_visibility(located, source)
    mask, template = _cell_template(cells.shape[0])
    if not np.array_equal(cells | mask, template):  # every cell '0.0,' or '1.0,'
        return _general_visibility(located, source)
    cells = cells.reshape(-1, 4)
    counts = [row.count(b'1') for row in contents]
    firsts = [row.find(b'1') // 4 if count else 0 for row, count in zip(contents, counts)]
    stops = [row.rfind(b'1') // 4 + 1 if count else 0 for row, count in zip(contents, counts)]
    sizes = [(len(row) + 1) // 4 if row else 0 for row in contents]
    mask = None
    if any(stop - first != count for first, stop, count in zip(firsts, stops, counts)):
        offsets = np.cumsum([0] + sizes[:-1]).tolist()
        mask = np.concatenate([cells[offset + first:offset + stop, 0] == _DIGIT_ONE
                               for offset, first, stop in zip(offsets, firsts, stops)])
    return _Visibility(sizes, firsts, stops, counts, mask, np.ones(sum(counts)))


def _prefix_end(buffer: bytes, span: Span, count: int, size: int) -> int:
    """End of a byte prefix of a row that likely holds its first ``count`` of ``size``
    numbers (a guess from the mean token width, cut at a comma so no token is split)."""
    start, close = span
    if count == 0 or count >= size:
        return start if count == 0 else close
    guess = start + (close - start) * count // size * 17 // 16 + 32
    comma = buffer.find(b',', guess, close) if guess < close else -1
    return comma if comma >= 0 else close


def _not_plain_numbers(row: bytes) -> bool:
    """Whether the bytes of a row hold a string, a true/false/null literal or an array."""
    return any(char in row for char in (b'"', b'u', b'l', b'['))


def _decode_rows(located: _Located, visibility: _Visibility, whole: bool,
                 source: str) -> Optional[List[list]]:
    """Per row (lane-major) at least its first ``stop`` numbers (``orjson``); None when a
    prefix guess fell short. A row decoded to its end must hold ``size`` numbers."""
    spans, ends = [], []
    for buffer, rows, stop, size in zip(located.buffers, located.xyz_rows, visibility.stops,
                                        visibility.sizes):
        for row in rows:
            end = row[1] if whole else _prefix_end(buffer, row, stop, size)
            spans.append(buffer[row[0]:end])
            ends.append((end == row[1], stop, size))
    joined = b'],['.join(spans)
    if b'"' in joined or b'u' in joined or b'l' in joined or \
            joined.count(b'[') != len(spans) - 1:  # a string, literal or nested array
        lane = next(idx // 3 for idx, span in enumerate(spans) if _not_plain_numbers(span))
        raise OpenLaneInputError(f'{source}: lane_lines[{lane}].xyz must be [3, n] plain numbers')
    try:
        decoded = orjson.loads(b'[[' + joined + b']]')
    except orjson.JSONDecodeError as err:
        raise OpenLaneInputError(f'{source}: lane_lines xyz: {err}') from None
    for idx, (row, (complete, stop, size)) in enumerate(zip(decoded, ends)):
        if complete and len(row) != size:
            raise OpenLaneInputError(
                f'{source}: lane_lines[{idx // 3}].xyz must be [3, n] with n = len(visibility) '
                f'= {size}, got a row of {len(row)} numbers')
        if len(row) < stop:
            return None
    return decoded


def _visible_xyz(located: _Located, visibility: _Visibility, source: str) -> np.ndarray:
    """(3, N) points with visibility > 0 of all lanes, lane after lane (x rows of all lanes
    first, then y, then z, so that one conversion gives the array)."""
    rows = _decode_rows(located, visibility, False, source)
    if rows is None:
        record_fallback('gt_prefix_guess_short')
        rows = _decode_rows(located, visibility, True, source)
    flat: List[float] = []
    ranges = list(zip(visibility.firsts, visibility.stops))
    for axis in range(3):
        for lane, (first, stop) in enumerate(ranges):
            flat += rows[3 * lane + axis][first:stop]
    # struct packs numbers into doubles faster than np.array / array.array (only numbers
    # are left: _decode_rows rejected strings, literals and arrays).
    points = np.frombuffer(struct.pack(f'{len(flat)}d', *flat)).reshape(3, -1)
    return points if visibility.mask is None else points[:, visibility.mask]


def _decode(located: _Located, source: str) -> OpenLaneGTRecord:
    """Step 2: the numbers of the located lanes."""
    extrinsic = np.array(located.extrinsic, dtype=np.float64)
    try:
        categories = np.array(located.categories, dtype=np.int64)
    except OverflowError:
        raise OpenLaneInputError(f'{source}: a lane_lines category is out of range') from None
    if not located.categories:
        return OpenLaneGTRecord(located.file_path, extrinsic, np.zeros((3, 0)),
                                np.zeros(0, dtype=np.int64), np.zeros(0), categories)
    visibility = _read_visibility(located, source)
    if located.checked_rows:
        for lane, (buffer, rows, size) in enumerate(zip(located.buffers, located.xyz_rows,
                                                        visibility.sizes)):
            for start, close in rows:
                numbers = buffer.count(b',', start, close) + 1 if close > start else 0
                if numbers != size:
                    raise OpenLaneInputError(
                        f'{source}: lane_lines[{lane}].xyz must be [3, n] with n = '
                        f'len(visibility) = {size}, got a row of {numbers} numbers')
    return OpenLaneGTRecord(located.file_path, extrinsic, _visible_xyz(located, visibility, source),
                            np.array(visibility.counts, dtype=np.int64), visibility.values,
                            categories)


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
        located = _locate_by_scan(data)
    except ScanDeclined:
        record = _decode(_locate_by_msgspec(data, source), source)
        record_fallback('gt_scanner_declined')  # only valid files get here
        return record
    return _decode(located, source)
