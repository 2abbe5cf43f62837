# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Fixtures shared by test files across the suite, each made once per session (once per worker
under pytest-xdist), the thread count of the workers and the order of the tests.

* ``official_models``: the official r50 checkpoints rebuilt from ``tests/data/official_model``,
  converted and run once per architecture (:class:`official_model_fixture.OfficialModels`);
* ``synthetic_set``: one small synthetic OpenLane-format set (4 training and 2 validation
  frames at 320 x 224) for the end-to-end tool tests; they read it and write elsewhere.
"""
import os

import pytest
from official_model_fixture import OfficialModels

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane


def pytest_configure(config):
    """Under pytest-xdist (``-n``), one thread per worker: the workers already use the cores,
    and subprocesses started by tests inherit the setting."""
    if os.environ.get('PYTEST_XDIST_WORKER'):
        os.environ['OMP_NUM_THREADS'] = '1'
        import torch
        torch.set_num_threads(1)


def pytest_collection_modifyitems(config, items):
    """The ``slow`` tests (end-to-end runs of tens of seconds) first, the rest in file order:
    handed out one at a time to several workers (``tools/run_tests.sh``: ``--dist loadgroup``),
    the long tests then spread over them and none ends the run on one worker while the others
    wait."""
    items.sort(key=lambda item: item.get_closest_marker('slow') is None)


@pytest.fixture(scope='session')
def official_models(tmp_path_factory):
    return OfficialModels(tmp_path_factory.mktemp('official_models'))


@pytest.fixture(scope='session')
def synthetic_set(tmp_path_factory) -> str:
    root = str(tmp_path_factory.mktemp('synthetic_set'))
    generate_synthetic_openlane(root, 4, 2, seed=2, image_size=(320, 224), progress=False)
    return root
