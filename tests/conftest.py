# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Fixtures shared by test files across the suite, each made once per session.

* ``official_models``: the official r50 checkpoints rebuilt from ``tests/data/official_model``,
  converted and run once per architecture (:class:`official_model_fixture.OfficialModels`);
* ``synthetic_set``: one small synthetic OpenLane-format set (4 training and 2 validation
  frames at 320 x 224) for the end-to-end tool tests;
* ``gloo_training``: one 2-process gloo training of the CPU demo config on that set
  (``tools/dist_train.sh``, 2 epochs), with its console output.
"""
import pytest
from official_model_fixture import OfficialModels


@pytest.fixture(scope='session')
def official_models(tmp_path_factory):
    return OfficialModels(tmp_path_factory.mktemp('official_models'))
