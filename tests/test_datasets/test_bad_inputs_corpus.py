# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Every file of ``tests/data/bad_inputs`` through every component that reads it.

One fault per file (``manifest.json``). Each (file, consumer) pair must raise the documented
error naming the file, or, where skipping is enabled, skip and count the frame:

* ``transform``: ``LoadLaneImageFromFile`` / ``LoadLaneHeightMap`` raise :class:`LaneDataError`;
* ``dataset``: ``OpenLaneDataset`` raises without ``skip_invalid``; with it the frame is either
  dropped and counted when the dataset is built, or replaced and counted when it is loaded;
* ``eval_gt`` / ``eval_pred``: ``tools/eval_openlane.py`` exits with status 2 naming the file;
* ``resume``: ``tools/train.py --resume PATH`` refuses the checkpoint naming it;
* ``converter``: ``tools/model_converters/convert_official_hsdf_lane.py`` exits naming it;
* ``inference``: ``inference_lane3d`` on the image raises :class:`LaneDataError`.
"""
import importlib.util
import json
import os
import os.path as osp
import shutil
from pathlib import Path

import numpy as np
import pytest
from lane_fixture_writer import INTRINSIC, waymo_extrinsic, write_openlane_frame

from projects.HSDF_Lane.hsdf_lane.datasets import LaneDataError, OpenLaneDataset
from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (LoadLaneHeightMap,
                                                              LoadLaneImageFromFile)
from projects.HSDF_Lane.hsdf_lane.engine.checkpoint_files import check_resume_checkpoint

REPO_ROOT = Path(__file__).resolve().parents[2]
CORPUS = REPO_ROOT / 'tests' / 'data' / 'bad_inputs'
MANIFEST = json.loads((CORPUS / 'manifest.json').read_text())
FRAME = MANIFEST['frame']
SPLIT, SEGMENT, NAME = FRAME.split('/')
TIMESTAMP = NAME[:-len('.jpg')]
GRID = MANIFEST['height_map_grid']
CASES = [(case['file'], consumer, case.get('fragments', {}).get(consumer, case['fragment']))
         for case in MANIFEST['cases'] for consumer in case['consumers']]
DEMO_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'


def _good_heights():
    heights = np.zeros((2, 4, 4), np.float32)
    heights[0, 2:], heights[1, 2:] = -0.3, 1.0
    return heights


def _openlane_root(root: str, corpus_file: str) -> str:
    """A two-frame OpenLane folder whose frame ``FRAME`` uses ``corpus_file``; its path there."""
    for timestamp in ('1000', TIMESTAMP):
        write_openlane_frame(root, SPLIT, SEGMENT, timestamp, heights=_good_heights())
    kind = corpus_file.split('/')[0]
    target = {
        'images': osp.join(root, 'images', FRAME),
        'height_maps': osp.join(root, f'heightmap_{SPLIT}', SEGMENT, f'{TIMESTAMP}.npy'),
        'annotations': osp.join(root, 'lane3d_1000', SPLIT, SEGMENT, f'{TIMESTAMP}.json'),
    }[kind]
    shutil.copyfile(CORPUS / corpus_file, target)
    return target


def _dataset(root: str, skip_invalid: bool) -> OpenLaneDataset:
    pipeline = [dict(type='LoadLaneImageFromFile'), dict(type='LoadLaneHeightMap', bev_grid=GRID),
                dict(type='PackLaneInputs')]
    return OpenLaneDataset(data_root=root, split=SPLIT, bev_grid=GRID, pipeline=pipeline,
                           skip_invalid=skip_invalid, max_refetch=5)


def _check_dataset(tmp_path, corpus_file, fragment):
    root = str(tmp_path / 'openlane')
    bad_path = _openlane_root(root, corpus_file)
    with pytest.raises(LaneDataError) as error:  # at build time or when the frame loads
        dataset = _dataset(root, skip_invalid=False)
        for idx in range(len(dataset)):
            dataset[idx]
    assert bad_path in str(error.value) and fragment in str(error.value)
    dataset = _dataset(root, skip_invalid=True)
    if dataset.num_skipped:  # dropped and counted while building
        assert len(dataset) == 1 and fragment in dataset.skipped_frames[0][1]
        return
    bad_idx = [dataset.get_data_info(i)['file_path'] for i in range(len(dataset))].index(FRAME)
    replacement = dataset[bad_idx]['data_samples']
    assert replacement.file_path != FRAME and set(replacement.skipped_frames) == {FRAME}
    assert dataset.num_load_skipped == len(replacement.skipped_frames)  # each failed load


def _check_transform(corpus_file, fragment):
    path = str(CORPUS / corpus_file)
    if corpus_file.startswith('images/'):
        transform, results = LoadLaneImageFromFile(), dict(img_path=path)
    else:
        transform, results = LoadLaneHeightMap(bev_grid=GRID), dict(height_map_path=path)
    with pytest.raises(LaneDataError) as error:
        transform(results)
    assert path in str(error.value) and fragment in str(error.value)


def _load_tool(relative: str):
    spec = importlib.util.spec_from_file_location(Path(relative).stem, REPO_ROOT / relative)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_eval(tmp_path, corpus_file, consumer, capsys):
    gt_dir, pred_dir = tmp_path / 'gt', tmp_path / 'pred'
    write_openlane_frame(str(tmp_path / 'ok'), SPLIT, SEGMENT, TIMESTAMP)
    good_gt = tmp_path / 'ok' / 'lane3d_1000' / SPLIT / SEGMENT / f'{TIMESTAMP}.json'
    for folder in (gt_dir, pred_dir):
        (folder / SPLIT / SEGMENT).mkdir(parents=True)
    target_gt = gt_dir / SPLIT / SEGMENT / f'{TIMESTAMP}.json'
    target_pred = pred_dir / SPLIT / SEGMENT / f'{TIMESTAMP}.json'
    shutil.copyfile(good_gt, target_gt)
    target_pred.write_text(json.dumps(dict(file_path=FRAME, lane_lines=[])))
    bad = target_gt if consumer == 'eval_gt' else target_pred
    shutil.copyfile(CORPUS / corpus_file, bad)
    cli = _load_tool('tools/eval_openlane.py')
    code = cli.main(['--gt-dir', str(gt_dir), '--pred-dir', str(pred_dir), '--no-progress',
                     '--out', str(tmp_path / 'out.json')])
    return code, capsys.readouterr().err, str(bad)


def _check_converter(tmp_path, corpus_file):
    path = str(CORPUS / corpus_file)
    converter = REPO_ROOT / 'tools' / 'model_converters' / 'convert_official_hsdf_lane.py'
    if not converter.is_file():
        pytest.skip('the model converter is not in this tree')
    tool = _load_tool(str(converter.relative_to(REPO_ROOT)))
    with pytest.raises(SystemExit) as stop:
        tool.main([path, str(tmp_path / 'out.pth')])
    return str(stop.value.code), path


@pytest.fixture(scope='module')
def demo_model():
    apis = pytest.importorskip('projects.HSDF_Lane.hsdf_lane.apis')
    return apis, apis.init_lane_model(str(REPO_ROOT / DEMO_CONFIG))


@pytest.mark.parametrize('corpus_file, consumer, fragment', CASES,
                         ids=[f'{c}:{f}' for f, c, _ in CASES])
def test_bad_input_is_a_clear_error_or_a_counted_skip(tmp_path, capsys, request, corpus_file,
                                                      consumer, fragment):
    if consumer == 'transform':
        _check_transform(corpus_file, fragment)
    elif consumer == 'dataset':
        _check_dataset(tmp_path, corpus_file, fragment)
    elif consumer in ('eval_gt', 'eval_pred'):
        code, stderr, bad = _check_eval(tmp_path, corpus_file, consumer, capsys)
        assert code == 2 and bad in stderr and fragment in stderr, stderr
    elif consumer == 'resume':
        path = str(CORPUS / corpus_file)
        with pytest.raises(RuntimeError) as error:
            check_resume_checkpoint(path)
        assert path in str(error.value) and fragment in str(error.value)
    elif consumer == 'converter':
        message, path = _check_converter(tmp_path, corpus_file)
        assert path in message and fragment in message, message
    elif consumer == 'inference':
        apis, model = request.getfixturevalue('demo_model')
        path = str(CORPUS / corpus_file)
        with pytest.raises(LaneDataError) as error:
            apis.inference_lane3d(model, path, INTRINSIC, waymo_extrinsic())
        assert path in str(error.value) and fragment in str(error.value)
    else:
        raise AssertionError(f'unknown consumer {consumer} in manifest.json')


def test_manifest_lists_every_corpus_file():
    listed = {case['file'] for case in MANIFEST['cases']}
    on_disk = {
        str(Path(dirpath, name).relative_to(CORPUS))
        for dirpath, _, names in os.walk(CORPUS) for name in names
        if name not in ('manifest.json', 'make_bad_inputs.py')
    }
    assert listed == on_disk
