# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``TimeBudgetHook``: train until a wall-clock budget ends, the learning rate annealed over it."""
import math
import time
from typing import List, Optional

from mmengine.hooks import Hook
from mmengine.runner import IterBasedTrainLoop

from ...registry import HOOKS

#: A validation frame's cost relative to a training frame's, before one is measured (a
#: forward pass without backward, post-processing and metric included: well below this).
VAL_FRAME_COST = 0.5


@HOOKS.register_module()
class TimeBudgetHook(Hook):
    """Size an ``IterBasedTrainLoop`` to a wall-clock budget while it runs.

    Before every iteration the hook re-plans the total number of iterations from what is left
    until ``end_time`` and the measured costs: the mean seconds per iteration over the last
    ``window`` iterations (data loading included, validations excluded) and the seconds of the
    latest validation pass. It keeps free, for after training, the final validation, the
    ``extra_eval_frames`` frames the caller evaluates after ``Runner.train()`` (at
    ``extra_eval_factor`` times the validation cost per frame) and ``margin`` seconds,
    subtracts the in-loop validations still to come every ``val_interval`` iterations (with
    ``val_each_pass`` set to one pass over the training set when training starts), and writes
    the plan into the loop's ``max_iters``. Once the
    next iteration would end after that point, it is the last one: the loop validates and the
    checkpoint hook saves (``save_last``) as after any planned last iteration. Until the first
    validation has run its cost is estimated as the frames of the validation set at
    :data:`VAL_FRAME_COST` of the training cost per frame. That estimate can be far off (the
    post-processing, the metrics and the figures do not scale with the training step), so when
    the plan would reach its end before the first in-loop validation, the hook runs one
    validation after ``probe_after`` iterations to measure it: the end is then planned from
    measured costs only.

    The learning rate of every parameter group is ``base * warmup * cosine``: a linear
    warm-up from ``warmup_start_factor`` over ``min(warmup_iters, max_warmup_fraction *
    total)`` iterations, and ``0.5 * (1 + cos(pi * iter / total))`` over the planned total, so
    it reaches 0 at the last iteration whatever the machine's speed. The config's
    ``param_scheduler`` must be off (``None``): this hook is the schedule.

    Args:
        end_time (float): ``time.time()`` by which everything after training must be done.
        margin (float): seconds kept free besides. Defaults to 0.
        extra_eval_frames (int): frames evaluated after training besides the final validation.
        extra_eval_factor (float): their cost per frame relative to a validation frame.
        val_each_pass (bool): validate after every pass over the training set. Defaults to
            True (else the loop's ``val_interval`` stays).
        warmup_iters (int): warm-up length before the cap. Defaults to 0 (none).
        warmup_start_factor (float): learning-rate factor of the first iteration.
        max_warmup_fraction (float): the warm-up is at most this fraction of the total.
        window (int): iterations of the moving mean of the iteration time. Defaults to 50.
        probe_after (int): iterations after which a validation is run to measure its cost when
            no in-loop validation would come before the planned end. Defaults to 3.
    """

    priority = 'HIGH'

    def __init__(self,
                 end_time: float,
                 margin: float = 0.0,
                 extra_eval_frames: int = 0,
                 extra_eval_factor: float = 1.0,
                 val_each_pass: bool = True,
                 warmup_iters: int = 0,
                 warmup_start_factor: float = 1e-2,
                 max_warmup_fraction: float = 0.1,
                 window: int = 50,
                 probe_after: int = 3) -> None:
        if min(margin, extra_eval_frames, extra_eval_factor, warmup_iters) < 0 or window < 1:
            raise ValueError(f'TimeBudgetHook: margin, extra_eval_frames, extra_eval_factor and '
                             f'warmup_iters must be >= 0, window >= 1; got {margin}, '
                             f'{extra_eval_frames}, {extra_eval_factor}, {warmup_iters}, '
                             f'{window}')
        self.end_time, self.margin = end_time, margin
        self.extra_eval_frames, self.extra_eval_factor = extra_eval_frames, extra_eval_factor
        self.val_each_pass = val_each_pass
        self.reserve_factor = 1.0  # validation passes kept for after training (before_train)
        self.warmup_iters, self.warmup_start_factor = warmup_iters, warmup_start_factor
        self.max_warmup_fraction, self.window = max_warmup_fraction, window
        self.probe_after = max(1, probe_after)
        self.probed = False  # whether a validation was run to measure its cost
        self.iter_seconds: List[float] = []
        self.val_seconds: Optional[float] = None
        self.planned_iters: Optional[int] = None
        self._base_lrs: List[float] = []
        self._stamp: Optional[float] = None
        self._val_start = 0.0
        self._val_time = 0.0  # validation seconds since the last stamp

    def before_train(self, runner) -> None:
        if not isinstance(runner.train_loop, IterBasedTrainLoop):
            raise TypeError('TimeBudgetHook needs train_cfg of type IterBasedTrainLoop')
        if runner.param_schedulers:
            raise ValueError('TimeBudgetHook sets the learning rate: set param_scheduler=None')
        self._base_lrs = [group['lr'] for group in runner.optim_wrapper.param_groups]
        loop = runner.train_loop
        if self.val_each_pass:
            loop.val_interval = len(runner.train_dataloader)
            loop.dynamic_intervals = [loop.val_interval]  # what the loop re-reads each iteration
        val_frames = max(len(runner.val_loop.dataloader.dataset), 1)
        self.reserve_factor = 1.0 + self.extra_eval_factor * self.extra_eval_frames / val_frames

    def before_train_iter(self, runner, batch_idx: int, data_batch=None) -> None:
        now = time.time()
        if self._stamp is not None:  # the previous iteration with its data, without validations
            self.iter_seconds.append(now - self._stamp - self._val_time)
        self._stamp, self._val_time = now, 0.0
        if self.iter_seconds:
            self.planned_iters = self.plan(runner, now)
            runner.train_loop._max_iters = self.planned_iters
        self._set_lr(runner, runner.iter)

    def after_train_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        """Measure a validation now if none would come before the planned end."""
        done = runner.iter + 1  # iterations finished (the loop counts this one after the hooks)
        loop = runner.train_loop
        if (self.val_seconds is None and not self.probed and runner.val_loop is not None
                and self.planned_iters is not None and done >= self.probe_after
                and done < self.planned_iters and loop.val_interval >= self.planned_iters):
            self.probed = True
            runner.val_loop.run()
            runner.model.train()

    def before_val_epoch(self, runner) -> None:
        self._val_start = time.time()

    def after_val_epoch(self, runner, metrics=None) -> None:
        self.val_seconds = time.time() - self._val_start
        self._val_time += self.val_seconds

    @property
    def seconds_per_iter(self) -> Optional[float]:
        """Mean of the last ``window`` iteration times after the first, which includes the
        loaders' start (that one alone, an overestimate, while it is the only one; None
        before it)."""
        recent = self.iter_seconds[1:][-self.window:] or self.iter_seconds[:1]
        return sum(recent) / len(recent) if recent else None

    def validation_estimate(self, runner) -> float:
        """Seconds of one validation pass: the latest measured, else :data:`VAL_FRAME_COST` of
        the training cost of as many frames as the validation set has."""
        if self.val_seconds is not None:
            return self.val_seconds
        frames = len(runner.val_loop.dataloader.dataset)
        return VAL_FRAME_COST * frames * self.seconds_per_iter / runner.train_dataloader.batch_size

    def plan(self, runner, now: float) -> int:
        """The total iterations that end training ``reserve`` seconds before ``end_time``."""
        seconds, val = self.seconds_per_iter, self.validation_estimate(runner)
        left = self.end_time - now - self.reserve_factor * val - self.margin
        interval, done = runner.train_loop.val_interval, runner.iter

        def cost(more: int) -> float:  # the iterations and the validations between them
            return more * seconds + val * max(0, (done + more - 1) // interval -
                                              done // interval)

        low, high = 0, max(0, int(left / seconds))  # the most iterations whose cost fits
        while low < high:
            middle = (low + high + 1) // 2
            low, high = (middle, high) if cost(middle) <= left else (low, middle - 1)
        return done + max(1, low)  # the coming iteration always runs

    def _set_lr(self, runner, index: int) -> None:
        total = self.planned_iters or runner.train_loop.max_iters
        warmup = min(self.warmup_iters, max(1, int(self.max_warmup_fraction * total)))
        factor = 0.5 * (1.0 + math.cos(math.pi * min(index / total, 1.0)))
        if warmup and index < warmup:
            start = self.warmup_start_factor
            factor *= start + (1.0 - start) * index / warmup
        for group, base in zip(runner.optim_wrapper.param_groups, self._base_lrs):
            group['lr'] = base * factor

    @property
    def warmup_length(self) -> int:
        """Warm-up iterations of the final plan."""
        total = self.planned_iters or 1
        return min(self.warmup_iters, max(1, int(self.max_warmup_fraction * total)))
