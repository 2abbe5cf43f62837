# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The OpenLane reader returns bit for bit what ``json.loads`` + the kit's selection give, and
rejects a file exactly when the datasets' rules (``hsdf_lane_core.openlane_annotation``) do,
with their message; mutated fixture files are each a clear error or read as ``json`` reads
them."""
import json
import re
import tarfile
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import openlane_reader
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_io import (parse_pred_frame,
                                                                      read_pred_groups)
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_reader import (decode_pred_lanes,
                                                                          read_openlane_gt)
from projects.HSDF_Lane.hsdf_lane_core.input_errors import LaneDataError, LaneInputError
from projects.HSDF_Lane.hsdf_lane_core.openlane_annotation import (decode_openlane_json,
                                                                   validate_openlane_annotation)

FIXTURE = Path(__file__).resolve().parents[2] / 'data' / 'openlane_eval'


def make_gt(visibility_patterns, rng, decimals=None):
    lanes = []
    for idx, pattern in enumerate(visibility_patterns):
        count = len(pattern)
        xyz = np.stack(
            [np.linspace(4, 150, count),
             rng.normal(idx, 0.3, count),
             rng.normal(-2, 0.05, count)])
        lanes.append(
            dict(category=idx + 1,
                 visibility=[float(v) for v in pattern],
                 uv=np.round(rng.uniform(0, 1900, (2, max(count // 2, 1))), 3).tolist(),
                 xyz=np.round(xyz, decimals or int(rng.integers(3, 9))).tolist(),
                 attribute=0,
                 track_id=idx))
    extrinsic = [[1.0, 0.001, 0.0, 1.54], [-0.001, 1.0, 0.0, -0.02], [0.0, 0.0, 1.0, 2.1],
                 [0.0, 0.0, 0.0, 1.0]]
    return dict(extrinsic=extrinsic,
                intrinsic=np.eye(3).tolist(),
                pose=np.eye(4).tolist(),
                lane_lines=lanes,
                file_path='validation/segment-0/100.jpg')


def reference(content: bytes):
    """What the kit keeps, computed with ``json`` and NumPy (an independent decoder)."""
    data = json.loads(content)
    xyz, counts, visibility = [np.zeros((3, 0))], [], [np.zeros(0)]
    for lane in data['lane_lines']:
        vis = np.asarray(lane['visibility'], dtype=np.float64)
        points = np.asarray(lane['xyz'], dtype=np.float64).reshape(3, -1)
        xyz.append(points[:, vis > 0])
        visibility.append(vis[vis > 0])
        counts.append(int(np.count_nonzero(vis > 0)))
    return (data['file_path'], np.asarray(data['extrinsic'], dtype=np.float64),
            np.concatenate(xyz, axis=1), np.array(counts, dtype=np.int64),
            np.concatenate(visibility),
            np.array([lane['category'] for lane in data['lane_lines']], dtype=np.int64))


def assert_same(record, expected):
    assert record[0] == expected[0]
    for ours, theirs in zip(record[1:], expected[1:]):
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
        assert np.array_equal(np.ascontiguousarray(ours).view(np.uint8),
                              np.ascontiguousarray(theirs).view(np.uint8))


def validated(content: bytes, source: str):
    """The verdict of the datasets' rules on a GT file: its record, or the error message."""
    try:
        annotation = validate_openlane_annotation(decode_openlane_json(content, source), source)
    except LaneDataError as error:
        return str(error)
    return openlane_reader._validated_record(annotation)


# Visible prefixes (OpenLane's layout), a lane without visible points, an empty lane, gaps.
PATTERNS = [[1] * 30 + [0] * 70, [0] * 12, [], [1] * 40, [1] * 7 + [0],
            [0] * 10 + [1] * 5 + [0] * 20 + [1] * 15, [0.0, 0.5, 1.0, 0.0, 1.0]]


@pytest.mark.parametrize('dump', [dict(separators=(',', ':')), dict(), dict(indent=2)])
def test_every_layout_is_read_like_json(dump):
    content = json.dumps(make_gt(PATTERNS, np.random.default_rng(0)), **dump).encode()
    assert openlane_reader._fast_read(content) is not None  # not the validating reader
    record = read_openlane_gt(content, 'a.json')
    assert_same(record, reference(content))
    assert record.counts.tolist() == [30, 0, 0, 40, 7, 20, 3]


