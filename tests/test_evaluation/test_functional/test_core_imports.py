# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The torch-free core imports no deep-learning stack, and the plugin re-exports it."""
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import projects.HSDF_Lane.hsdf_lane_core as core
from projects.HSDF_Lane.hsdf_lane_core import camera_frames as core_frames
from projects.HSDF_Lane.hsdf_lane_core import evaluation as core_evaluation

REPO_ROOT = Path(__file__).resolve().parents[3]
HEAVY = ('torch', 'mmengine', 'mmcv', 'mmdet', 'mmdet3d', 'cv2')


def core_modules():
    return sorted(info.name for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'))


def _loaded_after(code: str) -> list:
    probe = f'{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))'
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                          cwd=REPO_ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_every_core_module_imports_without_torch_or_mmengine():
    modules = core_modules()
    assert 'projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_dir_eval' in modules
    assert 'projects.HSDF_Lane.hsdf_lane_core.evaluation.apollo_files' in modules
    loaded = _loaded_after('\n'.join(f'import {name}' for name in modules))
    assert [name for name in loaded if name.split('.')[0] in HEAVY] == []
    assert not any(name.startswith('projects.HSDF_Lane.hsdf_lane.') for name in loaded)


def test_the_evaluation_clis_import_only_the_core():
    for tool in ('eval_openlane', 'eval_apollo'):
        code = ('import runpy, sys\nsys.argv = ["x", "--help"]\ntry:\n'
                f'    runpy.run_path("tools/{tool}.py", run_name="__main__")\n'
                'except SystemExit:\n    pass')
        loaded = _loaded_after(code)
        assert 'projects.HSDF_Lane.hsdf_lane_core.evaluation.cli_output' in loaded, tool
        assert [name for name in loaded if name.split('.')[0] in HEAVY] == [], tool
        assert 'projects.HSDF_Lane.hsdf_lane' not in loaded, tool


def test_the_plugin_re_exports_the_core_objects():
    from projects.HSDF_Lane.hsdf_lane.evaluation import functional
    from projects.HSDF_Lane.hsdf_lane.structures import camera_frames
    assert functional.__all__ == core_evaluation.__all__
    for name in core_evaluation.__all__:
        assert getattr(functional, name) is getattr(core_evaluation, name), name
    for name in camera_frames.__all__:
        assert getattr(camera_frames, name) is getattr(core_frames, name), name
