# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import os.path as osp
import subprocess
import sys

import pytest
from lane_fixture_writer import apollo_record, write_apollo_frame, write_jsonl, write_openlane_frame

from projects.HSDF_Lane.hsdf_lane.datasets import ApolloLaneDataset, OpenLaneDataset

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
TOOL = osp.join(REPO_ROOT, 'tools', 'create_data.py')


def _run(*args):
    return subprocess.run([sys.executable, TOOL, *args],
                          cwd=REPO_ROOT,
                          capture_output=True,
                          text=True,
                          timeout=120)


@pytest.mark.slow
def test_create_data_openlane_and_apollo(tmp_path):
    root = str(tmp_path)
    write_openlane_frame(root, 'training', 'segment-3_with_camera_labels', '11')
    write_openlane_frame(root,
                         'validation',
                         'segment-4_with_camera_labels',
                         '12',
                         version='lane3d_300')
    done = _run('openlane', '--root-path', root, '--out-dir', osp.join(root, 'infos'), '--version',
                'lane3d_300', '--splits', 'validation', '--workers', '0')
    assert done.returncode == 0, done.stderr
    dataset = OpenLaneDataset(data_root=root,
                              split='validation',
                              version='lane3d_300',
                              ann_file='infos/openlane_lane3d_300_infos_validation.pkl')
    assert dataset.get_data_info(0)['timestamp'] == '12'
    write_apollo_frame(root, 'images/01/0000005.jpg')
    write_jsonl(osp.join(root, 'data_splits', 'standard', 'test.json'),
                [apollo_record('images/01/0000005.jpg')])
    write_jsonl(osp.join(root, 'data_splits', 'standard', 'train.json'),
                [apollo_record('images/01/0000005.jpg')])
    done = _run('apollo', '--root-path', root, '--out-dir', root, '--splits', 'standard')
    assert done.returncode == 0, done.stderr
    dataset = ApolloLaneDataset(data_root=root,
                                subset='test',
                                ann_file='apollo_standard_infos_test.pkl')
    assert dataset.get_data_info(0)['file_path'] == 'images/01/0000005.jpg'


@pytest.mark.slow
def test_create_data_reports_bad_frames(tmp_path):
    root = str(tmp_path)
    write_openlane_frame(root, 'training', 'segment-3_with_camera_labels', '11')
    bad = osp.join(root, 'lane3d_1000', 'training', 'segment-3_with_camera_labels', '12.json')
    with open(bad, 'w') as handle:
        handle.write('{')
    done = _run('openlane', '--root-path', root, '--out-dir', root, '--splits', 'training')
    assert done.returncode != 0 and f'{bad}: malformed JSON' in done.stderr
    done = _run('openlane', '--root-path', root, '--out-dir', root, '--splits', 'training',
                '--skip-invalid')
    assert done.returncode == 0, done.stderr
    assert 'loaded 1 frames, skipped 1 invalid frame(s)' in done.stdout + done.stderr
