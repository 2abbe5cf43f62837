# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The datasets and the evaluation read annotations with one set of rules.

OpenLane JSON: ``lane_parsing.load_openlane_json`` (datasets, info converters) and the
evaluation's GT reader (``read_gt_groups``, on ``simdjson``) must accept the same files
and reject the others with the same message, naming the file and the field. Apollo-Sim JSONL:
the dataset's line tasks and the evaluation's ``read_apollo_jsonl`` decode a line with the same
reader, so the same ``file:line`` message.
"""
import json
from pathlib import Path

import numpy as np
import pytest
from lane_fixture_writer import apollo_record, default_lanes, openlane_json, waymo_extrinsic

from projects.HSDF_Lane.hsdf_lane.datasets.apollo_dataset import parse_apollo_task, read_jsonl_tasks
from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import (LaneDataError, load_openlane_json,
                                                                unpack_lanes)
from projects.HSDF_Lane.hsdf_lane_core.apollo_jsonl import ApolloGTLine, read_apollo_jsonl
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_io import read_gt_groups
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import LaneInputError

CORPUS = Path(__file__).resolve().parents[1] / 'data' / 'bad_inputs' / 'annotations'
FRAME = 'validation/segment-1_with_camera_labels/1000.jpg'


def _good():
    return openlane_json(FRAME, default_lanes(), waymo_extrinsic())


def _lane(**changes):
    data = _good()
    data['lane_lines'][0].update(changes)
    return data


def _non_rigid():
    data = _good()
    data['extrinsic'][3] = [0.0, 0.0, 0.5, 1.0]
    return data


def _without(field):
    data = _good()
    del data[field]
    return data


OPENLANE_CASES = {
    'missing extrinsic': (_without('extrinsic'), 'missing field "extrinsic"'),
    'missing intrinsic': (_without('intrinsic'), 'missing field "intrinsic"'),
    'non-numeric xyz': (_lane(xyz=[['a'] * 12, [0.0] * 12, [0.0] * 12]),
                        'field "lane_lines[0].xyz" is not a numeric array'),
    'ragged xyz': (_lane(xyz=[[1.0] * 12, [0.0] * 12, [0.0] * 11]),
                   'field "lane_lines[0].xyz" is not a numeric array (rows of different lengths)'),
    'nan xyz': (_lane(xyz=[[float('nan')] + [1.0] * 11, [0.0] * 12, [0.0] * 12]),
                'field "lane_lines[0].xyz" contains NaN or inf values'),
    'visibility length': (_lane(visibility=[1.0, 0.0]),
                          'field "lane_lines[0].visibility" has 2 entries for 12 points'),
    'visibility above 1': (_lane(visibility=[1.0] * 11 + [3.0]),
                           'field "lane_lines[0].visibility" has values outside [0, 1]'),
    'non-rigid extrinsic': (_non_rigid(), 'field "extrinsic": extrinsic must be homogeneous'),
    'singular intrinsic': (dict(_good(), intrinsic=np.zeros((3, 3)).tolist()),
                           'field "intrinsic" is singular'),
    'unknown category': (_lane(category=13), 'field "lane_lines[0].category" has unknown '
                         'category 13'),
    'string category': (_lane(category='dash'), 'field "lane_lines[0].category" must be an '
                        'integer'),
    'lane_lines not a list': (dict(_good(), lane_lines={'a': 1}), 'field "lane_lines" must be a '
                              'list'),
    'root not an object': ([1, 2], 'the JSON root must be an object'),
}


def _messages(path: str):
    """(dataset message, evaluation message) for one file."""
    with pytest.raises(LaneDataError) as dataset_error:
        load_openlane_json(path)
    with pytest.raises(LaneInputError) as eval_error:
        read_gt_groups(path)
    assert isinstance(eval_error.value, LaneDataError)  # the datasets' class, as a subclass
    return str(dataset_error.value), str(eval_error.value)


@pytest.mark.parametrize('case', sorted(OPENLANE_CASES))
def test_openlane_file_rejected_with_the_same_message(tmp_path, case):
    data, fragment = OPENLANE_CASES[case]
    path = tmp_path / 'frame.json'
    path.write_text(json.dumps(data))
    dataset_message, eval_message = _messages(str(path))
    assert dataset_message == eval_message
    assert dataset_message.startswith(f'{path}: ') and fragment in dataset_message


@pytest.mark.parametrize('name', sorted(p.name for p in CORPUS.glob('*.json')))
def test_corpus_annotations_rejected_with_the_same_message(name):
    dataset_message, eval_message = _messages(str(CORPUS / name))
    assert dataset_message == eval_message and str(CORPUS / name) in dataset_message


def test_valid_file_gives_the_same_visible_lanes(tmp_path):
    data = _good()  # the second lane is half invisible
    path = tmp_path / 'frame.json'
    path.write_text(json.dumps(data))
    info = unpack_lanes(load_openlane_json(str(path)))
    groups = read_gt_groups(str(path))
    visible = [lane[vis > 0] for lane, vis in zip(info['lanes_3d'], info['lane_visibility'])]
    assert groups.counts.tolist() == [len(lane) for lane in visible]
    np.testing.assert_allclose(groups.points, np.concatenate(visible), atol=1e-5)  # float32
    assert groups.categories.tolist() == info['lane_labels'].tolist()


def _huge_height():
    text = json.dumps(dict(apollo_record('images/00/1.jpg'), cam_height='H'))
    return text.replace('"H"', '1e999')


def _apollo(**changes):
    return json.dumps(dict(apollo_record('images/00/1.jpg'), **changes))


APOLLO_CASES = {
    'malformed': ('{"raw_file": "images/00/1.jpg", "cam_height": 1.', 'malformed JSON'),
    'missing cam_pitch': (json.dumps({k: v for k, v in apollo_record('images/00/1.jpg').items()
                                      if k != 'cam_pitch'}), 'missing field "cam_pitch"'),
    'huge height': (_huge_height(), 'field "cam_height": number out of range'),
    'string height': (_apollo(cam_height='high'), 'field "cam_height": expected `float`'),
    'visibility rows': (_apollo(laneLines_visibility=[]), 'field "laneLines_visibility" has 0 '
                        'entries for 2 lanes'),
    'point of 2': (_apollo(laneLines=[[[0.0, 1.0]]] * 2), 'field "laneLines[0][0]": expected '
                   '`array` of length 3'),
}


@pytest.mark.parametrize('case', sorted(APOLLO_CASES))
def test_apollo_line_rejected_with_the_same_message(tmp_path, case):
    line, fragment = APOLLO_CASES[case]
    path = tmp_path / 'test.json'
    path.write_text(json.dumps(apollo_record('images/00/0.jpg')) + '\n\n' + line + '\n')
    tasks = read_jsonl_tasks(str(path))
    assert [task[0] for task in tasks] == [f'{path}:1', f'{path}:3']
    parse_apollo_task(tasks[0], False)
    with pytest.raises(LaneDataError) as dataset_error:
        parse_apollo_task(tasks[1], False)
    with pytest.raises(LaneDataError) as eval_error:
        read_apollo_jsonl(str(path), ApolloGTLine)
    assert str(dataset_error.value) == str(eval_error.value)
    assert str(dataset_error.value).startswith(f'{path}:3: ') and fragment in str(
        dataset_error.value)


def test_missing_label_file_is_the_same_error(tmp_path):
    missing = str(tmp_path / 'none.json')
    with pytest.raises(FileNotFoundError) as dataset_error:
        read_jsonl_tasks(missing)
    with pytest.raises(LaneDataError) as eval_error:
        read_apollo_jsonl(missing, ApolloGTLine)
    assert str(dataset_error.value) == str(eval_error.value)
    assert str(eval_error.value) == f'JSONL file {missing} does not exist'
