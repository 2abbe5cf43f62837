# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every kind of bad OpenLane data: a clear error naming file and field, or a counted skip."""
import json
import os
import os.path as osp

import numpy as np
import pytest
from lane_fixture_writer import (BEV_GRID, default_lanes, openlane_json, waymo_extrinsic,
                                 write_openlane_frame)

from projects.HSDF_Lane.hsdf_lane.datasets import info_collection
from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import LaneDataError
from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import OpenLaneDataset

SEGMENT = 'segment-1_with_camera_labels'
BAD = f'training/{SEGMENT}/2000'


def _annotation(**changes):
    data = openlane_json(f'{BAD}.jpg', default_lanes(), waymo_extrinsic())
    data.update(changes)
    return data


def _lane_changed(**changes):
    data = _annotation()
    data['lane_lines'][0].update(changes)
    return data


def _without(field):
    data = _annotation()
    del data[field]
    return data


def _write_bad_frame(root, case):
    """Write the bad frame for ``case``; return (file named in the error, field fragment)."""
    json_path = osp.join(root, 'lane3d_1000', f'{BAD}.json')
    image = osp.join(root, 'images', f'{BAD}.jpg')
    npy = osp.join(root, 'heightmap_training', SEGMENT, '2000.npy')
    annotations = {
        'missing field': (_without('extrinsic'), 'missing field "extrinsic"'),
        'nan intrinsic':
        (_annotation(intrinsic=[[np.nan, 0, 1], [0, 1, 1], [0, 0, 1]]), '"intrinsic" contains NaN'),
        'singular intrinsic':
        (_annotation(intrinsic=np.zeros((3, 3)).tolist()), '"intrinsic" is singular'),
        'nan extrinsic': (_annotation(extrinsic=np.full((4, 4), np.nan).tolist()),
                          '"extrinsic": extrinsic contains NaN'),
        'singular extrinsic':
        (_annotation(extrinsic=[[0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 2], [0, 0, 0, 1]]),
         '"extrinsic": extrinsic is not invertible'),
        'unknown category': (_lane_changed(category=13), 'unknown category 13'),
        'non-integer category': (_lane_changed(category='dash'), 'lane_lines[0].category'),
        'ragged xyz': (_lane_changed(xyz=[[0.0, 1.0], [0.0], [1.0, 2.0]]),
                       '"lane_lines[0].xyz" is not a numeric array'),
        'nan xyz': (_lane_changed(xyz=[[np.nan, 1.0], [0.0, 1.0], [1.0, 2.0]],
                                  visibility=[1.0, 1.0]), '"lane_lines[0].xyz" contains NaN'),
        'visibility length': (_lane_changed(visibility=[1.0, 0.0]),
                              '"lane_lines[0].visibility" has 2 entries for 12 points'),
        'missing visibility':
        (_without_lane_field('visibility'), 'missing field "lane_lines[0].visibility"'),
        'file_path mismatch': (_annotation(file_path=f'training/{SEGMENT}/1.jpg'),
                               'the annotation location implies'),
        'lane_lines not a list': (_annotation(lane_lines={'a': 1}), '"lane_lines" must be a list'),
    }
    if case in annotations:
        annotation, fragment = annotations[case]
        write_openlane_frame(root, 'training', SEGMENT, '2000', annotation=annotation)
        return json_path, fragment
    write_openlane_frame(root, 'training', SEGMENT, '2000')
    if case == 'malformed json':
        with open(json_path, 'w') as handle:
            handle.write('{"file_path": "training/x.jpg", "lane_lines": [')
        return json_path, 'malformed JSON'
    if case == 'json root not an object':
        with open(json_path, 'w') as handle:
            json.dump([1, 2], handle)
        return json_path, 'JSON root must be an object'
    if case == 'missing image':
        os.remove(image)
        return image, 'field "img_path") does not exist'
    if case == 'missing height map':
        os.remove(npy)
        return npy, 'field "height_map_path") does not exist'
    if case == 'height map shape':
        np.save(npy, np.zeros((2, 10, 10)))
        return npy, 'height map has shape (2, 10, 10), expected (2, 200, 48)'
    if case == 'height map not npy':
        with open(npy, 'wb') as handle:
            handle.write(b'not a numpy file')
        return npy, 'not a valid .npy file'
    raise AssertionError(case)


