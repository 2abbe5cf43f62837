# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane (v1) 3D-lane dataset: lane3d_1000 / lane3d_300 with HSDF-Lane height maps."""
import os
import os.path as osp
from functools import partial
from typing import Any, Dict, List, Optional, Tuple

from ...hsdf_lane_core.evaluation.openlane_io import read_frame_list
from ..registry import DATASETS
from .base_lane_dataset import BaseLaneDataset
from .info_collection import SkippedFrames, collect_infos, record_invalid_frame
from .lane_parsing import OPENLANE_CATEGORIES, LaneDataError, load_openlane_json

OPENLANE_SPLITS = ('training', 'validation')
OPENLANE_VERSIONS = ('lane3d_1000', 'lane3d_300')


def openlane_info_path(out_dir: str, version: str, split: str) -> str:
    """Path of the info file of one version and split: ``openlane_<version>_infos_<split>.pkl``."""
    return osp.join(out_dir, f'openlane_{version}_infos_{split}.pkl')


def parse_openlane_task(task: Tuple[str, str], drop_invisible_points: bool) -> Dict[str, Any]:
    """Worker function: ``(json_path, file_path)`` -> raw info."""
    json_path, file_path = task
    return load_openlane_json(json_path, file_path, drop_invisible_points)


def scan_openlane_annotations(ann_dir: str, split: str) -> List[str]:
    """Sorted frame paths ``<split>/<segment>/<ts>.jpg`` of every JSON under ``ann_dir/split``.

    Args:
        ann_dir (str): the version folder, e.g. ``<root>/lane3d_1000``.
        split (str): ``'training'`` or ``'validation'``.

    Returns:
        list[str]: frame paths relative to ``ann_dir``.
    """
    split_dir = osp.join(ann_dir, split)
    if not osp.isdir(split_dir):
        raise FileNotFoundError(
            f'OpenLane annotation folder {split_dir} does not exist (resolved to '
            f'{osp.abspath(split_dir)}); point the dataset at the data with --data-root DIR '
            '(tools/train.py, tools/test.py) or data_root in the config')
    frames = []
    for segment in sorted(os.listdir(split_dir)):
        segment_dir = osp.join(split_dir, segment)
        if not osp.isdir(segment_dir):
            continue
        for name in sorted(os.listdir(segment_dir)):
            if name.endswith('.json'):
                frames.append(f'{split}/{segment}/{name[:-len(".json")]}.jpg')
    return frames


