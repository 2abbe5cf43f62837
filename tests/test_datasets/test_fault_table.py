# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The fault table of docs/robustness.md, re-measured: one frame of a small synthetic copy
broken at a time, read with the CPU demo's test pipeline by ``OpenLaneDataset``.

Every row must be an error naming the broken file (``skip_invalid=False``) and a counted skip
(``skip_invalid=True``: dropped when the dataset is built, or replaced when the frame loads).
Run with ``-s`` to print the table.
"""
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from mmengine.config import Config

from projects.HSDF_Lane.hsdf_lane.datasets import LaneDataError, OpenLaneDataset
from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane

REPO_ROOT = Path(__file__).resolve().parents[2]
DEMO_CONFIG = REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
ROWS = []


def _edit_json(path, edit):
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _lane(data):
    return data['lane_lines'][0]


def _break(root: Path, fault: str) -> Path:
    """Break the first training frame of ``root``; return the file that is now bad."""
    json_path = sorted((root / 'lane3d_1000' / 'training').rglob('*.json'))[0]
    rel = json_path.relative_to(root / 'lane3d_1000')
    image = root / 'images' / rel.with_suffix('.jpg')
    height_map = root / f'heightmap_{rel.parts[0]}' / Path(*rel.parts[1:]).with_suffix('.npy')
    if fault in ('truncated JPEG', 'truncated JPEG, skip_invalid=True'):
        image.write_bytes(image.read_bytes()[:len(image.read_bytes()) // 2])
        return image
    if fault == 'zero-byte JPEG':
        image.write_bytes(b'')
        return image
    if fault == 'missing image':
        image.unlink()
        return image
    if fault == 'height map of the wrong shape':
        np.save(height_map, np.zeros((2, 10, 10), np.float32))
        return height_map
    if fault == 'height map not an .npy':
        height_map.write_bytes(b'not numpy')
        return height_map
    if fault == 'heights and valid mask all NaN':
        np.save(height_map, np.full(np.load(height_map).shape, np.nan, np.float32))
        return height_map
    edits = {
        'NaN lane coordinates': lambda d: _lane(d)['xyz'][0].__setitem__(0, float('nan')),
        'singular intrinsic': lambda d: d.__setitem__('intrinsic', [[0.0] * 3] * 3),
        'unknown category': lambda d: _lane(d).__setitem__('category', 13),
        'visibility/xyz length mismatch': lambda d: _lane(d).__setitem__('visibility', [1.0]),
    }
    _edit_json(json_path, edits[fault])
    return json_path


FAULTS = [
    'truncated JPEG', 'missing image', 'height map of the wrong shape', 'height map not an .npy',
    'NaN lane coordinates', 'singular intrinsic', 'unknown category',
    'visibility/xyz length mismatch', 'truncated JPEG, skip_invalid=True', 'zero-byte JPEG',
    'heights and valid mask all NaN'
]


@pytest.fixture(scope='module')
def clean_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('table_clean')
    generate_synthetic_openlane(str(root), 3, 0, seed=11, image_size=(320, 224), progress=False)
    return root


def _dataset(root, skip_invalid):
    cfg = Config.fromfile(str(DEMO_CONFIG))
    return OpenLaneDataset(data_root=str(root), split='training', bev_grid=cfg.file_bev_grid,
                           pipeline=cfg.test_pipeline, skip_invalid=skip_invalid, max_refetch=5)


def _load_all(dataset):
    return [dataset[idx] for idx in range(len(dataset))]


@pytest.mark.parametrize('fault', FAULTS)
def test_fault_is_a_clear_error_or_a_counted_skip(tmp_path, clean_root, fault):
    root = tmp_path / 'copy'
    shutil.copytree(clean_root, root)
    bad = _break(root, fault)
    error_cell = '-'
    if 'skip_invalid=True' not in fault:
        with pytest.raises(LaneDataError) as error:
            _load_all(_dataset(root, skip_invalid=False))
        message = str(error.value)
        assert str(bad) in message, message
        error_cell = message.replace(str(root) + os.sep, '').splitlines()[0]
    dataset = _dataset(root, skip_invalid=True)
    samples = _load_all(dataset)
    replaced = [name for s in samples for name in s['data_samples'].metainfo.get(
        'skipped_frames', [])]
    assert dataset.num_skipped + dataset.num_load_skipped >= 1
    assert len(samples) == 3 - dataset.num_skipped
    if dataset.num_skipped:
        skip_cell = f'skipped when the dataset is built ({dataset.num_skipped} counted)'
    else:
        assert len(set(replaced)) == 1  # the broken frame (drawn again, it counts again)
        assert len(replaced) == dataset.num_load_skipped
        skip_cell = f'replaced when loaded ({dataset.num_load_skipped} counted)'
    ROWS.append(f'| {fault} | {error_cell} | {skip_cell} |')
    if len(ROWS) == len(FAULTS):
        print('\n| fault in one frame | skip_invalid=False | skip_invalid=True |\n|---|---|---|')
        print('\n'.join(ROWS))
