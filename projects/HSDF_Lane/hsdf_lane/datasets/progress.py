# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Progress of long loops: mmengine's progress bar on a terminal, a few log lines otherwise.

mmengine's ``ProgressBar`` redraws itself with ``\\r`` on every update; written to a file
(``python tools/train.py ... > log``) that leaves one frame per item in the log. When the stream
is not a terminal, :class:`LineProgress` logs one line per tenth of the work instead.
"""
import multiprocessing
import sys
import time
from typing import Any, Callable, List, Optional, Sequence, TextIO

from mmengine.logging import print_log
from mmengine.utils import ProgressBar


class LineProgress:
    """A progress report for logs: ``<name>: 450/900 (50%), 12.3 items/s`` every tenth.

    Args:
        total (int): number of items.
        name (str): what is counted, first word of each line.
        steps (int): number of lines over the whole task. Defaults to 10.
    """

    def __init__(self, total: int, name: str = 'progress', steps: int = 10) -> None:
        self.total, self.name, self.steps = int(total), name, max(int(steps), 1)
        self.completed = 0
        self.reported = 0
        self.start = time.perf_counter()

    def update(self, num_tasks: int = 1) -> None:
        """Count ``num_tasks`` more items; log when another tenth is done."""
        self.completed += num_tasks
        if self.total <= 0:
            return
        reached = min(self.steps, self.completed * self.steps // self.total)
        if reached > self.reported:
            self.reported = reached
            rate = self.completed / max(time.perf_counter() - self.start, 1e-9)
            print_log(f'{self.name}: {self.completed}/{self.total} '
                      f'({100 * self.completed // self.total}%), {rate:.1f} items/s',
                      logger='current')


def _is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, 'isatty', None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # a closed stream
        return False


def make_progress(total: int, name: str = 'progress', file: Optional[TextIO] = None):
    """mmengine's ``ProgressBar`` when ``file`` (stdout) is a terminal, else :class:`LineProgress`.

    Both have ``update(num_tasks=1)``.
    """
    file = sys.stdout if file is None else file
    if _is_terminal(file):
        return ProgressBar(total, file=file)
    return LineProgress(total, name)


def track_progress(tasks: Sequence[Any],
                   func: Callable[[Any], Any],
                   workers: int = 0,
                   chunksize: int = 16,
                   name: str = 'progress',
                   show: bool = True) -> List[Any]:
    """``[func(task) for task in tasks]`` in order, with progress, in ``workers`` processes.

    Args:
        tasks (Sequence): the inputs.
        func (Callable): picklable when ``workers > 0``.
        workers (int): worker processes; 0 runs in this process. Defaults to 0.
        chunksize (int): tasks per worker round trip. Defaults to 16.
        name (str): what the progress lines count.
        show (bool): report progress. Defaults to True.

    Returns:
        list: the outputs, in the order of ``tasks``.
    """
    tasks = list(tasks)
    progress = make_progress(len(tasks), name) if show and tasks else None
    outputs: List[Any] = []
    if workers > 0 and len(tasks) > 1:
        with multiprocessing.Pool(workers) as pool:
            for output in pool.imap(func, tasks, chunksize):
                outputs.append(output)
                if progress is not None:
                    progress.update()
    else:
        for task in tasks:
            outputs.append(func(task))
            if progress is not None:
                progress.update()
    finish_progress(progress)
    return outputs


def finish_progress(progress) -> None:
    """End the line of a terminal progress bar (log lines need nothing)."""
    if isinstance(progress, ProgressBar):
        progress.file.write('\n')
        progress.file.flush()

