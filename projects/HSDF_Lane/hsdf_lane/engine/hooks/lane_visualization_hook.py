# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneVisualizationHook``: draw validation/test frames with :class:`Lane3DLocalVisualizer`."""
import os
import os.path as osp
from typing import Optional, Sequence

import mmcv
from mmengine.fileio import get
from mmengine.hooks import Hook
from mmengine.logging import print_log
from mmengine.model import is_model_wrapper
from mmengine.runner import BaseLoop, IterBasedTrainLoop

from ...evaluation.functional import frame_key
from ...registry import HOOKS
from ...visualization import Lane3DLocalVisualizer


def frame_name(sample, index: int) -> str:
    """``<split>/<segment>/<timestamp>`` of a sample (its ``file_path`` without extension)."""
    path = sample.metainfo.get('file_path') or sample.metainfo.get('img_path') or f'{index:06d}'
    return frame_key(str(path))


@HOOKS.register_module()
class LaneVisualizationHook(Hook):
    """Draw every ``interval``-th validation or test frame (the mmdet visualisation hook pattern).

    Validation frames go to the visualizer's backends (``LocalVisBackend``: PNGs under
    ``<work_dir>/<timestamp>/vis_data/vis_image/``, ``TensorboardVisBackend``: image summaries)
    as ``val_<segment>_<timestamp>`` at step = epoch. Test frames are written as PNGs to
    ``test_out_dir`` (relative to ``<work_dir>/<timestamp>/``, the mmdet convention, keeping the
    ``<split>/<segment>/`` folders) or, without it, to the backends. ``tools/test.py --show-dir
    DIR [--show-interval N]`` turns it on. The runner's visualizer must be a
    :class:`Lane3DLocalVisualizer` (``visualizer.type`` in the config); its BEV grid is taken
    from the model. See ``docs/inference_and_visualization.md``.

    Args:
        draw (bool): draw at all. Defaults to False (the hook then costs nothing).
        interval (int): draw frames ``0, interval, 2 * interval, ...`` of each run.
        max_frames (int, optional): at most this many frames per validation/test run.
        last_epoch_only (bool): during training, draw only in the validation after the last
            epoch (and in any validation run after training).
        score_thr (float): hide predicted lanes scored below it.
        draw_gt (bool): also draw GT lanes and height maps. Defaults to True.
        show (bool): open a window per frame. Defaults to False.
        wait_time (float): seconds a shown window stays open.
        test_out_dir (str, optional): directory of the test PNGs.
        backend_args (dict, optional): mmengine fileio arguments for reading the images.
    """

    priority = 'NORMAL'

    def __init__(self,
                 draw: bool = False,
                 interval: int = 50,
                 max_frames: Optional[int] = None,
                 last_epoch_only: bool = False,
                 score_thr: float = 0.0,
                 draw_gt: bool = True,
                 show: bool = False,
                 wait_time: float = 0.0,
                 test_out_dir: Optional[str] = None,
                 backend_args: Optional[dict] = None) -> None:
        if interval < 1:
            raise ValueError(f'LaneVisualizationHook: interval must be >= 1, got {interval}')
        if max_frames is not None and max_frames < 1:
            raise ValueError(f'LaneVisualizationHook: max_frames must be >= 1, got {max_frames}')
        self.draw, self.interval, self.max_frames = draw, int(interval), max_frames
        self.last_epoch_only, self.score_thr, self.draw_gt = last_epoch_only, score_thr, draw_gt
        self.show, self.wait_time = show, wait_time
        self.test_out_dir, self.backend_args = test_out_dir, backend_args
        self._visualizer: Optional[Lane3DLocalVisualizer] = None
        self._seen = self._drawn = 0

    def before_run(self, runner) -> None:
        if not (self.draw or self.show):
            return
        visualizer = runner.visualizer  # the runner's own, not the process's latest one
        if not isinstance(visualizer, Lane3DLocalVisualizer):
            raise TypeError('LaneVisualizationHook needs visualizer=dict(type='
                            f"'Lane3DLocalVisualizer', ...) in the config, got "
                            f'{type(visualizer).__name__}')
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        visualizer.set_bev_grid(model.bev_grid)
        self._visualizer = visualizer

    def _reset(self, runner=None) -> None:
        self._seen = self._drawn = 0

    before_val_epoch = before_test_epoch = _reset

    def _in_last_epoch(self, runner) -> bool:
        loop = runner._train_loop
        if not isinstance(loop, BaseLoop):  # not training: validation of a finished model
            return True
        if hasattr(loop, 'max_epochs') and not isinstance(loop, IterBasedTrainLoop):
            return runner.epoch >= loop.max_epochs
        return runner.iter >= loop.max_iters

    def _selected(self, outputs: Sequence) -> list:
        """(global index, sample) of the samples of a batch that are drawn."""
        chosen = []
        for sample in outputs:
            index, self._seen = self._seen, self._seen + 1
            if index % self.interval:
                continue
            if self.max_frames is not None and self._drawn >= self.max_frames:
                continue
            self._drawn += 1
            chosen.append((index, sample))
        return chosen

    def _image(self, sample):
        path = sample.metainfo.get('img_path')
        if path is None:
            raise KeyError('LaneVisualizationHook: the data sample has no img_path metainfo')
        return mmcv.imfrombytes(get(path, backend_args=self.backend_args), channel_order='rgb')

    def _draw(self, name: str, sample, step: int, out_file: Optional[str] = None) -> None:
        self._visualizer.add_datasample(name, self._image(sample), data_sample=sample,
                                        draw_gt=self.draw_gt, show=self.show,
                                        wait_time=self.wait_time, out_file=out_file,
                                        pred_score_thr=self.score_thr, step=step)

    def after_val_iter(self, runner, batch_idx: int, data_batch=None,
                       outputs: Optional[Sequence] = None) -> None:
        if self._visualizer is None or not outputs:
            return
        if self.last_epoch_only and not self._in_last_epoch(runner):
            return
        for index, sample in self._selected(outputs):
            name = 'val_' + frame_name(sample, index).split('/', 1)[-1].replace('/', '_')
            self._draw(name, sample, step=runner.epoch)

    def after_test_iter(self, runner, batch_idx: int, data_batch=None,
                        outputs: Optional[Sequence] = None) -> None:
        if self._visualizer is None or not outputs:
            return
        out_dir = None
        if self.test_out_dir is not None:
            out_dir = osp.join(runner.work_dir, runner.timestamp, self.test_out_dir)
        for index, sample in self._selected(outputs):
            name = frame_name(sample, index)
            out_file = None
            if out_dir is not None:
                out_file = osp.join(out_dir, name + '.png')
                os.makedirs(osp.dirname(out_file), exist_ok=True)
            self._draw('test_' + name.replace('/', '_'), sample, step=index, out_file=out_file)

    def after_test_epoch(self, runner, metrics=None) -> None:
        if self._visualizer is not None and self.test_out_dir is not None:
            print_log(f'LaneVisualizationHook: drew {self._drawn} test frames into '
                      f'{osp.join(runner.work_dir, runner.timestamp, self.test_out_dir)}',
                      logger='current')
