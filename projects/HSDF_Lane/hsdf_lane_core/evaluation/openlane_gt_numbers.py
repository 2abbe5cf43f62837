# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Decode the ``visibility`` and ``xyz`` rows that :mod:`.openlane_gt_reader` located, and
choose the number decoder of this process (also used by the GT locator and for predictions).

Two decoders give the same arrays bit for bit (``tests/test_evaluation/test_functional/``
``test_json_number_rows.py`` and ``test_openlane_gt_reader.py``, which runs with both):

* **compiled** (``_json_number_rows.c``, built by ``pip install -e .`` when a C compiler is
  there): reads the numbers straight from the file's bytes into float64 arrays, no Python
  object per number. Every visibility number is read; of every ``xyz`` row the numbers up to
  the lane's last visible point. A token converts to the float64 that ``json.loads`` + NumPy
  give (an exact fast path, else CPython's own conversion).
* **python** (always there): visibility rows written ``0.0`` / ``1.0`` are checked and read
  straight from the bytes, other rows decoded by ``msgspec`` (a counted fallback); of every
  ``xyz`` row a prefix guessed from the mean token width is decoded by ``orjson`` (a short
  guess is decoded again, counted).

The compiled one is used when it is importable, unless the environment variable
``HSDF_LANE_GT_DECODER=python`` (read at import) asks for the other (to compare them, or to
rule the compiled code out); ``docs/evaluation.md``, "The compiled number decoder", has the
measurements. Both check that every ``xyz`` row has as many numbers as the visibility row
(the numbers after the last visible point are counted by their commas, not decoded) and
count the
``gt_visibility_not_binary`` fallback for visibility rows that are not all 0 / 1 (the Python
decoder also for 0 / 1 written otherwise than ``0.0`` / ``1.0``, e.g. ``1``).
"""
import os
import struct
import warnings
from typing import List, NamedTuple, Optional, Sequence, Tuple

import msgspec
import numpy as np

#: The ``INTERFACE_VERSION`` of ``_json_number_rows.c`` this module is written for.
COMPILED_INTERFACE_VERSION = 1

try:
    from . import _json_number_rows
except ImportError:  # built without a C compiler: the pure-Python decoder only
    _json_number_rows = None
if _json_number_rows is not None and getattr(_json_number_rows, 'INTERFACE_VERSION',
                                             None) != COMPILED_INTERFACE_VERSION:
    warnings.warn(f'{_json_number_rows.__file__} was built from another version of '
                  '_json_number_rows.c (rebuild it: pip install -e .); the evaluation reads the '
                  'GT with the pure-Python decoder')
    _json_number_rows = None

#: ``(first byte after '[', index of ']')`` of a row in its buffer.
Span = Tuple[int, int]
DECODER_ENV = 'HSDF_LANE_GT_DECODER'
_ROW_DECODER = msgspec.json.Decoder(List[float])
_DIGIT_ONE = ord('1')
_TEMPLATES = [np.zeros(0, dtype=np.uint8)] * 2
#: JSON's whitespace bytes.
WHITESPACE = b' \t\n\r'
_POINT, _SPACE = ord('.'), ord(' ')


class RowsRejected(Exception):
    """The rows are not what the fast path decodes: the reader's validating path decides."""


class Visibility(NamedTuple):
    """Per lane (lists or int64 arrays): number of points, index of its first visible point
    and one past its last (0, 0 if none) and number of visible points; ``mask``
    (sum(stop - first),) bool over the points first..stop of every lane (None when they are
    all visible, OpenLane's usual case) and ``values`` (N,) float64, the visibility of the
    visible points."""

    sizes: Sequence[int]
    firsts: Sequence[int]
    stops: Sequence[int]
    counts: Sequence[int]
    mask: Optional[np.ndarray]
    values: np.ndarray


def _chosen_decoder() -> str:
    if _json_number_rows is not None and os.environ.get(DECODER_ENV, 'compiled') != 'python':
        return 'compiled'
    return 'python'


#: The decoder of this process, chosen once at import (tests switch it with ``use_decoder``).
_DECODER = [_chosen_decoder()]


def decoder_name() -> str:
    """``'compiled'`` or ``'python'``: the decoder that :func:`read_visibility`,
    :func:`visible_xyz` and the GT locator use in this process."""
    return _DECODER[0]


def use_decoder(name: str) -> str:
    """Switch this process to the decoder ``name`` (``'compiled'`` needs the built module);
    returns the one used before."""
    if name not in ('compiled', 'python') or (name == 'compiled' and _json_number_rows is None):
        raise ValueError(f'no {name!r} number decoder here (compiled built: '
                         f'{_json_number_rows is not None})')
    previous, _DECODER[0] = _DECODER[0], name
    return previous


def _one_buffer(buffers: Sequence[bytes]) -> Tuple[bytes, List[int]]:
    """One buffer holding every lane's buffer and each lane's offset in it (the byte
    locator's lanes all share the file; the msgspec locator gives one buffer per lane)."""
    if all(buffer is buffers[0] for buffer in buffers):
        return buffers[0], [0] * len(buffers)
    offsets = np.cumsum([0] + [len(buffer) for buffer in buffers[:-1]]).tolist()
    return b''.join(buffers), offsets


def _compiled_lanes(buffers: Sequence[bytes], visibility_rows: Sequence[Span],
                    xyz_rows: Sequence[Sequence[Span]],
                    fallbacks: List[str]) -> Tuple[Visibility, np.ndarray]:
    buffer, offsets = _one_buffer(buffers)
    spans = np.array([(offset + vis[0], offset + vis[1], offset + x[0], offset + x[1],
                       offset + y[0], offset + y[1], offset + z[0], offset + z[1])
                      for offset, vis, (x, y, z) in zip(offsets, visibility_rows, xyz_rows)],
                     dtype=np.int64)
    decoded = _json_number_rows.decode_visible_lanes(buffer, spans)
    if decoded is None:
        raise RowsRejected
    stats = np.frombuffer(decoded[0], dtype=np.int64).reshape(-1, 5)
    sizes, firsts, stops, counts, binary = stats.T
    if decoded[1] is not None:  # binary rows, visible points contiguous: OpenLane's layout
        points = np.frombuffer(decoded[1]).reshape(3, -1)
        return Visibility(sizes, firsts, stops, counts, None, np.ones(points.shape[1])), points
    if not binary.all():
        fallbacks.append('gt_visibility_not_binary')
    # Gaps or fractional values: the visibility values over first..stop of every row, then
    # the xyz numbers over the same ranges.
    ranges = np.column_stack([spans[:, :2], firsts, stops - firsts, sizes])
    between = np.empty(int((stops - firsts).sum()))
    if not _json_number_rows.decode_rows(buffer, ranges, between):
        raise RowsRejected
    mask = between > 0
    visibility = Visibility(sizes, firsts, stops, counts, mask, between[mask])
    xyz_ranges = np.concatenate([
        np.column_stack([spans[:, 2 + 2 * axis:4 + 2 * axis], firsts, stops - firsts, sizes])
        for axis in range(3)
    ])
    points = np.empty((3, between.shape[0]))
    if not _json_number_rows.decode_rows(buffer, xyz_ranges, points):
        raise RowsRejected
    return visibility, points[:, mask]


def _general_visibility(buffers: Sequence[bytes], rows: Sequence[Span],
                        fallbacks: List[str]) -> Visibility:
    """Visibility rows that are not all ``0.0`` / ``1.0``, decoded as numbers in [0, 1]."""
    sizes, firsts, stops, masks, values = [], [], [], [], []
    for buffer, (start, close) in zip(buffers, rows):
        try:
            row = np.array(_ROW_DECODER.decode(buffer[start - 1:close + 1]), dtype=np.float64)
        except msgspec.DecodeError:
            raise RowsRejected from None
        if not np.all((row >= 0) & (row <= 1)):  # also NaN / inf
            raise RowsRejected
        visible = np.flatnonzero(row > 0)
        first, stop = (int(visible[0]), int(visible[-1]) + 1) if visible.shape[0] else (0, 0)
        sizes.append(row.shape[0])
        firsts.append(first)
        stops.append(stop)
        masks.append(row[first:stop] > 0)
        values.append(row[visible])
    fallbacks.append('gt_visibility_not_binary')
    return Visibility(sizes, firsts, stops, [int(mask.sum()) for mask in masks],
                      np.concatenate(masks), np.concatenate(values))


def _cell_template(length: int) -> Tuple[np.ndarray, np.ndarray]:
    """``(mask, template)`` of ``length`` bytes with ``cells | mask == template`` exactly for
    cells ``0.0,`` / ``1.0,`` (cached, grown on demand)."""
    if _TEMPLATES[0].shape[0] < length:
        cells = max(length // 4, 4096) * 2
        _TEMPLATES[:] = [np.tile(np.frombuffer(b'\x01\x00\x00\x00', dtype=np.uint8), cells),
                         np.tile(np.frombuffer(b'1.0,', dtype=np.uint8), cells)]
    return _TEMPLATES[0][:length], _TEMPLATES[1][:length]


def _space_at_a_point(text: bytes) -> bool:
    """Whether a byte <= ``' '`` (whitespace or a control character) touches a ``'.'``: such
    a token (``0. 0``) is not a JSON number, though removing the whitespace would make one."""
    codes = np.frombuffer(text, dtype=np.uint8)
    point, space = codes == _POINT, codes <= _SPACE
    return bool((point[1:] & space[:-1]).any() or (point[:-1] & space[1:]).any())


def _python_visibility(buffers: Sequence[bytes], rows: Sequence[Span],
                       fallbacks: List[str]) -> Visibility:
    """Rows of ``0.0`` / ``1.0`` (any whitespace between the tokens) are read from the bytes:
    without whitespace, joined by commas, every 4-byte cell is ``d.0,`` with d in {0, 1}
    (``'0' | 1 == '1'``), checked for all lanes at once; the visible range of a row is then
    found with byte searches for ``1``. Whitespace next to a point (inside a token) sends the
    rows to the general decoder, which refuses it."""
    raw_rows = [buffer[start:close] for buffer, (start, close) in zip(buffers, rows)]
    if _space_at_a_point(b','.join(raw_rows)):
        return _general_visibility(buffers, rows, fallbacks)  # e.g. "0.\n0": not JSON
    contents = [row.translate(None, WHITESPACE) for row in raw_rows]
    cells = np.frombuffer(b','.join([row for row in contents if row]) + b',', dtype=np.uint8)
    if cells.shape[0] % 4 or any((len(row) + 1) % 4 for row in contents if row):
        return _general_visibility(buffers, rows, fallbacks)
    mask, template = _cell_template(cells.shape[0])
    if not np.array_equal(cells | mask, template):  # every cell '0.0,' or '1.0,'
        return _general_visibility(buffers, rows, fallbacks)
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
    return Visibility(sizes, firsts, stops, counts, mask, np.ones(sum(counts)))


def _prefix_end(buffer: bytes, span: Span, count: int, size: int) -> int:
    """End of a byte prefix of a row that likely holds its first ``count`` of ``size``
    numbers (a guess from the mean token width, cut at a comma so no token is split)."""
    start, close = span
    if count == 0 or count >= size:
        return start if count == 0 else close
    guess = start + (close - start) * count // size * 17 // 16 + 32
    comma = buffer.find(b',', guess, close) if guess < close else -1
    return comma if comma >= 0 else close


def _decode_prefixes(buffers: Sequence[bytes], xyz_rows: Sequence[Sequence[Span]],
                     visibility: Visibility, whole: bool) -> Optional[List[list]]:
    """Per row (lane-major) at least its first ``stop`` numbers (``orjson``); None when a
    prefix guess fell short. A row decoded to its end must hold ``size`` numbers."""
    spans, ends = [], []
    for buffer, rows, stop, size in zip(buffers, xyz_rows, visibility.stops, visibility.sizes):
        for row in rows:
            end = row[1] if whole else _prefix_end(buffer, row, stop, size)
            spans.append(buffer[row[0]:end])
            ends.append((end == row[1], stop, size))
    joined = b'],['.join(spans)
    if b'"' in joined or b'u' in joined or b'l' in joined or \
            joined.count(b'[') != len(spans) - 1:  # a string, literal or nested array
        raise RowsRejected
    import orjson  # the Python decoder only
    try:
        decoded = orjson.loads(b'[[' + joined + b']]')
    except orjson.JSONDecodeError:
        raise RowsRejected from None
    for row, (complete, stop, size) in zip(decoded, ends):
        if complete and len(row) != size:
            raise RowsRejected
        if len(row) < stop:
            return None
    return decoded


def _row_length(buffer: bytes, start: int, close: int) -> int:
    """Numbers in a row body, counted as its commas + 1 (0 for an empty body): the numbers
    after the decoded prefix are counted, not decoded (as the compiled decoder does)."""
    commas = buffer.count(b',', start, close)
    if commas == 0 and not buffer[start:close].strip(WHITESPACE):
        return 0
    return commas + 1


def _python_xyz(buffers: Sequence[bytes], xyz_rows: Sequence[Sequence[Span]],
                visibility: Visibility, fallbacks: List[str]) -> np.ndarray:
    for buffer, rows, size in zip(buffers, xyz_rows, visibility.sizes):
        if any(_row_length(buffer, start, close) != size for start, close in rows):
            raise RowsRejected
    rows = _decode_prefixes(buffers, xyz_rows, visibility, False)
    if rows is None:
        fallbacks.append('gt_prefix_guess_short')
        rows = _decode_prefixes(buffers, xyz_rows, visibility, True)
    flat: List[float] = []
    ranges = list(zip(visibility.firsts, visibility.stops))
    for axis in range(3):
        for lane, (first, stop) in enumerate(ranges):
            flat += rows[3 * lane + axis][first:stop]
    # struct packs numbers into doubles faster than np.array / array.array (only numbers
    # are left: _decode_prefixes rejected strings, literals and arrays).
    return np.frombuffer(struct.pack(f'{len(flat)}d', *flat)).reshape(3, -1)


def decode_lanes(buffers: Sequence[bytes], visibility_rows: Sequence[Span],
                 xyz_rows: Sequence[Sequence[Span]],
                 fallbacks: List[str]) -> Tuple[Visibility, np.ndarray]:
    """The visibility rows of all lanes and their points with visibility > 0.

    Args:
        buffers (Sequence[bytes]): per lane, the buffer its spans index.
        visibility_rows (Sequence[tuple[int, int]]): per lane, the span of its visibility row.
        xyz_rows (Sequence[Sequence[tuple[int, int]]]): per lane, the spans of its 3 rows.
        fallbacks (list[str]): fallback names are appended here (the reader counts them).

    Returns:
        tuple[Visibility, np.ndarray]: sizes, visible ranges and values of the visibility
        rows, and the (3, N) float64 visible points of all lanes, lane after lane
        (N = sum of ``counts``).

    Raises:
        RowsRejected: a visibility row that is not numbers in [0, 1], an ``xyz`` row whose
            length differs from its visibility row's or whose numbers up to the lane's last
            visible point are not JSON numbers.
    """
    if decoder_name() == 'compiled':
        return _compiled_lanes(buffers, visibility_rows, xyz_rows, fallbacks)
    visibility = _python_visibility(buffers, visibility_rows, fallbacks)
    points = _python_xyz(buffers, xyz_rows, visibility, fallbacks)
    return visibility, points if visibility.mask is None else points[:, visibility.mask]
