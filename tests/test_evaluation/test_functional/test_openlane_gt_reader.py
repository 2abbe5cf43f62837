# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The fast GT decoder returns exactly what ``json.loads`` gives, or falls back to it."""
import json

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.evaluation.functional import (OpenLaneInputError,
                                                                openlane_gt_reader,
                                                                read_openlane_gt)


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


def assert_same(fast, stdlib):
    assert fast.file_path == stdlib.file_path
    for ours, theirs in zip(fast[1:], stdlib[1:]):
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
        assert np.array_equal(ours.view(np.uint8), theirs.view(np.uint8))


# Visible prefixes (OpenLane's layout), a lane without visible points, an empty lane.
PREFIXES = [[1] * 30 + [0] * 70, [0] * 12, [], [1] * 40, [1] * 7 + [0]]
# Visibility with gaps and values other than 0 / 1.
GAPS = [[0] * 10 + [1] * 5 + [0] * 20 + [1] * 15, [0.0, 0.5, 1.0, 0.0, 1.0]]


@pytest.mark.parametrize('patterns', [PREFIXES, GAPS, PREFIXES + GAPS])
@pytest.mark.parametrize('dump', [dict(separators=(',', ':')), dict(), dict(indent=2)])
def test_fast_reader_equals_stdlib_and_takes_the_fast_path(patterns, dump):
    content = json.dumps(make_gt(patterns, np.random.default_rng(0)), **dump).encode()
    fast = openlane_gt_reader._decode_fast(content)  # raises _NotFastPath if it would fall back
    assert_same(fast, read_openlane_gt(content, 'a.json', 'stdlib'))
    assert_same(read_openlane_gt(content, 'a.json', 'fast'), fast)
    expected = [int(np.count_nonzero(np.array(p) > 0)) for p in patterns]
    assert fast.counts.tolist() == expected and fast.xyz.shape == (3, sum(expected))


def test_a_short_prefix_guess_is_decoded_again():
    # Narrow tokens first, wide ones after: the guess from the mean width falls short.
    gt = make_gt([[1] * 60 + [0] * 60], np.random.default_rng(1))
    gt['lane_lines'][0]['xyz'][0] = [1.0] * 60 + [-123.4567890123] * 60
    content = json.dumps(gt).encode()
    fast = openlane_gt_reader._decode_fast(content)
    assert_same(fast, read_openlane_gt(content, 'b.json', 'stdlib'))
    np.testing.assert_array_equal(fast.xyz[0], np.ones(60))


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
    fast = openlane_gt_reader._decode_fast(content)
    assert np.array_equal(fast.xyz.view(np.uint64), values.view(np.uint64))
    assert_same(fast, read_openlane_gt(content, 'd.json', 'stdlib'))


@pytest.mark.parametrize(
    'edit',
    [
        lambda s: s.replace('"validation/', '"valid\\u0061tion/'),  # escapes outside arrays
        lambda s: s.replace('"xyz":[[4.0', '"xyz":[[4e0'),  # exponent
        lambda s: s.replace('"uv":[[', '"uv":[["a]",', 1),  # strings inside skipped arrays
        lambda s: s.replace('"visibility":[1.0,', '"visibility":[true,', 1),
        lambda s: s.replace('"xyz":[[4.0', '"xyz":[[true', 1),
        lambda s: s.replace('"category":1', '"category":1.0', 1),
        lambda s: s.replace('"extrinsic":[[1.0', '"extrinsic":[[1.0,2.0', 1),
        lambda s: s.replace('"file_path":"validation', '"file_path":"a\\"xyz\\": [1]\\"validation',
                            1),  # a lane-array key inside a string
        lambda s: s.replace('{"extrinsic"', '{"a\\"xyz": [1], "extrinsic"', 1),  # ... in a key
    ])
def test_unusual_files_decode_like_stdlib(edit):
    content = edit(
        json.dumps(make_gt(GAPS[:1] + PREFIXES[:1], np.random.default_rng(1), decimals=3),
                   separators=(',', ':'))).encode()
    try:
        expected = read_openlane_gt(content, 'b.json', 'stdlib')
    except OpenLaneInputError as err:
        with pytest.raises(OpenLaneInputError) as fast_err:
            read_openlane_gt(content, 'b.json', 'fast')
        assert str(fast_err.value) == str(err)
    else:
        assert_same(read_openlane_gt(content, 'b.json', 'fast'), expected)


@pytest.mark.parametrize('decoder', ['fast', 'stdlib'])
def test_malformed_gt_raises_naming_file_and_field(decoder):
    good = json.dumps(make_gt(PREFIXES[:1], np.random.default_rng(2)), separators=(',', ':'))
    with pytest.raises(OpenLaneInputError, match='c.json: malformed JSON'):
        read_openlane_gt(good[:-40].encode(), 'c.json', decoder)
    bad_shape = json.loads(good)
    bad_shape['lane_lines'][0]['visibility'].append(1.0)
    with pytest.raises(OpenLaneInputError, match=r'c.json: lane_lines\[0\] xyz must be \[3, n\]'):
        read_openlane_gt(json.dumps(bad_shape).encode(), 'c.json', decoder)
    two_rows = json.loads(good)
    del two_rows['lane_lines'][0]['xyz'][2]
    with pytest.raises(OpenLaneInputError, match=r'lane_lines\[0\] xyz must be \[3, n\]'):
        read_openlane_gt(json.dumps(two_rows).encode(), 'c.json', decoder)
    no_extrinsic = json.loads(good)
    del no_extrinsic['extrinsic']
    with pytest.raises(OpenLaneInputError, match='c.json: missing field "extrinsic"'):
        read_openlane_gt(json.dumps(no_extrinsic).encode(), 'c.json', decoder)
    bad_category = json.loads(good)
    bad_category['lane_lines'][0]['category'] = 'curb'
    with pytest.raises(OpenLaneInputError, match='"category" must be an integer'):
        read_openlane_gt(json.dumps(bad_category).encode(), 'c.json', decoder)
    with pytest.raises(ValueError, match='decoder must be one of'):
        read_openlane_gt(good.encode(), 'c.json', 'orjson')
