# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/eval_openlane.py and tools/eval_apollo.py: the ``--workers`` rule (0 = in this
process, N >= 1 = N worker processes) and the missing-predictions error that says how to select
one split of a GT root holding training and validation."""
import importlib.util
import json
import os.path as osp
import shutil
from pathlib import Path

import pytest

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane_core.evaluation import (LaneInputError, evaluate_openlane_dirs,
                                                          list_json_files, load_gt_frame,
                                                          write_pred_frame)

REPO_ROOT = Path(__file__).resolve().parents[2]


def _load_tool(relative: str):
    spec = importlib.util.spec_from_file_location(Path(relative).stem, REPO_ROOT / relative)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def synthetic_set(tmp_path_factory):
    """A synthetic set with both splits; predictions (= GT lanes) for the validation split."""
    root = str(tmp_path_factory.mktemp('synthetic'))
    generate_synthetic_openlane(root, 4, 3, seed=3, image_size=(96, 64), progress=False)
    gt_dir = osp.join(root, 'lane3d_1000')
    pred_dir = osp.join(root, 'preds')
    for frame in list_json_files(osp.join(gt_dir, 'validation')):
        gt = load_gt_frame(osp.join(gt_dir, 'validation', frame))
        write_pred_frame(pred_dir, gt.file_path, gt.lanes, gt.categories)
    return gt_dir, pred_dir


def _run(cli, args, tmp_path, capsys):
    out = str(tmp_path / 'metrics.json')
    code = cli.main(args + ['--no-progress', '--out', out])
    err = capsys.readouterr().err
    metrics = json.load(open(out)) if code == 0 else None
    return code, err, metrics


def test_missing_predictions_name_the_list_and_the_split_folders(synthetic_set, tmp_path,
                                                                 capsys):
    gt_dir, pred_dir = synthetic_set
    cli = _load_tool('tools/eval_openlane.py')
    code, err, _ = _run(cli, ['--gt-dir', gt_dir, '--pred-dir', pred_dir], tmp_path, capsys)
    assert code == 2
    assert 'predictions are missing for 4 of 7 frames' in err
    split_list = osp.join(gt_dir, 'test', 'validation.txt')
    assert f'--test-list {split_list}' in err
    split_gt, split_pred = osp.join(gt_dir, 'validation'), osp.join(pred_dir, 'validation')
    assert f'--gt-dir {split_gt} --pred-dir {split_pred}' in err
    # both suggestions evaluate the 3 validation frames (perfect predictions)
    for args in (['--gt-dir', gt_dir, '--pred-dir', pred_dir, '--test-list', split_list],
                 ['--gt-dir', split_gt, '--pred-dir', split_pred]):
        code, err, metrics = _run(cli, args, tmp_path, capsys)
        assert code == 0, err
        assert metrics['frames'] == 3 and metrics['F1'] == pytest.approx(1.0)


def test_hint_without_a_split_list_shows_the_list_format(synthetic_set, tmp_path):
    gt_dir, pred_dir = synthetic_set
    bare_gt = tmp_path / 'gt'  # both splits, but no test/<split>.txt
    for split in ('training', 'validation'):
        shutil.copytree(osp.join(gt_dir, split), bare_gt / split)
    with pytest.raises(LaneInputError, match=r'--test-list LIST \(one validation/<segment>/'):
        evaluate_openlane_dirs(str(bare_gt), pred_dir, progress=False)


@pytest.mark.parametrize('workers', [1, 2])
def test_workers_0_is_in_process_and_n_workers_give_the_same_numbers(synthetic_set, tmp_path,
                                                                      capsys, workers):
    gt_dir, pred_dir = synthetic_set
    cli = _load_tool('tools/eval_openlane.py')
    args = ['--gt-dir', osp.join(gt_dir, 'validation'), '--pred-dir',
            osp.join(pred_dir, 'validation'), '--chunk-size', '1']
    code, err, in_process = _run(cli, args, tmp_path, capsys)  # default: --workers 0
    assert code == 0, err
    code, err, pooled = _run(cli, args + ['--workers', str(workers)], tmp_path, capsys)
    assert code == 0, err
    for key in ('F1', 'recall', 'precision', 'x_error_close', 'z_error_far', 'frames'):
        assert pooled[key] == in_process[key], key
    assert cli.parse_args(['--gt-dir', 'g', '--pred-dir', 'p', '--out', 'o']).workers == 0


@pytest.mark.parametrize('tool', ['tools/eval_openlane.py', 'tools/eval_apollo.py'])
def test_negative_workers_are_refused(tool, tmp_path, capsys):
    cli = _load_tool(tool)
    if tool.endswith('openlane.py'):
        args = ['--gt-dir', str(tmp_path), '--pred-dir', str(tmp_path)]
    else:
        for name in ('gt.json', 'pred.json'):
            (tmp_path / name).write_text('')
        args = ['--gt-file', str(tmp_path / 'gt.json'), '--pred-file', str(tmp_path / 'pred.json')]
    assert cli.main(args + ['--workers', '-1', '--out', str(tmp_path / 'o.json')]) == 2
    assert 'workers must be >= 0 (0: in this process)' in capsys.readouterr().err
    assert cli.parse_args(args + ['--out', 'o']).workers == 0
