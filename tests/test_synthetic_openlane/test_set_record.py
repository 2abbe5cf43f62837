# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The record of a generated set and ``tools/create_synthetic_openlane.py`` on a root that
already holds one: the same set is left alone, another one is refused with what differs and
without a byte changed, a new split is added beside the others, ``--overwrite`` empties the
root first."""
import importlib.util
import json
import os
import os.path as osp

import pytest

from projects.HSDF_Lane.synthetic_openlane import (SPLIT_RECORD, STYLE_RECORD, ExistingSetError,
                                                   SyntheticSceneConfig, check_root,
                                                   generate_synthetic_openlane, planned_splits,
                                                   recorded_splits)

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
SMALL = ['--image-size', '96', '64', '--frames-per-segment', '1']


def _load_tool():
    path = osp.join(REPO_ROOT, 'tools', 'create_synthetic_openlane.py')
    spec = importlib.util.spec_from_file_location('create_synthetic_openlane', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TOOL = _load_tool()


def _run(root, *args):
    TOOL.main(['--out-dir', str(root), *args])


def _snapshot(root):
    """Relative path -> bytes of every file under ``root``."""
    files = {}
    for folder, _, names in os.walk(root):
        for name in names:
            path = osp.join(folder, name)
            with open(path, 'rb') as handle:
                files[osp.relpath(path, root)] = handle.read()
    return files


def test_the_generator_records_each_split_it_writes(tmp_path):
    one = SyntheticSceneConfig(frames_per_segment=1)
    generate_synthetic_openlane(str(tmp_path), 2, 0, seed=4, image_size=(96, 64),
                                scene_config=one, progress=False)
    record = recorded_splits(str(tmp_path))
    assert record == planned_splits(2, 0, seed=4, image_size=(96, 64), scene_config=one)
    entry = record['training']
    assert (entry['frames'], entry['image_size'], entry['seed'], entry['seed_split']) == (
        2, [96, 64], 4, None)
    assert entry['configs'][0]['frames_per_segment'] == 1 and len(entry['configs']) == 1
    # no validation frames: no validation lists either
    assert not osp.exists(osp.join(str(tmp_path), 'lane3d_1000', 'test'))
    assert check_root(str(tmp_path), record)  # the same set
    assert not check_root(str(tmp_path / 'absent'), record)  # nothing there yet


def test_cli_leaves_the_same_set_and_refuses_another(tmp_path, capsys):
    root = tmp_path / 'data'
    _run(root, '--num-train', '2', '--num-val', '1', *SMALL)
    made = _snapshot(root)
    assert json.loads((root / STYLE_RECORD).read_text()) == dict(training='default',
                                                                 validation='default')
    capsys.readouterr()
    _run(root, '--num-train', '2', '--num-val', '1', '--workers', '0', *SMALL)
    assert 'already holds this set (training, validation): nothing to do' in \
        capsys.readouterr().out
    # the issue this guards against: a second run at another size and count merged into it
    with pytest.raises(SystemExit) as refused:
        _run(root, '--num-train', '4', '--num-val', '1', '--image-size', '128', '64',
             '--frames-per-segment', '1')
    message = str(refused.value)
    assert 'training: frames 4 asked, 2 there; image_size 128 x 64 asked, 96 x 64 there' in message
    assert 'validation: image_size 128 x 64 asked, 96 x 64 there' in message
    assert '--overwrite' in message
    with pytest.raises(SystemExit, match='training: style "widened" asked, "default" there '
                       r'\(synthetic_styles.json\); scene config fields albedo_blob_size'):
        _run(root, '--num-train', '2', '--num-val', '1', '--style', 'widened', *SMALL)
    with pytest.raises(SystemExit, match='scene config fields speed_range'):
        _run(root, '--num-train', '2', '--num-val', '1', '--set', 'speed_range=(10,20)', *SMALL)
    assert _snapshot(root) == made  # nothing was written


def test_cli_adds_a_new_split_and_refuses_unrecorded_files(tmp_path):
    root = tmp_path / 'data'
    _run(root, '--num-val', '1', *SMALL)
    validation = _snapshot(root / 'lane3d_1000' / 'test')
    _run(root, '--num-train', '2', *SMALL)  # training beside it: the validation lists stay
    _run(root, '--num-val', '1', '--style', 'shifted', '--split-name', 'extra', *SMALL)
    assert _snapshot(root / 'lane3d_1000' / 'test')['validation.txt'] == \
        validation['validation.txt']
    assert sorted(recorded_splits(str(root))) == ['extra', 'training', 'validation']
    assert json.loads((root / STYLE_RECORD).read_text()) == dict(training='default',
                                                                 validation='default',
                                                                 extra='shifted')
    (root / 'images' / 'other').mkdir()  # frames of a split the record does not know
    with pytest.raises(SystemExit, match=r'other: images/other there but not in '
                       r'synthetic_splits.json \(an interrupted run\?\)'):
        _run(root, '--num-val', '1', '--split-name', 'other', *SMALL)
    foreign = tmp_path / 'foreign'
    (foreign / 'lane3d_1000' / 'training').mkdir(parents=True)
    with pytest.raises(SystemExit, match='holds lane3d_1000 but no synthetic_splits.json'):
        _run(foreign, '--num-train', '1', *SMALL)
    with pytest.raises(ExistingSetError, match='holds lane3d_1000'):
        check_root(str(foreign), {})


def test_cli_overwrite_empties_the_root_first(tmp_path, capsys):
    root, fresh = tmp_path / 'data', tmp_path / 'fresh'
    _run(root, '--num-train', '3', '--num-val', '2', '--image-size', '128', '64',
         '--frames-per-segment', '1')
    (root / 'notes.txt').write_text('left by someone')
    capsys.readouterr()
    _run(root, '--num-train', '2', '--num-val', '1', '--overwrite', *SMALL)
    assert '--overwrite: emptied' in capsys.readouterr().out
    _run(fresh, '--num-train', '2', '--num-val', '1', *SMALL)
    assert _snapshot(root) == _snapshot(fresh)  # as if made in an empty root
    assert SPLIT_RECORD in _snapshot(fresh)
    made = _snapshot(root)
    _run(root, '--num-train', '2', '--num-val', '1', '--overwrite', *SMALL)  # the same set again
    assert _snapshot(root) == made
