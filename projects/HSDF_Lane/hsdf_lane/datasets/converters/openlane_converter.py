# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane annotation JSONs -> mmengine info files ``{metainfo, data_list}`` (pkl)."""
import logging
import os
import os.path as osp
from functools import partial
from typing import List, Sequence

from mmengine.logging import print_log

from ..info_collection import collect_infos, write_info_file
from ..openlane_dataset import (OPENLANE_SPLITS, OPENLANE_VERSIONS, openlane_info_path,
                                parse_openlane_task, scan_openlane_annotations)


def create_openlane_infos(root_path: str,
                          out_dir: str,
                          version: str = 'lane3d_1000',
                          splits: Sequence[str] = OPENLANE_SPLITS,
                          workers: int = 0,
                          skip_invalid: bool = False,
                          drop_invisible_points: bool = False) -> List[str]:
    """Parse every annotation JSON once and write one info file per split.

    The info files hold the parsed, validated, ground-frame lanes (``lane_parsing`` raw-info
    layout), so :class:`OpenLaneDataset` with ``ann_file`` starts without reading any JSON.
    Scenario subsets (``lane3d_1000/test/1000_<case>.txt``) need no info file of their own: give
    the validation info file plus ``scenario_list`` to the dataset.

    Args:
        root_path (str): OpenLane root (holding ``<version>/<split>/``).
        out_dir (str): output folder (created if missing).
        version (str): ``'lane3d_1000'`` or ``'lane3d_300'``. Defaults to ``'lane3d_1000'``.
        splits (Sequence[str]): splits to convert. Defaults to training and validation.
        workers (int): parsing processes (0 = this process). Defaults to 0.
        skip_invalid (bool): skip (log and count) invalid frames instead of stopping.
        drop_invisible_points (bool): drop lane points with visibility <= 0, which neither the
            targets nor the evaluator read (the info file shrinks roughly 3-5x on OpenLane,
            where 17-29 % of the points are visible). Defaults to False.

    Returns:
        list[str]: the written info files.
    """
    if version not in OPENLANE_VERSIONS:
        raise ValueError(f'create_openlane_infos: version must be one of {OPENLANE_VERSIONS}, '
                         f'got {version!r}')
    os.makedirs(out_dir, exist_ok=True)
    ann_dir = osp.join(root_path, version)
    written = []
    for split in splits:
        if split not in OPENLANE_SPLITS:
            raise ValueError(f'create_openlane_infos: split must be one of {OPENLANE_SPLITS}, '
                             f'got {split!r}')
        frames = scan_openlane_annotations(ann_dir, split)
        tasks = [(osp.join(ann_dir, frame[:-len('.jpg')] + '.json'), frame) for frame in frames]
        print_log(f'OpenLane {version}/{split}: parsing {len(tasks)} annotation files',
                  logger='current',
                  level=logging.INFO)
        infos, skipped = collect_infos(
            tasks, partial(parse_openlane_task, drop_invisible_points=drop_invisible_points),
            [task[0] for task in tasks], skip_invalid, workers)
        metainfo = dict(dataset='OpenLane', version=version, split=split,
                        drop_invisible_points=drop_invisible_points)
        written.append(
            write_info_file(openlane_info_path(out_dir, version, split), infos, skipped,
                            metainfo, f'create_openlane_infos({version}/{split})',
                            skip_invalid))
    return written