def test_full_precision_numbers_are_correctly_rounded():
    # json writes the shortest repr that round-trips (up to 17 digits, also exponents); the
    # doubles come from random bit patterns, so they span the whole range.
    rng = np.random.default_rng(3)
    values = rng.integers(0, 2**63, (3, 3000), dtype=np.uint64).view(np.float64)
    values = np.where(np.isfinite(values), values, 1.5)
    values[:, :50] = rng.normal(0, 40, (3, 50)) * np.logspace(-8, 3, 50)
    gt = make_gt([[1] * 3000], rng)
    gt['lane_lines'][0]['xyz'] = values.tolist()
    content = json.dumps(gt).encode()
    record = read_openlane_gt(content, 'd.json')
    assert np.array_equal(record.xyz.view(np.uint64), values.view(np.uint64))
    assert_same(record, reference(content))


def _good_gt() -> str:
    return json.dumps(make_gt(PATTERNS[:1], np.random.default_rng(2), decimals=3),
                      separators=(',', ':'))


@pytest.mark.parametrize('edit', [
    lambda s: s.replace('"validation/', '"valid\\u0061tion/'),  # an escape
    lambda s: s.replace('"xyz":[[4.0', '"xyz":[[4e0'),  # an exponent
    lambda s: s.replace('{"extrinsic"', '{"meta":{"xyz":[[1],[2]]},"extrinsic"', 1),
    lambda s: s.replace('"uv":[[', '"uv":[["a]",', 1),  # strings in unread arrays
    lambda s: s.replace('"file_path":"validation', '"file_path":"a[1]\\"validation', 1),
    lambda s: s.replace('"category":1', '"category":1.0', 1),
    lambda s: s.replace('"xyz":[[4.0', '"xyz":[[true', 1),  # true is 1 (as NumPy reads it)
    lambda s: s.replace('"visibility":[1.0,', '"visibility":[true,', 1),
    lambda s: s.replace('"lane_lines":[', '"lane_lines":[{"xyz":[],"visibility":[],"category":0},',
                        1),
    lambda s: s.replace('"category":1', '"category":13,"category":1', 1),  # json: the last
])
def test_unusual_but_valid_files_are_read_like_json(edit):
    content = edit(_good_gt()).encode()
    assert_same(read_openlane_gt(content, 'b.json'), reference(content))


#: A bad token in place of an xyz number of an invisible point, of a visible one, and of a
#: visibility value; each must raise the datasets' message naming the field.
BAD_TOKENS = {
    '"abc"': 'is not a numeric array$',
    'null': 'is not a numeric array$',
    'NaN': 'contains NaN or inf values',
    'Infinity': 'contains NaN or inf values',
    '-Infinity': 'contains NaN or inf values',
    '1e999': 'contains NaN or inf values',
    '[2.5]': r'is not a numeric array \(rows of different lengths\)',
    '{}': 'is not a numeric array$',
}


@pytest.mark.parametrize('token,message', BAD_TOKENS.items())
@pytest.mark.parametrize('where', ['invisible xyz', 'visible xyz', 'visibility'])
def test_a_bad_token_anywhere_in_a_row_is_an_error_naming_the_field(token, message, where):
    gt = make_gt([[1] * 10 + [0] * 20], np.random.default_rng(5), decimals=3)
    lane = gt['lane_lines'][0]
    row, index, field = {'invisible xyz': (lane['xyz'][1], 25, 'xyz'),
                         'visible xyz': (lane['xyz'][2], 3, 'xyz'),
                         'visibility': (lane['visibility'], 28, 'visibility')}[where]
    row[index] = '@@'
    content = json.dumps(gt).replace('"@@"', token).encode()
    with pytest.raises(LaneDataError) as error:
        read_openlane_gt(content, 'c.json')
    assert isinstance(error.value, LaneInputError)  # what the CLIs report
    assert re.search(rf'^c\.json: field "lane_lines\[0\]\.{field}" {message}', str(error.value))
    assert str(error.value) == validated(content, 'c.json')


def test_a_short_row_holding_an_array_is_an_error():
    gt = make_gt([[1, 1, 0]], np.random.default_rng(6), decimals=3)
    for field, row in (('visibility', gt['lane_lines'][0]['visibility']),
                       ('xyz', gt['lane_lines'][0]['xyz'][0])):
        content = json.dumps(gt).replace(json.dumps(row), json.dumps(row[:2] + [row[2:]]))
        with pytest.raises(LaneDataError, match=rf'"lane_lines\[0\]\.{field}" is not a numeric '
                           r'array \(rows of different lengths\)'):
            read_openlane_gt(content.encode(), 'c.json')


