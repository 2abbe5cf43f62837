# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import json
import os.path as osp

import numpy as np
import pytest
from lane_fixture_writer import (BEV_GRID, apollo_record, straight_lane, write_apollo_frame,
                                 write_jsonl)

from projects.HSDF_Lane.hsdf_lane.datasets.apollo_dataset import ApolloLaneDataset
from projects.HSDF_Lane.hsdf_lane.datasets.converters import (apollo_info_path, create_apollo_infos)
from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import LaneDataError
from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import OpenLaneDataset
from projects.HSDF_Lane.hsdf_lane.registry import DATASETS
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import apollo_ground2cam

TRAIN = ['images/00/0000001.jpg', 'images/03/0000002.jpg']
TEST = ['images/06/0000010.jpg']


def _make_root(root, splits=('standard', 'rare_subset', 'illus_chg')):
    for raw_file in TRAIN + TEST:
        write_apollo_frame(root, raw_file)
    for split in splits:
        write_jsonl(
            osp.join(root, 'data_splits', split, 'train.json'),
            [apollo_record(TRAIN[0]), apollo_record(TRAIN[1], 1.9, 0.02)])
        write_jsonl(osp.join(root, 'data_splits', split, 'test.json'),
                    [apollo_record(TEST[0], 1.5, 0.1)])


