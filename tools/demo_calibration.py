# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Calibration and timing of ``tools/run_demo.py --time-budget`` (docs/cpu_demo.md,
"Time budget").

:func:`calibrate` builds the demo's model, loaders, optimizer and evaluator from the config the
way the Runner does, times one warm-up and ``iters`` training iterations, a few validation
batches and the dataset pipeline, and returns what they cost. The calibration model is thrown
away: the Runner then trains from the config's own initialisation, so a budgeted run equals a
run with the same schedule given by ``--cfg-options``. :class:`RunTimingHook` records what the
real run's epochs and validations took, for the predicted-vs-actual line of the summary.
"""
import copy
import time
from dataclasses import asdict, dataclass
from typing import List, Optional

from mmengine.hooks import Hook


@dataclass
class Calibration:
    """Measured costs (seconds) of the calibration.

    Args:
        model_build_seconds (float): building the model.
        train_dataset_seconds (float): building the training loader (parsing its dataset).
        val_dataset_seconds (float): building the validation loader.
        warmup_iter_seconds (float): the first training iteration (loader start included).
        iter_seconds (list[float]): the timed training iterations after it (data included).
        val_warmup_seconds (float): the first validation batch (loader start included).
        val_batch_seconds (list[float]): the timed validation batches after it.
        val_batch_frames (int): frames of those timed validation batches.
        metric_seconds (float): the evaluator's aggregation over the timed batches.
        pipeline_frame_seconds (float): one frame through the test pipeline (``dataset[i]``).
        train_frames (int): frames of the training set.
        val_frames (int): frames of the validation set.
        batch_size (int): training batch size.
        total_seconds (float): the whole calibration.
    """

    model_build_seconds: float
    train_dataset_seconds: float
    val_dataset_seconds: float
    warmup_iter_seconds: float
    iter_seconds: List[float]
    val_warmup_seconds: float
    val_batch_seconds: List[float]
    val_batch_frames: int
    metric_seconds: float
    pipeline_frame_seconds: float
    train_frames: int
    val_frames: int
    batch_size: int
    total_seconds: float

    @property
    def seconds_per_iter(self) -> float:
        """Mean of the timed training iterations."""
        return sum(self.iter_seconds) / len(self.iter_seconds)

    @property
    def seconds_per_val_frame(self) -> float:
        """Validation seconds per frame over the timed batches."""
        return sum(self.val_batch_seconds) / max(self.val_batch_frames, 1)

    def as_dict(self) -> dict:
        """The fields and the two rates as a JSON-ready dict."""
        return dict(asdict(self), seconds_per_iter=self.seconds_per_iter,
                    seconds_per_val_frame=self.seconds_per_val_frame)


def _cycle(loader):
    """Batches of ``loader`` without end (the set may be smaller than the calibration)."""
    while True:
        yielded = False
        for batch in loader:
            yielded = True
            yield batch
        if not yielded:
            raise ValueError('calibration: the training loader yields no batch (empty dataset)')


def _timed(function, *args):
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def _build_model(cfg):
    from mmengine.device import get_device
    from mmengine.registry import MODELS
    model = MODELS.build(copy.deepcopy(cfg.model))
    model.init_weights()
    return model.to(get_device())


def _time_training(model, cfg, loader, iters: int):
    from mmengine.optim import build_optim_wrapper
    optim_wrapper = build_optim_wrapper(model, copy.deepcopy(cfg.optim_wrapper))
    model.train()
    batches = _cycle(loader)
    times = []
    for _ in range(iters + 1):
        start = time.perf_counter()
        model.train_step(next(batches), optim_wrapper)
        times.append(time.perf_counter() - start)
    return times[0], times[1:]


def _time_validation(model, cfg, loader, batches: int):
    """(first batch s, later batch s, their frames, metric aggregation s) of validation."""
    import torch
    from mmengine.evaluator import Evaluator
    metrics = copy.deepcopy(cfg.val_evaluator)
    for metric in metrics if isinstance(metrics, list) else [metrics]:
        metric.pop('scenario_lists', None)  # a few frames: the lists would only warn
    evaluator = Evaluator(metrics)
    evaluator.dataset_meta = loader.dataset.metainfo
    model.eval()
    times, counts = [], []
    iterator = iter(loader)
    with torch.no_grad():
        for _ in range(batches + 1):
            start = time.perf_counter()
            batch = next(iterator, None)
            if batch is None:
                break
            outputs = model.val_step(batch)
            evaluator.process(data_samples=outputs, data_batch=batch)
            times.append(time.perf_counter() - start)
            counts.append(len(outputs))
    if not times:
        raise ValueError('calibration: the validation loader yields no batch (empty dataset)')
    start = time.perf_counter()
    evaluator.evaluate(sum(counts))
    metric_seconds = time.perf_counter() - start
    if len(times) == 1:  # a one-batch set: its only batch is both warm-up and sample
        return times[0], times, counts[0], metric_seconds
    return times[0], times[1:], sum(counts[1:]), metric_seconds


def _time_pipeline(dataset, frames: int = 2) -> float:
    start = time.perf_counter()
    count = min(frames, len(dataset))
    for index in range(count):
        dataset[index]
    return (time.perf_counter() - start) / max(count, 1)


def calibrate(cfg, iters: int = 5, val_batches: int = 2, seed: Optional[int] = 0) -> Calibration:
    """Time the demo's training and validation steps on a throw-away copy of the model.

    Args:
        cfg (mmengine.Config): the run's config (schedule not yet sized; not modified).
        iters (int): timed training iterations after one warm-up iteration.
        val_batches (int): timed validation batches after one warm-up batch.
        seed (int, optional): seed of the loaders' samplers and workers.

    Returns:
        Calibration: the measured costs.
    """
    if iters < 1 or val_batches < 1:
        raise ValueError(f'calibration: iters and val_batches must be >= 1, got {iters} and '
                         f'{val_batches}')
    from mmengine.registry import init_default_scope
    from mmengine.runner import Runner
    from mmengine.utils.dl_utils import set_multi_processing
    start = time.perf_counter()
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    set_multi_processing(**cfg.get('env_cfg', {}).get('mp_cfg', {}), distributed=False)
    model, model_s = _timed(_build_model, cfg)
    train_loader, train_s = _timed(Runner.build_dataloader, copy.deepcopy(cfg.train_dataloader),
                                   seed)
    val_loader, val_s = _timed(Runner.build_dataloader, copy.deepcopy(cfg.val_dataloader), seed)
    warmup, iter_times = _time_training(model, cfg, train_loader, iters)
    val_warmup, val_times, timed_frames, metric_s = _time_validation(model, cfg, val_loader,
                                                                   val_batches)
    pipeline_s = _time_pipeline(val_loader.dataset)
    train_frames, val_frames = len(train_loader.dataset), len(val_loader.dataset)
    del train_loader, val_loader, model
    return Calibration(model_build_seconds=model_s,
                       train_dataset_seconds=train_s,
                       val_dataset_seconds=val_s,
                       warmup_iter_seconds=warmup,
                       iter_seconds=iter_times,
                       val_warmup_seconds=val_warmup,
                       val_batch_seconds=val_times,
                       val_batch_frames=timed_frames,
                       metric_seconds=metric_s,
                       pipeline_frame_seconds=pipeline_s,
                       train_frames=train_frames,
                       val_frames=val_frames,
                       batch_size=int(cfg.train_dataloader.batch_size),
                       total_seconds=time.perf_counter() - start)


class RunTimingHook(Hook):
    """Wall-clock seconds of every training epoch and validation pass of a run.

    ``epoch_seconds[i]`` spans ``before_train_epoch`` to ``after_train_epoch`` of epoch i (its
    iterations with their data loading, and the epoch's hooks such as checkpoint saving);
    ``val_seconds[i]`` spans one validation pass. ``last_val_metrics`` keeps the metrics of the
    latest validation, i.e. those of the final checkpoint once training ends (mmengine's epoch
    loop always validates after the last epoch).
    """

    priority = 'LOWEST'

    def __init__(self) -> None:
        self.epoch_seconds: List[float] = []
        self.val_seconds: List[float] = []
        self.iterations = 0
        self.last_val_metrics: Optional[dict] = None
        self._start = None

    def before_train_epoch(self, runner) -> None:
        self._start = time.perf_counter()

    def after_train_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        self.iterations += 1

    def after_train_epoch(self, runner) -> None:
        self.epoch_seconds.append(time.perf_counter() - self._start)

    def before_val_epoch(self, runner) -> None:
        self._start = time.perf_counter()

    def after_val_epoch(self, runner, metrics: Optional[dict] = None) -> None:
        self.val_seconds.append(time.perf_counter() - self._start)
        self.last_val_metrics = dict(metrics or {})

    @property
    def seconds_per_iter(self) -> Optional[float]:
        """Training-epoch seconds per iteration (None before the first epoch ends)."""
        if not self.iterations or not self.epoch_seconds:
            return None
        return sum(self.epoch_seconds) / self.iterations


def run_costs(calibration: Calibration, val_frames: int, extra_eval_frames: int = 0):
    """:class:`~demo_budget.RunCosts` of a run from its calibration.

    The Runner repeats the calibration's builds (model, both datasets) and the first
    iteration's extra cost; a validation pass costs its frames, the metric aggregation and the
    first batch's extra cost; after training come the extra evaluations (a dataset build, their
    frames, one pass's fixed cost each) and the flat-ground baselines (every evaluated frame
    through the test pipeline once more).

    Args:
        calibration (Calibration): the measurements.
        val_frames (int): frames of the in-loop validation split.
        extra_eval_frames (int): frames of the splits evaluated after training (0: none).

    Returns:
        RunCosts: the costs.
    """
    from demo_budget import RunCosts
    per_frame = calibration.seconds_per_val_frame
    batch_mean = sum(calibration.val_batch_seconds) / len(calibration.val_batch_seconds)
    per_validation = calibration.metric_seconds + max(0.0, calibration.val_warmup_seconds -
                                                      batch_mean)
    startup = (calibration.model_build_seconds + calibration.train_dataset_seconds +
               calibration.val_dataset_seconds +
               max(0.0, calibration.warmup_iter_seconds - calibration.seconds_per_iter))
    final = (val_frames + extra_eval_frames) * calibration.pipeline_frame_seconds
    if extra_eval_frames:
        final += (calibration.val_dataset_seconds * extra_eval_frames / max(val_frames, 1)
                  + per_validation + extra_eval_frames * per_frame)
    return RunCosts(seconds_per_iter=calibration.seconds_per_iter,
                    seconds_per_val_frame=per_frame,
                    seconds_per_validation=per_validation,
                    train_startup_seconds=startup,
                    final_seconds=final,
                    val_frames=val_frames)


def warmup_scheduler(cfg):
    """The iteration-based scheduler that starts at 0 (the linear warm-up), or None."""
    schedulers = cfg.get('param_scheduler') or []
    schedulers = [schedulers] if isinstance(schedulers, dict) else schedulers
    for scheduler in schedulers:
        if not scheduler.get('by_epoch', True) and scheduler.get('begin', 0) == 0:
            return scheduler
    return None


def spread_indices(indices, train_frames: int, frames: int) -> list:
    """``frames`` dataset indices spread evenly over the training frames (so a shortened epoch
    still sees every drive); ``indices`` is the config's own subset (None, a count or a list)."""
    if isinstance(indices, int):
        pool = list(range(indices))
    elif indices is None:
        pool = list(range(train_frames))
    else:
        pool = list(indices)
    if not 1 <= frames <= len(pool):
        raise ValueError(f'frames per epoch must be in [1, {len(pool)}], got {frames}')
    return [pool[i * len(pool) // frames] for i in range(frames)]


def apply_schedule(cfg, schedule, train_frames: int, options: Optional[dict] = None) -> None:
    """Write a :class:`~demo_budget.BudgetSchedule` into the config.

    ``train_cfg.max_epochs``; the epoch-based schedulers that ended with the old last epoch
    (``sync_schedule_with_epochs``), so the cosine still reaches its end at the end of
    training; the warm-up's length; the checkpoint interval when it was the old epoch count;
    and, when an epoch is shorter than a pass over the training frames,
    ``train_dataloader.dataset.indices`` (:func:`spread_indices`).

    Args:
        cfg (mmengine.Config): the run's config (modified).
        schedule (BudgetSchedule): the schedule.
        train_frames (int): frames of the training set before the change.
        options (dict, optional): the ``--cfg-options`` (explicit ``param_scheduler`` keys are
            respected, see ``sync_schedule_with_epochs``).
    """
    from lane_tool_common import sync_schedule_with_epochs
    old_epochs = cfg.train_cfg.max_epochs
    cfg.train_cfg.max_epochs = schedule.max_epochs
    sync_schedule_with_epochs(cfg, old_epochs, options or {})
    warmup = warmup_scheduler(cfg)
    if warmup is not None and 'end' in warmup:
        warmup['end'] = schedule.warmup_iters
    checkpoint = cfg.get('default_hooks', {}).get('checkpoint')
    if checkpoint is not None and checkpoint.get('interval') == old_epochs:
        checkpoint['interval'] = schedule.max_epochs
    if schedule.frames_per_epoch < train_frames:
        dataset = cfg.train_dataloader.dataset
        if 'dataset' in dataset or 'datasets' in dataset:
            raise ValueError('--time-budget: train_dataloader.dataset is a dataset wrapper; '
                             'shortened epochs need a plain dataset (indices)')
        dataset['indices'] = spread_indices(dataset.get('indices'), train_frames,
                                            schedule.frames_per_epoch)
