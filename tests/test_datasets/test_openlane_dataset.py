# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import os
import os.path as osp

import numpy as np
import pytest
from lane_fixture_writer import (BEV_GRID, INTRINSIC, default_lanes, straight_lane, waymo_extrinsic,
                                 write_openlane_frame)

from projects.HSDF_Lane.hsdf_lane.datasets.converters import (create_openlane_infos,
                                                              openlane_info_path)
from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import LaneDataError
from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import OpenLaneDataset
from projects.HSDF_Lane.hsdf_lane.registry import DATASETS
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import openlane_ground2cam

SEGMENT_A = 'segment-100_with_camera_labels'
SEGMENT_B = 'segment-200_with_camera_labels'


def _make_root(root):
    frames = [
        write_openlane_frame(root, 'training', SEGMENT_A, '1500'),
        write_openlane_frame(root,
                             'training',
                             SEGMENT_A,
                             '1600',
                             extrinsic=waymo_extrinsic(height=2.1, pitch=-0.01)),
        write_openlane_frame(root, 'training', SEGMENT_B, '1700', lanes=[]),
        write_openlane_frame(root, 'validation', SEGMENT_B, '2500'),
        write_openlane_frame(root, 'validation', SEGMENT_B, '2600'),
    ]
    return frames


def test_scan_parses_frames_into_ground_frame_infos(tmp_path):
    _make_root(str(tmp_path))
    dataset = OpenLaneDataset(data_root=str(tmp_path), split='training', bev_grid=BEV_GRID)
    assert len(dataset) == 3
    info = dataset.get_data_info(1)
    assert info['file_path'] == f'training/{SEGMENT_A}/1600.jpg'
    assert info['img_path'] == osp.join(str(tmp_path), 'images', info['file_path'])
    assert info['height_map_path'] == osp.join(str(tmp_path), 'heightmap_training', SEGMENT_A,
                                               '1600.npy')
    assert info['segment'] == SEGMENT_A and info['timestamp'] == '1600'
    assert info['sample_idx'] == 1
    np.testing.assert_allclose(info['intrinsic'], INTRINSIC)
    extrinsic = waymo_extrinsic(height=2.1, pitch=-0.01)
    np.testing.assert_allclose(info['extrinsic'], extrinsic)
    np.testing.assert_allclose(info['ground2cam'], openlane_ground2cam(extrinsic))
    # lanes come back in the ground frame where the fixture put them (JSON round trip)
    expected = default_lanes()
    assert len(info['lanes_3d']) == 2
    for lane, ref in zip(info['lanes_3d'], expected):
        assert lane.dtype == np.float32 and lane.shape == (12, 3)
        np.testing.assert_allclose(lane, ref['points'], atol=1e-5)
    np.testing.assert_array_equal(info['lane_visibility'][1], np.r_[np.ones(6), np.zeros(6)])
    # right curb 21 merged into 20 by default
    assert info['lane_labels'].dtype == np.int64
    assert info['lane_labels'].tolist() == [1, 20]
    # a frame without lanes is kept with empty lists
    empty = dataset.get_data_info(2)
    assert empty['lanes_3d'] == [] and empty['lane_labels'].shape == (0, )
    assert dataset.num_skipped == 0


def test_metainfo_and_merge_option(tmp_path):
    _make_root(str(tmp_path))
    dataset = DATASETS.build(
        dict(type='OpenLaneDataset',
             data_root=str(tmp_path),
             split='validation',
             merge_curb_categories=False))
    assert len(dataset) == 2
    assert dataset.get_data_info(0)['lane_labels'].tolist() == [1, 21]
    assert len(dataset.metainfo['classes']) == 14
    assert dataset.metainfo['category_ids'] == (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 20, 21)
    assert dataset.metainfo['classes'][-2:] == ('left-curbside', 'right-curbside')
    assert dataset.metainfo['merge_curb_categories'] is False


