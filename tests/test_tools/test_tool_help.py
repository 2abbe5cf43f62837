# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every command-line tool answers ``--help`` with exit status 0 before importing torch.

The tools are found, not listed: every ``tools/**/*.py`` and ``demo/*.py`` with a
``if __name__ == '__main__':`` block. Each runs as ``python TOOL --help`` would (its folder first
on ``sys.path``) inside a probe that then reports the exit status and which of the heavy
packages (torch, mmengine, mmcv, mmdet, mmdet3d, OpenCV) got imported: none may be.
"""
import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
HEAVY = ('torch', 'mmengine', 'mmcv', 'mmdet', 'mmdet3d', 'cv2')
_PROBE = """
import json, os, runpy, sys
tool = sys.argv[1]
sys.argv = [tool, '--help']
sys.path.insert(0, os.path.dirname(os.path.abspath(tool)))  # as `python TOOL` does
status = 0
try:
    runpy.run_path(tool, run_name='__main__')
except SystemExit as exit:
    status = exit.code if isinstance(exit.code, int) else (0 if exit.code is None else 1)
print(json.dumps(dict(status=status, heavy=sorted(m for m in HEAVY if m in sys.modules))))
"""


def _tools():
    """Repository-relative paths of the scripts with a ``__main__`` block."""
    found = []
    for folder, pattern in (('tools', '**/*.py'), ('demo', '*.py')):
        for path in sorted((REPO_ROOT / folder).glob(pattern)):
            if "if __name__ == '__main__':" in path.read_text(encoding='utf-8'):
                found.append(path.relative_to(REPO_ROOT).as_posix())
    return found


TOOLS = _tools()


def test_the_tools_are_found():
    """The discovery sees the tools (an empty list would pass every case below)."""
    for tool in ('tools/train.py', 'tools/eval_openlane.py', 'tools/misc/print_config.py',
                 'tools/deployment/pytorch2onnx.py', 'demo/lane3d_demo.py'):
        assert tool in TOOLS


#: (tool, module beside it) imports still allowed
SIBLING_IMPORTS = set()


def test_no_tool_edits_sys_path_or_imports_another_tool():
    """The tools stand on the installed package: no ``sys.path`` edit, no import of a module
    that lives in ``tools/`` (code shared by tools belongs in the package)."""
    siblings = {path.stem for path in (REPO_ROOT / 'tools').rglob('*.py')}
    found = []
    for path in sorted((REPO_ROOT / 'tools').rglob('*.py')) + sorted(
            (REPO_ROOT / 'demo').glob('*.py')):
        tool = path.relative_to(REPO_ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Attribute) and node.attr == 'path' and \
                    isinstance(node.value, ast.Name) and node.value.id == 'sys':
                found.append(f'{tool}:{node.lineno} uses sys.path')
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import) else
                     [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                if name.split('.')[0] in siblings and (tool, name) not in SIBLING_IMPORTS:
                    found.append(f'{tool}:{node.lineno} imports {name} from tools/')
    assert found == []


@pytest.mark.parametrize('tool', TOOLS)
def test_help_exits_0_without_importing_torch(tool):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    probe = f'HEAVY = {HEAVY!r}\n' + _PROBE
    proc = subprocess.run([sys.executable, '-c', probe, tool], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    assert 'usage:' in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads(lines[-1])
    assert report['status'] == 0, proc.stderr[-2000:]
    assert report['heavy'] == [], f'{tool} --help imported {report["heavy"]}'
