# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneSkippedFramesHook``: report per training epoch the frames skipped while loading."""
import logging
from typing import List, Optional, Sequence

import torch
from mmengine.dist import all_reduce
from mmengine.hooks import Hook

from ...registry import HOOKS


def skipped_frames_of_batch(data_batch) -> List[str]:
    """The ``skipped_frames`` metainfo of every data sample of a batch (file paths)."""
    samples = data_batch.get('data_samples') if isinstance(data_batch, dict) else None
    names: List[str] = []
    for sample in samples if isinstance(samples, Sequence) else []:
        metainfo = getattr(sample, 'metainfo', None) or {}
        names.extend(metainfo.get('skipped_frames', ()))
    return names


@HOOKS.register_module()
class LaneSkippedFramesHook(Hook):
    """Count the frames that failed to load and were replaced, and report them every epoch.

    With ``skip_invalid=True`` a lane dataset replaces a frame whose loading raises
    :class:`LaneDataError` and lists it in the replacement's ``skipped_frames`` metainfo
    (``BaseLaneDataset.__getitem__``). The count travels with the batches, so it is exact with
    dataloader workers; at the end of each epoch it is summed over the ranks, logged
    (a warning when non-zero, with the first file names) and written as the scalar
    ``train/skipped_frames`` (TensorBoard, ``scalars.json``). See docs/robustness.md.

    Args:
        max_names (int): file names quoted in the epoch report. Defaults to 5.
    """

    priority = 'NORMAL'

    def __init__(self, max_names: int = 5) -> None:
        self.max_names = max_names
        self.epoch_names: List[str] = []
        self.total = 0

    def before_train(self, runner) -> None:
        self.total = int(runner.message_hub.get_info('skipped_frames_total', 0))

    def before_train_epoch(self, runner) -> None:
        self.epoch_names = []

    def after_train_iter(self,
                         runner,
                         batch_idx: int,
                         data_batch=None,
                         outputs: Optional[dict] = None) -> None:
        self.epoch_names.extend(skipped_frames_of_batch(data_batch))

    def after_train_epoch(self, runner) -> None:
        count = torch.tensor(float(len(self.epoch_names)), dtype=torch.float64)
        all_reduce(count)
        num = int(count.item())
        self.total += num
        if num:
            names = ', '.join(self.epoch_names[:self.max_names]) or '(other ranks)'
            runner.logger.log(
                logging.WARNING,
                f'Epoch {runner.epoch + 1}: {num} frame load(s) failed and were replaced '
                f'(skip_invalid=True; {self.total} in this run); this rank: {names}')
        else:
            runner.logger.info(f'Epoch {runner.epoch + 1}: 0 frames skipped while loading')
        runner.visualizer.add_scalars({'train/skipped_frames': num}, step=runner.iter)
        runner.message_hub.update_info('skipped_frames_total', self.total)
