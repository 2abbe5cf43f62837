# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The GT reader returns bit for bit what ``json.loads`` + the kit's selection give, and
rejects a file exactly when the datasets' rules (``hsdf_lane_core.openlane_annotation``) do,
with their message; every test runs with both number decoders (compiled and pure Python)."""
import json

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import fast_path, openlane_gt_numbers
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_gt_reader import read_openlane_gt
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import OpenLaneInputError
from projects.HSDF_Lane.hsdf_lane_core.input_errors import LaneDataError
from projects.HSDF_Lane.hsdf_lane_core.openlane_annotation import (decode_openlane_json,
                                                                   validate_openlane_annotation)


@pytest.fixture(params=['compiled', 'python'], autouse=True)
def decoder(request):
    """Runs the test with each number decoder (:mod:`.openlane_gt_numbers`)."""
    if request.param == 'compiled' and openlane_gt_numbers._json_number_rows is None:
        pytest.skip('the compiled number decoder is not built (no C compiler at install)')
    previous = openlane_gt_numbers.use_decoder(request.param)
    yield request.param
    openlane_gt_numbers.use_decoder(previous)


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
    assert record.file_path == expected[0]
    for ours, theirs in zip(record[1:], expected[1:]):
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
        assert np.array_equal(np.ascontiguousarray(ours).view(np.uint8),
                              np.ascontiguousarray(theirs).view(np.uint8))


# Visible prefixes (OpenLane's layout), a lane without visible points, an empty lane, gaps.
PREFIXES = [[1] * 30 + [0] * 70, [0] * 12, [], [1] * 40, [1] * 7 + [0],
            [0] * 10 + [1] * 5 + [0] * 20 + [1] * 15]
NON_BINARY = [[0.0, 0.5, 1.0, 0.0, 1.0]]


@pytest.mark.parametrize('dump', [dict(separators=(',', ':')), dict(), dict(indent=2)])
def test_binary_visibility_takes_the_fast_path_in_every_layout(dump):
    content = json.dumps(make_gt(PREFIXES, np.random.default_rng(0)), **dump).encode()
    record = read_openlane_gt(content, 'a.json')  # strict mode: a fallback would raise
    assert_same(record, reference(content))
    assert record.counts.tolist() == [30, 0, 0, 40, 7, 20]


def test_non_binary_visibility_is_decoded_and_counted(monkeypatch):
    content = json.dumps(make_gt(PREFIXES[:2] + NON_BINARY, np.random.default_rng(0))).encode()
    with pytest.raises(fast_path.FastPathFallback, match='gt_visibility_not_binary'):
        read_openlane_gt(content, 'a.json')
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    fast_path.take_counts()
    assert_same(read_openlane_gt(content, 'a.json'), reference(content))
    assert fast_path.take_counts()[0] == {'gt_visibility_not_binary': 1}


def test_a_short_prefix_guess_is_decoded_again_and_counted(monkeypatch, decoder):
    # Wide tokens first, narrow ones after: the Python decoder's guess from the mean width
    # falls short (the compiled decoder reads tokens up to the count, no guess).
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    gt = make_gt([[1] * 60 + [0] * 60], np.random.default_rng(1))
    gt['lane_lines'][0]['xyz'][0] = [-123.4567890123] * 60 + [1.0] * 60
    content = json.dumps(gt).encode()
    fast_path.take_counts()
    record = read_openlane_gt(content, 'b.json')
    assert fast_path.take_counts()[0] == ({'gt_prefix_guess_short': 1}
                                          if decoder == 'python' else {})
    assert_same(record, reference(content))
    np.testing.assert_array_equal(record.xyz[0], np.full(60, -123.4567890123))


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


@pytest.mark.parametrize(
    'edit,declined',
    [
        (lambda s: s.replace('"validation/', '"valid\\u0061tion/'), False),  # an escape
        (lambda s: s.replace('"xyz":[[4.0', '"xyz":[[4e0'), False),  # exponent
        (lambda s: s.replace('{"extrinsic"', '{"meta":{"xyz":[[1],[2]]},"extrinsic"', 1),
         False),  # an unrelated "xyz" key
        (lambda s: s.replace('"uv":[[', '"uv":[["a]",', 1), True),  # strings in skipped arrays
        (lambda s: s.replace('"file_path":"validation', '"file_path":"a\\"xyz\\": [1]\\"validation',
                             1), False),  # a lane-array key inside a string
        (lambda s: s.replace('{"extrinsic"', '{"a\\"xyz": [1], "extrinsic"', 1), True),  # a key
        (lambda s: s.replace('"validation/', '"\\u0000validation/'), True),  # placeholder text
    ])
def test_unusual_but_valid_files_read_like_json(monkeypatch, edit, declined):
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    content = edit(
        json.dumps(make_gt(PREFIXES[:1], np.random.default_rng(1), decimals=3),
                   separators=(',', ':'))).encode()
    fast_path.take_counts()
    assert_same(read_openlane_gt(content, 'b.json'), reference(content))
    assert fast_path.take_counts()[0] == ({'gt_scanner_declined': 1} if declined else {})


def _good_gt() -> str:
    return json.dumps(make_gt(PREFIXES[:1], np.random.default_rng(2), decimals=3),
                      separators=(',', ':'))


def _shared_rule_message(content: bytes, source: str) -> str:
    """What the datasets' rules (:mod:`hsdf_lane_core.openlane_annotation`) say of a file."""
    with pytest.raises(LaneDataError) as error:
        validate_openlane_annotation(decode_openlane_json(content, source), source)
    return str(error.value)


