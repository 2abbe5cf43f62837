# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The time-budget arithmetic of ``tools/run_demo.py --time-budget`` (pure Python, no torch).

A budget is a wall-clock time for the whole ``run_demo.py`` run. After the calibration has
measured what a training iteration, a validation frame and the fixed steps cost
(:class:`RunCosts`), :func:`plan_schedule` picks the number of epochs and the iterations per
epoch that train the most iterations while the training, the in-loop validations and the final
evaluations still fit what is left of the budget (docs/cpu_demo.md, "Time budget").
"""
import math
import re
from dataclasses import asdict, dataclass
from typing import Optional

_UNITS = {'': 1.0, 's': 1.0, 'm': 60.0, 'h': 3600.0}
_BUDGET = re.compile(r'^\s*(\d+(?:\.\d*)?|\.\d+)\s*([smh]?)\s*$', re.IGNORECASE)


def parse_duration(text: str) -> float:
    """Seconds of a duration written as ``90``, ``90s``, ``15m``, ``1.5h``.

    Args:
        text (str): a positive number with an optional unit ``s``, ``m`` or ``h`` (seconds
            without one).

    Returns:
        float: the duration in seconds.

    Raises:
        ValueError: not a positive duration in that form.
    """
    match = _BUDGET.match(str(text))
    if match is None:
        raise ValueError(f'--time-budget: {text!r} is not a duration such as 90s, 15m, 1h or '
                         'a number of seconds')
    seconds = float(match.group(1)) * _UNITS[match.group(2).lower()]
    if seconds <= 0:
        raise ValueError(f'--time-budget: {text!r} must be longer than 0 s')
    return seconds


def count_validations(max_epochs: int, val_interval: int, val_begin: int = 1) -> int:
    """Validations an mmengine ``EpochBasedTrainLoop`` runs: after every ``val_interval``-th
    epoch from ``val_begin`` on, and always after the last one."""
    if max_epochs < 1 or val_interval < 1:
        raise ValueError(f'max_epochs and val_interval must be >= 1, got {max_epochs} and '
                         f'{val_interval}')
    first = max(1, val_begin)
    if first > max_epochs:
        return 0
    multiples = max_epochs // val_interval - (first - 1) // val_interval
    return multiples + (0 if max_epochs % val_interval == 0 else 1)


#: A schedule with fewer epochs wins if it trains at most this fraction fewer iterations.
ITERATION_TOLERANCE = 0.02
#: A sized schedule warms up for at most this fraction of its iterations.
MAX_WARMUP_FRACTION = 0.1


def scaled_warmup(total_iters: int, config_warmup: int) -> int:
    """Warm-up iterations of a schedule of ``total_iters``: the config's warm-up, but at most
    :data:`MAX_WARMUP_FRACTION` of the schedule (at least 1 iteration when the config warms
    up), so the warm-up always ends well before the cosine does. The demo config's own
    schedule (100 of 1,000 iterations) is exactly at the limit, so a shorter budget schedule
    keeps its proportions and a longer one its 100 iterations."""
    if total_iters < 1 or config_warmup < 0:
        raise ValueError(f'total_iters must be >= 1 and config_warmup >= 0, got {total_iters} '
                         f'and {config_warmup}')
    if config_warmup == 0:
        return 0
    # floor, not round: 'at most a tenth' (16 iterations -> 1, not 2)
    return min(config_warmup, max(1, int(total_iters * MAX_WARMUP_FRACTION)))


@dataclass(frozen=True)
class RunCosts:
    """What the rest of a demo run costs, as measured by the calibration.

    Args:
        seconds_per_iter (float): one training iteration, data loading included.
        seconds_per_val_frame (float): one validation frame (inference and metric update).
        seconds_per_validation (float): fixed cost of one validation pass (loader start, metric
            aggregation, figures).
        train_startup_seconds (float): what the Runner spends before the first iteration
            (building the model, the datasets and the loaders).
        final_seconds (float): everything after training (evaluation of the extra splits, the
            flat-ground baselines, the summary).
        val_frames (int): frames of one in-loop validation.
    """

    seconds_per_iter: float
    seconds_per_val_frame: float
    seconds_per_validation: float
    train_startup_seconds: float
    final_seconds: float
    val_frames: int

    def __post_init__(self) -> None:
        if not self.seconds_per_iter > 0:
            raise ValueError(f'RunCosts.seconds_per_iter must be > 0, got '
                             f'{self.seconds_per_iter}')
        for name in ('seconds_per_val_frame', 'seconds_per_validation',
                     'train_startup_seconds', 'final_seconds', 'val_frames'):
            if getattr(self, name) < 0:
                raise ValueError(f'RunCosts.{name} must be >= 0, got {getattr(self, name)}')

    @property
    def validation_seconds(self) -> float:
        """One in-loop validation pass."""
        return self.seconds_per_validation + self.val_frames * self.seconds_per_val_frame


@dataclass(frozen=True)
class BudgetSchedule:
    """The schedule :func:`plan_schedule` chose, with its predicted durations (seconds).

    Args:
        max_epochs (int): epochs to train.
        iters_per_epoch (int): iterations per epoch.
        frames_per_epoch (int): training frames per epoch (``iters_per_epoch`` batches).
        total_iters (int): ``max_epochs * iters_per_epoch``.
        warmup_iters (int): linear warm-up iterations (:func:`scaled_warmup`).
        validations (int): in-loop validations.
        predicted_iteration_seconds (float): the training iterations alone.
        predicted_train_seconds (float): ``Runner.train()``: startup, iterations, validations.
        predicted_seconds (float): the rest of the run: training plus ``final_seconds``.
        available_seconds (float): what the budget left when the schedule was planned, less the
            safety margin.
    """

    max_epochs: int
    iters_per_epoch: int
    frames_per_epoch: int
    total_iters: int
    warmup_iters: int
    validations: int
    predicted_iteration_seconds: float
    predicted_train_seconds: float
    predicted_seconds: float
    available_seconds: float

    def as_dict(self) -> dict:
        """The fields as a JSON-ready dict."""
        return asdict(self)


def safety_margin(budget_seconds: float) -> float:
    """Seconds kept free of a budget for what the calibration cannot see (machine load, the
    first iteration of each epoch): 4 % of it and at least 5 s."""
    return max(5.0, 0.04 * budget_seconds)


def predict_seconds(costs: RunCosts, max_epochs: int, iters_per_epoch: int,
                    val_interval: int) -> tuple:
    """(iterations, ``Runner.train()``, everything left) in seconds for one schedule."""
    iterations = max_epochs * iters_per_epoch * costs.seconds_per_iter
    train = (costs.train_startup_seconds + iterations
             + count_validations(max_epochs, val_interval) * costs.validation_seconds)
    return iterations, train, train + costs.final_seconds


def plan_schedule(remaining_seconds: float,
                  costs: RunCosts,
                  train_frames: int,
                  batch_size: int,
                  val_interval: int,
                  config_warmup: int,
                  margin_seconds: float = 0.0,
                  max_epochs_cap: Optional[int] = None) -> BudgetSchedule:
    """The schedule that trains the most iterations within ``remaining_seconds``.

    For every epoch count E the iterations per epoch are the most that fit (at most a full
    pass over the training frames). The smallest E whose iterations in all are within
    :data:`ITERATION_TOLERANCE` of the most any E reaches wins: fewer validations and fuller
    epochs (every training frame seen) are worth a few iterations.

    Args:
        remaining_seconds (float): what is left of the budget now.
        costs (RunCosts): the measured costs.
        train_frames (int): training frames (a full epoch passes over all of them).
        batch_size (int): training batch size (frames per iteration; the last batch of a full
            epoch may be smaller).
        val_interval (int): ``train_cfg.val_interval``.
        config_warmup (int): the config's warm-up iterations (:func:`scaled_warmup`).
        margin_seconds (float): kept free (:func:`safety_margin`).
        max_epochs_cap (int, optional): never more epochs than this.

    Returns:
        BudgetSchedule: the chosen schedule.

    Raises:
        ValueError: not even one epoch of one iteration fits; the message gives the costs.
    """
    if train_frames < 1 or batch_size < 1:
        raise ValueError(f'train_frames and batch_size must be >= 1, got {train_frames} and '
                         f'{batch_size}')
    full_iters_per_epoch = -(-train_frames // batch_size)
    available = remaining_seconds - margin_seconds
    fixed = costs.train_startup_seconds + costs.final_seconds
    cap = max_epochs_cap or max(1, int(available / costs.seconds_per_iter) + 1)
    totals = []  # (epochs, iterations per epoch) that fit, by epochs
    for epochs in range(1, cap + 1):
        spare = available - fixed - count_validations(epochs, val_interval) * \
            costs.validation_seconds
        iters = min(full_iters_per_epoch,
                    int(math.floor(spare / (epochs * costs.seconds_per_iter))))
        if iters < 1:
            break
        totals.append((epochs, iters))
    best = None
    if totals:
        most = max(epochs * iters for epochs, iters in totals)
        best = next((epochs, iters) for epochs, iters in totals
                    if epochs * iters >= (1.0 - ITERATION_TOLERANCE) * most)
    if best is None:
        need = fixed + costs.validation_seconds + costs.seconds_per_iter
        raise ValueError(
            f'--time-budget: {remaining_seconds:.0f} s are left but one epoch of one iteration '
            f'needs {need:.0f} s (startup {costs.train_startup_seconds:.0f} s, a validation '
            f'{costs.validation_seconds:.0f} s, after training {costs.final_seconds:.0f} s, an '
            f'iteration {costs.seconds_per_iter:.2f} s) plus a margin of {margin_seconds:.0f} s')
    epochs, iters = best
    total = epochs * iters
    iteration_s, train_s, all_s = predict_seconds(costs, epochs, iters, val_interval)
    return BudgetSchedule(max_epochs=epochs,
                          iters_per_epoch=iters,
                          frames_per_epoch=min(train_frames, iters * batch_size),
                          total_iters=total,
                          warmup_iters=scaled_warmup(total, config_warmup),
                          validations=count_validations(epochs, val_interval),
                          predicted_iteration_seconds=iteration_s,
                          predicted_train_seconds=train_s,
                          predicted_seconds=all_s,
                          available_seconds=available)
