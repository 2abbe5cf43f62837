# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneCheckpointHook``: mmengine's ``CheckpointHook`` with crash-safe (atomic) saves."""
from mmengine.dist import is_main_process
from mmengine.fileio import LocalBackend
from mmengine.hooks import CheckpointHook

from ...registry import HOOKS
from ..checkpoint_files import atomic_checkpoint_saves, remove_stale_temp_files


@HOOKS.register_module()
class LaneCheckpointHook(CheckpointHook):
    """``CheckpointHook`` whose checkpoints are written to a temporary file and renamed.

    Same arguments and behaviour as :class:`mmengine.hooks.CheckpointHook`; every checkpoint
    it saves (interval, last and ``save_best`` ones) goes through
    :func:`~projects.HSDF_Lane.hsdf_lane.engine.checkpoint_files.atomic_checkpoint_saves`, so
    a run killed while saving leaves either the complete new file or none, never a truncated
    ``epoch_N.pth``. Temporary files of such a killed save are removed when training starts.
    ``last_checkpoint`` is still written by mmengine; ``tools/train.py --resume`` copes with
    it naming a missing, empty or corrupt file by falling back to the newest readable
    checkpoint (docs/robustness.md).
    """

    def before_train(self, runner) -> None:
        super().before_train(runner)
        if (is_main_process() and isinstance(self.file_backend, LocalBackend)
                and self.file_backend.isdir(self.out_dir)):
            for path in remove_stale_temp_files(self.out_dir):
                runner.logger.warning(f'removed {path}, left by a save that did not finish')

    def _save_checkpoint_with_step(self, runner, step, meta) -> None:
        with atomic_checkpoint_saves(runner, self.backend_args):
            super()._save_checkpoint_with_step(runner, step, meta)

    def _save_best_checkpoint(self, runner, metrics) -> None:
        with atomic_checkpoint_saves(runner, self.backend_args):
            super()._save_best_checkpoint(runner, metrics)
