# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Locate the number arrays of an OpenLane GT JSON with byte searches (the fast locator).

:mod:`.openlane_gt_reader` needs, per lane, where the ``xyz`` rows and the ``visibility`` row
lie in the file; the numbers themselves are decoded there. Letting ``msgspec`` find them means
letting it tokenise every number of the file (``uv`` and the invisible ``xyz`` points
included), which costs as much as this whole locator plus the decoding (measured in
``docs/evaluation.md``, "Why the GT locator scans bytes"). So the arrays are found here with
``bytes.find`` and two small regular expressions, the bracket and comma layout between the
rows is checked, each array is replaced by a placeholder string and the small remainder (the
"skeleton": ``file_path``, ``extrinsic``, ``category`` ...) is left to ``msgspec``.

Anything this locator does not handle (escapes before a lane-array key, unexpected layouts)
raises :class:`ScanDeclined`; the reader then locates the arrays with ``msgspec`` instead
and counts a fallback.
"""
import re
from typing import List, Tuple

from .openlane_gt_numbers import _json_number_rows, decoder_name

_ARRAY_DEPTH = {b'xyz': 2, b'visibility': 1, b'uv': 2}
_ARRAY_KEY = re.compile(rb'"(xyz|visibility|uv)"[ \t\n\r]*:[ \t\n\r]*\[')
_FIRST_ROW = re.compile(rb'[ \t\n\r]*[\[\]]')
_AFTER_ROW = re.compile(rb'[ \t\n\r]*(?:\]|,[ \t\n\r]*\[)')
_OPEN_BRACKET = ord('[')
#: Placeholder string that replaces the ``i``-th array: ``"\u0000<i>"``.
PLACEHOLDER = '\u0000'

Span = Tuple[int, int]


class ScanDeclined(Exception):
    """The file holds something the byte locator does not handle."""


def _array_rows(data: bytes, start: int, depth: int) -> Tuple[List[Span], int]:
    """Rows ``(after '[', at ']')`` of the number array opening at ``start``, and its end."""
    if depth == 1:
        close = data.find(b']', start + 1)
        if close < 0:
            raise ScanDeclined('unterminated array')
        return [(start + 1, close)], close + 1
    if data[start + 1:start + 2] == b'[':  # json.dumps layouts, checked without regexes
        pos = start + 1
    else:
        token = _FIRST_ROW.match(data, start + 1)
        if token is None:
            raise ScanDeclined('unexpected array layout')
        pos = token.end() - 1
    rows = []
    while data[pos] == _OPEN_BRACKET:
        close = data.find(b']', pos + 1)
        if close < 0:
            raise ScanDeclined('unterminated array')
        rows.append((pos + 1, close))
        after = data[close + 1:close + 4]
        if after[:2] == b',[':
            pos = close + 2
        elif after == b', [':
            pos = close + 3
        else:
            token = _AFTER_ROW.match(data, close + 1)
            if token is None:
                raise ScanDeclined('unexpected array layout')
            pos = token.end() - 1
    return rows, pos + 1


def locate_arrays(data: bytes) -> Tuple[bytes, List[List[Span]]]:
    """:func:`locate_arrays_in_python`, by the compiled module where it is used
    (:func:`.openlane_gt_numbers.decoder_name`): the same rules, the same results."""
    if decoder_name() == 'compiled':
        located = _json_number_rows.locate_arrays(data)
        if located is None:
            raise ScanDeclined('declined by the compiled locator (see locate_arrays_in_python)')
        return located
    return locate_arrays_in_python(data)


def locate_arrays_in_python(data: bytes) -> Tuple[bytes, List[List[Span]]]:
    """The file with every lane array replaced by a placeholder string, and the arrays' rows.

    A key's opening quote cannot be escaped, and a quote inside a string must be, so a match
    of ``"xyz": [`` preceded by a backslash is the only way to match inside a string: such
    files are declined. Everything outside the arrays is left to ``msgspec``.

    Args:
        data (bytes): the file content.

    Returns:
        tuple[bytes, list[list[tuple[int, int]]]]: the skeleton and, per array in file order,
        its rows as ``(first byte after '[', index of ']')`` into ``data``.
    """
    pieces, arrays = [], []
    copied = pos = 0
    while True:
        key = _ARRAY_KEY.search(data, pos)
        if key is None:
            break
        if data[key.start() - 1:key.start()] == b'\\':
            raise ScanDeclined('escaped quote before a lane array key')
        rows, pos = _array_rows(data, key.end() - 1, _ARRAY_DEPTH[key.group(1)])
        pieces += [data[copied:key.end() - 1], b'"\\u0000%d"' % len(arrays)]
        arrays.append(rows)
        copied = pos
    pieces.append(data[copied:])
    return b''.join(pieces), arrays


def placeholder_index(value: str) -> int:
    """Index of the array a placeholder string stands for; :class:`ScanDeclined` if the
    value is not a placeholder (a lane field that is not a number array)."""
    if not value.startswith(PLACEHOLDER) or not value[1:].isdigit():
        raise ScanDeclined('lane value is not a number array')
    return int(value[1:])
