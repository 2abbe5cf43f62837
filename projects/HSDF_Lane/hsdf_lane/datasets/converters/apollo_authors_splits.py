# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The HSDF-Lane authors' Apollo-Sim splits, drawn from ``laneline_label.json``.

The authors' Apollo-Sim figures are computed on splits of their own, not on the Gen-LaneNet
split files (docs/data_preparation.md "Apollo-Sim splits"). Their rule, with seed 42 and lists
cut to a multiple of the batch size 8:

* ``standard``: all lines of ``laneline_label.json`` shuffled with ``random.Random(42)``; the
  first ``floor(0.8 N / 8) * 8`` are the training frames, the next ``floor(0.2 N / 8) * 8`` the
  test frames;
* ``rare_subset``: the ``standard`` training frames; the test frames are every frame of the
  folders 06-11 (taken from all lines, so they overlap the training frames);
* ``illus_chg``: training frames outside the folders 00, 01, 06, 07, test frames inside them.

A line is in folder ``NN`` when its text contains ``/NN/`` (the ``raw_file`` is
``images/NN/<id>.jpg``). Only ``standard`` is shuffled; the folder lists keep the file order.
Lines are copied unchanged, so the files are in the Gen-LaneNet split-file format.
"""
import math
import os
import os.path as osp
import random
from typing import Dict, List, Sequence

from ....hsdf_lane_core.input_errors import LaneFileMissingError

#: Folder under the Apollo-Sim root that holds the authors' splits.
AUTHORS_SPLITS_DIR = 'authors_splits'
RARE_FOLDERS = ('06', '07', '08', '09', '10', '11')
ILLUS_CHG_FOLDERS = ('00', '01', '06', '07')


def _in_folders(line: str, folders: Sequence[str]) -> bool:
    return any(f'/{folder}/' in line for folder in folders)


def _cut(lines: List[str], batch_size: int) -> List[str]:
    return lines[:len(lines) // batch_size * batch_size]


def authors_apollo_splits(lines: Sequence[str],
                          seed: int = 42,
                          batch_size: int = 8) -> Dict[str, Dict[str, List[str]]]:
    """The three splits of the authors' rule (module docstring) from the label-file lines.

    Args:
        lines (Sequence[str]): every line of ``laneline_label.json``, in file order.
        seed (int): seed of the ``standard`` shuffle. Defaults to 42.
        batch_size (int): every list is cut to a multiple of it. Defaults to 8.

    Returns:
        dict[str, dict[str, list[str]]]: ``{split: {'train': lines, 'test': lines}}`` for
        ``standard``, ``rare_subset`` and ``illus_chg``.
    """
    lines = list(lines)
    shuffled = lines[:]
    random.Random(seed).shuffle(shuffled)
    num_train = int(math.floor(len(lines) * 0.8 / batch_size) * batch_size)
    num_test = int(math.floor(len(lines) * 0.2 / batch_size) * batch_size)
    standard_train = shuffled[:num_train]
    return dict(
        standard=dict(train=standard_train, test=shuffled[num_train:num_train + num_test]),
        rare_subset=dict(train=standard_train,
                         test=_cut([line for line in lines if _in_folders(line, RARE_FOLDERS)],
                                   batch_size)),
        illus_chg=dict(
            train=_cut([line for line in lines if not _in_folders(line, ILLUS_CHG_FOLDERS)],
                       batch_size),
            test=_cut([line for line in lines if _in_folders(line, ILLUS_CHG_FOLDERS)],
                      batch_size)))


def write_authors_apollo_splits(root_path: str,
                                label_file: str = 'laneline_label.json',
                                out_dir: str = AUTHORS_SPLITS_DIR,
                                seed: int = 42,
                                batch_size: int = 8) -> Dict[str, int]:
    """Write ``<root_path>/<out_dir>/<split>/{train,test}.json`` by the authors' rule.

    Args:
        root_path (str): the Apollo-Sim release root.
        label_file (str): the label file of every frame, relative to ``root_path`` (or
            absolute). Defaults to ``'laneline_label.json'``.
        out_dir (str): output folder relative to ``root_path``. Defaults to
            ``'authors_splits'``.
        seed (int): seed of the ``standard`` shuffle. Defaults to 42.
        batch_size (int): list lengths are multiples of it. Defaults to 8.

    Returns:
        dict[str, int]: the written files and their number of lines.

    Raises:
        LaneFileMissingError: the label file does not exist.
    """
    source = label_file if osp.isabs(label_file) else osp.join(root_path, label_file)
    if not osp.isfile(source):
        raise LaneFileMissingError(
            f'write_authors_apollo_splits: label file {source} does not exist (resolved to '
            f'{osp.abspath(source)}); the authors\' splits are drawn from the Apollo-Sim '
            'release\'s laneline_label.json')
    with open(source, encoding='utf-8') as handle:
        lines = handle.readlines()
    written = {}
    for split, subsets in authors_apollo_splits(lines, seed, batch_size).items():
        for subset, subset_lines in subsets.items():
            path = osp.join(root_path, out_dir, split, f'{subset}.json')
            os.makedirs(osp.dirname(path), exist_ok=True)
            with open(path, 'w', encoding='utf-8') as handle:
                handle.writelines(line if line.endswith('\n') else line + '\n'
                                  for line in subset_lines)
            written[path] = len(subset_lines)
    return written
