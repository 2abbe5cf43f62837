# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The fast GT decoder returns exactly what ``json.loads`` gives, or falls back to it."""
import json
import random

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.evaluation.functional import (OpenLaneInputError,
                                                                openlane_gt_reader,
                                                                read_openlane_gt)
from projects.HSDF_Lane.hsdf_lane.evaluation.functional.json_number_arrays import (
    NotFastPath, decode_number_tokens, split_tokens)


def decode(tokens):
    data = (','.join(tokens) + ',').encode()
    starts, ends = split_tokens(np.frombuffer(data, dtype=np.uint8), np.array([0]),
                                np.array([len(tokens)]))
    return decode_number_tokens(data, starts, ends)


def test_token_decoder_is_bitwise_float():
    rng = random.Random(3)
    tokens = [
        '0', '-0', '0.0', '-0.0', '1.0', '0.1', '9007199254740992', '9007199254740993',
        '12345678901234567', '1e5', '2.5E-3', '-7.25e+2', '0.30000000000000004', '7', '-5', '10',
        '-0.5', '123456789.1234567', '-1234567.12345678', '99999999.99999999',
        '12345678901234567890'
    ]
    tokens += [repr(round(rng.uniform(-300, 300), rng.randint(0, 9))) for _ in range(3000)]
    tokens += [repr(float(np.float32(rng.uniform(-80, 80)))) for _ in range(1000)]
    tokens += [repr(rng.uniform(-1e-7, 1e-7)) for _ in range(200)]
    values = decode(tokens)
    reference = np.array([float(token) for token in tokens])
    assert np.array_equal(values.view(np.int64), reference.view(np.int64))


@pytest.mark.parametrize('junk', [
    '1.2.3', '01', '-', '1.', '.5', '+1', 'NaN', '1e', '--1', '1-2', '0x1', '1 2', '', '-01.5',
    '1./5', '-.5', '00'
])
def test_token_decoder_rejects_non_json_numbers(junk):
    with pytest.raises(NotFastPath):
        decode(['1.0', junk, '2'])


def make_gt(visibility_patterns, rng):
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
                 xyz=np.round(xyz, rng.integers(3, 9)).tolist(),
                 attribute=0,
                 track_id=idx))
    extrinsic = [[1.0, 0.001, 0.0, 1.54], [-0.001, 1.0, 0.0, -0.02], [0.0, 0.0, 1.0, 2.1],
                 [0.0, 0.0, 0.0, 1.0]]
    return dict(extrinsic=extrinsic,
                intrinsic=np.eye(3).tolist(),
                lane_lines=lanes,
                file_path='validation/segment-0/100.jpg')


def assert_same(fast, stdlib):
    assert fast.file_path == stdlib.file_path and fast.categories == stdlib.categories
    assert np.array_equal(fast.extrinsic, stdlib.extrinsic)
    assert len(fast.xyz) == len(stdlib.xyz)
    for a, b in zip(fast.xyz + fast.visibility, stdlib.xyz + stdlib.visibility):
        assert a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


PATTERNS = [[1] * 30 + [0] * 70, [0] * 10 + [1] * 5 + [0] * 20 + [1] * 15, [0] * 12, [], [1] * 40,
            [0.0, 0.5, 1.0, 0.0, 1.0]]


@pytest.mark.parametrize('dump', [dict(separators=(',', ':')), dict(), dict(indent=2)])
def test_fast_reader_equals_stdlib_and_takes_the_fast_path(dump):
    content = json.dumps(make_gt(PATTERNS, np.random.default_rng(0)), **dump).encode()
    openlane_gt_reader._decode_fast(content)  # raises NotFastPath if it would fall back
    fast = read_openlane_gt(content, 'a.json', 'fast')
    assert_same(fast, read_openlane_gt(content, 'a.json', 'stdlib'))
    assert [x.shape[1] for x in fast.xyz] == [30, 20, 0, 0, 40, 3]


@pytest.mark.parametrize(
    'edit',
    [
        lambda s: s.replace('"validation/', '"valid\\u0061tion/'),  # escapes
        lambda s: s.replace('"xyz":[[4.0', '"xyz":[[4e0'),  # exponent, still fast
        lambda s: s.replace('"uv":[[', '"uv":[["a]",', 1),  # strings inside skipped arrays
        lambda s: s.replace('"visibility":[1.0,', '"visibility":[true,', 1),
    ])
def test_unusual_files_decode_like_stdlib(edit):
    content = edit(
        json.dumps(make_gt(PATTERNS[:2], np.random.default_rng(1)),
                   separators=(',', ':'))).encode()
    try:
        expected = read_openlane_gt(content, 'b.json', 'stdlib')
    except OpenLaneInputError as err:
        with pytest.raises(OpenLaneInputError, match=str(err)[:20]):
            read_openlane_gt(content, 'b.json', 'fast')
    else:
        assert_same(read_openlane_gt(content, 'b.json', 'fast'), expected)


@pytest.mark.parametrize('decoder', ['fast', 'stdlib'])
def test_malformed_gt_raises_naming_file_and_field(decoder):
    good = json.dumps(make_gt(PATTERNS[:1], np.random.default_rng(2)), separators=(',', ':'))
    with pytest.raises(OpenLaneInputError, match='c.json: malformed JSON'):
        read_openlane_gt(good[:-40].encode(), 'c.json', decoder)
    bad_shape = json.loads(good)
    bad_shape['lane_lines'][0]['visibility'].append(1.0)
    with pytest.raises(OpenLaneInputError, match=r'c.json: lane_lines\[0\] xyz must be \[3, n\]'):
        read_openlane_gt(json.dumps(bad_shape).encode(), 'c.json', decoder)
    no_extrinsic = json.loads(good)
    del no_extrinsic['extrinsic']
    with pytest.raises(OpenLaneInputError, match='c.json: missing field "extrinsic"'):
        read_openlane_gt(json.dumps(no_extrinsic).encode(), 'c.json', decoder)
    bad_category = json.loads(good)
    bad_category['lane_lines'][0]['category'] = 'curb'
    with pytest.raises(OpenLaneInputError, match='"category" must be an integer'):
        read_openlane_gt(json.dumps(bad_category).encode(), 'c.json', decoder)