@pytest.mark.parametrize('edit,message', [
    (lambda s: s[:-40], r'c\.json: malformed JSON \('),
    (lambda s: s.replace('"xyz":[[4.0', '"xyz":[4.0,1.0,2.0],"x":[[4.0', 1),
     r'field "lane_lines\[0\]\.xyz" must have shape \(3, n\), got \(3,\)'),
    (lambda s: s.replace('"visibility":[1.0', '"visibility":5,"v":[1.0', 1),
     r'field "lane_lines\[0\]\.visibility" has 1 entries for 100 points'),
    (lambda s: s.replace('"visibility":[1.0', '"visibility":[1.5', 1),
     r'field "lane_lines\[0\]\.visibility" has values outside \[0, 1\]'),
    (lambda s: s.replace('"visibility":', '"visibilities":', 1),
     r'c\.json: missing field "lane_lines\[0\]\.visibility"'),
    (lambda s: s.replace('"category":1', '"category":"curb"', 1),
     r'field "lane_lines\[0\]\.category" must be an integer, got \'curb\''),
    (lambda s: s.replace('"category":1', '"category":13', 1),
     r'field "lane_lines\[0\]\.category" has unknown category 13'),
    (lambda s: s.replace('"extrinsic":[[1.0', '"extrinsic":[[1.0,2.0', 1),
     r'c\.json: field "extrinsic" is not a numeric array'),
    (lambda s: s.replace('[0.0,0.0,0.0,1.0]]', '[0.0,0.0,1.0,1.0]]', 1),
     r'c\.json: field "extrinsic": extrinsic must be homogeneous'),
    (lambda s: s.replace('"extrinsic"', '"extrinsics"', 1), r'c\.json: missing field "extrinsic"'),
    (lambda s: s.replace('"intrinsic":[[1.0', '"intrinsic":[[0.0', 1),
     r'c\.json: field "intrinsic" is singular or has a non-positive focal length'),
    (lambda s: s.replace('"intrinsic"', '"K"', 1), r'c\.json: missing field "intrinsic"'),
    (lambda s: s.replace('"lane_lines":[', '"lane_lines":[7,', 1),
     r'c\.json: field "lane_lines\[0\]" must be an object'),
])
def test_malformed_gt_raises_the_datasets_message(edit, message):
    content = edit(_good_gt()).encode()
    with pytest.raises(LaneDataError, match=message) as error:
        read_openlane_gt(content, 'c.json')
    assert str(error.value) == validated(content, 'c.json')


@pytest.mark.parametrize('change,numbers', [('append', 31), ('delete', 29)])
def test_rows_must_match_the_visibility_length(change, numbers):
    gt = make_gt([[1] * 30], np.random.default_rng(2))
    row = gt['lane_lines'][0]['xyz'][2]
    row.append(1.0) if change == 'append' else row.pop()
    with pytest.raises(LaneDataError,
                       match=r'c\.json: field "lane_lines\[0\]\.xyz" is not a numeric array '
                       r'\(rows of different lengths\)'):
        read_openlane_gt(json.dumps(gt).encode(), 'c.json')
    for xyz_row in gt['lane_lines'][0]['xyz'][:2]:
        xyz_row.append(1.0) if change == 'append' else xyz_row.pop()
    with pytest.raises(LaneDataError, match=rf'field "lane_lines\[0\]\.visibility" has 30 '
                       rf'entries for {numbers} points'):
        read_openlane_gt(json.dumps(gt).encode(), 'c.json')
    del gt['lane_lines'][0]['xyz'][2]
    with pytest.raises(LaneDataError, match=r'field "lane_lines\[0\]\.xyz" must have shape '
                       r'\(3, n\), got \(2, '):
        read_openlane_gt(json.dumps(gt).encode(), 'c.json')


def _pred(**lane_changes) -> dict:
    lane = dict(xyz=[[1.5, 3.0 + i, -0.1 * i] for i in range(20)], category=2)
    return dict(file_path='validation/segment-0/100.jpg',
                lane_lines=[dict(lane, **lane_changes), dict(lane, category=20)])


def test_predictions_are_read_like_json():
    for dump in (dict(separators=(',', ':')), dict(), dict(indent=2)):
        content = json.dumps(_pred(), **dump).encode()
        groups = decode_pred_lanes(content)
        frame = parse_pred_frame(json.loads(content), 'p.json')
        assert groups is not None and groups.file_path == frame.file_path
        assert np.array_equal(groups.points, np.concatenate(frame.lanes))
        assert groups.counts.tolist() == [20, 20] and groups.categories.tolist() == [2, 20]
        assert groups.points.flags.writeable


@pytest.mark.parametrize('token', ['"abc"', 'null', 'NaN', 'Infinity', '1e999', '[2.5]', 'true'])
def test_a_prediction_with_a_bad_token_goes_to_the_validating_reader(token):
    pred = _pred()
    pred['lane_lines'][1]['xyz'][7][2] = '@@'
    assert decode_pred_lanes(json.dumps(pred).replace('"@@"', token).encode()) is None


