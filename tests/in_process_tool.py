# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Run a documented ``python SCRIPT ARGS`` line in the test process (the imports are paid once,
not per command), as the docs-page tests do."""
import os
import runpy
import shlex
import sys
import warnings
from pathlib import Path
from typing import Dict, List, Optional, Tuple


def run_in_process(command: str, capfd, cwd: Optional[Path] = None,
                   env: Optional[Dict[str, str]] = None) -> Tuple[str, List[str]]:
    """Run ``command`` (``python SCRIPT ARGS``, ``$VARS`` expanded after ``env`` is applied) as
    ``__main__`` in ``cwd``; ``sys.argv``, the working directory and the environment are restored
    afterwards. A non-zero exit fails with the command and its output.

    Returns:
        The command's stdout + stderr and the texts of the warnings it raised.
    """
    saved_env, saved_cwd, saved_argv = dict(os.environ), os.getcwd(), sys.argv
    os.environ.update(env or {})
    words = shlex.split(os.path.expandvars(command))
    assert words[0] == 'python', command
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as raised:
        warnings.simplefilter('always')
        try:
            os.chdir(cwd or saved_cwd)
            sys.argv = words[1:]
            runpy.run_path(words[1], run_name='__main__')
        except SystemExit as stop:
            assert stop.code in (0, None), (command, stop.code, capfd.readouterr())
        finally:
            sys.argv = saved_argv
            os.chdir(saved_cwd)
            os.environ.clear()
            os.environ.update(saved_env)
    captured = capfd.readouterr()
    return captured.out + captured.err, [str(item.message) for item in raised]
