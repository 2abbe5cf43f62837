# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The evaluation core's fast-path counters in the metrics (``docs/evaluation.md``,
"Fast-path report"): what the CLIs print at the end of a run, logged once per evaluation.

The counters are per process. A metric takes them after every scored sample
(``take_counts``, which resets them) and stores them with the sample's result, so that they
travel to rank 0 with the results; :func:`log_fast_path_counts` adds up those of the kept
(deduplicated) results and logs them with ``MMLogger.get_current_instance()``.
"""
import logging
from typing import Dict, Iterable, Tuple

from mmengine.logging import print_log

from ....hsdf_lane_core.evaluation.fast_path import format_counts, merge_counts

#: ``(fallbacks, branches)``: counts by name (see :mod:`hsdf_lane_core.evaluation.fast_path`).
Counts = Tuple[Dict[str, int], Dict[str, int]]


def log_fast_path_counts(metric: str, counts: Iterable[Counts]) -> Counts:
    """Log the summed counters: one INFO line, and a WARNING when any fallback is > 0.

    Args:
        metric (str): the metric's name for the log lines, e.g. ``'OpenLaneMetric'``.
        counts (Iterable[Counts]): the counts stored with each kept result.

    Returns:
        Counts: the sums.
    """
    total: Counts = ({}, {})
    for part in counts:
        merge_counts(total, part)
    print_log(f'{metric}: ' + format_counts(*total).replace('\n', '; '), logger='current')
    declined = sum(total[0].values())
    if declined:
        print_log(
            f'{metric}: the evaluation fast paths declined {declined} input(s) '
            f'({", ".join(sorted(total[0]))}); the results are exact (the general paths ran) '
            'but a fast path may have a bug: see docs/evaluation.md "Fast-path report"',
            logger='current',
            level=logging.WARNING)
    return total
