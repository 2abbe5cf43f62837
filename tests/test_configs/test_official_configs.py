# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every ``*_official`` config applies every official switch of the shared base.

``configs/_base_/models/hsdf-lane_official-switches.py`` holds the official code's behaviour: the
model switches, the FPN initialisation, the per-epoch cosine and the BEV-LaneDet evaluation. The
configs are found by name, so a new ``*_official`` config is checked as soon as it exists.
"""
import glob
import math
from pathlib import Path

import pytest
import torch
from mmengine.config import Config
from mmengine.optim.scheduler import CosineAnnealingLR

from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import \
    official_switch_differences

REPO_ROOT = Path(__file__).resolve().parents[2]
SWITCHES = Config.fromfile(
    str(REPO_ROOT / 'configs' / '_base_' / 'models' / 'hsdf-lane_official-switches.py'))
OFFICIAL = sorted(p for p in glob.glob(str(REPO_ROOT / 'configs' / 'hsdf_lane' / '**' /
                                           '*_official.py'), recursive=True)
                  if 'geometry' not in Path(p).name)  # the geometry-core configs have no model


def _plain(path):
    return Config.fromfile(path.replace('_official.py', '.py'))


def _cosines(cfg):
    return [s for s in cfg.param_scheduler if s.type == 'CosineAnnealingLR']


def _openlane_metrics(evaluator):
    return [m for m in evaluator if m.type == 'OpenLaneMetric']


def test_the_official_configs_are_found():
    names = {Path(p).name for p in OFFICIAL}
    assert {'hsdf-lane_r50_8xb4-24e_openlane-1000_official.py',
            'hsdf-lane_r50-fpn_8xb4-24e_openlane-1000_official.py'} <= names


@pytest.mark.parametrize('path', OFFICIAL, ids=lambda p: Path(p).name)
def test_official_config_applies_every_switch(path):
    cfg = Config.fromfile(path)
    plain = _plain(path)
    assert official_switch_differences(cfg.model, SWITCHES.official_switches) == []
    if cfg.model.get('neck') is not None:
        assert cfg.model.neck.init_cfg == SWITCHES.official_fpn_switches.neck.init_cfg
        assert cfg.model.neck.init_cfg.type == 'TorchDefaultInit'
    # the cosine steps per epoch over the whole training; everything else is the plain config's
    assert _cosines(plain) and all(s.convert_to_iter_based for s in _cosines(plain))
    assert len(cfg.param_scheduler) == len(plain.param_scheduler)
    for official, base in zip(cfg.param_scheduler, plain.param_scheduler):
        if official.type == 'CosineAnnealingLR':
            assert official.by_epoch is True and official.convert_to_iter_based is False
            assert official.begin == 0
            assert official.end == official.T_max == cfg.train_cfg.max_epochs
            assert dict(official, convert_to_iter_based=True) == base
        else:
            assert official == base
    # OpenLane: the BEV-LaneDet evaluation of the paper-eval configs; the kit one override away
    for name in ('val_evaluator', 'test_evaluator'):
        metrics = _openlane_metrics(cfg[name])
        assert all(m.mode == SWITCHES.official_openlane_metric.mode == 'bevlanedet'
                   for m in metrics)
        assert [dict(m, mode='official') if m.type == 'OpenLaneMetric' else m
                for m in cfg[name]] == list(plain[name])
    paper_eval = Path(path.replace('_official.py', '_paper-eval.py'))
    if paper_eval.exists():
        assert cfg.val_evaluator == Config.fromfile(str(paper_eval)).val_evaluator
    if _openlane_metrics(cfg.test_evaluator):
        cfg.merge_from_dict({'val_evaluator.0.mode': 'official',
                             'test_evaluator.0.mode': 'official'})
        assert cfg.val_evaluator == plain.val_evaluator
        assert cfg.test_evaluator == plain.test_evaluator


def test_official_cosine_gives_the_authors_epoch_learning_rates():
    """CosineAnnealingLR(T_max=24) stepped once per epoch: epoch e trains at
    2.5e-4 * (1 + cos(pi * e / 24)), 2.1e-6 in the last epoch."""
    cfg = Config.fromfile(OFFICIAL[0])
    cosine = dict(_cosines(cfg)[0])
    assert cosine.pop('convert_to_iter_based') is False
    cosine.pop('type')
    optimizer = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))],
                                  lr=cfg.optim_wrapper.optimizer.lr)
    scheduler = CosineAnnealingLR(optimizer, **cosine)
    rates = []
    for _ in range(cfg.train_cfg.max_epochs):
        rates.append(optimizer.param_groups[0]['lr'])
        optimizer.step()  # (no gradient: nothing moves)
        scheduler.step()  # once per epoch (ParamSchedulerHook.after_train_epoch)
    expected = [2.5e-4 * (1 + math.cos(math.pi * e / 24)) for e in range(24)]
    assert rates == pytest.approx(expected, rel=1e-9)
    assert rates[-1] == pytest.approx(2.14e-6, rel=1e-2)
