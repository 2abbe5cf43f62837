# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Apollo-Sim split files (Gen-LaneNet's or the authors') -> mmengine info files (pkl)."""
import os
import os.path as osp
from functools import partial
from typing import List, Sequence

from ..apollo_dataset import (APOLLO_SPLITS, APOLLO_SUBSETS, apollo_info_path, parse_apollo_task,
                              read_jsonl_tasks)
from ..info_collection import collect_infos, write_info_file


def create_apollo_infos(root_path: str,
                        out_dir: str,
                        splits: Sequence[str] = APOLLO_SPLITS,
                        subsets: Sequence[str] = APOLLO_SUBSETS,
                        splits_dir: str = 'data_splits',
                        workers: int = 0,
                        skip_invalid: bool = False,
                        drop_invisible_points: bool = False) -> List[str]:
    """Parse the split files and write one info file per split/subset.

    Args:
        root_path (str): the Apollo-Sim release root.
        out_dir (str): output folder (created if missing).
        splits (Sequence[str]): split names, subsets of ``('standard', 'rare_subset',
            'illus_chg')``. Splits whose folder is missing are an error.
        subsets (Sequence[str]): ``'train'`` and/or ``'test'``.
        splits_dir (str): folder of the split files relative to ``root_path``:
            ``'data_splits'`` (Gen-LaneNet's, the default) or ``'authors_splits'``
            (:func:`write_authors_apollo_splits`). It is recorded in the info files' metainfo
            and names them (:func:`apollo_info_path`).
        workers (int): parsing processes (0 = this process).
        skip_invalid (bool): skip (log and count) invalid records instead of stopping.
        drop_invisible_points (bool): drop points with visibility <= 0.

    Returns:
        list[str]: the written info files.
    """
    os.makedirs(out_dir, exist_ok=True)
    written = []
    for split in splits:
        if split not in APOLLO_SPLITS:
            raise ValueError(f'create_apollo_infos: split must be one of {APOLLO_SPLITS}, got '
                             f'{split!r}')
        for subset in subsets:
            if subset not in APOLLO_SUBSETS:
                raise ValueError(f'create_apollo_infos: subset must be one of {APOLLO_SUBSETS},'
                                 f' got {subset!r}')
            tasks = read_jsonl_tasks(osp.join(root_path, splits_dir, split, f'{subset}.json'))
            infos, skipped = collect_infos(
                tasks, partial(parse_apollo_task, drop_invisible_points=drop_invisible_points),
                [task[0] for task in tasks], skip_invalid, workers)
            metainfo = dict(dataset='ApolloSim', split=split, subset=subset,
                            splits_dir=splits_dir, drop_invisible_points=drop_invisible_points)
            written.append(
                write_info_file(apollo_info_path(out_dir, split, subset, splits_dir), infos,
                                skipped, metainfo, f'create_apollo_infos({split}/{subset})',
                                skip_invalid))
    return written
