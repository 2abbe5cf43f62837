# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""LaneVisualizationHook: which frames it draws, where they go, and its configuration errors."""
import os.path as osp
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from mmengine.runner import BaseLoop, IterBasedTrainLoop
from mmengine.structures import InstanceData, PixelData
from mmengine.visualization import Visualizer

from projects.HSDF_Lane.hsdf_lane.engine.hooks import LaneVisualizationHook
from projects.HSDF_Lane.hsdf_lane.registry import HOOKS
from projects.HSDF_Lane.hsdf_lane.structures import LaneDataSample
from projects.HSDF_Lane.hsdf_lane.testing import forward_camera
from projects.HSDF_Lane.hsdf_lane.visualization import Lane3DLocalVisualizer

GRID = dict(forward_range=(3.0, 23.0), lateral_range=(-4.0, 4.0), resolution=0.5)


class _EpochLoop(BaseLoop):
    """A built 3-epoch training loop, as far as the hook looks at it."""

    max_epochs = 3

    def __init__(self) -> None:  # no dataloader needed
        pass

    def run(self) -> None:
        pass


def _runner(tmp_path, epoch=3):
    """A runner stand-in whose visualizer is the latest one the test made."""
    return SimpleNamespace(model=SimpleNamespace(bev_grid=GRID), epoch=epoch, iter=0,
                           _train_loop=_EpochLoop(), work_dir=str(tmp_path),
                           timestamp='20260101', visualizer=Visualizer.get_current_instance())


def _samples(tmp_path, count):
    image = np.full((48, 64, 3), 90, np.uint8)
    path = str(tmp_path / 'frame.jpg')
    cv2.imwrite(path, image)
    intrinsic, ground2cam = forward_camera((48, 64))
    samples = []
    for index in range(count):
        sample = LaneDataSample(metainfo=dict(
            intrinsic=intrinsic, ground2cam=ground2cam, img_shape=(48, 64), img_path=path,
            file_path=f'validation/segment-{index // 2}/{index}.jpg'))
        sample.pred_lanes_3d = InstanceData(
            points=[np.stack([np.zeros(5), np.linspace(5, 20, 5), np.zeros(5)], 1)],
            labels=torch.tensor([1]), scores=torch.tensor([0.9]))
        sample.pred_height_map = PixelData(height=torch.zeros(1, 40, 16))
        samples.append(sample)
    return samples


@pytest.fixture
def visualizer(tmp_path):
    vis = Lane3DLocalVisualizer.get_instance(f'hook_test_{tmp_path.name}', save_dir=str(tmp_path),
                                             vis_backends=[dict(type='LocalVisBackend')])
    assert Visualizer.get_current_instance() is vis
    return vis


def test_registered():
    assert HOOKS.get('LaneVisualizationHook') is LaneVisualizationHook


def test_val_frames_every_interval_up_to_max(tmp_path, visualizer):
    hook = LaneVisualizationHook(draw=True, interval=2, max_frames=2)
    runner = _runner(tmp_path)
    hook.before_run(runner)
    assert visualizer.bev_grid.shape == (40, 16)
    hook.before_val_epoch(runner)
    samples = _samples(tmp_path, 7)
    hook.after_val_iter(runner, 0, None, samples[:4])
    hook.after_val_iter(runner, 1, None, samples[4:])
    written = sorted(p.name for p in (tmp_path / 'vis_data' / 'vis_image').iterdir())
    # frames 0, 2 (4 and 6 are over max_frames), named <segment>_<timestamp>_<epoch>
    assert written == ['val_segment-0_0_3.png', 'val_segment-1_2_3.png']


def test_last_epoch_only(tmp_path, visualizer):
    hook = LaneVisualizationHook(draw=True, interval=1, last_epoch_only=True)
    runner = _runner(tmp_path, epoch=2)
    hook.before_run(runner)
    hook.before_val_epoch(runner)
    hook.after_val_iter(runner, 0, None, _samples(tmp_path, 2))
    assert not (tmp_path / 'vis_data' / 'vis_image').exists()
    runner.epoch = 3
    hook.before_val_epoch(runner)
    hook.after_val_iter(runner, 0, None, _samples(tmp_path, 2))
    assert len(list((tmp_path / 'vis_data' / 'vis_image').iterdir())) == 2


def test_last_epoch_only_in_an_iteration_loop(tmp_path, visualizer):
    """An ``IterBasedTrainLoop`` (one nominal epoch) draws in the validation after its last
    iteration only."""
    hook = LaneVisualizationHook(draw=True, interval=1, last_epoch_only=True)
    runner = _runner(tmp_path, epoch=0)
    runner._train_loop = object.__new__(IterBasedTrainLoop)  # only max_iters is read
    runner._train_loop._max_iters, runner._train_loop._max_epochs = 10, 1
    runner.iter = 5
    hook.before_run(runner)
    hook.before_val_epoch(runner)
    hook.after_val_iter(runner, 0, None, _samples(tmp_path, 2))
    assert not (tmp_path / 'vis_data' / 'vis_image').exists()
    runner.iter = 10
    hook.before_val_epoch(runner)
    hook.after_val_iter(runner, 0, None, _samples(tmp_path, 2))
    assert len(list((tmp_path / 'vis_data' / 'vis_image').iterdir())) == 2


def test_test_frames_go_to_the_show_dir(tmp_path, visualizer):
    hook = LaneVisualizationHook(draw=True, interval=3, test_out_dir='show')
    runner = _runner(tmp_path)
    hook.before_run(runner)
    hook.before_test_epoch(runner)
    hook.after_test_iter(runner, 0, None, _samples(tmp_path, 4))
    out = osp.join(str(tmp_path), '20260101', 'show', 'validation')
    assert osp.isfile(osp.join(out, 'segment-0', '0.png'))
    assert osp.isfile(osp.join(out, 'segment-1', '3.png'))
    assert not osp.exists(osp.join(out, 'segment-0', '1.png'))
    assert cv2.imread(osp.join(out, 'segment-1', '3.png')).shape[0] == 720


def test_draw_false_does_nothing(tmp_path, visualizer):
    hook = LaneVisualizationHook()
    runner = _runner(tmp_path)
    hook.before_run(runner)
    hook.after_val_iter(runner, 0, None, _samples(tmp_path, 2))
    assert not (tmp_path / 'vis_data' / 'vis_image').exists()


def test_errors(tmp_path):
    with pytest.raises(ValueError, match='interval'):
        LaneVisualizationHook(interval=0)
    with pytest.raises(ValueError, match='max_frames'):
        LaneVisualizationHook(max_frames=0)
    Visualizer.get_instance(f'plain_{tmp_path.name}')
    with pytest.raises(TypeError, match='Lane3DLocalVisualizer'):
        LaneVisualizationHook(draw=True).before_run(_runner(tmp_path))
