# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The time-budget arithmetic of tools/run_demo.py (tools/demo_budget.py): durations, counted
validations, warm-up scaling and the schedule chosen for a budget, checked by hand."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'tools'))
from demo_budget import (ITERATION_TOLERANCE, RunCosts, count_validations,  # noqa: E402
                         parse_duration, plan_schedule, predict_seconds, safety_margin,
                         scaled_warmup)


@pytest.mark.parametrize('text, seconds', [('90s', 90.0), ('15m', 900.0), ('1h', 3600.0),
                                           ('900', 900.0), ('1.5h', 5400.0), (' 2M ', 120.0),
                                           ('.5m', 30.0)])
def test_parse_duration(text, seconds):
    assert parse_duration(text) == seconds


@pytest.mark.parametrize('text', ['', 'm', '15 min', '-5m', '0', '1h30m', 'abc', '0s'])
def test_parse_duration_rejects(text):
    with pytest.raises(ValueError, match='--time-budget'):
        parse_duration(text)


def test_count_validations_matches_the_loop_rule():
    for epochs in range(1, 13):
        for interval in range(1, 6):
            for begin in range(1, 4):
                expected = sum(1 for e in range(1, epochs + 1)
                               if e >= begin and (e % interval == 0 or e == epochs))
                assert count_validations(epochs, interval, begin) == expected
    assert count_validations(5, 1) == 5
    assert count_validations(12, 3) == 4
    assert count_validations(7, 3) == 3  # 3, 6 and the last
    assert count_validations(2, 1, val_begin=3) == 0
    with pytest.raises(ValueError):
        count_validations(0, 1)


def test_scaled_warmup():
    assert scaled_warmup(1000, 100) == 100  # the demo config: exactly a tenth
    assert scaled_warmup(3000, 100) == 100  # longer: the config's length
    assert scaled_warmup(600, 100) == 60  # shorter: a tenth
    assert scaled_warmup(28, 100) == 2  # at most a tenth: 2.8 -> 2
    assert scaled_warmup(16, 100) == 1
    assert scaled_warmup(4, 100) == 1  # never 0 when the config warms up
    assert scaled_warmup(500, 0) == 0
    with pytest.raises(ValueError):
        scaled_warmup(0, 100)


def _costs(**kwargs):
    values = dict(seconds_per_iter=1.0, seconds_per_val_frame=0.05, seconds_per_validation=1.0,
                  train_startup_seconds=10.0, final_seconds=9.0, val_frames=100)
    values.update(kwargs)
    return RunCosts(**values)


def test_validation_seconds_and_prediction():
    costs = _costs()
    assert costs.validation_seconds == pytest.approx(6.0)  # 1 + 100 x 0.05
    iterations, train, total = predict_seconds(costs, 5, 200, 1)
    assert iterations == pytest.approx(1000.0)
    assert train == pytest.approx(10.0 + 1000.0 + 5 * 6.0)
    assert total == pytest.approx(train + 9.0)


def test_plan_schedule_full_epochs_fit_exactly():
    # 5 full epochs need 10 + 9 + 5 x (200 + 6) = 1049 s
    plan = plan_schedule(1049.0, _costs(), 800, 4, 1, 100)
    assert (plan.max_epochs, plan.iters_per_epoch, plan.frames_per_epoch) == (5, 200, 800)
    assert plan.total_iters == 1000 and plan.warmup_iters == 100 and plan.validations == 5
    assert plan.predicted_seconds == pytest.approx(1049.0)
    assert plan.predicted_train_seconds == pytest.approx(1040.0)


def test_plan_schedule_prefers_more_iterations_over_full_epochs():
    # 1048 s: 5 full epochs miss by 1 s; 5 epochs of 199 iterations (1034 s) beat 4 full ones
    plan = plan_schedule(1048.0, _costs(), 800, 4, 1, 100)
    assert (plan.max_epochs, plan.iters_per_epoch) == (5, 199)
    assert plan.frames_per_epoch == 796 and plan.total_iters == 995
    assert plan.warmup_iters == 99  # at most a tenth of 995
    assert plan.predicted_seconds <= 1048.0
    # the same with the margin taken out first
    margin = plan_schedule(1048.0 + 30.0, _costs(), 800, 4, 1, 100, margin_seconds=30.0)
    assert (margin.max_epochs, margin.iters_per_epoch) == (5, 199)
    assert margin.available_seconds == pytest.approx(1048.0)


