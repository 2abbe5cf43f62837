# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every command line of the README and of ``docs/*.md`` names a script that exists and options
that its argument parser accepts.

The ``bash`` blocks are read from the pages; continuation lines are joined, ``VAR=value``
assignments of a block are substituted into its later lines, and the usage notation is
expanded: ``[--opt VALUE]`` groups are kept (so every optional flag is checked too),
``{a,b}`` and ``a|b`` take the first choice, ``<placeholder>`` becomes a word. Each
``python tools/...`` or ``python demo/...`` line then runs its script in this process with
``argparse`` stopped right after a successful parse: an unknown option, a missing argument or a
value outside ``choices`` fails the test with the page and the line. ``bash tools/*.sh`` lines
must name a script of the repository; ``run_main_job.sh`` passes its arguments to
``tools/run_demo.py``, so those are parsed by it.

Commands that run on the synthetic set are also run for real elsewhere: docs/real_data.md by
``test_real_data_page.py``, the main job by ``tests/test_apis/test_cpu_demo.py``, the figure
commands of docs/inference_and_visualization.md by ``test_figure_commands_run_as_written``
below.
"""
import argparse
import os
import re
import runpy
import shlex
import sys
from pathlib import Path
from typing import Dict, List, Tuple

import pytest
from in_process_tool import run_in_process

REPO_ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted((REPO_ROOT / 'docs').glob('*.md')) + [REPO_ROOT / 'README.md']
SHELL_VARIABLE = re.compile(r'^([A-Z][A-Z0-9_]*)=(\S*)$')


def block_commands(text: str) -> List[str]:
    """The command lines of the ``bash`` blocks of one page, variables substituted."""
    commands = []
    for block in re.findall(r'```(?:bash|shell|sh)\n(.*?)```', text, flags=re.S):
        variables: Dict[str, str] = {}
        block = re.sub(r'\\\n\s*', ' ', block)
        for raw in block.splitlines():
            for line in raw.split(';'):
                line = re.sub(r'\s+#.*$', '', line).strip()
                if not line or line.startswith('#'):
                    continue
                assignment = SHELL_VARIABLE.match(line)
                loop = re.match(r'^for (\w+) in (\S+)', line)
                if assignment or loop:  # a loop's variable takes its first value
                    name, value = (assignment or loop).groups()
                    variables[name] = value
                    continue
                if line in ('do', 'done'):
                    continue
                for name, value in variables.items():
                    line = line.replace(f'${name}', value)
                commands.append(' '.join(line.split()))
    return commands


def expand_usage(line: str) -> str:
    """The usage notation of a command written as a plain command line."""
    line = re.sub(r'<[^>]*>', 'PLACEHOLDER', line)
    line = re.sub(r'\{([^,}]*),[^}]*\}', r'\1', line)  # {a,b,c} -> a (not brace expansion)
    line = re.sub(r'\[(--?[^\]]*)\]', r'\1', line)  # optional flags: kept
    line = re.sub(r'\[[A-Z_]+\]', 'OPTIONAL', line)  # an optional positional
    line = re.sub(r'(\s--?[\w-]+\s+)([\w.]+)(\|[\w.|]+)', r'\1\2', line)  # a|b -> a
    line = re.sub(r' \.\.\.', '', line)  # "A B ...": the values written before it
    line = re.sub(r'(?<= )N(?= |$)', '1', line)  # a count
    return line


def tool_lines() -> List[Tuple[str, str]]:
    """(page, line) of every line that runs a script of the repository."""
    found = []
    for page in PAGES:
        for line in block_commands(page.read_text()):
            words = line.split()
            while words and SHELL_VARIABLE.match(words[0]):  # OMP_NUM_THREADS=1 python ...
                words = words[1:]
            if len(words) >= 2 and words[0] in ('python', 'bash') and (
                    words[1].startswith(('tools/', 'demo/'))):
                found.append((page.name, ' '.join(words)))
    return found


class ParsedArguments(Exception):
    """Raised by the patched ``parse_args`` once the arguments parsed."""


def parse_only(script: Path, argv: List[str], monkeypatch) -> argparse.Namespace:
    """Run ``script`` as ``__main__`` until its arguments are parsed; return them."""
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(parser, args=None, namespace=None):
        raise ParsedArguments(original(parser, args, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, 'parse_args', parse_then_stop)
    monkeypatch.setattr(sys, 'argv', [str(script)] + argv)
    monkeypatch.chdir(REPO_ROOT)
    try:
        runpy.run_path(str(script), run_name='__main__')
    except ParsedArguments as parsed:
        return parsed.args[0]
    raise AssertionError(f'{script} finished without parsing any arguments')


LINES = tool_lines()


def test_the_pages_have_commands():
    pages = {page for page, _ in LINES}
    assert {'README.md', 'get_started.md', 'evaluation.md', 'cpu_demo.md',
            'inference_and_visualization.md', 'official_checkpoints.md'} <= pages
    assert len(LINES) >= 60


@pytest.mark.parametrize('page,line', LINES, ids=[f'{p}:{i}' for i, (p, _) in enumerate(LINES)])
def test_command_parses(page, line, monkeypatch):
    words = shlex.split(expand_usage(line))
    interpreter, script, argv = words[0], REPO_ROOT / words[1], words[2:]
    assert script.is_file(), f'{page}: {line}: {words[1]} does not exist'
    if interpreter == 'bash':
        if script.name != 'run_main_job.sh':
            return  # launchers: tests/test_tools/test_launch_scripts.py runs them
        script = REPO_ROOT / 'tools' / 'run_demo.py'
    try:
        parse_only(script, argv, monkeypatch)
    except SystemExit as stop:
        pytest.fail(f'{page}: `{line}` is refused by {script.name}\'s arguments '
                    f'(exit {stop.code})')


def test_expand_usage_and_variables():
    text = ('```bash\nC=configs/x.py\npython tools/a.py $C \\\n    [--opt 3] {u,v} '
            '--mode a|b [--workers N] [--rows A B ...]  # note\nD=d; python tools/b.py $D/<f>\n'
            'for s in 0 1; do\n  python tools/c.py --seed $s\ndone\n```\n')
    assert [expand_usage(line) for line in block_commands(text)] == [
        'python tools/a.py configs/x.py --opt 3 u --mode a --workers 1 --rows A B',
        'python tools/b.py d/PLACEHOLDER', 'python tools/c.py --seed 0']


def test_a_wrong_option_fails(monkeypatch):
    with pytest.raises(SystemExit):
        parse_only(REPO_ROOT / 'tools' / 'eval_apollo.py', ['--no-such-option'], monkeypatch)
    argv = ['--gt-file', 'g.json', '--pred-file', 'p.json', '--out', 'o.json']
    parsed = parse_only(REPO_ROOT / 'tools' / 'eval_apollo.py', argv, monkeypatch)
    assert parsed.gt_file == 'g.json'


def figure_commands() -> List[str]:
    page = (REPO_ROOT / 'docs' / 'inference_and_visualization.md').read_text()
    section = page.split('### Example: a synthetic frame', 1)[1]
    block = section.split('```bash\n', 1)[1].split('```', 1)[0]
    return block_commands(f'```bash\n{block}```')


@pytest.mark.slow
def test_figure_commands_run_as_written(tmp_path, monkeypatch, capfd):
    """The figure commands of docs/inference_and_visualization.md as written, in this process,
    from a scratch directory: the main job's set and checkpoint are stood in for by the first 8
    validation frames of the same set (seed 0, 480 x 320) and the demo model's initial weights
    saved as ``epoch_5.pth``. Each run prints its lane count and writes its figure without a
    matplotlib layout warning; the random-weight run is reproducible."""
    import torch
    from mmengine.config import Config
    from mmengine.registry import init_default_scope

    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
    from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane

    commands = figure_commands()
    assert commands[0] == 'bash tools/run_main_job.sh', commands
    config = re.search(r'(configs/\S+\.py)', commands[1]).group(1)
    checkpoint = re.search(r'(work_dirs/\S+\.pth)', commands[1]).group(1)
    assert checkpoint == 'work_dirs/demo_synthetic/epoch_5.pth'
    for name in ('configs', 'projects', 'demo', 'tools'):
        (tmp_path / name).symlink_to(REPO_ROOT / name)
    monkeypatch.chdir(tmp_path)
    generate_synthetic_openlane('data/synthetic_openlane', 0, 8, seed=0, image_size=(480, 320),
                                progress=False)
    cfg = Config.fromfile(config)
    cfg.model.backbone.pop('init_cfg', None)
    init_default_scope('mmdet3d')
    torch.manual_seed(0)
    os.makedirs(os.path.dirname(checkpoint))
    torch.save({'state_dict': MODELS.build(cfg.model).state_dict()}, checkpoint)

    demo_lines = [line for line in commands if 'demo/lane3d_demo.py' in line]
    assert len(demo_lines) == 3
    counts = []
    for line in demo_lines + demo_lines[-1:]:  # the random-weight figure twice
        output, raised = run_in_process(line, capfd)
        assert not [text for text in raised if 'constrained_layout' in text], (line, raised)
        out_dir = Path(re.search(r'--out-dir (\S+)', line).group(1))
        assert len(list(out_dir.glob('*.png'))) == 1, line
        counts.append(re.search(r'(\d+) lanes?', output).group(0))
    assert counts[2] == counts[3], counts  # --seed 0: the same random model and lanes
