# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Apollo 3D Lane Synthetic dataset (Gen-LaneNet) with Gen-LaneNet's or the authors' splits."""
import os.path as osp
from functools import partial
from typing import Any, Dict, List, Optional, Tuple, Union

from ...hsdf_lane_core.apollo_jsonl import read_jsonl_lines
from ..registry import DATASETS
from .base_lane_dataset import BaseLaneDataset
from .info_collection import SkippedFrames, collect_infos
from .lane_parsing import APOLLO_LANE_CATEGORY, LaneDataError, parse_apollo_line

APOLLO_SPLITS = ('standard', 'rare_subset', 'illus_chg')
APOLLO_SUBSETS = ('train', 'test')


def apollo_info_path(out_dir: str, split: str, subset: str,
                     splits_dir: str = 'data_splits') -> str:
    """Path of one info file: ``apollo_<split>_infos_<subset>.pkl`` for the Gen-LaneNet split
    files (``splits_dir='data_splits'``), ``apollo_<splits_dir>_<split>_infos_<subset>.pkl``
    for split files in another folder (e.g. ``apollo_authors_splits_standard_infos_test.pkl``).
    """
    tag = '' if splits_dir == 'data_splits' else f'{osp.basename(osp.normpath(splits_dir))}_'
    return osp.join(out_dir, f'apollo_{tag}{split}_infos_{subset}.pkl')


def parse_apollo_task(task: Tuple[str, Union[bytes, str]],
                      drop_invisible_points: bool) -> Dict[str, Any]:
    """Worker function: ``(source, line)`` -> raw info (:func:`parse_apollo_line`)."""
    source, line = task
    return parse_apollo_line(line, source, drop_invisible_points)


def read_jsonl_tasks(jsonl_file: str) -> List[Tuple[str, bytes]]:
    """``(file:line, bytes)`` of every non-empty line of a JSONL label file.

    The line numbering of the core's Gen-LaneNet reader, which the Apollo-Sim evaluation uses
    too (``hsdf_lane_core.apollo_jsonl``); each line is then decoded by a worker.

    Args:
        jsonl_file (str): ``laneline_label.json`` or an official split file.

    Returns:
        list[tuple[str, bytes]]: one task per record.

    Raises:
        LaneFileMissingError: (a ``FileNotFoundError``) the file does not exist.
    """
    return read_jsonl_lines(jsonl_file)


