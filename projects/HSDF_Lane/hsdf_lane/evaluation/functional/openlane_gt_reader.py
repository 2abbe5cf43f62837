# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read the parts of an OpenLane GT JSON that the evaluation uses.

The evaluation needs, per lane, ``category`` and the ``xyz`` columns whose ``visibility`` is
> 0 (the kit drops every other point first), plus ``file_path`` and ``extrinsic``. Two
decoders return the same arrays bit for bit:

* ``'stdlib'``: ``json.loads`` of the whole file, then the selection.
* ``'fast'`` (default): finds the ``xyz`` / ``visibility`` / ``uv`` arrays with byte searches,
  hands the small remainder to ``json.loads``, decodes every visibility value and only the
  visible xyz tokens with :mod:`.json_number_arrays`, and skips ``uv`` (unused). It checks
  the bracket and comma layout of every array and the JSON number grammar of every decoded
  token, and falls back to ``'stdlib'`` on anything unusual (escapes, NaN literals, nested
  values ...), so errors and edge cases are those of ``json``. It does not parse the numbers
  of ``uv`` and of invisible xyz points; use ``'stdlib'`` to validate those too.
"""
import json
from typing import Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from .json_number_arrays import NotFastPath, decode_number_tokens, split_tokens
from .openlane_eval import OpenLaneInputError

JSON_DECODERS = ('fast', 'stdlib')
_ARRAY_DEPTH = {b'xyz': 2, b'visibility': 1, b'uv': 2}
_PLACEHOLDER = '\u0000array '
_WHITESPACE = b' \t\n\r'


class OpenLaneGTRecord(NamedTuple):
    """Visible GT of one frame, still in the Waymo camera frame of the file.

    Attributes:
        file_path (str): the JSON's ``file_path`` (join key).
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle.
        xyz (list[np.ndarray]): per lane (3, k_i) points with visibility > 0.
        visibility (list[np.ndarray]): per lane (k_i,) their visibility values.
        categories (list[int]): per lane category id.
    """

    file_path: str
    extrinsic: np.ndarray
    xyz: List[np.ndarray]
    visibility: List[np.ndarray]
    categories: List[int]


def _skip_whitespace(data: bytes, pos: int) -> int:
    while pos < len(data) and data[pos] in _WHITESPACE:
        pos += 1
    return pos


def _array_rows(data: bytes, start: int, depth: int) -> Tuple[List[Tuple[int, int]], int]:
    """Rows ``(open, close)`` of the number array opening at ``start`` and its end offset."""
    if depth == 1:
        close = data.find(b']', start + 1)
        if close < 0 or data.find(b'[', start + 1, close) >= 0:
            raise NotFastPath('unexpected array layout')
        return [(start, close)], close + 1
    rows = []
    pos = _skip_whitespace(data, start + 1)
    if data[pos:pos + 1] == b']':
        return rows, pos + 1
    while True:
        if data[pos:pos + 1] != b'[':
            raise NotFastPath('unexpected array layout')
        close = data.find(b']', pos + 1)
        if close < 0:
            raise NotFastPath('unterminated array')
        rows.append((pos, close))
        pos = _skip_whitespace(data, close + 1)
        separator = data[pos:pos + 1]
        if separator == b']':
            return rows, pos + 1
        if separator != b',':
            raise NotFastPath('unexpected array layout')
        pos = _skip_whitespace(data, pos + 1)


def _locate_arrays(data: bytes) -> Tuple[dict, List[List[Tuple[int, int]]]]:
    """Decode the file with every lane array replaced by a placeholder string."""
    pieces, arrays = [], []
    copied = pos = 0
    while True:
        open_quote = data.find(b'"', pos)
        if open_quote < 0:
            break
        close_quote = data.find(b'"', open_quote + 1)
        if close_quote < 0:
            raise NotFastPath('unterminated string')
        name = data[open_quote + 1:close_quote]
        if b'\\' in name:
            raise NotFastPath('escaped string')
        pos = close_quote + 1
        depth = _ARRAY_DEPTH.get(name)
        if depth is None:
            continue
        colon = _skip_whitespace(data, pos)
        value = _skip_whitespace(data, colon + 1)
        if data[colon:colon + 1] != b':' or data[value:value + 1] != b'[':
            continue
        rows, end = _array_rows(data, value, depth)
        pieces += [data[copied:value], b'"\\u0000array %d"' % len(arrays)]
        arrays.append(rows)
        copied = pos = end
    pieces.append(data[copied:])
    return json.loads(b''.join(pieces)), arrays


def _row_tokens(data: bytes, spans: List[Tuple[int, int]], wanted: List[int]) -> np.ndarray:
    """Decode the first ``wanted[r]`` numbers of every byte span [start, stop) of ``data``."""
    segments = [data[start:stop] for start, stop in spans]
    joined = b','.join(segments) + b','
    lengths = np.fromiter((len(s) + 1 for s in segments), dtype=np.int64, count=len(segments))
    segment_starts = np.zeros(len(segments), dtype=np.int64)
    np.cumsum(lengths[:-1], out=segment_starts[1:])
    starts, ends = split_tokens(np.frombuffer(joined, dtype=np.uint8), segment_starts,
                                np.asarray(wanted, dtype=np.int64))
    return decode_number_tokens(joined, starts, ends)


def _prefix_span(data: bytes, row: Tuple[int, int], count: int, size: int) -> Tuple[int, int]:
    """Bytes of a row that hold at least its first ``count`` of ``size`` numbers (a guess
    from the mean token width, cut at a comma so that no token is split)."""
    start, close = row[0] + 1, row[1]
    if count >= size:
        return start, close
    guess = start + (close - start) * count // size * 5 // 4 + 64
    comma = data.find(b',', guess, close) if guess < close else -1
    return (start, comma) if comma >= 0 else (start, close)


def _placeholder_index(value) -> int:
    if not (isinstance(value, str) and value.startswith(_PLACEHOLDER)):
        raise NotFastPath('lane value is not a number array')
    return int(value[len(_PLACEHOLDER):])


def _canonical_visibility(data: bytes, rows: List[Tuple[int, int]],
                          sizes: List[int]) -> Optional[np.ndarray]:
    """Visibility rows written as ``1.0``/``0.0`` with one separator style, else None.

    The rows are joined with their own separator, viewed as (N, stride) bytes, and every
    column checked: ``d.0,`` (stride 4) or ``d.0, `` (stride 5) with d in {0, 1}.
    """
    total = sum(sizes)
    first = data[rows[0][0] + 1:rows[0][0] + 6]
    separator = b', ' if first[3:5] == b', ' else b','
    stride = 3 + len(separator)
    joined = separator.join(data[start + 1:close]
                            for (start, close), size in zip(rows, sizes) if size) + separator
    if len(joined) != total * stride:
        return None
    cells = np.frombuffer(joined, dtype=np.uint8).reshape(total, stride)
    digit = cells[:, 0]
    if not ((cells[:, 1] == 46).all() and (cells[:, 2] == 48).all() and
            (cells[:, 3] == 44).all() and (stride == 4 or (cells[:, 4] == 32).all()) and
            ((digit == 48) | (digit == 49)).all()):
        return None
    return (digit - 48).astype(np.float64)


def _row_size(data: bytes, start: int, close: int) -> int:
    commas = data.count(b',', start, close)
    return commas + 1 if commas or data[start + 1:close].strip(_WHITESPACE) else 0


def _decode_fast(data: bytes) -> Tuple[dict, List[np.ndarray], List[np.ndarray]]:
    skeleton, arrays = _locate_arrays(data)
    lanes = skeleton.get('lane_lines') if isinstance(skeleton, dict) else None
    if not isinstance(lanes, list) or not all(isinstance(lane, dict) for lane in lanes):
        raise NotFastPath('unexpected lane_lines')
    xyz_ids = [_placeholder_index(lane.get('xyz')) for lane in lanes]
    vis_ids = [_placeholder_index(lane.get('visibility')) for lane in lanes]
    vis_rows = [arrays[idx][0] for idx in vis_ids]
    vis_sizes = [_row_size(data, start, close) for start, close in vis_rows]
    vis_flat = _canonical_visibility(data, vis_rows, vis_sizes) if sum(vis_sizes) else None
    if vis_flat is None:
        vis_spans = [(start + 1, close) for start, close in vis_rows]
        vis_flat = _row_tokens(data, vis_spans, vis_sizes) if lanes else np.zeros(0)
    visibility = np.split(vis_flat, np.cumsum(vis_sizes)[:-1]) if lanes else []
    selections, xyz_rows, wanted = [], [], []
    for lane_idx, (xyz_id, vis) in enumerate(zip(xyz_ids, visibility)):
        rows = arrays[xyz_id]
        if len(rows) != 3 or any(_row_size(data, *row) != vis.shape[0] for row in rows):
            raise NotFastPath(f'lane {lane_idx}: xyz is not [3, n] with n = len(visibility)')
        selection = np.flatnonzero(vis > 0)
        selections.append(selection)
        xyz_rows += rows
        wanted += [int(selection[-1]) + 1 if selection.size else 0] * 3
    sizes = [vis.shape[0] for vis in visibility for _ in range(3)]
    spans = [
        _prefix_span(data, row, count, size) for row, count, size in zip(xyz_rows, wanted, sizes)
    ]
    try:
        flat = _row_tokens(data, spans, wanted) if xyz_rows else np.zeros(0)
    except NotFastPath:
        flat = _row_tokens(data, [(start + 1, close) for start, close in xyz_rows], wanted)
    xyz, offset = [], 0
    for selection, count in zip(selections, wanted[::3]):
        lane = flat[offset:offset + 3 * count].reshape(3, count)
        xyz.append(np.ascontiguousarray(lane[:, selection]))
        offset += 3 * count
    return skeleton, xyz, [vis[sel] for vis, sel in zip(visibility, selections)]


def _decode_stdlib(data: bytes, source: str) -> Tuple[dict, List[np.ndarray], List[np.ndarray]]:
    try:
        content = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise OpenLaneInputError(f'{source}: malformed JSON: {err}') from None
    lanes = content.get('lane_lines') if isinstance(content, dict) else None
    if not isinstance(lanes, list):
        raise OpenLaneInputError(f'{source}: missing or non-list field "lane_lines"')
    xyz, visibility = [], []
    for idx, lane in enumerate(lanes):
        if not isinstance(lane, dict):
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] is not an object')
        try:
            vis = np.asarray(lane['visibility'], dtype=np.float64)
            points = np.asarray(lane['xyz'], dtype=np.float64)
        except KeyError as err:
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] has no field {err}') from None
        except (TypeError, ValueError) as err:
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] xyz/visibility is not a '
                                     f'number array: {err}') from None
        if vis.ndim != 1 or points.shape != (3, vis.shape[0]):
            raise OpenLaneInputError(
                f'{source}: lane_lines[{idx}] xyz must be [3, n] with n = len(visibility) = '
                f'{vis.shape[0] if vis.ndim == 1 else vis.shape}, got shape {points.shape}')
        selection = vis > 0
        xyz.append(np.ascontiguousarray(points[:, selection]))
        visibility.append(vis[selection])
    return content, xyz, visibility


def read_openlane_gt(data: bytes, source: str, decoder: str = 'fast') -> OpenLaneGTRecord:
    """Decode one OpenLane GT JSON (bytes of the file) into its visible lanes.

    Args:
        data (bytes): the file content.
        source (str): file name used in error messages.
        decoder (str): ``'fast'`` (default) or ``'stdlib'``, see the module docstring.

    Returns:
        OpenLaneGTRecord: ``file_path``, ``extrinsic`` and the visible points per lane.

    Raises:
        OpenLaneInputError: malformed JSON, missing fields or wrong shapes, naming ``source``.
    """
    if decoder not in JSON_DECODERS:
        raise ValueError(f'decoder must be one of {JSON_DECODERS}, got {decoder!r}')
    decoded: Optional[Tuple[Dict, List[np.ndarray], List[np.ndarray]]] = None
    if decoder == 'fast':
        try:
            decoded = _decode_fast(data)
        except (NotFastPath, json.JSONDecodeError, UnicodeDecodeError, ValueError):
            decoded = None
    content, xyz, visibility = decoded if decoded is not None else _decode_stdlib(data, source)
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
    categories = []
    for idx, lane in enumerate(content['lane_lines']):
        category = lane.get('category')
        if not isinstance(category, int) or isinstance(category, bool):
            raise OpenLaneInputError(f'{source}: lane_lines[{idx}] "category" must be an '
                                     f'integer, got {category!r}')
        categories.append(category)
    return OpenLaneGTRecord(file_path, extrinsic, xyz, visibility, categories)
