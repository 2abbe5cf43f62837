# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The synthetic sets are byte-identical to the ones the generator wrote before its refactors.

``GOLDEN_SHA256`` was recorded with the generator of commit b7f258f (before the distribution
ranges moved into ``SyntheticSceneConfig`` and the long functions were split), numpy 1.26.4 and
OpenCV 4.11.0 on x86-64; it is the same with numpy's AVX2 and AVX-512 code paths
(``NPY_DISABLE_CPU_FEATURES``). Any change to the default distributions, to the order in which
the generator draws its random numbers, or to the rendering changes it. The validation list
file (``lane3d_1000/test/validation.txt``) came later and is checked on its own.

``STYLE_SETS`` pins small sets of the ``default`` and ``widened`` styles, the ``varied``
mixture (with the default validation split), a ``shifted`` split of its own name and a factor
split of the validation drives (``val_seed_split``), recorded with the generator of commit
b766ba6 (before it left ``hsdf_lane/datasets/synthetic``), the same numpy and OpenCV. The
root's split record (``synthetic_splits.json``) came later and is left out of the digest.
"""
import hashlib
import os
import os.path as osp

import cv2
import numpy as np
import pytest

from projects.HSDF_Lane.synthetic_openlane import (SHIFTED_FACTORS, SPLIT_RECORD,
                                                   SyntheticSceneConfig, apply_overrides,
                                                   generate_synthetic_openlane,
                                                   style_mixture)

GOLDEN_SHA256 = 'a30b77f7e5b54063479c116f6020ebc67c893a54d4167f3158d8b01497e774c2'
GOLDEN_FILES = 95  # 30 frames x (jpg, json, npy) + 5 scenario lists
VALIDATION_LIST = 'lane3d_1000/test/validation.txt'
PINNED = dict(numpy='1.26.4', cv2='4.11.0')


#: name -> (generator arguments, sha256 digest of the set, number of files)
STYLE_SETS = dict(
    default=(dict(num_train=6, num_val=2),
             '15b9930cd7902fff319f4286bdb3119cf592e93223976702b2427dba7b3d6cdc', 30),
    widened=(dict(num_train=6, num_val=2, scene_config='widened'),
             '0f178eaab428ce68a2bea2126d8e40e9863ddc70e9804941c2f80acfea849c60', 30),
    varied=(dict(num_train=6, num_val=2, scene_config='varied', val_scene_config='default'),
            'dddb3a85036782a4a82f8f9651d52a1c2796f990696749209b06764193a65851', 30),
    shifted_split=(dict(num_train=0, num_val=2, scene_config='shifted', image_size=(144, 96),
                        val_split='validation_shifted'),
                   '5c02a2cc7397be787f8bdb0f4f5f39397eff78622b4b263732b89c6f7564251b', 12),
    factor_split=(dict(num_train=0, num_val=2, scene_config='camera', val_split='factor_camera',
                       val_seed_split='validation'),
                  '83a56e42be38881bdc5be12ee9bb7de1c7bb5e2999e05fa7be9d941065b13be6', 12))


def _configs(name: str):
    """A style or mixture name as configs; ``camera`` is the shifted style's camera factor."""
    if name == 'camera':
        return apply_overrides(SyntheticSceneConfig(), SHIFTED_FACTORS['camera'])
    return style_mixture(name)


def _digest(root: str, skip: str) -> tuple:
    """sha256 over (relative path, sha256 of the bytes) of every file but ``skip`` and the split
    record, sorted."""
    paths = sorted(
        osp.relpath(osp.join(folder, name), root).replace(os.sep, '/')
        for folder, _, names in os.walk(root) for name in names)
    paths = [path for path in paths if path not in (skip, SPLIT_RECORD)]
    digest = hashlib.sha256()
    for path in paths:
        with open(osp.join(root, path), 'rb') as handle:
            digest.update(path.encode() + b'\0' + hashlib.sha256(handle.read()).digest())
    return digest.hexdigest(), len(paths)


@pytest.mark.skipif(np.__version__ != PINNED['numpy'] or cv2.__version__ != PINNED['cv2'],
                    reason=f'the golden checksum was recorded with {PINNED}')
def test_default_config_output_is_byte_identical(tmp_path):
    root = str(tmp_path)
    generate_synthetic_openlane(root, 15, 15, seed=0, image_size=(128, 96), workers=0,
                                progress=False)
    assert _digest(root, VALIDATION_LIST) == (GOLDEN_SHA256, GOLDEN_FILES)


@pytest.mark.skipif(np.__version__ != PINNED['numpy'] or cv2.__version__ != PINNED['cv2'],
                    reason=f'the checksums were recorded with {PINNED}')
@pytest.mark.parametrize('name', list(STYLE_SETS))
def test_style_sets_are_byte_identical(tmp_path, name):
    """About 1 s per set: a few frames at 128 x 96 (144 x 96 for the shifted split)."""
    arguments, digest, count = STYLE_SETS[name]
    arguments = dict(arguments)
    for key in ('scene_config', 'val_scene_config'):
        if key in arguments:
            arguments[key] = _configs(arguments[key])
    arguments.setdefault('image_size', (128, 96))
    generate_synthetic_openlane(str(tmp_path), seed=3, progress=False, **arguments)
    assert _digest(str(tmp_path), skip='') == (digest, count)


def test_validation_list_names_every_validation_frame_once(tmp_path):
    root = str(tmp_path)
    generate_synthetic_openlane(root, 3, 4, seed=1, image_size=(96, 64), progress=False)
    with open(osp.join(root, VALIDATION_LIST)) as handle:
        listed = handle.read().splitlines()
    images = sorted(
        osp.relpath(osp.join(folder, name), osp.join(root, 'images')).replace(os.sep, '/')
        for folder, _, names in os.walk(osp.join(root, 'images', 'validation'))
        for name in names)
    assert listed == images and len(listed) == 4
