# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The default synthetic set is byte-identical to the one the generator wrote before its refactor.

``GOLDEN_SHA256`` was recorded with the generator of commit b7f258f (before the distribution
ranges moved into ``SyntheticSceneConfig`` and the long functions were split), numpy 1.26.4 and
OpenCV 4.11.0 on x86-64; it is the same with numpy's AVX2 and AVX-512 code paths
(``NPY_DISABLE_CPU_FEATURES``). Any change to the default distributions, to the order in which
the generator draws its random numbers, or to the rendering changes it. The validation list
file (``lane3d_1000/test/validation.txt``) came later and is checked on its own.
"""
import hashlib
import os
import os.path as osp

import cv2
import numpy as np
import pytest

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane

GOLDEN_SHA256 = 'a30b77f7e5b54063479c116f6020ebc67c893a54d4167f3158d8b01497e774c2'
GOLDEN_FILES = 95  # 30 frames x (jpg, json, npy) + 5 scenario lists
VALIDATION_LIST = 'lane3d_1000/test/validation.txt'
PINNED = dict(numpy='1.26.4', cv2='4.11.0')


def _digest(root: str, skip: str) -> tuple:
    """sha256 over (relative path, sha256 of the bytes) of every file but ``skip``, sorted."""
    paths = sorted(
        osp.relpath(osp.join(folder, name), root).replace(os.sep, '/')
        for folder, _, names in os.walk(root) for name in names)
    paths = [path for path in paths if path != skip]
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
