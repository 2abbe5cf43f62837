# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The compiled number decoder (``_json_number_rows.c``): tokens convert exactly as
``json.loads`` + float64 do, the JSON number grammar is enforced, the row rules hold, and the
compiled locator and reader agree with the pure-Python ones on valid, odd and broken files."""
import json
import struct

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import fast_path, openlane_gt_numbers
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_gt_reader import read_openlane_gt
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_io import read_pred_groups
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import OpenLaneInputError
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_gt_scan import (
    ScanDeclined, locate_arrays_in_python)
from projects.HSDF_Lane.hsdf_lane_core.input_errors import LaneDataError

compiled = openlane_gt_numbers._json_number_rows
pytestmark = pytest.mark.skipif(
    compiled is None, reason='the compiled number decoder is not built (no C compiler at install)')


def decode(tokens, separator=', '):
    """All numbers of one row made of ``tokens`` (None if the decoder refuses it)."""
    body = separator.join(tokens).encode()
    data = b'[' + body + b']'
    out = np.empty(len(tokens))
    spans = np.array([[1, len(data) - 1, 0, len(tokens), len(tokens)]], dtype=np.int64)
    return out if compiled.decode_rows(data, spans, out) else None


def bits(values) -> list:
    return [struct.pack('<d', value) for value in values]


def as_json_reads(tokens) -> list:
    """What ``json.loads`` + float64 give: ints (no negative zero) or floats."""
    return [float(json.loads(token)) for token in tokens]


EDGE_TOKENS = [
    '0', '-0', '0.0', '-0.0', '1', '-1', '0.1', '0.5', '1e22', '1e23', '1E22', '1e+22', '1e-22',
    '1e-23', '9007199254740992', '9007199254740993', '9007199254740992.5', '9007199254740993.0',
    '4503599627370496.5', '4503599627370497.5', '2.2250738585072011e-308',
    '2.2250738585072014e-308', '4.9e-324', '5e-324', '2.4703282292062327e-324',
    '2.4703282292062328e-324', '1e-400', '1.7976931348623157e308', '1.7976931348623158e308',
    '123456789012345678901234567890', '0.000000000000000000000000000001234',
    '1234567890123456789.0123456789', '89255.0e-22', '3.0000000000000004', '0.30000000000000004',
    '-12.345678', '100000000000000000000000', '1e0000000000000000000001', '0e99999999',
    '1.00000000000000011102230246251565404236316680908203125',
    '1.00000000000000011102230246251565404236316680908203124',
    '1.00000000000000011102230246251565404236316680908203126'
]


def test_edge_tokens_convert_like_json():
    values = decode(EDGE_TOKENS)
    assert values is not None
    assert bits(values) == bits(as_json_reads(EDGE_TOKENS))
    assert bits(decode(['-0.0', '-0', '-0e0', '-0E+5', '0'])) == bits([-0.0, 0.0, -0.0, -0.0, 0.0])


@pytest.mark.parametrize('seed', [0, 1])
def test_random_tokens_convert_like_json(seed):
    rng = np.random.default_rng(seed)
    patterns = rng.integers(0, 2**63, 20000, dtype=np.uint64).view(np.float64)
    doubles = patterns[np.isfinite(patterns)] * rng.choice([-1.0, 1.0], 1)
    tokens = [repr(float(value)) for value in doubles]  # shortest round-trip, any exponent
    tokens += [json.dumps(round(float(value), int(digits)))
               for value, digits in zip(rng.normal(0, 50, 20000), rng.integers(0, 10, 20000))]
    # Random digit strings: 1-25 digits, a point anywhere, exponents up to +-330.
    for _ in range(20000):
        digits = ''.join(rng.choice(list('0123456789'), int(rng.integers(1, 26))))
        digits = digits.lstrip('0') or '0'
        point = int(rng.integers(0, len(digits) + 1))
        token = digits[:point] + ('.' + digits[point:] if 0 < point < len(digits) else '')
        token = token or '0'
        if rng.random() < 0.5:
            token += f'e{int(rng.integers(-330, 310))}'
        if rng.random() < 0.5:
            token = '-' + token
        if np.isfinite(float(token)):
            tokens.append(token)
    values = decode(tokens)
    assert values is not None
    assert bits(values) == bits(as_json_reads(tokens))


@pytest.mark.parametrize('token', [
    '1e400', '-1e400', 'NaN', 'Infinity', '-Infinity', '01', '-01', '00', '+1', '.5', '1.', '-',
    '--1', '1e', '1e+', '1E-', '0x10', '1.0.0', '1e5.0', '1ee5', '"1"', 'true', 'null', '1_000',
    '', '1 2', '٣'
])
def test_non_json_or_non_finite_tokens_are_refused(token):
    assert decode(['1.0', token, '2.0']) is None
    assert decode([token]) is None


def test_whitespace_commas_and_row_lengths():
    np.testing.assert_array_equal(decode(['1', '2', '3'], separator=' \t,\n\r '), [1, 2, 3])
    np.testing.assert_array_equal(decode(['1', '2'], separator=','), [1, 2])
    data = b'[ 1.5 ,2.5,3.5 , 4.5,5.5 ]'
    out = np.full(3, np.nan)

    def run(skip, take, size, capacity=3, stop=len(data) - 1):
        spans = np.array([[1, stop, skip, take, size]], dtype=np.int64)
        return compiled.decode_rows(data, spans, out[:capacity])

    assert run(1, 2, 5) and out[:2].tolist() == [2.5, 3.5]  # numbers 1 and 2 of 5
    assert run(2, 3, 5) and out.tolist() == [3.5, 4.5, 5.5]  # read to the end: 5 numbers
    assert not run(0, 3, 3)  # 3 numbers are not the row's end
    assert not run(3, 3, 6)  # the row ends before 6 numbers
    assert not run(0, 3, 2)  # more wanted than the row's size
    assert not run(0, 3, 5, capacity=2)  # out too small
    assert not run(0, 1, 5, stop=len(data) + 1)  # a span outside the data
    assert run(0, 0, 5)  # nothing wanted from a non-empty row
    empty = np.array([[1, 1, 0, 0, 0]], dtype=np.int64)
    assert compiled.decode_rows(b'[]', empty, np.empty(0))
    assert not compiled.decode_rows(b'[1.0, ]', np.array([[1, 6, 0, 2, 2]], dtype=np.int64),
                                    np.empty(2))  # a trailing comma


def _lanes(*lanes):
    """A buffer of lanes (visibility row, x, y, z rows) and their span table."""
    data, spans = b'', []
    for lane in lanes:
        row = []
        for body in lane:
            start = len(data) + 1
            data += b'[' + body.encode() + b']'
            row += [start, len(data) - 1]
        spans.append(row)
    return data, np.array(spans, dtype=np.int64).reshape(-1, 8)


def test_visible_lanes_in_openlane_layout():
    data, spans = _lanes(('1.0, 1.0, 0.0', '1, 2, 3', '4, 5, 6', '7, 8, 9'),
                         ('0.0,0.0', '1e1,2', '3,4', '5,6'), ('1.0', '-1.5', '2.5', '3.5'))
    stats, points = compiled.decode_visible_lanes(data, spans)
    assert np.frombuffer(stats, dtype=np.int64).reshape(-1, 5).tolist() == [
        [3, 0, 2, 2, 1], [2, 0, 0, 0, 1], [1, 0, 1, 1, 1]]
    assert np.frombuffer(points).reshape(3, -1).tolist() == [[1, 2, -1.5], [4, 5, 2.5],
                                                             [7, 8, 3.5]]


def test_visible_lanes_that_need_the_general_path_or_break_the_rules():
    gaps, spans = _lanes(('1.0, 0.0, 1.0', '1, 2, 3', '4, 5, 6', '7, 8, 9'))
    stats, points = compiled.decode_visible_lanes(gaps, spans)
    assert points is None and np.frombuffer(stats, dtype=np.int64).tolist() == [3, 0, 3, 2, 1]
    fraction, spans = _lanes(('0.5, 1', '1, 2', '4, 5', '7, 8'))
    stats, points = compiled.decode_visible_lanes(fraction, spans)
    assert points is None and np.frombuffer(stats, dtype=np.int64).tolist() == [2, 0, 2, 2, 0]
    broken = [('1.5', '1', '2', '3'), ('-0.1', '1', '2', '3'), ('1.0, 1.0', '1', '2, 3', '4, 5'),
              ('1.0, 0.0', '1, 2', '3, 4', '5'), ('1.0', '1, 2', '3', '4'),
              ('1.0', 'x', '2', '3'), ('1.0,', '1', '2', '3')]
    for lane in broken:
        data, spans = _lanes(lane)
        assert compiled.decode_visible_lanes(data, spans) is None, lane


def _unchecked(base: bytes, visible: int) -> np.ndarray:
    """Bytes of ``base`` that neither decoder reads (documented): the ``uv`` rows and the
    ``xyz`` tokens after a row's last visible point (counted by their commas only); the
    visibility rows are read whole."""
    mask = np.zeros(len(base) + 1, dtype=bool)
    _, arrays = locate_arrays_in_python(base)
    for rows in arrays:
        for start, close in rows:
            if len(rows) == 3:  # xyz: the tail, after the comma after the last visible number
                for _ in range(visible):
                    start = base.index(b',', start) + 1
            mask[start:close + 1] = len(rows) != 1  # up to the ']' (text inserted before it)
    return mask


def _variants(base: bytes, rng: np.random.Generator, count: int):
    """Mutations of ``base`` outside its unchecked bytes: bytes deleted, a JSON token or
    punctuation inserted, a piece duplicated."""
    alphabet = list('[]{},:" \n0123456789.-eE\\u') + ['"xyz": [', '"visibility":[', '"uv": [[']
    allowed = np.flatnonzero(~_unchecked(base, 6))
    for _ in range(count):
        at = int(rng.choice(allowed))
        kind = rng.integers(0, 3)
        if kind == 0:
            yield base[:at] + base[at + int(rng.integers(1, 4)):]
        elif kind == 1:
            yield base[:at] + str(rng.choice(alphabet)).encode() + base[at:]
        else:
            yield base[:at] + base[at:at + int(rng.integers(1, 40))] * 2 + base[at:]


def _read(content: bytes, decoder: str):
    previous = openlane_gt_numbers.use_decoder(decoder)
    try:
        fast_path.take_counts()
        record = read_openlane_gt(content, 'm.json')
        return ('record', [np.asarray(part).tobytes() if not isinstance(part, str) else part
                           for part in record], fast_path.take_counts()[0])
    except LaneDataError as error:
        return ('error', str(error), fast_path.take_counts()[0])
    finally:
        openlane_gt_numbers.use_decoder(previous)


@pytest.mark.parametrize('separators', [(', ', ': '), (',', ':')])
def test_mutated_files_read_the_same_with_both_decoders(monkeypatch, separators):
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    rng = np.random.default_rng(7)
    lanes = [
        dict(category=int(idx + 1), visibility=[1.0] * 6 + [0.0] * 4,
             uv=np.round(rng.uniform(0, 1900, (2, 5)), 3).tolist(),
             xyz=np.round(rng.normal(0, 20, (3, 10)), 6).tolist(), attribute=0, track_id=idx)
        for idx in range(2)
    ]
    base = json.dumps(dict(extrinsic=np.eye(4).tolist(), intrinsic=np.eye(3).tolist(),
                           lane_lines=lanes, file_path='validation/s/1.jpg'),
                      separators=separators).encode()
    outcomes = set()
    for content in [base] + list(_variants(base, rng, 600)):
        try:
            in_python = locate_arrays_in_python(content)
        except ScanDeclined:
            in_python = None
        assert compiled.locate_arrays(content) == in_python, content
        compiled_read, python_read = _read(content, 'compiled'), _read(content, 'python')
        # Only the Python decoder guesses prefixes, and it counts visibility 0 / 1 written
        # otherwise than 0.0 / 1.0 (e.g. "0") as not binary; the compiled one reads values.
        python_counts = {name: value for name, value in python_read[2].items()
                         if name != 'gt_prefix_guess_short' and (
                             name != 'gt_visibility_not_binary' or name in compiled_read[2])}
        assert compiled_read == python_read[:2] + (python_counts, ), content
        outcomes.add(compiled_read[0])
    assert outcomes == {'record', 'error'}  # the mutations reach both outcomes


def test_the_unchecked_tail_is_counted_not_decoded():
    # Documented: past a row's last visible point the tokens are counted by their commas.
    gt = dict(extrinsic=np.eye(4).tolist(), intrinsic=np.eye(3).tolist(),
              file_path='validation/s/2.jpg',
              lane_lines=[dict(category=1, visibility=[1.0] * 5 + [0.0] * 995,
                               xyz=np.full((3, 1000), 2.5).tolist())])
    content = json.dumps(gt).encode()
    tail = content.rindex(b'2.5, 2.5]')
    broken = content[:tail] + b'"x"' + content[tail + 3:]
    for decoder in ('compiled', 'python'):
        assert _read(broken, decoder) == _read(content, decoder)
    shorter = content[:tail] + content[tail + 5:]  # one number fewer in the last row
    assert _read(shorter, 'compiled')[1] == _read(shorter, 'python')[1] == (
        'm.json: field "lane_lines[0].xyz" is not a numeric array (rows of different lengths)')


def test_number_grids_decode_rows_of_a_fixed_width():
    grid = compiled.decode_number_grid(b' [ [1, 2.5, -3e2] ,[4,5,6]\n] ', 3)
    assert np.frombuffer(grid).tolist() == [1, 2.5, -300, 4, 5, 6]
    assert compiled.decode_number_grid(b'[]', 3) == b''
    for refused in [b'[[1, 2]]', b'[[1, 2, 3, 4]]', b'[[1, 2, 3],]', b'[[1, 2, 3]] x', b'[1, 2, 3]',
                    b'[[1, 2, "3"]]', b'[[1, 2, 3]', b'[[1, 2, NaN]]', b'{}', b'', b'[[1, 2, 3]][]']:
        assert compiled.decode_number_grid(refused, 3) is None, refused


def _pred_read(content: bytes, decoder: str, tmp_path):
    path = tmp_path / 'p.json'
    path.write_bytes(content)
    previous = openlane_gt_numbers.use_decoder(decoder)
    try:
        fast_path.take_counts()
        groups = read_pred_groups(str(path))
        return ('groups', groups.file_path, groups.points.tobytes(), groups.counts.tolist(),
                groups.categories.tolist(), fast_path.take_counts()[0])
    except OpenLaneInputError as error:
        return ('error', str(error).replace(str(path), 'p.json'), fast_path.take_counts()[0])
    finally:
        openlane_gt_numbers.use_decoder(previous)


def test_predictions_read_the_same_with_both_decoders(monkeypatch, tmp_path):
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    rng = np.random.default_rng(11)
    base = json.dumps(dict(file_path='validation/s/1.jpg', lane_lines=[
        dict(xyz=np.round(rng.normal(0, 10, (4, 3)), 4).tolist(), category=int(idx + 1))
        for idx in range(2)])).encode()
    alphabet = list('[]{},:" 0123456789.-eE') + ['"xyz": [', 'NaN', '1e999']
    outcomes = set()
    for _ in range(300):
        at = int(rng.integers(0, len(base)))
        kind = rng.integers(0, 3)
        if kind == 0:
            content = base[:at] + base[at + int(rng.integers(1, 4)):]
        elif kind == 1:
            content = base[:at] + str(rng.choice(alphabet)).encode() + base[at:]
        else:
            content = base[:at] + base[at:at + int(rng.integers(1, 30))] * 2 + base[at:]
        compiled_read = _pred_read(content, 'compiled', tmp_path)
        assert compiled_read == _pred_read(content, 'python', tmp_path), content
        outcomes.add(compiled_read[0])
    assert outcomes == {'groups', 'error'}
