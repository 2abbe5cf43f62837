# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Frames that fail while loading: error, or replaced and counted (training and test mode),
and the metrics report the frames they did not see."""
import numpy as np
import pytest
from lane_fixture_writer import write_openlane_frame

from projects.HSDF_Lane.hsdf_lane.datasets import LaneDataError, OpenLaneDataset
from projects.HSDF_Lane.hsdf_lane.datasets import base_lane_dataset
from projects.HSDF_Lane.hsdf_lane.evaluation.metrics import HeightMapMetric, OpenLaneMetric

SEGMENT = 'segment-7_with_camera_labels'
GRID = dict(forward_range=(3., 5.), lateral_range=(-1., 1.), resolution=0.5)
PIPELINE = [dict(type='LoadLaneImageFromFile'), dict(type='LoadLaneHeightMap', bev_grid=GRID),
            dict(type='PackLaneInputs')]


def _heights():
    heights = np.zeros((2, 4, 4), np.float32)
    heights[0, 2:], heights[1, 2:] = -0.25, 1.0
    return heights


def _root(tmp_path, split, broken=('2000', )):
    """Frames 1000..4000 of ``split``; the images of ``broken`` are cut to 40 bytes."""
    root = str(tmp_path)
    for timestamp in ('1000', '2000', '3000', '4000'):
        write_openlane_frame(root, split, SEGMENT, timestamp, heights=_heights())
    for timestamp in broken:
        image = tmp_path / 'images' / split / SEGMENT / f'{timestamp}.jpg'
        image.write_bytes(image.read_bytes()[:40])
    return root


def _dataset(root, split, **kwargs):
    return OpenLaneDataset(data_root=root, split=split, bev_grid=GRID, pipeline=PIPELINE,
                           **kwargs)


def test_training_frame_that_fails_to_load_is_replaced_logged_and_counted(tmp_path, monkeypatch):
    root = _root(tmp_path, 'training')
    with pytest.raises(LaneDataError, match=f'{SEGMENT}/2000.jpg: image file .*cannot be'):
        _dataset(root, 'training')[1]
    messages = []
    monkeypatch.setattr(base_lane_dataset, 'print_log', lambda msg, **kw: messages.append(msg))
    dataset = _dataset(root, 'training', skip_invalid=True)
    np.random.seed(3)
    out = dataset[1]['data_samples']
    assert out.file_path != f'training/{SEGMENT}/2000.jpg'
    assert out.skipped_frames == [f'training/{SEGMENT}/2000.jpg']
    assert dataset.num_load_skipped == 1
    assert 'skipping frame 1 that failed to load' in messages[0] and '2000.jpg' in messages[0]
    assert 'skipped_frames' not in dataset[0]['data_samples']  # a good frame is untouched


def test_refetching_is_bounded_by_max_refetch(tmp_path):
    root = _root(tmp_path, 'training', broken=('1000', '2000', '3000', '4000'))
    dataset = _dataset(root, 'training', skip_invalid=True, max_refetch=3)
    with pytest.raises(LaneDataError, match='no frame could be loaded after 3 replacements'):
        dataset[0]
    assert dataset.num_load_skipped == 4


def _as_prediction(sample):
    """The sample as the metric sees it, with its GT as the prediction."""
    data = sample.to_dict()
    gt = data['gt_lanes_3d']
    data['pred_lanes_3d'] = dict(points=gt['points'], labels=gt['labels'],
                                 scores=np.ones(len(gt['points'])))
    data['pred_height_map'] = dict(height=data['gt_height_map']['height'])
    return data


def test_test_mode_errors_unless_asked_and_metrics_count_what_they_did_not_see(tmp_path):
    root = _root(tmp_path, 'validation')
    (tmp_path / 'lane3d_1000' / 'validation' / SEGMENT / '4000.json').write_text('{"oops": ')
    with pytest.raises(LaneDataError, match='4000.json: malformed JSON'):
        _dataset(root, 'validation', test_mode=True)
    (tmp_path / 'lane3d_1000' / 'validation' / SEGMENT / '4000.json').unlink()
    with pytest.raises(LaneDataError, match='2000.jpg'):
        _dataset(root, 'validation', test_mode=True)[1]
    write_openlane_frame(root, 'validation', SEGMENT, '5000', heights=_heights())
    (tmp_path / 'lane3d_1000' / 'validation' / SEGMENT / '5000.json').write_text('{"oops": ')
    dataset = _dataset(root, 'validation', test_mode=True, skip_invalid=True)
    assert len(dataset) == 3 and dataset.metainfo['num_invalid_frames'] == 1  # 5000 dropped
    samples = [dataset[idx]['data_samples'] for idx in range(len(dataset))]
    assert [s.file_path.split('/')[-1] for s in samples] == ['1000.jpg', '3000.jpg', '3000.jpg']
    assert samples[1].skipped_frames == [f'validation/{SEGMENT}/2000.jpg']  # the next frame
    for metric in (OpenLaneMetric(), HeightMapMetric(bev_grid=GRID)):
        metric.dataset_meta = dataset.metainfo
        metric.process({}, [_as_prediction(s) for s in samples])
        metrics = metric.compute_metrics(metric.results)
        assert metrics['skipped_frames'] == 2  # 5000 at build time, 2000 while loading
    assert metrics['cells'] == 2 * 8  # frames 1000 and 3000 once each
    clean = OpenLaneMetric()
    clean.dataset_meta = dict(skip_invalid=False, num_invalid_frames=0)
    clean.process({}, [_as_prediction(samples[0])])
    assert 'skipped_frames' not in clean.compute_metrics(clean.results)