def _without_lane_field(field):
    data = _annotation()
    del data['lane_lines'][0][field]
    return data


CASES = [
    'missing field', 'nan intrinsic', 'singular intrinsic', 'nan extrinsic', 'singular extrinsic',
    'unknown category', 'non-integer category', 'ragged xyz', 'nan xyz', 'visibility length',
    'missing visibility', 'file_path mismatch', 'lane_lines not a list', 'malformed json',
    'json root not an object', 'missing image', 'missing height map', 'height map shape',
    'height map not npy'
]


@pytest.mark.parametrize('case', CASES)
def test_bad_frame_raises_naming_file_and_field(tmp_path, case):
    root = str(tmp_path)
    write_openlane_frame(root, 'training', SEGMENT, '1000')
    bad_file, fragment = _write_bad_frame(root, case)
    with pytest.raises(LaneDataError) as error:
        OpenLaneDataset(data_root=root, split='training', bev_grid=BEV_GRID)
    assert bad_file in str(error.value)
    assert fragment in str(error.value)


@pytest.mark.parametrize('case', ['nan intrinsic', 'malformed json', 'height map shape'])
def test_skip_invalid_counts_logs_and_reports(tmp_path, monkeypatch, case):
    root = str(tmp_path)
    write_openlane_frame(root, 'training', SEGMENT, '1000')
    bad_file, fragment = _write_bad_frame(root, case)
    messages = []
    monkeypatch.setattr(info_collection,
                        'print_log',
                        lambda msg, logger=None, level=None: messages.append(msg))
    dataset = OpenLaneDataset(data_root=root,
                              split='training',
                              bev_grid=BEV_GRID,
                              skip_invalid=True)
    assert len(dataset) == 1
    assert dataset.get_data_info(0)['timestamp'] == '1000'
    assert dataset.num_skipped == 1
    frame, reason = dataset.skipped_frames[0]
    assert bad_file in reason and fragment in reason
    assert any(msg.startswith('skipping invalid frame:') and fragment in msg for msg in messages)
    assert 'loaded 1 frames, skipped 1 invalid frame(s)' in messages[-1]


def test_skip_invalid_in_converter_and_worker_processes(tmp_path, monkeypatch):
    from projects.HSDF_Lane.hsdf_lane.datasets.converters import create_openlane_infos
    root = str(tmp_path)
    write_openlane_frame(root, 'training', SEGMENT, '1000')
    _write_bad_frame(root, 'unknown category')
    with pytest.raises(LaneDataError, match='unknown category 13'):
        create_openlane_infos(root, root, splits=('training', ), workers=2)
    create_openlane_infos(root, root, splits=('training', ), workers=2, skip_invalid=True)
    dataset = OpenLaneDataset(data_root=root,
                              split='training',
                              ann_file='openlane_lane3d_1000_infos_training.pkl')
    assert len(dataset) == 1
    assert dataset.metainfo['num_skipped'] == 1


def test_files_checked_only_on_request(tmp_path):
    root = str(tmp_path)
    write_openlane_frame(root, 'training', SEGMENT, '1000', with_image=False, with_height_map=False)
    with pytest.raises(LaneDataError, match='img_path'):
        OpenLaneDataset(data_root=root, split='training')
    assert len(OpenLaneDataset(data_root=root, split='training', check_files=False)) == 1
    no_maps = OpenLaneDataset(data_root=root,
                              split='training',
                              check_files=False,
                              with_height_map=False)
    assert no_maps.get_data_info(0)['height_map_path'] is None
