# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Read lane / height-map fields out of the data samples mmengine's Evaluator hands a metric.

``BaseMetric.process`` receives samples as dicts (``LaneDataSample.to_dict()``): metainfo
keys at the top level, InstanceData / PixelData fields as nested dicts whose values may be
tensors. These helpers return NumPy arrays and raise ValueError naming the frame and field.
"""
import logging
from typing import Any, Iterable, List, Mapping, Optional, Tuple

import numpy as np
from mmengine.logging import print_log


def to_numpy(value: Any, dtype=np.float64) -> np.ndarray:
    """A tensor (any device) or array-like as a NumPy array of ``dtype``."""
    if hasattr(value, 'detach'):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=dtype)


def as_sample_dict(sample: Any) -> Mapping:
    """A data sample as the dict the Evaluator passes (objects are converted)."""
    return sample.to_dict() if hasattr(sample, 'to_dict') else sample


def sample_name(sample: Mapping) -> str:
    """The frame's ``file_path`` (or ``sample_idx``) for keys and messages."""
    if sample.get('file_path'):
        return str(sample['file_path'])
    if 'sample_idx' in sample:
        return f'sample_idx={sample["sample_idx"]}'
    raise ValueError('data sample has neither "file_path" nor "sample_idx" in its metainfo')


def sample_field(sample: Mapping, field: str, name: str) -> Mapping:
    """The nested dict ``sample[field]``; ValueError naming the frame if absent."""
    value = sample.get(field)
    if value is None:
        raise ValueError(f'{name}: data sample has no "{field}"')
    return value


def lane_points(instances: Mapping, field: str, name: str) -> List[np.ndarray]:
    """``instances['points']`` as a list of (n_i, 3) float64 arrays."""
    if 'points' not in instances:
        raise ValueError(f'{name}: {field} has no "points"')
    lanes = []
    for idx, lane in enumerate(instances['points']):
        lane = to_numpy(lane)
        if lane.ndim != 2 or lane.shape[1] != 3:
            raise ValueError(f'{name}: {field}.points[{idx}] must be (n, 3), got {lane.shape}')
        lanes.append(lane)
    return lanes


def lane_vector(instances: Mapping,
                key: str,
                field: str,
                name: str,
                count: int,
                dtype=np.float64) -> np.ndarray:
    """``instances[key]`` as a (count,) array (labels, scores)."""
    if key not in instances:
        raise ValueError(f'{name}: {field} has no "{key}"')
    values = to_numpy(instances[key], dtype).reshape(-1)
    if values.shape[0] != count:
        raise ValueError(f'{name}: {field}.{key} has {values.shape[0]} entries for {count} '
                         'lanes')
    return values


def gt_lanes(sample: Mapping,
             name: str,
             with_labels: bool = True) -> Tuple[List[np.ndarray], List[np.ndarray], List[int]]:
    """GT lanes (n_i, 3), visibility (n_i,) and categories (empty if not ``with_labels``)
    from ``gt_lanes_3d``."""
    instances = sample_field(sample, 'gt_lanes_3d', name)
    lanes = lane_points(instances, 'gt_lanes_3d', name)
    if 'visibility' not in instances:
        raise ValueError(f'{name}: gt_lanes_3d has no "visibility"')
    visibility = [to_numpy(vis).reshape(-1) for vis in instances['visibility']]
    if len(visibility) != len(lanes):
        raise ValueError(f'{name}: gt_lanes_3d has {len(lanes)} lanes but {len(visibility)} '
                         'visibility arrays')
    if not with_labels:
        return lanes, visibility, []
    labels = lane_vector(instances, 'labels', 'gt_lanes_3d', name, len(lanes), np.int64)
    return lanes, visibility, labels.tolist()


def skipped_frame_names(sample: Mapping) -> List[str]:
    """Frames this sample replaced because they failed to load (``skipped_frames`` metainfo)."""
    return [str(name) for name in sample.get('skipped_frames') or ()]


def count_unseen_frames(metric: str, dataset_meta: Optional[Mapping],
                        replaced: Iterable[str]) -> Optional[int]:
    """Frames a metric did not see, logged as a warning when there are any.

    They are the frames the dataset dropped when it was built (``num_invalid_frames`` of its
    metainfo) and the distinct frames replaced at load time (``replaced``), both only possible
    with ``skip_invalid=True`` (docs/robustness.md).

    Args:
        metric (str): the metric's name, for the message.
        dataset_meta (Mapping, optional): the dataset's metainfo.
        replaced (Iterable[str]): ``skipped_frames`` of every collected sample.

    Returns:
        int or None: the count; None when the dataset does not skip and none was skipped.
    """
    meta = dataset_meta or {}
    names = sorted(set(replaced))
    count = int(meta.get('num_invalid_frames', 0)) + len(names)
    if count:
        first = f'; replaced at load time: {", ".join(names[:5])}' if names else ''
        print_log(f'{metric}: {count} frame(s) were not evaluated (invalid data skipped with '
                  f'skip_invalid=True){first}', logger='current', level=logging.WARNING)
    if count == 0 and not meta.get('skip_invalid', False):
        return None
    return count