def test_official_split_files_and_camera(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    dataset = DATASETS.build(
        dict(type='ApolloLaneDataset',
             data_root=root,
             split='standard',
             subset='train',
             bev_grid=BEV_GRID))
    assert len(dataset) == 2
    info = dataset.get_data_info(1)
    assert info['file_path'] == TRAIN[1]
    assert info['img_path'] == osp.join(root, TRAIN[1])
    assert info['height_map_path'] == osp.join(root, 'map', '03', '0000002.npy')
    assert info['segment'] == '03' and info['timestamp'] == '0000002'
    np.testing.assert_array_equal(info['intrinsic'],
                                  [[2015., 0., 960.], [0., 2015., 540.], [0., 0., 1.]])
    np.testing.assert_allclose(info['ground2cam'], apollo_ground2cam(1.9, 0.02))
    assert info['cam_height'] == 1.9 and info['cam_pitch'] == 0.02
    # laneLines are already ground-frame points
    np.testing.assert_allclose(info['lanes_3d'][0], straight_lane(-1.8, 5., 60., z=0.0), atol=1e-6)
    np.testing.assert_array_equal(info['lane_visibility'][1], [1, 1, 1, 1, 0, 0])
    assert info['lane_labels'].tolist() == [1, 1]
    assert dataset.metainfo['classes'] == ('lane_line', )
    test_set = ApolloLaneDataset(data_root=root, split='rare_subset', subset='test')
    assert [test_set.get_data_info(0)['file_path']] == TEST
    np.testing.assert_allclose(test_set.get_data_info(0)['ground2cam'], apollo_ground2cam(1.5, 0.1))


def test_info_files_per_split_and_subset(tmp_path):
    root = str(tmp_path)
    _make_root(root, splits=('standard', 'illus_chg'))
    written = create_apollo_infos(root, root, splits=('standard', 'illus_chg'))
    assert written == [
        apollo_info_path(root, 'standard', 'train'),
        apollo_info_path(root, 'standard', 'test'),
        apollo_info_path(root, 'illus_chg', 'train'),
        apollo_info_path(root, 'illus_chg', 'test')
    ]
    scanned = ApolloLaneDataset(data_root=root, split='illus_chg', subset='train')
    loaded = ApolloLaneDataset(data_root=root,
                               split='illus_chg',
                               subset='train',
                               ann_file='apollo_illus_chg_infos_train.pkl')
    assert len(loaded) == 2
    for idx in range(2):
        np.testing.assert_array_equal(
            loaded.get_data_info(idx)['lanes_3d'][1],
            scanned.get_data_info(idx)['lanes_3d'][1])
    with pytest.raises(LaneDataError, match='metainfo.subset'):
        ApolloLaneDataset(data_root=root,
                          split='illus_chg',
                          subset='test',
                          ann_file='apollo_illus_chg_infos_train.pkl')
    with pytest.raises(FileNotFoundError, match='rare_subset'):
        create_apollo_infos(root, root, splits=('rare_subset', ))
    with pytest.raises(LaneDataError, match='"metainfo.dataset" is \'ApolloSim\', expected'):
        OpenLaneDataset(data_root=root, ann_file='apollo_illus_chg_infos_train.pkl')


def test_full_label_file_via_split_file(tmp_path):
    root = str(tmp_path)
    _make_root(root, splits=('standard', ))
    write_jsonl(osp.join(root, 'laneline_label.json'),
                [apollo_record(name) for name in TRAIN + TEST])
    dataset = ApolloLaneDataset(data_root=root, split_file='laneline_label.json')
    assert [dataset.get_data_info(i)['file_path'] for i in range(3)] == TRAIN + TEST


def _bad_records():
    # Lines are decoded by the core's Gen-LaneNet reader (hsdf_lane_core.apollo_jsonl), the
    # one the Apollo-Sim evaluation uses: JSON has no NaN, and msgspec refuses 1e999.
    huge_pitch = json.dumps(dict(apollo_record(TRAIN[1]), cam_pitch='P')).replace('"P"', '1e999')
    vis = apollo_record(TRAIN[1])
    vis['laneLines_visibility'][0] = [1.0]
    no_height = apollo_record(TRAIN[1])
    del no_height['cam_height']
    ragged = apollo_record(TRAIN[1])
    ragged['laneLines'][0] = [[0.0, 1.0], [0.0, 1.0, 2.0]]
    above_one = apollo_record(TRAIN[1])
    above_one['laneLines_visibility'][0][3] = 2.0
    return [
        ('{"raw_file": "images/03/0000002.jpg", "cam_height": 1.', 'malformed JSON'),
        (huge_pitch, 'field "cam_pitch": number out of range'),
        (vis, 'field "laneLines_visibility[0]" has 1 entries for 12 points'),
        (no_height, 'missing field "cam_height"'),
        (ragged, 'field "laneLines[0][0]": expected `array` of length 3'),
        (above_one, 'field "laneLines_visibility[0]" has values outside [0, 1]'),
    ]


@pytest.mark.parametrize('bad_index', range(6))
def test_bad_records_name_file_line_and_field(tmp_path, bad_index):
    root = str(tmp_path)
    _make_root(root, splits=())
    record, fragment = _bad_records()[bad_index]
    split_file = osp.join(root, 'data_splits', 'standard', 'train.json')
    write_jsonl(split_file, [apollo_record(TRAIN[0]), record])
    with pytest.raises(LaneDataError) as error:
        ApolloLaneDataset(data_root=root)
    assert f'{split_file}:2' in str(error.value) and fragment in str(error.value)
    dataset = ApolloLaneDataset(data_root=root, skip_invalid=True)
    assert len(dataset) == 1 and dataset.num_skipped == 1
    assert dataset.skipped_frames[0][0] == f'{split_file}:2'


def test_missing_files_and_wrong_height_map(tmp_path):
    root = str(tmp_path)
    _make_root(root, splits=('standard', ))
    np.save(osp.join(root, 'map', '03', '0000002.npy'), np.zeros((5, 3), np.float32))
    with pytest.raises(LaneDataError, match=r'0000002.npy: height map has shape \(5, 3\)'):
        ApolloLaneDataset(data_root=root, bev_grid=BEV_GRID)
    dataset = ApolloLaneDataset(data_root=root, bev_grid=BEV_GRID, skip_invalid=True)
    assert len(dataset) == 1 and dataset.num_skipped == 1
    with pytest.raises(FileNotFoundError, match='illus_chg'):
        ApolloLaneDataset(data_root=root, split='illus_chg')
    with pytest.raises(ValueError, match='split must be one of'):
        ApolloLaneDataset(data_root=root, split='random')
