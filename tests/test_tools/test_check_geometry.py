# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import subprocess
import sys
from pathlib import Path

import pytest
from mmengine.config import Config
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.registry import MODELS

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ['configs/hsdf_lane/hsdf-geometry_openlane-grid.py',
           'configs/hsdf_lane/hsdf-geometry_openlane-grid_official.py']


@pytest.mark.parametrize('config', CONFIGS)
def test_config_builds_the_view_transform_through_the_mmdet3d_registry(config):
    cfg = Config.fromfile(str(REPO_ROOT / config))
    init_default_scope(cfg.default_scope)
    view_transform = MODELS.build(cfg.view_transform)
    assert type(view_transform).__name__ == 'HSDFViewTransform'
    assert view_transform.sampler.grid.shape == (200, 48)
    expected_valid = 64608 if 'official' in config else 73680
    assert int(view_transform.sampler.sample_mask.sum()) == expected_valid


@pytest.mark.slow
def test_check_geometry_tool_reports_ok():
    proc = subprocess.run(
        [sys.executable, 'tools/check_geometry.py', CONFIGS[1],
         '--cfg-options', 'view_transform.in_channels=8'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
        env={'PYTHONPATH': str(REPO_ROOT), 'PATH': '/usr/bin:/bin'})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'OK: worst rendering error' in proc.stdout
    assert 'valid 64608' in proc.stdout
