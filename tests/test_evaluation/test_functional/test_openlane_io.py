# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane I/O: list files, prediction validation, directory planning, CLI errors."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.camera_frames import ground_to_openlane_lane
from projects.HSDF_Lane.hsdf_lane_core.evaluation import (LaneInputError, evaluate_openlane_dirs,
                                                          frame_key, load_gt_frame, load_pred_frame,
                                                          parse_pred_frame, plan_dir_eval,
                                                          read_frame_list, write_pred_frame)

REPO_ROOT = Path(__file__).resolve().parents[3]
EXTRINSIC = np.array([[1.0, 0.0, 0.0, 1.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 2.0],
                      [0.0, 0.0, 0.0, 1.0]])


def ground_lane(x, y_stop=100.0):
    y = np.arange(3.0, y_stop + 0.5)
    return np.stack([np.full_like(y, x), y, np.full_like(y, -2.0)], axis=1)


def write_gt(root, rel, lanes, categories):
    lane_lines = []
    for lane, category in zip(lanes, categories):
        xyz = ground_to_openlane_lane(lane, EXTRINSIC)
        lane_lines.append(
            dict(xyz=xyz.tolist(),
                 visibility=[1.0] * len(lane),
                 category=category,
                 uv=[[0.0], [0.0]],
                 attribute=0,
                 track_id=0))
    path = Path(root) / (frame_key(rel) + '.json')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            dict(file_path=rel,
                 extrinsic=EXTRINSIC.tolist(),
                 intrinsic=np.eye(3).tolist(),
                 lane_lines=lane_lines)))


FRAMES = ['validation/segment-1/100.jpg', 'validation/segment-1/200.jpg']


@pytest.fixture()
def dataset(tmp_path):
    gt_dir, pred_dir = tmp_path / 'gt', tmp_path / 'pred'
    short = np.array([[4.0, 10.0, -2.0], [4.0, 11.0, -2.0], [4.0, 12.5, -2.0]])
    write_gt(gt_dir, FRAMES[0], [ground_lane(1.0), ground_lane(-2.5)], [1, 21])
    write_gt(gt_dir, FRAMES[1], [ground_lane(0.0), short], [2, 2])
    write_pred_frame(str(pred_dir), FRAMES[0], [ground_lane(1.2), ground_lane(-2.5)], [1, 20])
    write_pred_frame(str(pred_dir), FRAMES[1], [ground_lane(0.1, 60.0)], [7])
    (tmp_path / 'list.txt').write_text('\n'.join(FRAMES) + '\n\n')
    return tmp_path


def test_gt_is_converted_back_to_the_ground_frame(dataset):
    gt = load_gt_frame(str(dataset / 'gt' / 'validation/segment-1/100.json'))
    np.testing.assert_allclose(gt.lanes[0], ground_lane(1.0), atol=1e-9)
    assert gt.categories == [1, 21] and gt.file_path == FRAMES[0]


def test_directory_evaluation_by_hand(dataset):
    metrics, plan = evaluate_openlane_dirs(str(dataset / 'gt'),
                                           str(dataset / 'pred'),
                                           str(dataset / 'list.txt'),
                                           progress=False)
    # Frame 1: 2 GT, 2 TPs, categories 1/1 and 21/20 both hit. Frame 2: GT 0..100 and a short
    # GT; the prediction covers y 3..60 (58 of 98 samples, cost 65 against it and 94 against
    # the short GT): precision TP only, category miss.
    assert (metrics['gt_count'], metrics['pred_count'], metrics['match_count']) == (4, 3, 3)
    assert (metrics['recall_tp'], metrics['precision_tp'], metrics['category_hits']) == (2, 3, 2)
    np.testing.assert_allclose(metrics['x_error_close'], (0.2 + 0.0 + 0.1) / 3, atol=1e-9)
    assert plan.frames == ['validation/segment-1/100.json', 'validation/segment-1/200.json']
    variant, _ = evaluate_openlane_dirs(str(dataset / 'gt'),
                                        str(dataset / 'pred'),
                                        mode='bevlanedet',
                                        workers=2,
                                        chunk_size=1,
                                        progress=False)
    assert variant['gt_count'] == 3 and variant['category_accuracy'] is None


def test_missing_extra_and_mismatched_predictions_are_named(dataset):
    gt_dir, pred_dir = str(dataset / 'gt'), str(dataset / 'pred')
    (dataset / 'pred' / 'validation/segment-1/200.json').unlink()
    with pytest.raises(LaneInputError, match='missing for 1 of 2 frames.*segment-1/200'):
        plan_dir_eval(gt_dir, pred_dir)
    write_pred_frame(pred_dir, 'validation/segment-1/200.jpg', [], [])
    write_pred_frame(pred_dir, 'validation/segment-9/300.jpg', [], [])
    with pytest.raises(LaneInputError, match='1 prediction files .* no GT.*segment-9/300'):
        plan_dir_eval(gt_dir, pred_dir)
    assert plan_dir_eval(gt_dir, pred_dir, str(dataset / 'list.txt')).ignored_predictions == \
        ['validation/segment-9/300.json']
    write_pred_frame(pred_dir, 'validation/segment-1/999.jpg', [], [])
    (dataset / 'pred' / 'validation/segment-1/999.json').replace(dataset / 'pred' /
                                                                 'validation/segment-1/200.json')
    with pytest.raises(LaneInputError, match='does not match the GT file_path'):
        evaluate_openlane_dirs(gt_dir, pred_dir, str(dataset / 'list.txt'), progress=False)