@DATASETS.register_module()
class ApolloLaneDataset(BaseLaneDataset):
    """Apollo-Sim 3D lanes (``Apollo_Sim_3D_Lane_Release``) with the Gen-LaneNet or the
    HSDF-Lane authors' splits.

    Layout under ``data_root`` (docs/data_preparation.md "Apollo-Sim")::

        images/<folder>/<id>.jpg                         (raw_file, under data_prefix['img'])
        data_splits/{standard,rare_subset,illus_chg}/{train,test}.json   (splits_dir)
        authors_splits/{standard,rare_subset,illus_chg}/{train,test}.json
        map/<folder>/<id>.npy  (2, H, W)                 (data_prefix['height_map'])

    Split files are JSONL in the ``laneline_label.json`` format: ``data_splits`` holds the
    Gen-LaneNet dataset's files (the default, what the literature's Apollo-Sim figures use),
    ``authors_splits`` the HSDF-Lane authors' own splits (``tools/create_data.py apollo
    --split-source authors``; their ``rare_subset`` test frames overlap its training frames,
    docs/data_preparation.md "Apollo-Sim splits"). ``laneLines`` are already in
    the ground frame (x right, y forward, z up); K is the fixed
    [[2015, 0, 960], [0, 2015, 540], [0, 0, 1]] and ``ground2cam = apollo_ground2cam(cam_height,
    cam_pitch)``. Every lane gets label 1 (``lane_line``); ``file_path`` is ``raw_file``.

    Args:
        data_root (str): the release root.
        split (str): ``'standard'``, ``'rare_subset'`` or ``'illus_chg'``.
            Defaults to ``'standard'``.
        subset (str): ``'train'`` or ``'test'``. Defaults to ``'train'``.
        ann_file (str): info file from ``tools/create_data.py apollo``. Empty: parse the split
            file. ``'auto'``: the info file :func:`apollo_info_path` names in ``data_root`` if
            it exists, else parse the split file.
        split_file (str, optional): a JSONL label file to use instead of
            ``<splits_dir>/<split>/<subset>.json`` (e.g. ``laneline_label.json``).
        splits_dir (str): folder of the split files, relative to ``data_root``:
            ``'data_splits'`` (Gen-LaneNet's, the default) or ``'authors_splits'``. An info
            file must have been made from the same folder.
        data_prefix (dict): ``img`` (root of ``raw_file``) and ``height_map``. Defaults to
            ``dict(img='', height_map='map')``.
        **kwargs: :class:`BaseLaneDataset` / :class:`mmengine.dataset.BaseDataset` arguments.
    """

    DATASET_NAME = 'ApolloSim'
    METAINFO = dict(dataset='ApolloSim',
                    classes=('lane_line', ),
                    category_ids=(APOLLO_LANE_CATEGORY, ))

    def __init__(self,
                 data_root: str,
                 split: str = 'standard',
                 subset: str = 'train',
                 ann_file: str = '',
                 split_file: Optional[str] = None,
                 splits_dir: str = 'data_splits',
                 data_prefix: Optional[dict] = None,
                 **kwargs) -> None:
        if split not in APOLLO_SPLITS:
            raise ValueError(f'ApolloLaneDataset: split must be one of {APOLLO_SPLITS}, got '
                             f'{split!r}')
        if subset not in APOLLO_SUBSETS:
            raise ValueError(f'ApolloLaneDataset: subset must be one of {APOLLO_SUBSETS}, got '
                             f'{subset!r}')
        self.split = split
        self.subset = subset
        self.splits_dir = splits_dir
        if split_file is None:
            split_file = osp.join(splits_dir, split, f'{subset}.json')
        if not osp.isabs(split_file):
            split_file = osp.join(data_root, split_file)
        self.split_file = split_file
        if data_prefix is None:
            data_prefix = dict(img='', height_map='map')
        kwargs.setdefault('merge_curb_categories', False)
        super().__init__(data_root=data_root, ann_file=ann_file, data_prefix=data_prefix, **kwargs)

    def default_info_file(self) -> str:
        """:func:`apollo_info_path` of this split, subset and ``splits_dir``."""
        return apollo_info_path('', self.split, self.subset, self.splits_dir)

    def describe(self) -> str:
        """Short name used in log messages."""
        source = '' if self.splits_dir == 'data_splits' else f'{self.splits_dir}/'
        return f'ApolloLaneDataset({source}{self.split}/{self.subset})'

    def scan_raw_infos(self) -> Tuple[List[Dict[str, Any]], SkippedFrames]:
        """Parse the split file, one record per line.

        Returns:
            tuple[list[dict], list]: raw infos and ``(frame, reason)`` of skipped frames.
        """
        tasks = read_jsonl_tasks(self.split_file)
        return collect_infos(
            tasks, partial(parse_apollo_task, drop_invisible_points=self.drop_invisible_points),
            [task[0] for task in tasks], self.skip_invalid, self.num_workers)

    def check_info_metainfo(self, metainfo: Dict[str, Any]) -> None:
        """The info file must hold this dataset's split, subset and split-file folder (info
        files without ``splits_dir`` were made from ``data_splits``)."""
        metainfo = dict(metainfo)
        metainfo.setdefault('splits_dir', 'data_splits')
        for field, expected in (('split', self.split), ('subset', self.subset),
                                ('splits_dir', self.splits_dir)):
            if metainfo.get(field) != expected:
                raise LaneDataError(f'{self.ann_file}: field "metainfo.{field}" is '
                                    f'{metainfo.get(field)!r} but the dataset was built with '
                                    f'{field}={expected!r}')