@DATASETS.register_module()
class OpenLaneDataset(BaseLaneDataset):
    """OpenLane v1 3D lanes in the official folder layout.

    Layout under ``data_root`` (docs/data_preparation.md "OpenLane")::

        images/<split>/<segment>/<ts>.jpg                   (data_prefix['img'])
        <version>/<split>/<segment>/<ts>.json               (version: lane3d_1000 | lane3d_300)
        <version>/test/1000_<case>.txt                      (scenario lists)
        heightmap_<split>/<segment>/<ts>.npy  (2, H, W)     (under data_prefix['height_map'])

    Lanes are converted once, at parsing, from the Waymo camera frame to the ground frame
    (``openlane_lane_to_ground``); ``ground2cam = openlane_ground2cam(extrinsic)``.

    Labels are the OpenLane category ids (1..12, 20, 21; 0 is the spec's ``unkown``), not
    contiguous indices. With ``merge_curb_categories=True`` (default) right curb 21 becomes
    left curb 20, as PersFormer and LATR train (``num_category = 21``, class 20 = road edge); the
    official evaluator accepts prediction 20 for GT 21. Ids outside the spec are invalid data.

    Args:
        data_root (str): OpenLane root.
        split (str): ``'training'`` or ``'validation'``. Defaults to ``'training'``.
        version (str): ``'lane3d_1000'`` or ``'lane3d_300'``. Defaults to ``'lane3d_1000'``.
        ann_file (str): info file from ``tools/create_data.py openlane`` (relative to
            ``data_root`` or absolute). Empty: scan and parse the JSONs (with a progress bar).
            ``'auto'``: ``openlane_<version>_infos_<split>.pkl`` in ``data_root`` if it
            exists, else scan.
        scenario_list (str, optional): a scenario frame list, e.g.
            ``'lane3d_1000/test/1000_curve.txt'`` (relative to ``data_root`` or absolute); only
            its frames are used, in its order. Frames the list names that are missing are
            invalid data.
        data_prefix (dict): ``img`` (image root) and ``height_map`` (folder holding
            ``heightmap_<split>``), relative to ``data_root``. Defaults to
            ``dict(img='images', height_map='')``.
        **kwargs: :class:`BaseLaneDataset` and :class:`mmengine.dataset.BaseDataset` arguments
            (``skip_invalid``, ``check_files``, ``with_height_map``, ``bev_grid``,
            ``merge_curb_categories``, ``drop_invisible_points``, ``num_workers``, ``pipeline``,
            ``test_mode``, ``indices``, ...).
    """

    DATASET_NAME = 'OpenLane'
    METAINFO = dict(dataset='OpenLane',
                    classes=tuple(OPENLANE_CATEGORIES.values()),
                    category_ids=tuple(OPENLANE_CATEGORIES))

    def __init__(self,
                 data_root: str,
                 split: str = 'training',
                 version: str = 'lane3d_1000',
                 ann_file: str = '',
                 scenario_list: Optional[str] = None,
                 data_prefix: Optional[dict] = None,
                 **kwargs) -> None:
        if split not in OPENLANE_SPLITS:
            raise ValueError(f'OpenLaneDataset: split must be one of {OPENLANE_SPLITS}, got '
                             f'{split!r}')
        if version not in OPENLANE_VERSIONS:
            raise ValueError(f'OpenLaneDataset: version must be one of {OPENLANE_VERSIONS}, '
                             f'got {version!r}')
        self.split = split
        self.version = version
        if scenario_list is not None and not osp.isabs(scenario_list):
            scenario_list = osp.join(data_root, scenario_list)
        self.scenario_list = scenario_list
        if data_prefix is None:
            data_prefix = dict(img='images', height_map='')
        super().__init__(data_root=data_root, ann_file=ann_file, data_prefix=data_prefix, **kwargs)

    def default_info_file(self) -> str:
        """``openlane_<version>_infos_<split>.pkl`` (``ann_file='auto'``)."""
        return openlane_info_path('', self.version, self.split)

    def describe(self) -> str:
        """Short name used in log messages."""
        scenario = f', {osp.basename(self.scenario_list)}' if self.scenario_list else ''
        return f'OpenLaneDataset({self.version}/{self.split}{scenario})'

    def _frames_to_scan(self) -> List[str]:
        """Frame paths to parse: the scenario list, or every JSON of the split."""
        if self.scenario_list is not None:
            return read_frame_list(self.scenario_list)
        return scan_openlane_annotations(osp.join(self.data_root, self.version), self.split)

    def scan_raw_infos(self) -> Tuple[List[Dict[str, Any]], SkippedFrames]:
        """Parse the annotation JSONs of the split (or of the scenario list).

        Returns:
            tuple[list[dict], list]: raw infos and ``(frame, reason)`` of skipped frames.
        """
        ann_dir = osp.join(self.data_root, self.version)
        frames = self._frames_to_scan()
        tasks = [(osp.join(ann_dir, frame[:-len('.jpg')] + '.json'), frame) for frame in frames]
        return collect_infos(
            tasks, partial(parse_openlane_task, drop_invisible_points=self.drop_invisible_points),
            [task[0] for task in tasks], self.skip_invalid, self.num_workers)

    def check_info_metainfo(self, metainfo: Dict[str, Any]) -> None:
        """The info file must hold this dataset's version and split."""
        for field, expected in (('version', self.version), ('split', self.split)):
            if metainfo.get(field) != expected:
                raise LaneDataError(f'{self.ann_file}: field "metainfo.{field}" is '
                                    f'{metainfo.get(field)!r} but the dataset was built with '
                                    f'{field}={expected!r}')

    def select_raw_infos(self, raw_infos: List[Dict[str, Any]],
                         skipped: SkippedFrames) -> List[Dict[str, Any]]:
        """Restrict info-file frames to the scenario list (in its order).

        Args:
            raw_infos (list[dict]): raw infos.
            skipped (list): skipped-frame records, extended by listed frames that are missing.

        Returns:
            list[dict]: the selected raw infos.
        """
        if self.scenario_list is None or not self.ann_file:
            return raw_infos
        by_path = {info['file_path']: info for info in raw_infos}
        selected = []
        for frame in read_frame_list(self.scenario_list):
            if frame in by_path:
                selected.append(by_path[frame])
            else:
                record_invalid_frame(
                    f'{self.scenario_list}: frame "{frame}" is not in ann_file {self.ann_file}',
                    frame, self.skip_invalid, skipped)
        return selected