@pytest.mark.parametrize('edit,message', [
    (lambda s: s[:-40], r'c\.json: malformed JSON \('),
    (lambda s: s.replace('"xyz":[[4.0', '"xyz":[["4.0"', 1),
     r'c\.json: field "lane_lines\[0\]\.xyz" is not a numeric array$'),
    (lambda s: s.replace('"xyz":[[4.0', '"xyz":[[[4.0]', 1),
     r'field "lane_lines\[0\]\.xyz" is not a numeric array \(rows of different lengths\)'),
    (lambda s: s.replace('"xyz":[[4.0', '"xyz":[[1e999', 1),
     r'field "lane_lines\[0\]\.xyz" contains NaN or inf values'),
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
def test_malformed_gt_raises_the_datasets_message(monkeypatch, edit, message):
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    content = edit(_good_gt()).encode()
    fast_path.take_counts()
    with pytest.raises(LaneDataError, match=message) as error:
        read_openlane_gt(content, 'c.json')
    assert isinstance(error.value, OpenLaneInputError)  # what the CLIs report
    assert str(error.value) == _shared_rule_message(content, 'c.json')
    assert fast_path.take_counts()[0] == {}  # an invalid file counts no fallback


@pytest.mark.parametrize('edit', [
    lambda s: s.replace('"category":1', '"category":1.0', 1),
    lambda s: s.replace('"xyz":[[4.0', '"xyz":[[true', 1),
    lambda s: s.replace('"visibility":[1.0,', '"visibility":[true,', 1),
    lambda s: s.replace('"lane_lines":[', '"lane_lines":[{"xyz":[],"visibility":[],"category":0},',
                        1),
])
def test_valid_files_the_fast_path_declines_are_read_by_the_validating_path(monkeypatch, edit):
    content = edit(_good_gt()).encode()
    with pytest.raises(fast_path.FastPathFallback, match='gt_validating_path'):
        read_openlane_gt(content, 'e.json')
    monkeypatch.delenv(fast_path.STRICT_ENV, raising=False)
    fast_path.take_counts()
    record = read_openlane_gt(content, 'e.json')
    assert fast_path.take_counts()[0] == {'gt_validating_path': 1}
    expected = reference(content)
    assert_same(record, expected[:5] + (expected[5].astype(np.int64), ))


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


@pytest.mark.parametrize('visible,escape', [(30, False), (12, True)])
def test_rows_longer_than_the_visibility_are_caught_where_they_are_decoded(visible, escape):
    # With the last point visible the byte locator decodes the rows to their end. Else it
    # never reads their tail (documented), but the msgspec locator (here: the placeholder
    # escape in file_path makes the byte locator decline) checks every row.
    gt = make_gt([[1] * visible + [0] * (30 - visible)], np.random.default_rng(4))
    for row in gt['lane_lines'][0]['xyz']:
        row.append(2.0)
    content = json.dumps(gt, separators=(',', ':'))
    if escape:
        content = content.replace('"validation/', '"\\u0000validation/')
    with pytest.raises(LaneDataError, match=r'"lane_lines\[0\]\.visibility" has 30 entries '
                       r'for 31 points'):
        read_openlane_gt(content.encode(), 'c.json')
