# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The schedule record and the printed table of ``tools/run_demo.py`` (docs/cpu_demo.md)."""
from typing import Optional

#: Rows of the printed table: (summary key, label).
TABLE_ROWS = (('F1', 'F1'), ('recall', 'recall'), ('precision', 'precision'),
              ('category_accuracy', 'category accuracy'), ('x_error_close', 'x error close (m)'),
              ('x_error_far', 'x error far (m)'), ('z_error_close', 'z error close (m)'),
              ('z_error_far', 'z error far (m)'), ('height_mae', 'height MAE (m)'),
              ('height_rmse', 'height RMSE (m)'),
              ('flat_ground_height_mae', 'flat-ground MAE (m)'),
              ('height_to_flat_ratio', 'MAE / flat-ground MAE'), ('frames', 'frames'))


def schedule_summary(cfg, runner, timing, validations: int, budget: Optional[dict],
                     budget_seconds: Optional[float], train_seconds: float) -> dict:
    """Which schedule ran, and its predicted and measured durations.

    Args:
        cfg (mmengine.Config): the config the Runner was built from.
        runner (mmengine.runner.Runner): the trained Runner.
        timing (RunTimingHook): the run's timings.
        validations (int): in-loop validations that ran.
        budget (dict, optional): what ``size_schedule`` returned (None: no budget).
        budget_seconds (float, optional): the budget.
        train_seconds (float): measured ``Runner.train()`` seconds.

    Returns:
        dict: ``source`` ('config' or 'time_budget'), ``max_epochs``, ``iters_per_epoch``,
        ``total_iters``, ``frames_per_epoch``, ``train_frames``, ``warmup_iters``,
        ``val_interval``, ``validations``, ``seconds_per_iter`` (measured over the training
        epochs), ``validation_seconds`` (mean in-loop pass), ``budget_seconds``,
        ``train_seconds``, ``epoch_seconds`` and ``val_seconds`` (per pass), and with a
        budget ``calibrated_seconds_per_iter``, ``predicted_train_seconds``,
        ``predicted_total_seconds``, ``calibration_seconds`` and the ``plan``/``costs``/
        ``calibration`` records.
    """
    from demo_calibration import warmup_scheduler
    loader = runner.train_dataloader
    warmup = warmup_scheduler(cfg)
    record = dict(source='time_budget' if budget else 'config',
                  max_epochs=int(cfg.train_cfg.max_epochs),
                  iters_per_epoch=len(loader),
                  total_iters=timing.iterations,
                  frames_per_epoch=len(loader.dataset),
                  train_frames=(budget['calibration']['train_frames']
                                if budget else len(loader.dataset)),
                  warmup_iters=int(warmup['end']) if warmup and 'end' in warmup else 0,
                  val_interval=int(cfg.train_cfg.get('val_interval', 1)),
                  validations=validations,
                  seconds_per_iter=timing.seconds_per_iter,
                  validation_seconds=(sum(timing.val_seconds[:validations]) / validations
                                      if validations else None),
                  budget_seconds=budget_seconds,
                  train_seconds=train_seconds,
                  epoch_seconds=list(timing.epoch_seconds),
                  val_seconds=list(timing.val_seconds[:validations]))
    if budget:
        plan = budget['plan']
        record.update(calibrated_seconds_per_iter=budget['costs']['seconds_per_iter'],
                      predicted_train_seconds=plan['predicted_train_seconds'],
                      predicted_total_seconds=(budget['elapsed_before_training']
                                               + plan['predicted_seconds']),
                      calibration_seconds=budget['calibration']['total_seconds'],
                      plan=plan, costs=budget['costs'], calibration=budget['calibration'])
    return record


def _cell(value) -> str:
    if value is None:
        return '-'
    return f'{value:.4f}' if isinstance(value, float) else str(value)


def print_summary(summary: dict) -> None:
    """Print the per-split table and the schedule lines of a run summary."""
    splits = summary['splits']
    names = list(splits)
    print('\n==> HSDF-Lane CPU demo on the synthetic OpenLane set')
    print(f'  {"":<24}' + ''.join(f'{name:>20}' for name in names))
    for key, label in TABLE_ROWS:
        print(f'  {label:<24}' + ''.join(f'{_cell(splits[n].get(key)):>20}' for n in names))
    sched = summary['schedule']
    source = ('sized to --time-budget ' + f'{sched["budget_seconds"]:.0f} s'
              if sched['source'] == 'time_budget' else 'the config\'s')
    print(f'  schedule ({source}): {sched["max_epochs"]} epochs x {sched["iters_per_epoch"]} '
          f'iterations = {sched["total_iters"]} iterations, {sched["frames_per_epoch"]} of '
          f'{sched["train_frames"]} training frames per epoch, warm-up '
          f'{sched["warmup_iters"]} iterations, {sched["validations"]} validations')
    measured = _cell(sched['seconds_per_iter'])
    if sched['source'] == 'time_budget':
        print(f'  s/iteration: calibrated {sched["calibrated_seconds_per_iter"]:.4f}, measured '
              f'{measured}; train seconds: predicted {sched["predicted_train_seconds"]:.1f}, '
              f'actual {summary["train_seconds"]:.1f}; whole run: predicted '
              f'{sched["predicted_total_seconds"]:.1f}, actual {summary["total_seconds"]:.1f} '
              f'(budget {sched["budget_seconds"]:.0f})')
    else:
        print(f'  s/iteration measured {measured}; train seconds {summary["train_seconds"]:.1f}; '
              f'whole run {summary["total_seconds"]:.1f}')
    print(f'  checkpoint {summary["checkpoint"]}')
