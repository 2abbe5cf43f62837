# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``OpenLaneMetric``: the official OpenLane 3D-lane metric as an mmengine metric."""
import logging
import os.path as osp
from collections import OrderedDict
from typing import Dict, Optional, Sequence

import numpy as np
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from ...registry import METRICS
from ..functional import (OFFICIAL_MODE, LaneMetricAccumulator, check_eval_mode, evaluate_frame,
                          frame_key, json_path, load_gt_frame, read_frame_list, write_pred_frame)
from .sample_fields import (as_sample_dict, count_unseen_frames, gt_lanes, lane_points, lane_vector,
                            sample_field, sample_name, skipped_frame_names)


@METRICS.register_module()
class OpenLaneMetric(BaseMetric):
    """Official OpenLane 3D-lane metric (F1, recall, precision, category accuracy, x/z errors).

    Every frame is scored in :meth:`process` with
    :func:`~projects.HSDF_Lane.hsdf_lane.evaluation.functional.evaluate_frame` and only its
    sums and per-match errors travel to rank 0, keyed by ``file_path``. :meth:`compute_metrics`
    drops repeated frames (the padding of distributed samplers), then aggregates exactly like
    one process: counts are summed and the errors averaged over matched pairs, so the result
    does not depend on the world size.

    Args:
        mode (str): ``'official'`` (default) or ``'bevlanedet'``.
        data_root (str, optional): root that ``scenario_lists`` and ``gt_dir`` are relative to;
            when None, the evaluated dataset's ``data_root`` (from ``dataset_meta``).
        scenario_lists (dict[str, str], optional): name -> OpenLane list file, e.g.
            ``dict(up_down='lane3d_1000/test/1000_up_down.txt', ...)``; each adds the metrics
            of its frames under ``<name>/...``. The whole set is reported without a name. A
            scenario none of whose frames were evaluated is left out of the metrics, and the
            frames of the lists that were not evaluated are reported in one warning.
        gt_dir (str, optional): read GT from ``<gt_dir>/<file_path>.json`` (official JSON,
            converted with ``openlane_lane_to_ground``) instead of ``gt_lanes_3d``.
        score_threshold (float, optional): drop predicted lanes whose score is below it
            (the official format has no scores; by default every predicted lane counts).
        format_only (bool): only write official prediction JSONs to ``outfile_prefix``.
        outfile_prefix (str, optional): output directory of ``format_only``.
        collect_device (str): ``'cpu'`` or ``'gpu'`` for collecting results across ranks.
        prefix (str, optional): metric-name prefix; defaults to ``'openlane'``.
    """

    default_prefix = 'openlane'

    def __init__(self,
                 mode: str = OFFICIAL_MODE,
                 data_root: Optional[str] = None,
                 scenario_lists: Optional[Dict[str, str]] = None,
                 gt_dir: Optional[str] = None,
                 score_threshold: Optional[float] = None,
                 format_only: bool = False,
                 outfile_prefix: Optional[str] = None,
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        self.mode = check_eval_mode(mode)
        self.data_root = data_root
        self._gt_dir = gt_dir
        self._scenario_lists = OrderedDict(scenario_lists or {})
        if data_root is not None:  # otherwise checked once the dataset's root is known
            self._check_scenario_lists()
        self._last_unevaluated = None
        if format_only and not outfile_prefix:
            raise ValueError('OpenLaneMetric: format_only=True needs outfile_prefix')
        self.score_threshold = score_threshold
        self.format_only = format_only
        self.outfile_prefix = outfile_prefix

    @property
    def root(self) -> Optional[str]:
        """``data_root``, or the evaluated dataset's when not given."""
        if self.data_root is not None:
            return self.data_root
        return (self.dataset_meta or {}).get('data_root')

    def _resolve(self, path: str) -> str:
        root = self.root
        return path if osp.isabs(path) or not root else osp.join(root, path)

    @property
    def gt_dir(self) -> Optional[str]:
        """The resolved ``gt_dir`` (None: GT from the data samples)."""
        return self._resolve(self._gt_dir) if self._gt_dir else None

    @property
    def scenario_lists(self) -> Dict[str, str]:
        """Scenario name -> resolved list file."""
        return OrderedDict(
            (name, self._resolve(path)) for name, path in self._scenario_lists.items())

    def _check_scenario_lists(self) -> None:
        for name, path in self.scenario_lists.items():
            if not osp.isfile(path):
                raise ValueError(f'OpenLaneMetric: scenario list {name!r} ({path}, resolved to '
                                 f'{osp.abspath(path)}; data_root {self.root!r}) not found; '
                                 'evaluate without scenario lists with scenario_lists=None '
                                 '(--cfg-options val_evaluator.0.scenario_lists=None '
                                 'test_evaluator.0.scenario_lists=None)')

    def _predictions(self, sample: dict, name: str):
        instances = sample_field(sample, 'pred_lanes_3d', name)
        lanes = lane_points(instances, 'pred_lanes_3d', name)
        labels = lane_vector(instances, 'labels', 'pred_lanes_3d', name, len(lanes), np.int64)
        if self.score_threshold is not None:
            scores = lane_vector(instances, 'scores', 'pred_lanes_3d', name, len(lanes))
            keep = scores >= self.score_threshold
            lanes = [lane for lane, kept in zip(lanes, keep) if kept]
            labels = labels[keep]
        return lanes, labels.tolist()

    def process(self, data_batch, data_samples: Sequence) -> None:
        """Score every sample of the batch (or keep its predictions with ``format_only``).

        Args:
            data_batch: the batch from the dataloader (unused).
            data_samples (Sequence[dict]): model outputs as dicts with ``pred_lanes_3d``
                (points list of (m_j, 3), labels (M,), scores (M,)), ``gt_lanes_3d``
                (points, visibility, labels) unless ``gt_dir`` is set, and ``file_path``.
        """
        for sample in data_samples:
            sample = as_sample_dict(sample)
            name = sample_name(sample)
            pred, categories = self._predictions(sample, name)
            if self.format_only:
                self.results.append(
                    dict(key=frame_key(name), file_path=name, lanes=pred, categories=categories,
                         skipped=skipped_frame_names(sample)))
                continue
            if self.gt_dir is not None:
                gt = load_gt_frame(json_path(self.gt_dir, name))
                gt_points, gt_vis, gt_cats = gt.lanes, gt.visibility, gt.categories
            else:
                gt_points, gt_vis, gt_cats = gt_lanes(sample, name)
            result = evaluate_frame(gt_points,
                                    gt_vis,
                                    gt_cats,
                                    pred,
                                    categories,
                                    mode=self.mode,
                                    frame_name=name)
            self.results.append(
                dict(key=frame_key(name),
                     result=result,
                     skipped=skipped_frame_names(sample)))

    def _unique(self, results: list) -> list:
        unique = OrderedDict()
        for item in results:
            unique.setdefault(item['key'], item)
        if len(unique) < len(results):
            print_log(
                f'OpenLaneMetric: dropped {len(results) - len(unique)} repeated frames '
                '(distributed padding or duplicate samples)',
                logger='current')
        return list(unique.values())

    def compute_metrics(self, results: list) -> Dict[str, float]:
        """Aggregate the collected frames over the whole set and each scenario list.

        Returns:
            dict[str, float]: ``F1``, ``recall``, ``precision``, ``category_accuracy``,
            ``x_error_close`` ... and the raw sums for the whole set, the same under
            ``<scenario>/`` for every scenario list (``{}`` with ``format_only``), and
            ``skipped_frames``, the frames skipped as invalid data, when the dataset skips.
        """
        unseen = count_unseen_frames('OpenLaneMetric', self.dataset_meta,
                                     (name for item in results for name in item['skipped']))
        results = self._unique(results)
        if self.format_only:
            for item in results:
                write_pred_frame(self.outfile_prefix, item['file_path'], item['lanes'],
                                 item['categories'])
            print_log(
                f'OpenLaneMetric: wrote {len(results)} prediction JSONs to '
                f'{self.outfile_prefix}',
                logger='current')
            return {}
        metrics = self._summary('', results)
        self._check_scenario_lists()
        unevaluated = []
        for name, list_file in self.scenario_lists.items():
            wanted = {frame_key(line) for line in read_frame_list(list_file)}
            selected = [item for item in results if item['key'] in wanted]
            if len(selected) < len(wanted):
                unevaluated.append(f'{name} {len(wanted) - len(selected)}/{len(wanted)}')
            if selected:  # a scenario without evaluated frames has no metrics (not F1 0)
                metrics.update(self._summary(f'{name}/', selected))
        self._warn_unevaluated(unevaluated)
        if unseen is not None:
            metrics['skipped_frames'] = unseen
        return metrics

    def _warn_unevaluated(self, unevaluated: list) -> None:
        """One warning for all scenario lists with frames that were not evaluated; repeated
        validations only warn again when the counts change."""
        if not unevaluated or unevaluated == self._last_unevaluated:
            return
        self._last_unevaluated = unevaluated
        print_log(
            'OpenLaneMetric: frames of the scenario lists that were not evaluated (not in the '
            f'evaluated split, or skipped): {", ".join(unevaluated)}; scenarios with none '
            'evaluated are left out of the metrics',
            logger='current',
            level=logging.WARNING)

    def _summary(self, prefix: str, results: list) -> Dict[str, float]:
        accumulator = LaneMetricAccumulator()
        for item in results:
            accumulator.add(item['result'])
        return {
            prefix + key: value
            for key, value in accumulator.summary(self.mode).items() if value is not None
        }
