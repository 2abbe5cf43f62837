# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Crash-safe checkpoint files: atomic saves, validation, and the ``--resume`` fallback.

* :func:`atomic_checkpoint_saves` makes the Runner write a checkpoint to a hidden temporary
  file in the same folder, flush it to disk and rename it into place (``os.replace`` is
  atomic on POSIX and Windows), so a run killed during a save never leaves a truncated
  ``epoch_N.pth``. It wraps ``runner.save_checkpoint`` of *one* runner for the duration of a
  ``with`` block; :class:`LaneCheckpointHook` uses it, nothing is patched globally.
* :func:`checkpoint_problem` loads a checkpoint on the CPU and says what is wrong with it.
* :func:`find_resumable_checkpoint` picks the checkpoint ``--resume`` continues from: the
  one ``last_checkpoint`` names, else the newest other one of the work dir, skipping (and
  naming) corrupt files; it raises when checkpoints exist but none is readable.

See docs/robustness.md.
"""
import contextlib
import glob
import logging
import os
import os.path as osp
import re
from typing import Iterator, List, Optional

from mmengine.dist import is_main_process
from mmengine.fileio import LocalBackend, get_file_backend
from mmengine.logging import print_log
from mmengine.runner.checkpoint import _load_checkpoint

#: Checkpoint files the Runner writes (``CheckpointHook.filename_tmpl`` and ``save_best``).
CHECKPOINT_PATTERN = re.compile(r'^(epoch|iter)_(\d+)\.pth$|^best_.*\.pth$')
#: Temporary files of :func:`atomic_checkpoint_saves`: ``.<name>.tmp-<pid>``.
TEMP_PATTERN = re.compile(r'^\..+\.tmp-\d+$')


def _fsync(path: str) -> None:
    """Flush a file (or a folder entry, where the OS allows it) to disk."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_checkpoint_saves(runner, backend_args: Optional[dict] = None) -> Iterator[None]:
    """Within the block, ``runner.save_checkpoint`` writes temp files and renames them.

    Non-local destinations (e.g. object stores, whose uploads do not leave partial objects)
    are saved as before.

    Args:
        runner: the mmengine Runner.
        backend_args (dict, optional): fileio backend arguments of the checkpoint folder.
    """
    original = runner.save_checkpoint

    def save(out_dir: str, filename: str, *args, **kwargs):
        if not isinstance(get_file_backend(out_dir, backend_args=backend_args), LocalBackend):
            return original(out_dir, filename, *args, **kwargs)
        temp_name = f'.{filename}.tmp-{os.getpid()}'
        temp_path, final_path = osp.join(out_dir, temp_name), osp.join(out_dir, filename)
        try:
            result = original(out_dir, temp_name, *args, **kwargs)
        except BaseException:
            if osp.exists(temp_path):
                os.remove(temp_path)
            raise
        if is_main_process() and osp.exists(temp_path):  # save_checkpoint is master-only
            _fsync(temp_path)
            os.replace(temp_path, final_path)
            _fsync(out_dir)
        return result

    had_own = 'save_checkpoint' in vars(runner)
    runner.save_checkpoint = save
    try:
        yield
    finally:
        if had_own:
            runner.save_checkpoint = original
        else:
            del runner.save_checkpoint  # back to the class method


def remove_stale_temp_files(folder: str) -> List[str]:
    """Delete the temporary files a killed save left in ``folder``; returns their paths."""
    removed = []
    for path in glob.glob(osp.join(folder, '.*.tmp-*')):
        if TEMP_PATTERN.match(osp.basename(path)):
            os.remove(path)
            removed.append(path)
    return removed


def checkpoint_problem(path: str) -> Optional[str]:
    """What is wrong with a training checkpoint, or None when it can be resumed.

    Args:
        path (str): the checkpoint file.

    Returns:
        str or None: a message naming the file.
    """
    if not osp.isfile(path):
        return f'{path}: checkpoint file does not exist'
    if osp.getsize(path) == 0:
        return f'{path}: checkpoint file is empty (0 bytes)'
    try:
        checkpoint = _load_checkpoint(path, map_location='cpu')
    except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError, ...
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        return f'{path}: checkpoint file cannot be read, it is corrupt or truncated ({first})'
    if not isinstance(checkpoint, dict) or 'state_dict' not in checkpoint:
        return f'{path}: not a training checkpoint (no "state_dict")'
    meta = checkpoint.get('meta')
    if not isinstance(meta, dict) or 'epoch' not in meta or 'iter' not in meta:
        return f'{path}: not a training checkpoint (no "meta" with "epoch" and "iter")'
    return None


def _candidates(work_dir: str) -> List[str]:
    """``last_checkpoint``'s file first, then the other checkpoints, newest first."""
    named = None
    pointer = osp.join(work_dir, 'last_checkpoint')
    if osp.isfile(pointer):
        with open(pointer) as handle:
            named = handle.read().strip() or None
        if named is None:
            print_log(f'{pointer} is empty; looking for checkpoints in {work_dir}',
                      logger='current', level=logging.WARNING)
    folders = {work_dir} | ({osp.dirname(named)} if named else set())
    others = [
        path for folder in folders for path in glob.glob(osp.join(folder, '*.pth'))
        if CHECKPOINT_PATTERN.match(osp.basename(path)) and path != named
    ]
    others.sort(key=lambda path: (osp.getmtime(path), path), reverse=True)
    return ([named] if named else []) + others


def find_resumable_checkpoint(work_dir: str) -> Optional[str]:
    """The checkpoint ``--resume`` (without a path) continues from.

    Args:
        work_dir (str): the run's work dir.

    Returns:
        str or None: the newest readable checkpoint (``last_checkpoint``'s first), None when
        the work dir has no checkpoint at all (training starts from scratch).
    """
    if not osp.isdir(work_dir):
        return None
    problems = []
    for path in _candidates(work_dir):
        problem = checkpoint_problem(path)
        if problem is None:
            if problems:
                print_log(f'resuming from {path}, the newest readable checkpoint, instead',
                          logger='current', level=logging.WARNING)
            return path
        problems.append(problem)
        print_log(f'cannot resume from {problem}', logger='current', level=logging.WARNING)
    if problems:
        raise RuntimeError(f'--resume: no readable checkpoint in {work_dir}: ' +
                           '; '.join(problems) + '. Delete them to train from scratch, or '
                           'pass --resume PATH')
    return None


def check_resume_checkpoint(path: str) -> str:
    """An explicit ``--resume PATH``: the path when it is readable, else a clear error."""
    problem = checkpoint_problem(path)
    if problem is not None:
        raise RuntimeError(f'--resume: {problem}')
    return path


def resume_checkpoint(resume: str, work_dir: str) -> Optional[str]:
    """The checkpoint for ``--resume`` (``'auto'``: the newest readable one of ``work_dir``).

    A corrupt or truncated checkpoint is named; ``'auto'`` then falls back to the previous
    readable one (:func:`find_resumable_checkpoint`), an explicit path stops with the error
    (:func:`check_resume_checkpoint`). Returns None when ``'auto'`` finds no checkpoint
    (training starts from scratch).
    """
    if resume == 'auto':
        return find_resumable_checkpoint(work_dir)
    return check_resume_checkpoint(resume)