def test_info_file_start_reads_no_json(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    scanned = OpenLaneDataset(data_root=root, split='training')
    written = create_openlane_infos(root, root, version='lane3d_1000', workers=0)
    assert written == [
        openlane_info_path(root, 'lane3d_1000', 'training'),
        openlane_info_path(root, 'lane3d_1000', 'validation')
    ]
    # delete every annotation JSON: the info file alone must be enough
    for folder, _, files in os.walk(osp.join(root, 'lane3d_1000')):
        for name in files:
            os.remove(osp.join(folder, name))
    loaded = OpenLaneDataset(data_root=root,
                             split='training',
                             ann_file='openlane_lane3d_1000_infos_training.pkl')
    assert len(loaded) == len(scanned) == 3
    for idx in range(3):
        ref, got = scanned.get_data_info(idx), loaded.get_data_info(idx)
        assert got['file_path'] == ref['file_path'] and got['img_path'] == ref['img_path']
        np.testing.assert_array_equal(got['ground2cam'], ref['ground2cam'])
        assert got['lane_labels'].tolist() == ref['lane_labels'].tolist()
        for lane_got, lane_ref in zip(got['lanes_3d'], ref['lanes_3d']):
            np.testing.assert_array_equal(lane_got, lane_ref)
    assert loaded.metainfo['version'] == 'lane3d_1000'
    with pytest.raises(LaneDataError, match='metainfo.split'):
        OpenLaneDataset(data_root=root,
                        split='validation',
                        ann_file='openlane_lane3d_1000_infos_training.pkl')


def test_parallel_conversion_matches_serial(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    serial = create_openlane_infos(root, osp.join(root, 'serial'), splits=('training', ))
    parallel = create_openlane_infos(root,
                                     osp.join(root, 'parallel'),
                                     splits=('training', ),
                                     workers=2)
    a = OpenLaneDataset(data_root=root, split='training', ann_file=serial[0])
    b = OpenLaneDataset(data_root=root, split='training', ann_file=parallel[0])
    assert [a.get_data_info(i)['file_path'] for i in range(3)] == \
        [b.get_data_info(i)['file_path'] for i in range(3)]


def test_scenario_list_and_lane3d_300(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    write_openlane_frame(root, 'validation', SEGMENT_A, '3000', version='lane3d_300')
    list_file = osp.join(root, 'lane3d_1000', 'test', '1000_curve.txt')
    os.makedirs(osp.dirname(list_file))
    with open(list_file, 'w') as handle:
        handle.write(f'validation/{SEGMENT_B}/2600.jpg\n\n')
    scan = OpenLaneDataset(data_root=root,
                           split='validation',
                           scenario_list='lane3d_1000/test/1000_curve.txt')
    assert [scan.get_data_info(0)['file_path']] == [f'validation/{SEGMENT_B}/2600.jpg']
    create_openlane_infos(root, root, splits=('validation', ))
    info_mode = OpenLaneDataset(data_root=root,
                                split='validation',
                                ann_file='openlane_lane3d_1000_infos_validation.pkl',
                                scenario_list=list_file)
    assert len(info_mode) == 1
    assert info_mode.get_data_info(0)['timestamp'] == '2600'
    small = OpenLaneDataset(data_root=root, split='validation', version='lane3d_300')
    assert len(small) == 1 and small.get_data_info(0)['timestamp'] == '3000'
    # a listed frame that is not in the info file is an error, or a counted skip
    with open(list_file, 'a') as handle:
        handle.write(f'validation/{SEGMENT_B}/9999.jpg\n')
    with pytest.raises(LaneDataError, match='9999.jpg'):
        OpenLaneDataset(data_root=root,
                        split='validation',
                        scenario_list=list_file,
                        ann_file='openlane_lane3d_1000_infos_validation.pkl')
    skipping = OpenLaneDataset(data_root=root,
                               split='validation',
                               scenario_list=list_file,
                               ann_file='openlane_lane3d_1000_infos_validation.pkl',
                               skip_invalid=True)
    assert len(skipping) == 1 and skipping.num_skipped == 1


def test_zero_visible_lane_is_kept_in_gt(tmp_path):
    root = str(tmp_path)
    lanes = [dict(points=straight_lane(0.5, 5., 30.), visibility=np.zeros(12), category=2)]
    write_openlane_frame(root, 'training', SEGMENT_A, '1', lanes=lanes)
    info = OpenLaneDataset(data_root=root, split='training').get_data_info(0)
    assert len(info['lanes_3d']) == 1 and info['lane_visibility'][0].sum() == 0
    dropped = OpenLaneDataset(data_root=root, split='training', drop_invisible_points=True)
    lane = dropped.get_data_info(0)['lanes_3d'][0]
    assert lane.shape == (0, 3)
    assert dropped.get_data_info(0)['lane_labels'].tolist() == [2]


def test_serialized_lanes_follow_subsets(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    dataset = OpenLaneDataset(data_root=root, split='training')
    plain = OpenLaneDataset(data_root=root, split='training', serialize_data=False)
    subset = dataset.get_subset([1, 0])
    assert subset.get_data_info(0)['file_path'] == plain.get_data_info(1)['file_path']
    for got, ref in zip(subset.get_data_info(0)['lanes_3d'], plain.get_data_info(1)['lanes_3d']):
        np.testing.assert_array_equal(got, ref)
    # the returned arrays are copies: editing them does not change the dataset
    subset.get_data_info(1)['lanes_3d'][0][:] = 0
    np.testing.assert_array_equal(
        subset.get_data_info(1)['lanes_3d'][0],
        plain.get_data_info(0)['lanes_3d'][0])


def test_empty_scenario_list_gives_empty_dataset(tmp_path):
    root = str(tmp_path)
    _make_root(root)
    list_file = tmp_path / 'night.txt'
    list_file.write_text('')
    dataset = OpenLaneDataset(data_root=root, split='validation', scenario_list=str(list_file))
    assert len(dataset) == 0 and dataset.num_skipped == 0
