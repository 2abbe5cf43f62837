# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The authors' Apollo-Sim splits on a synthetic label file, against counts made by hand, and
``tools/create_data.py apollo --split-source authors`` with the datasets' ``splits_dir``."""
import json
import os.path as osp
import random
import subprocess
import sys

import pytest
from lane_fixture_writer import apollo_record, write_jsonl

from projects.HSDF_Lane.hsdf_lane.datasets import ApolloLaneDataset, LaneDataError
from projects.HSDF_Lane.hsdf_lane.datasets.converters import (authors_apollo_splits,
                                                              write_authors_apollo_splits)

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))

# Folder NN holds 5 + NN frames: 126 frames, 00: 5, 01: 6, ..., 11: 16.
FOLDER_SIZES = {f'{folder:02d}': 5 + folder for folder in range(12)}


def _raw_files():
    return [f'images/{folder}/{index:07d}.jpg' for folder, size in FOLDER_SIZES.items()
            for index in range(size)]


def _folder(line):
    return json.loads(line)['raw_file'].split('/')[1]


def _write_label_file(root):
    write_jsonl(osp.join(root, 'laneline_label.json'), [apollo_record(raw) for raw in _raw_files()])
    with open(osp.join(root, 'laneline_label.json')) as handle:
        return handle.readlines()


def test_split_sizes_and_members_by_hand(tmp_path):
    lines = _write_label_file(str(tmp_path))
    assert len(lines) == 126
    splits = authors_apollo_splits(lines)
    # standard: floor(0.8 * 126 / 8) * 8 = floor(12.6) * 8 = 96; floor(0.2 * 126 / 8) * 8 =
    # floor(3.15) * 8 = 24 (6 frames are in neither list).
    standard = splits['standard']
    assert (len(standard['train']), len(standard['test'])) == (96, 24)
    shuffled = lines[:]
    random.Random(42).shuffle(shuffled)
    assert standard['train'] == shuffled[:96] and standard['test'] == shuffled[96:120]
    assert standard['train'] != lines[:96]  # shuffled, not the file order
    # rare_subset: the standard training list; test = folders 06-11 in file order,
    # 11 + 12 + 13 + 14 + 15 + 16 = 81 frames cut to 80 (the last frame of folder 11 is dropped).
    rare = splits['rare_subset']
    assert rare['train'] == standard['train']
    rare_lines = [line for line in lines if _folder(line) in ('06', '07', '08', '09', '10', '11')]
    assert len(rare_lines) == 81 and rare['test'] == rare_lines[:80]
    assert set(rare['test']) & set(rare['train'])  # the authors' rare_subset overlaps training
    # illus_chg: test = folders 00, 01, 06, 07: 5 + 6 + 11 + 12 = 34 -> 32; train = the other
    # 126 - 34 = 92 -> 88, both in file order.
    illus = splits['illus_chg']
    assert (len(illus['train']), len(illus['test'])) == (88, 32)
    assert {_folder(line) for line in illus['test']} == {'00', '01', '06', '07'}
    assert not {_folder(line) for line in illus['train']} & {'00', '01', '06', '07'}
    assert illus['test'] == [line for line in lines if _folder(line) in ('00', '01', '06',
                                                                         '07')][:32]


def test_folder_is_read_from_the_line_text():
    # The rule matches '/NN/' anywhere in the line; a folder-less line is never in a folder.
    lines = [f'{{"raw_file": "images/{folder}/1.jpg"}}\n' for folder in ('06', '00', '12')]
    lines.append('{"raw_file": "x.jpg"}\n')
    splits = authors_apollo_splits(lines, batch_size=1)
    assert splits['rare_subset']['test'] == lines[:1]
    assert splits['illus_chg']['test'] == lines[:2]
    assert splits['illus_chg']['train'] == lines[2:]


def test_missing_label_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match='laneline_label.json does not exist'):
        write_authors_apollo_splits(str(tmp_path))


@pytest.mark.slow
def test_create_data_authors_splits_and_splits_dir(tmp_path):
    root = str(tmp_path)
    lines = _write_label_file(root)
    for subset in ('train', 'test'):  # a Gen-LaneNet split file beside them
        write_jsonl(osp.join(root, 'data_splits', 'standard', f'{subset}.json'),
                    [apollo_record('images/03/0000001.jpg')])
    done = subprocess.run([
        sys.executable, 'tools/create_data.py', 'apollo', '--root-path', root, '--out-dir', root,
        '--split-source', 'authors', '--workers', '0'
    ], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f'{osp.join(root, "authors_splits", "illus_chg", "test.json")}: 32 frames' in done.stdout
    with open(osp.join(root, 'authors_splits', 'standard', 'test.json')) as handle:
        assert handle.readlines() == authors_apollo_splits(lines)['standard']['test']
    assert osp.isfile(osp.join(root, 'apollo_authors_splits_rare_subset_infos_test.pkl'))
    # ann_file='auto' takes the info file of the configured splits_dir ...
    authors = ApolloLaneDataset(data_root=root, split='rare_subset', subset='test',
                                splits_dir='authors_splits', ann_file='auto', check_files=False)
    assert authors.ann_file.endswith('apollo_authors_splits_rare_subset_infos_test.pkl')
    assert len(authors) == 80 and authors.get_data_info(0)['file_path'] == 'images/06/0000000.jpg'
    # ... and parses the split file when there is none (no Gen-LaneNet info file was made)
    gen_lanenet = ApolloLaneDataset(data_root=root, split='standard', subset='test',
                                    ann_file='auto', check_files=False)
    assert gen_lanenet.ann_file == '' and len(gen_lanenet) == 1
    # an info file of the other split source is refused, naming the field
    with pytest.raises(LaneDataError, match='"metainfo.splits_dir" is \'authors_splits\''):
        ApolloLaneDataset(data_root=root, split='standard', subset='test', check_files=False,
                          ann_file='apollo_authors_splits_standard_infos_test.pkl')
