# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The field rules of an OpenLane annotation JSON, written once (``docs/data_preparation.md``).

Both readers of OpenLane annotations use them: the datasets and info converters
(``hsdf_lane.datasets.lane_parsing``, which also needs every point of every lane) and the
evaluation's reader (:mod:`.evaluation.openlane_reader`, which reads with ``simdjson`` what
the evaluation needs, checks it against these rules and, whenever it finds anything odd, asks
:func:`validate_openlane_annotation` for the verdict and the message). So a file is
accepted or rejected with the same :class:`~.input_errors.LaneDataError` message by both,
``<file>: field "<field>" ...`` or ``<file>: missing field "<field>"``.

The rules: the root is an object with ``file_path`` (a string), ``intrinsic`` (K: finite
3 x 3, fx, fy > 0, invertible, last row 0 0 1), ``extrinsic`` (finite 4 x 4 rigid transform,
:func:`~.camera_frames.check_rigid`) and ``lane_lines`` (a list); every lane is an object with
``xyz`` (3 x n finite numbers, Waymo camera frame), ``visibility`` (n numbers in [0, 1]) and
``category`` (an integer id of :data:`OPENLANE_CATEGORIES` or 0; ``3.0`` is 3). In number
arrays, ``true`` / ``false`` are read as 1 / 0 (as NumPy does). Other fields (``uv``,
``pose``, ``attribute`` ...) are not read.
"""
import json
import math
from typing import Any, List, NamedTuple, Optional, Sequence, Union

import numpy as np

from .camera_frames import check_rigid
from .input_errors import LaneDataError, LaneFileMissingError

#: The 14 annotated OpenLane categories (docs/data_preparation.md "OpenLane"), id -> name.
OPENLANE_CATEGORIES = {
    1: 'white-dash',
    2: 'white-solid',
    3: 'double-white-dash',
    4: 'double-white-solid',
    5: 'white-ldash-rsolid',
    6: 'white-lsolid-rdash',
    7: 'yellow-dash',
    8: 'yellow-solid',
    9: 'double-yellow-dash',
    10: 'double-yellow-solid',
    11: 'yellow-ldash-rsolid',
    12: 'yellow-lsolid-rdash',
    20: 'left-curbside',
    21: 'right-curbside'
}
#: Id 0 is the spec's ``unkown`` (sic) category: accepted and kept as label 0.
OPENLANE_UNKNOWN_CATEGORY = 0
#: Every category id an annotation may hold.
VALID_CATEGORY_IDS = frozenset(OPENLANE_CATEGORIES) | {OPENLANE_UNKNOWN_CATEGORY}

_TOP_FIELDS = ('file_path', 'intrinsic', 'extrinsic', 'lane_lines')
_LANE_FIELDS = ('xyz', 'visibility', 'category')


class OpenLaneAnnotation(NamedTuple):
    """A validated annotation, still in the Waymo camera frame of the file.

    Attributes:
        file_path (str): the ``file_path`` field (``<split>/<segment>/<ts>.jpg``).
        intrinsic (np.ndarray): (3, 3) float64 K.
        extrinsic (np.ndarray): (4, 4) float64 Waymo camera -> vehicle.
        xyz (list[np.ndarray]): per lane (3, n_i) float64 points.
        visibility (list[np.ndarray]): per lane (n_i,) float64 values in [0, 1].
        categories (list[int]): per lane category id.
    """

    file_path: str
    intrinsic: np.ndarray
    extrinsic: np.ndarray
    xyz: List[np.ndarray]
    visibility: List[np.ndarray]
    categories: List[int]


def _as_numbers(value: Any) -> Union[np.ndarray, str]:
    """Float64 array of a value made of numbers only (``true`` / ``false`` count as 1 / 0),
    else why not: ragged lists, strings, null or objects (``np.asarray(..., float)`` would
    turn ``"1"`` into 1.0)."""
    try:
        array = np.asarray(value)
    except ValueError:  # ragged nesting
        return 'is not a numeric array (rows of different lengths)'
    if array.size and array.dtype.kind not in 'biuf':
        return 'is not a numeric array'
    return array.astype(np.float64, copy=False)


def numeric_array(value: Any, source: str, field: str) -> np.ndarray:
    """A float64 array of a JSON value of numbers (nested lists of one depth per axis).

    Args:
        value: the JSON value (or an array).
        source (str): the file, used in the message.
        field (str): the field, used in the message.

    Returns:
        np.ndarray: the finite float64 array.

    Raises:
        LaneDataError: ``field "<field>" is not a numeric array`` for ragged lists, strings,
            null or objects; ``... contains NaN or inf values``.
    """
    array = _as_numbers(value)
    if isinstance(array, str):
        raise LaneDataError(f'{source}: field "{field}" {array}')
    if not np.isfinite(array).all():
        raise LaneDataError(f'{source}: field "{field}" contains NaN or inf values')
    return array


def intrinsic_problem(rows: Sequence[Sequence[float]]) -> Optional[str]:
    """Why the rows of a finite 3 x 3 K break the rules (None if they do not): fx, fy > 0,
    invertible, last row 0 0 1. On Python floats (run on every evaluated frame)."""
    (a, b, c), (d, e, f), last_row = rows
    g, h, i = last_row
    determinant = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if a <= 0 or e <= 0 or abs(determinant) < 1e-9:
        return f'is singular or has a non-positive focal length (fx={a}, fy={e})'
    last_row = list(last_row)
    if last_row != [0.0, 0.0, 1.0] and not np.allclose(last_row, [0., 0., 1.]):
        return f'must have last row [0, 0, 1], got {last_row}'
    return None


def check_intrinsic(value: Any, source: str) -> np.ndarray:
    """Validate a camera matrix K.

    Args:
        value: the JSON value, expected (3, 3) numeric.
        source (str): file (and line) used in the error message.

    Returns:
        np.ndarray: (3, 3) float64 K with finite entries, positive focal lengths and
        last row (0, 0, 1).
    """
    intrinsic = numeric_array(value, source, 'intrinsic')
    if intrinsic.shape != (3, 3):
        raise LaneDataError(f'{source}: field "intrinsic" must have shape (3, 3), '
                            f'got {intrinsic.shape}')
    problem = intrinsic_problem(intrinsic.tolist())
    if problem is not None:
        raise LaneDataError(f'{source}: field "intrinsic" {problem}')
    return intrinsic


def check_extrinsic(value: Any, source: str) -> np.ndarray:
    """Validate the OpenLane ``extrinsic``: a (4, 4) rigid transform (float64 copy)."""
    array = _as_numbers(value)
    if isinstance(array, str):
        raise LaneDataError(f'{source}: field "extrinsic" {array}')
    try:
        return check_rigid(array, 'extrinsic')
    except ValueError as err:
        raise LaneDataError(f'{source}: field "extrinsic": {err}') from None


def check_visibility(value: Any, num_points: int, source: str, field: str) -> np.ndarray:
    """Visibility array of ``num_points`` entries in [0, 1] (float64)."""
    visibility = numeric_array(value, source, field).reshape(-1)
    if visibility.shape[0] != num_points:
        raise LaneDataError(f'{source}: field "{field}" has {visibility.shape[0]} entries '
                            f'for {num_points} points')
    if np.any((visibility < 0) | (visibility > 1)):
        raise LaneDataError(f'{source}: field "{field}" has values outside [0, 1]')
    return visibility


def check_category(value: Any, source: str, field: str) -> int:
    """A category id: an integer (``3`` or ``3.0``) of :data:`VALID_CATEGORY_IDS`."""
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (isinstance(value, float) and not math.isfinite(value)) or value != int(value)):
        raise LaneDataError(f'{source}: field "{field}" must be an integer, got {value!r}')
    category = int(value)
    if category not in VALID_CATEGORY_IDS:
        raise LaneDataError(f'{source}: field "{field}" has unknown category {category}; '
                            f'valid ids are 0 and {sorted(OPENLANE_CATEGORIES)}')
    return category


def _field(container: dict, name: str, source: str, prefix: str = '') -> None:
    if name not in container:
        raise LaneDataError(f'{source}: missing field "{prefix}{name}"')


def validate_openlane_annotation(data: Any, source: str) -> OpenLaneAnnotation:
    """Check one decoded OpenLane annotation against the rules of this module.

    Args:
        data: the decoded JSON value.
        source (str): the file, used in the messages.

    Returns:
        OpenLaneAnnotation: the validated fields.

    Raises:
        LaneDataError: the first broken rule, in the order of the module docstring (fields
            before lanes, lanes in order), naming ``source`` and the field.
    """
    if not isinstance(data, dict):
        raise LaneDataError(f'{source}: the JSON root must be an object, got '
                            f'{type(data).__name__}')
    for name in _TOP_FIELDS:
        _field(data, name, source)
    file_path = data['file_path']
    if not isinstance(file_path, str):
        raise LaneDataError(f'{source}: field "file_path" must be a string')
    intrinsic = check_intrinsic(data['intrinsic'], source)
    extrinsic = check_extrinsic(data['extrinsic'], source)
    lanes = data['lane_lines']
    if not isinstance(lanes, list):
        raise LaneDataError(f'{source}: field "lane_lines" must be a list')
    points, visibility, categories = [], [], []
    for index, lane in enumerate(lanes):
        prefix = f'lane_lines[{index}]'
        if not isinstance(lane, dict):
            raise LaneDataError(f'{source}: field "{prefix}" must be an object')
        for name in _LANE_FIELDS:
            _field(lane, name, source, f'{prefix}.')
        xyz = numeric_array(lane['xyz'], source, f'{prefix}.xyz')
        if xyz.size == 0:
            xyz = xyz.reshape(3, 0)
        if xyz.ndim != 2 or xyz.shape[0] != 3:
            raise LaneDataError(f'{source}: field "{prefix}.xyz" must have shape (3, n), '
                                f'got {xyz.shape}')
        visibility.append(
            check_visibility(lane['visibility'], xyz.shape[1], source, f'{prefix}.visibility'))
        categories.append(check_category(lane['category'], source, f'{prefix}.category'))
        points.append(xyz)
    return OpenLaneAnnotation(file_path, intrinsic, extrinsic, points, visibility, categories)


def decode_openlane_json(content: bytes, source: str) -> Any:
    """``json.loads`` of an annotation file; ``<source>: malformed JSON (...)`` otherwise."""
    try:
        return json.loads(content)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LaneDataError(f'{source}: malformed JSON ({err})') from None


def read_openlane_annotation(json_path: str) -> OpenLaneAnnotation:
    """Read, decode and validate one annotation file (``LaneFileMissingError`` if absent)."""
    try:
        with open(json_path, 'rb') as handle:
            content = handle.read()
    except FileNotFoundError:
        raise LaneFileMissingError(f'{json_path}: annotation file does not exist') from None
    return validate_openlane_annotation(decode_openlane_json(content, json_path), json_path)
