# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``ApolloLaneMetric``: the Gen-LaneNet Apollo-Sim protocol with AP over 19 thresholds."""
import json
import os
import os.path as osp
from collections import OrderedDict
from typing import Dict, Optional, Sequence

import numpy as np
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from ...registry import METRICS
from ..functional import (APOLLO_PROB_THRESHOLDS, LaneMetricAccumulator,
                          evaluate_apollo_frame_thresholds, frame_key, summarize_apollo)
from .sample_fields import (as_sample_dict, gt_lanes, lane_points, lane_vector, sample_field,
                            sample_name)


@METRICS.register_module()
class ApolloLaneMetric(BaseMetric):
    """Apollo-Sim 3D-lane metric (Gen-LaneNet, docs/evaluation.md "Apollo-Sim").

    Each frame is scored at every lane-probability threshold (a predicted lane counts if its
    score is > the threshold); rank 0 sums the counts per threshold, computes AP over the
    interpolated P(R) curve, and reports F1, recall, precision and the x/z errors at the
    threshold with the highest F. Frames are deduplicated by ``file_path``. Only the lane
    lines carried by ``pred_lanes_3d`` / ``gt_lanes_3d`` are scored (Gen-LaneNet also scores
    centre lines, which this model does not predict).

    With ``format_only`` nothing is scored: the predictions are written to
    ``<outfile_prefix>/apollo_pred.json`` in the Gen-LaneNet JSONL format (``raw_file``,
    ``laneLines``, ``laneLines_prob``), the file ``tools/eval_apollo.py --pred-file`` reads.

    Args:
        thresholds (Sequence[float], optional): probability thresholds; defaults to
            ``linspace(0.05, 0.95, 19)``.
        format_only (bool): only write the prediction file (no GT needed). Defaults to False.
        outfile_prefix (str, optional): output directory of ``format_only``.
        collect_device (str): ``'cpu'`` or ``'gpu'``.
        prefix (str, optional): metric-name prefix; defaults to ``'apollo'``.
    """

    default_prefix = 'apollo'

    def __init__(self,
                 thresholds: Optional[Sequence[float]] = None,
                 format_only: bool = False,
                 outfile_prefix: Optional[str] = None,
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        if format_only and not outfile_prefix:
            raise ValueError('ApolloLaneMetric: format_only=True needs outfile_prefix')
        self.format_only = format_only
        self.outfile_prefix = outfile_prefix
        self.thresholds = np.asarray(APOLLO_PROB_THRESHOLDS if thresholds is None else thresholds,
                                     dtype=np.float64)

    def process(self, data_batch, data_samples: Sequence) -> None:
        """Score every sample at every threshold.

        Args:
            data_batch: the batch (unused).
            data_samples (Sequence[dict]): with ``pred_lanes_3d`` (points, scores),
                ``gt_lanes_3d`` (points, visibility) and ``file_path`` (or ``sample_idx``).
        """
        for sample in data_samples:
            sample = as_sample_dict(sample)
            name = sample_name(sample)
            instances = sample_field(sample, 'pred_lanes_3d', name)
            pred = lane_points(instances, 'pred_lanes_3d', name)
            scores = lane_vector(instances, 'scores', 'pred_lanes_3d', name, len(pred))
            if self.format_only:
                self.results.append(
                    dict(key=frame_key(name), raw_file=name,
                         laneLines=[np.asarray(lane, dtype=np.float64).tolist() for lane in pred],
                         laneLines_prob=np.asarray(scores, dtype=np.float64).tolist()))
                continue
            gt_points, gt_vis, _ = gt_lanes(sample, name, with_labels=False)
            per_threshold = evaluate_apollo_frame_thresholds(gt_points,
                                                             gt_vis,
                                                             pred,
                                                             scores,
                                                             self.thresholds,
                                                             frame_name=name)
            self.results.append(
                dict(key=frame_key(name), results=per_threshold))

    def compute_metrics(self, results: list) -> Dict[str, float]:
        """AP and the best-F metrics of the unique frames.

        Returns:
            dict[str, float]: ``AP``, ``F1``, ``recall``, ``precision``, ``prob_threshold``,
            ``x_error_close`` ... ``z_error_far`` and the raw counts at the best threshold.
        """
        unique = OrderedDict()
        for item in results:
            unique.setdefault(item['key'], item)
        if len(unique) < len(results):
            print_log(f'ApolloLaneMetric: dropped {len(results) - len(unique)} repeated frames',
                      logger='current')
        if self.format_only:
            self._write_predictions(list(unique.values()))
            return {}
        accumulators = [LaneMetricAccumulator() for _ in self.thresholds]
        for item in unique.values():
            for accumulator, result in zip(accumulators, item['results']):
                accumulator.add(result)
        return summarize_apollo(accumulators, self.thresholds)

    def _write_predictions(self, results: list) -> None:
        """One Gen-LaneNet JSONL line per frame to ``<outfile_prefix>/apollo_pred.json``."""
        os.makedirs(self.outfile_prefix, exist_ok=True)
        path = osp.join(self.outfile_prefix, 'apollo_pred.json')
        with open(path, 'w', encoding='utf-8') as handle:
            for item in results:
                fields = ('raw_file', 'laneLines', 'laneLines_prob')
                handle.write(json.dumps({key: item[key] for key in fields}) + '\n')
        print_log(f'ApolloLaneMetric: wrote the predictions of {len(results)} frames to {path}',
                  logger='current')