@pytest.mark.parametrize('xyz', [[[1.0, 2.0], [3.0, 4.0, 5.0, 6.0]], [[1.0, 2.0, 3.0, 4.0]], [],
                                 [1.0, 2.0, 3.0]])
def test_a_prediction_of_another_shape_goes_to_the_validating_reader(xyz):
    assert decode_pred_lanes(json.dumps(_pred(xyz=xyz)).encode()) is None


# ---------------------------------------------------------------------------- mutation test
_NUMBER = re.compile(rb'-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?')
_TOKENS = (b'"abc"', b'null', b'NaN', b'Infinity', b'-Infinity', b'1e999', b'1e-999', b'[2.5]',
           b'[]', b'true', b'{}', b'"1.5"', b'-', b'1.5.2', b'01', b'99999999999999999999999')


def _mutations(content: bytes, rng: np.random.Generator, count: int):
    """``count`` mutated copies of ``content``: a truncation, a byte flip, or a number token
    replaced by a bad (or an odd but valid) token."""
    numbers = [match.span() for match in _NUMBER.finditer(content)]
    for _ in range(count):
        kind = rng.integers(3)
        if kind == 0:
            yield content[:int(rng.integers(len(content)))]
        elif kind == 1:
            data = bytearray(content)
            data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
            yield bytes(data)
        else:
            start, stop = numbers[int(rng.integers(len(numbers)))]
            yield content[:start] + _TOKENS[int(rng.integers(len(_TOKENS)))] + content[stop:]


@pytest.fixture(scope='module')
def fixture_files():
    """A few GT and prediction files of the fixture (small ones, so that the test is fast)."""
    with tarfile.open(FIXTURE / 'openlane_eval_public.tar.gz') as tar:
        members = sorted((m for m in tar.getmembers() if m.name.endswith('.json') and
                          '/validation/' in m.name), key=lambda m: m.name)
        gt = [m for m in members if '/gt/' in m.name and 2000 < m.size < 20000][:4]
        pred = [m for m in members if '/pred/' in m.name and 500 < m.size < 5000][:4]
        return ([tar.extractfile(m).read() for m in gt], [tar.extractfile(m).read() for m in pred])


def test_mutated_gt_files_are_clear_errors_or_read_as_json_reads_them(fixture_files):
    rng = np.random.default_rng(25)
    outcomes = {'error': 0, 'valid': 0}
    for content in fixture_files[0]:
        for mutated in _mutations(content, rng, 100):
            expected = validated(mutated, 'm.json')
            try:
                record = read_openlane_gt(mutated, 'm.json')
            except LaneDataError as error:
                assert str(error) == expected and str(error).startswith('m.json: ')
                outcomes['error'] += 1
                continue
            assert not isinstance(expected, str), f'accepted a bad file: {expected}'
            assert_same(record, expected)
            outcomes['valid'] += 1
    assert min(outcomes.values()) > 20, outcomes


def test_mutated_prediction_files_are_clear_errors_or_read_as_json_reads_them(
        fixture_files, tmp_path):
    rng = np.random.default_rng(26)
    path = tmp_path / 'p.json'
    outcomes = {'error': 0, 'valid': 0}
    for content in fixture_files[1]:
        for mutated in _mutations(content, rng, 100):
            path.write_bytes(mutated)
            try:
                expected = parse_pred_frame(json.loads(mutated), str(path))
            except (ValueError, UnicodeDecodeError):  # JSONDecodeError, LaneInputError
                expected = None
            try:
                groups = read_pred_groups(str(path))
            except LaneInputError as error:
                assert expected is None and str(error).startswith(f'{path}: ')
                outcomes['error'] += 1
                continue
            assert expected is not None, 'accepted a bad file'
            assert groups.file_path == expected.file_path
            assert groups.categories.tolist() == expected.categories
            assert np.array_equal(groups.points, np.concatenate([np.zeros((0, 3))] +
                                                                expected.lanes))
            outcomes['valid'] += 1
    assert min(outcomes.values()) > 20, outcomes


def test_the_parser_is_reused_after_a_rejected_file():
    good = _good_gt().encode()
    with pytest.raises(LaneDataError) as error:  # keeps the traceback alive
        read_openlane_gt(good.replace(b'[[4.0', b'[["abc"', 1), 'c.json')
    assert error.value is not None
    assert openlane_reader._fast_read(good) is not None  # no proxy of the bad file is left
    assert decode_pred_lanes(json.dumps(_pred()).encode()) is not None