@pytest.mark.parametrize('workers', [0, 2])  # 0: in this process
def test_errors_name_the_first_bad_frame_of_a_chunk(dataset, workers):
    duplicate_end = np.array([[1.0, 50.0, -2.0], [1.0, 60.0, -2.0], [1.0, 60.0, -2.0]])
    write_pred_frame(str(dataset / 'pred'), FRAMES[0], [duplicate_end], [1])
    (dataset / 'pred' / 'validation/segment-1/200.json').write_text('{"lane_lines": [')
    with pytest.raises(LaneInputError, match=r'segment-1/100.json: a predicted lane'):
        evaluate_openlane_dirs(str(dataset / 'gt'),
                               str(dataset / 'pred'),
                               workers=workers,
                               chunk_size=2,
                               progress=False)


def test_list_files_are_validated(tmp_path):
    listed = tmp_path / 'a.txt'
    listed.write_text('validation/s/1.jpg\n\nvalidation/s/2.jpg\n')
    assert read_frame_list(str(listed)) == ['validation/s/1.jpg', 'validation/s/2.jpg']
    listed.write_text('validation/s/1.jpg\n./validation/s/1.jpg\n')
    with pytest.raises(LaneInputError, match='a.txt:2: .* already listed on line 1'):
        read_frame_list(str(listed))
    for line in ('validation/s/1.json', 'segment/1.jpg'):
        listed.write_text(f'validation/s/0.jpg\n{line}\n')
        with pytest.raises(LaneInputError,
                           match=r'a.txt:2: expected "<split>/<segment>/<ts>.jpg"'):
            read_frame_list(str(listed))
    listed.write_text('/abs/validation/s/1.jpg\n')
    with pytest.raises(LaneInputError, match='relative'):
        read_frame_list(str(listed))
    with pytest.raises(LaneInputError, match='does not exist'):
        read_frame_list(str(tmp_path / 'none.txt'))


@pytest.mark.parametrize('content,message', [
    ([], 'top level must be a JSON object'),
    (dict(file_path='x'), 'missing field "lane_lines"'),
    (dict(lane_lines=[dict(xyz=[[1, 2, 3, 4]], category=1)]), r'\[n, 3\]'),
    (dict(lane_lines=[dict(xyz=[], category=1)]), r'non-empty \[n, 3\]'),
    (dict(lane_lines=[dict(xyz=[[1, 2, float('nan')]], category=1)]), 'NaN/inf'),
    (dict(lane_lines=[dict(xyz=[[1, 2, 3]])]), r'lane_lines\[0\]: missing field "category"'),
    (dict(lane_lines=[dict(xyz=[['a', 2, 3]], category=1)]), 'not a number array'),
])
def test_bad_predictions_are_rejected(content, message, tmp_path):
    with pytest.raises(LaneInputError, match=message):
        parse_pred_frame(content, 'p.json')
    path = tmp_path / 'p.json'
    path.write_text(json.dumps(content))  # the msgspec reader falls back to the same checks
    with pytest.raises(LaneInputError, match=message):
        load_pred_frame(str(path))


def test_written_predictions_are_sorted_and_read_back(tmp_path):
    lane = np.array([[0.5, 30.0, 0.1], [0.4, 10.0, 0.0], [0.45, 20.0, 0.05]])
    path = write_pred_frame(str(tmp_path), 'validation/s/5.jpg', [lane, lane[:2] + 1e-17], [20, 3])
    frame = load_pred_frame(path)
    assert frame.file_path == 'validation/s/5.jpg' and frame.categories == [20, 3]
    np.testing.assert_array_equal(frame.lanes[0], lane[[1, 2, 0]])
    reference = parse_pred_frame(json.loads(Path(path).read_text()), path)
    for ours, theirs in zip(frame.lanes, reference.lanes):
        assert ours.flags.writeable and np.array_equal(ours.view(np.uint64), theirs.view(np.uint64))
    (tmp_path / 'bad.json').write_text('{"lane_lines": [')
    with pytest.raises(LaneInputError, match='bad.json: malformed JSON'):
        load_pred_frame(str(tmp_path / 'bad.json'))


def test_cli_reports_errors_and_writes_per_frame_lines(dataset):
    command = [
        sys.executable,
        str(REPO_ROOT / 'tools' / 'eval_openlane.py'), '--gt-dir',
        str(dataset / 'gt'), '--pred-dir',
        str(dataset / 'pred'), '--no-progress', '--out',
        str(dataset / 'out.json'), '--per-frame',
        str(dataset / 'frames.jsonl')
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in (dataset / 'frames.jsonl').read_text().splitlines()]
    assert [line['match_count'] for line in lines] == [2, 1]
    assert json.loads((dataset / 'out.json').read_text())['precision_tp'] == 3
    (dataset / 'pred' / 'validation/segment-1/100.json').write_text('{"lane_lines": [{"xyz"')
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'segment-1/100.json: malformed JSON' in done.stderr
