# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Counters of the evaluation's slower branches, reported at the end of a run.

The readers and the lane assignment have fast paths for the common case (binary visibility
rows, an ``xyz`` prefix guessed from the token width, a rigid extrinsic, an assignment whose
optimum is provably unique). Where a fast path declines, a slower general path gives the same
result; so that a bug in a fast path shows up as a number instead of a silent slowdown:

* :func:`record_fallback` counts a *fallback*: input that a fast path was meant to handle
  went the slow way. With the environment variable ``HSDF_LANE_EVAL_STRICT=1`` (the test
  suite sets it) it raises :class:`FastPathFallback` instead.
* :func:`record_path` counts which of the legitimate branches ran (e.g. frames handed to
  OR-Tools because their optimum is tied); it never raises.

Counts are per process: the directory evaluation collects them from its workers with every
chunk (:func:`take_counts`) and the CLIs print them (:func:`format_counts`). See
``docs/evaluation.md``, "Fast-path report".
"""
import os
from collections import Counter
from typing import Dict, Tuple

STRICT_ENV = 'HSDF_LANE_EVAL_STRICT'
_FALLBACKS: Counter = Counter()
_PATHS: Counter = Counter()


class FastPathFallback(RuntimeError):
    """A fast path declined an input while ``HSDF_LANE_EVAL_STRICT=1``."""


def record_fallback(name: str) -> None:
    """Count one fallback ``name``; raise :class:`FastPathFallback` in strict mode."""
    if os.environ.get(STRICT_ENV) == '1':
        raise FastPathFallback(f'evaluation fast path declined: {name} ({STRICT_ENV}=1)')
    _FALLBACKS[name] += 1


def record_path(name: str, count: int = 1) -> None:
    """Count ``count`` uses of the branch ``name`` (informational, never raises)."""
    _PATHS[name] += count


def take_counts() -> Tuple[Dict[str, int], Dict[str, int]]:
    """``(fallbacks, paths)`` counted in this process since the last call; resets both."""
    counts = dict(_FALLBACKS), dict(_PATHS)
    _FALLBACKS.clear()
    _PATHS.clear()
    return counts


def merge_counts(total: Tuple[Dict[str, int], Dict[str, int]],
                 part: Tuple[Dict[str, int], Dict[str, int]]) -> None:
    """Add the ``(fallbacks, paths)`` of ``part`` into ``total`` in place."""
    for into, source in zip(total, part):
        for name, value in source.items():
            into[name] = into.get(name, 0) + value


def format_counts(fallbacks: Dict[str, int], paths: Dict[str, int]) -> str:
    """One line per kind, e.g. ``fast-path fallbacks: none`` and the branch counts."""
    lines = []
    for label, counts in (('fast-path fallbacks', fallbacks), ('evaluation branches', paths)):
        text = ', '.join(f'{name} {value}' for name, value in sorted(counts.items()))
        lines.append(f'{label}: {text or "none"}')
    return '\n'.join(lines)
