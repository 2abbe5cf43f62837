# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The generator is a package of its own: it imports neither torch nor mmengine nor the plugin,
and the plugin does not import it (a fresh interpreter each, so other tests' imports do not
count)."""
import os.path as osp
import subprocess
import sys

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))


def _modules_after(statement: str) -> list:
    """The names in ``sys.modules`` after running ``statement`` in a fresh interpreter."""
    code = f'{statement}\nimport sys\nprint("\\n".join(sorted(sys.modules)))'
    done = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=300, env=dict(PYTHONPATH=REPO_ROOT,
                                                           OMP_NUM_THREADS='1'))
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.split()


def test_the_generator_needs_neither_torch_nor_the_plugin():
    modules = _modules_after('import projects.HSDF_Lane.synthetic_openlane')
    assert 'projects.HSDF_Lane.synthetic_openlane.split_writer' in modules
    for heavy in ('torch', 'mmengine', 'mmdet3d', 'projects.HSDF_Lane.hsdf_lane'):
        assert heavy not in modules, heavy


def test_the_plugin_does_not_import_the_generator():
    modules = _modules_after('import projects.HSDF_Lane.hsdf_lane')
    assert 'projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset' in modules
    assert not [name for name in modules if 'synthetic' in name]
