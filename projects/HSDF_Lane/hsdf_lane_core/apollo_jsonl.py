# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The one reader of Gen-LaneNet JSONL files (Apollo-Sim labels, split files, predictions).

One JSON object per line (``docs/data_preparation.md`` "Apollo-Sim", ``docs/evaluation.md``):

* GT / labels (``laneline_label.json``, ``data_splits/<split>/{train,test}.json``):
  ``raw_file``, ``cam_height``, ``cam_pitch``, ``laneLines`` ([[x, y, z], ...] per lane, ground
  frame, metres) and ``laneLines_visibility`` (one value in [0, 1] per point);
* predictions: ``raw_file``, ``laneLines`` and ``laneLines_prob`` (one probability per lane).

Other fields (centre lines ...) are not read. The datasets and info converters (one line per
task, see ``hsdf_lane.datasets.apollo_dataset``) and the evaluation
(:func:`read_apollo_jsonl`) decode every line with :func:`decode_apollo_line`: a typed
``msgspec`` decoder (the types: strings, numbers, (n, 3) points; JSON has no NaN / inf and
out-of-range numbers are refused) and then the rules the types cannot say (as many visibility
rows as lanes and entries as points, values in [0, 1]). Every problem raises
:class:`~.input_errors.LaneDataError` as ``<file>:<line>: field "<field>" ...`` /
``missing field "<field>"`` / ``malformed JSON (...)``, the same for both.
"""
import math
import re
from typing import Any, Dict, List, Tuple, Type, Union

import msgspec

from .input_errors import LaneDataError, LaneFileMissingError

_Point = Tuple[float, float, float]
_AT_FIELD = ' - at `$'
_MISSING = re.compile(r'Object missing required field `(.+)`')


class ApolloGTLine(msgspec.Struct):
    """One GT line of a Gen-LaneNet JSONL file (other fields are ignored)."""

    raw_file: str
    cam_height: float
    cam_pitch: float
    laneLines: List[List[_Point]]
    laneLines_visibility: List[List[float]]


class ApolloPredLine(msgspec.Struct):
    """One prediction line of a Gen-LaneNet JSONL file (other fields are ignored)."""

    raw_file: str
    laneLines: List[List[_Point]]
    laneLines_prob: List[float]


ApolloLine = Union[ApolloGTLine, ApolloPredLine]
_DECODERS = {ApolloGTLine: msgspec.json.Decoder(ApolloGTLine),
             ApolloPredLine: msgspec.json.Decoder(ApolloPredLine)}


def _describe(err: msgspec.ValidationError) -> str:
    """``msgspec``'s ``<what> - at `$.a[0].b``` as ``field "a[0].b": <what>`` (or
    ``missing field "a[0].b"``)."""
    text = str(err)
    what, _, where = text.partition(_AT_FIELD)
    where = where.rstrip('`').lstrip('.')
    missing = _MISSING.fullmatch(what)
    if missing:
        return f'missing field "{where + "." if where else ""}{missing.group(1)}"'
    if not where:
        return f'the record: {what[0].lower()}{what[1:]}'
    return f'field "{where}": {what[0].lower()}{what[1:]}'


def _check_finite(line: ApolloLine, source: str) -> None:
    """No NaN / inf (``msgspec`` decodes none from JSON, ``json.loads`` may give them)."""
    for name in ('cam_height', 'cam_pitch'):
        value = getattr(line, name, 0.0)
        if not math.isfinite(value):
            raise LaneDataError(f'{source}: field "{name}" must be a finite number, got {value!r}')
    for index, lane in enumerate(line.laneLines):
        if not all(map(math.isfinite, (value for point in lane for value in point))):
            raise LaneDataError(f'{source}: field "laneLines[{index}]" contains NaN or inf values')


def check_apollo_line(line: ApolloLine, source: str) -> ApolloLine:
    """The rules on a decoded line that its types do not express (see the module docstring).

    Args:
        line (ApolloGTLine | ApolloPredLine): the decoded line.
        source (str): ``<file>:<line>`` for the messages.

    Returns:
        The same line.
    """
    per_lane, field = ((line.laneLines_prob, 'laneLines_prob') if isinstance(
        line, ApolloPredLine) else (line.laneLines_visibility, 'laneLines_visibility'))
    if len(per_lane) != len(line.laneLines):
        raise LaneDataError(f'{source}: field "{field}" has {len(per_lane)} entries for '
                            f'{len(line.laneLines)} lanes')
    if isinstance(line, ApolloPredLine):
        return line
    for index, (lane, visibility) in enumerate(zip(line.laneLines, line.laneLines_visibility)):
        field = f'laneLines_visibility[{index}]'
        if len(visibility) != len(lane):
            raise LaneDataError(f'{source}: field "{field}" has {len(visibility)} entries for '
                                f'{len(lane)} points')
        if not all(0.0 <= value <= 1.0 for value in visibility):
            raise LaneDataError(f'{source}: field "{field}" has values outside [0, 1]')
    return line


def decode_apollo_line(data: Union[bytes, str], source: str,
                       line_type: Type[ApolloLine] = ApolloGTLine) -> ApolloLine:
    """Decode and check one JSONL line.

    Args:
        data (bytes | str): the line.
        source (str): ``<file>:<line>`` for the messages.
        line_type (type): :class:`ApolloGTLine` (default) or :class:`ApolloPredLine`.

    Returns:
        ApolloGTLine | ApolloPredLine: the line.

    Raises:
        LaneDataError: naming ``source`` and the field.
    """
    try:
        line = _DECODERS[line_type].decode(data)
    except msgspec.ValidationError as err:
        raise LaneDataError(f'{source}: {_describe(err)}') from None
    except msgspec.DecodeError as err:
        raise LaneDataError(f'{source}: malformed JSON ({err})') from None
    return check_apollo_line(line, source)


def convert_apollo_record(record: Any, source: str,
                          line_type: Type[ApolloLine] = ApolloGTLine) -> ApolloLine:
    """:func:`decode_apollo_line` for a line that is already decoded (a dict)."""
    try:
        line = msgspec.convert(record, line_type)
    except msgspec.ValidationError as err:
        raise LaneDataError(f'{source}: {_describe(err)}') from None
    _check_finite(line, source)
    return check_apollo_line(line, source)


def read_jsonl_lines(path: str) -> List[Tuple[str, bytes]]:
    """``(<path>:<line>, bytes)`` of every non-empty line of a JSONL file, lines from 1.

    Raises:
        LaneFileMissingError: the file does not exist.
    """
    try:
        with open(path, 'rb') as handle:
            lines = handle.read().splitlines()
    except FileNotFoundError:
        raise LaneFileMissingError(f'JSONL file {path} does not exist') from None
    return [(f'{path}:{number}', data) for number, data in enumerate(lines, start=1)
            if data.strip()]


def read_apollo_jsonl(path: str, line_type: Type[ApolloLine]) -> Dict[str, ApolloLine]:
    """Read a whole Gen-LaneNet JSONL file into ``{raw_file: line}`` in file order.

    Args:
        path (str): the file.
        line_type (type): :class:`ApolloGTLine` or :class:`ApolloPredLine`.

    Returns:
        dict[str, ApolloGTLine | ApolloPredLine]: the decoded lines by ``raw_file``.

    Raises:
        LaneDataError: a missing file, a line that breaks a rule (:func:`decode_apollo_line`),
            or a ``raw_file`` already on an earlier line (the evaluation joins by it).
    """
    frames: Dict[str, ApolloLine] = {}
    seen: Dict[str, str] = {}
    for source, data in read_jsonl_lines(path):
        line = decode_apollo_line(data, source, line_type)
        if line.raw_file in seen:
            raise LaneDataError(f'{source}: raw_file {line.raw_file!r} already on line '
                                f'{seen[line.raw_file].rsplit(":", 1)[1]}')
        seen[line.raw_file] = source
        frames[line.raw_file] = line
    return frames