def test_plan_schedule_short_budget():
    # 300 s: E=1 -> min(200, 275) = 200; E=2 -> floor(269 / 2) = 134 -> 268 iterations (best);
    # E=3 -> floor(263 / 3) = 87 -> 261
    plan = plan_schedule(300.0, _costs(), 800, 4, 1, 100)
    assert (plan.max_epochs, plan.iters_per_epoch, plan.total_iters) == (2, 134, 268)
    assert plan.frames_per_epoch == 536 and plan.warmup_iters == 26
    assert plan.predicted_seconds == pytest.approx(10 + 9 + 268 + 2 * 6.0)


def test_plan_schedule_long_budget_and_val_interval():
    # 45 min with validations every 3rd epoch: 13 full epochs cost 19 + 2600 + 5 x 6 = 2649 s;
    # 14 epochs of floor(2651 / 14) = 189 iterations train 2646 (the most), 1.8 % more: the
    # 13 full epochs win (within ITERATION_TOLERANCE)
    plan = plan_schedule(2700.0, _costs(), 800, 4, 3, 100)
    assert plan.max_epochs == 13 and plan.iters_per_epoch == 200
    assert plan.validations == 5 and plan.warmup_iters == 100
    assert plan.predicted_seconds == pytest.approx(2649.0)
    # 2800 s: 14 full epochs (19 + 2800 + 30 = 2849) do not fit; 14 x 196 = 2744 is the most
    # (15 x 183 = 2745 is more by 1 but needs ITERATION_TOLERANCE only: 14 epochs win)
    plan = plan_schedule(2800.0, _costs(), 800, 4, 3, 100)
    assert (plan.max_epochs, plan.iters_per_epoch) == (14, 196)


def test_plan_schedule_partial_last_batch():
    # 801 frames at batch 4: a full epoch is 201 iterations and all 801 frames
    plan = plan_schedule(5000.0, _costs(), 801, 4, 1, 100, max_epochs_cap=3)
    assert (plan.max_epochs, plan.iters_per_epoch, plan.frames_per_epoch) == (3, 201, 801)


def test_plan_schedule_too_small_names_the_costs():
    with pytest.raises(ValueError, match='one epoch of one iteration needs 26 s'):
        plan_schedule(20.0, _costs(), 800, 4, 1, 100)
    with pytest.raises(ValueError, match='margin of 5 s'):
        plan_schedule(28.0, _costs(), 800, 4, 1, 100, margin_seconds=5.0)


def test_plan_schedule_is_the_best_by_brute_force():
    costs = _costs(seconds_per_iter=0.8, final_seconds=20.0)
    for remaining in (200.0, 555.0, 900.0, 1333.0):
        plan = plan_schedule(remaining, costs, 800, 4, 2, 100)
        by_epochs = {}
        for epochs in range(1, 30):
            for iters in range(1, 201):
                if predict_seconds(costs, epochs, iters, 2)[2] <= remaining:
                    by_epochs[epochs] = max(by_epochs.get(epochs, 0), epochs * iters)
        best = max(by_epochs.values())
        assert plan.total_iters >= (1 - ITERATION_TOLERANCE) * best
        assert all(total < (1 - ITERATION_TOLERANCE) * best
                   for epochs, total in by_epochs.items() if epochs < plan.max_epochs)
        assert plan.total_iters == by_epochs[plan.max_epochs]
        assert plan.predicted_seconds <= remaining


def test_run_costs_and_margin_checks():
    with pytest.raises(ValueError, match='seconds_per_iter'):
        _costs(seconds_per_iter=0.0)
    with pytest.raises(ValueError, match='final_seconds'):
        _costs(final_seconds=-1.0)
    assert safety_margin(60.0) == 5.0
    assert safety_margin(900.0) == pytest.approx(36.0)
