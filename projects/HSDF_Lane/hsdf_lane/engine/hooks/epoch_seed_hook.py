# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneEpochSeedHook``: reseed every RNG at the start of each training epoch."""
from typing import Optional

from mmengine.dist import get_rank
from mmengine.hooks import Hook
from mmengine.runner.utils import set_random_seed

from ...registry import HOOKS


@HOOKS.register_module()
class LaneEpochSeedHook(Hook):
    """Seed Python, NumPy and torch with ``seed + epoch`` (+ rank) before every epoch.

    mmengine checkpoints do not store RNG states, so after ``--resume`` dropout masks and
    augmentations in the main process would follow a different stream than in an uninterrupted
    run. Reseeding per epoch makes each epoch's randomness a function of (seed, epoch, rank)
    only, so a run resumed at an epoch boundary continues exactly as the uninterrupted one (with
    ``randomness.deterministic=True`` on CPU; dataloader workers are reseeded by mmengine when
    they start, so use ``persistent_workers=False`` for exact resumes with ``num_workers > 0``).

    Args:
        seed (int, optional): base seed; defaults to the Runner's seed.
    """

    priority = 'VERY_HIGH'

    def __init__(self, seed: Optional[int] = None) -> None:
        self.seed = seed

    def before_train_epoch(self, runner) -> None:
        base = runner.seed if self.seed is None else self.seed
        deterministic = bool(runner.cfg.get('randomness', {}).get('deterministic', False))
        set_random_seed(base + runner.epoch + 1000 * get_rank(), deterministic=deterministic)
