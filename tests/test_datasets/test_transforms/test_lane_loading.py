# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import cv2
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (LoadLaneHeightMap,
                                                              LoadLaneImageFromFile)
from projects.HSDF_Lane.hsdf_lane.registry import TRANSFORMS

BEV_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)


def test_image_is_loaded_bgr_with_shapes(tmp_path):
    img = np.zeros((6, 10, 3), np.uint8)
    img[..., 0], img[..., 2] = 10, 250  # blue 10, red 250 in BGR order
    path = str(tmp_path / 'frame.png')
    cv2.imwrite(path, img)
    results = TRANSFORMS.build(dict(type='LoadLaneImageFromFile'))(dict(img_path=path))
    assert results['img'].dtype == np.uint8 and results['img'].shape == (6, 10, 3)
    assert results['img'][0, 0].tolist() == [10, 0, 250]
    assert results['img_shape'] == (6, 10) and results['ori_shape'] == (6, 10)
    as_float = LoadLaneImageFromFile(to_float32=True)(dict(img_path=path))['img']
    assert as_float.dtype == np.float32


def test_missing_and_corrupt_image_name_the_file(tmp_path):
    missing = str(tmp_path / 'nope.jpg')
    with pytest.raises(FileNotFoundError, match='nope.jpg: image file'):
        LoadLaneImageFromFile()(dict(img_path=missing))
    corrupt = tmp_path / 'bad.jpg'
    corrupt.write_bytes(b'\x00\x01not an image')
    with pytest.raises(ValueError, match='bad.jpg: image file .* cannot be decoded'):
        LoadLaneImageFromFile()(dict(img_path=str(corrupt)))


def test_height_map_float64_to_float32_with_mask(tmp_path):
    array = np.zeros((2, 200, 48))
    array[0, 150:, :] = -0.3125
    array[1, 150:, :] = 1.0
    array[0, 10, 10] = 7.0  # a height in a masked-out cell is zeroed
    path = str(tmp_path / 'map.npy')
    np.save(path, array)
    out = LoadLaneHeightMap(bev_grid=BEV_GRID)(dict(height_map_path=path))['gt_height_map']
    assert out['height'].shape == (1, 200, 48) and out['height'].dtype == np.float32
    assert out['mask'].shape == (1, 200, 48) and out['mask'].dtype == np.float32
    assert out['mask'].sum() == 50 * 48
    assert out['height'][0, 199, 0] == -0.3125 and out['height'][0, 10, 10] == 0.0


@pytest.mark.parametrize('content, message', [
    (np.zeros((3, 200, 48)), r'height map has shape \(3, 200, 48\), expected \(2, 200, 48\)'),
    (np.zeros((200, 48)), r'height map has shape \(200, 48\)'),
    (b'garbage', 'not a valid .npy array'),
])
def test_bad_height_maps_name_file_and_shape(tmp_path, content, message):
    path = tmp_path / 'map.npy'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        np.save(str(path), content)
    with pytest.raises(ValueError, match=message) as error:
        LoadLaneHeightMap(bev_grid=BEV_GRID)(dict(height_map_path=str(path)))
    assert str(path) in str(error.value)


def test_missing_and_nan_height_maps(tmp_path):
    with pytest.raises(FileNotFoundError, match='gone.npy: height map file'):
        LoadLaneHeightMap(bev_grid=BEV_GRID)(dict(height_map_path=str(tmp_path / 'gone.npy')))
    array = np.zeros((2, 200, 48), np.float32)
    array[1, 5, 5] = 1.0
    array[0, 5, 5] = np.nan
    path = str(tmp_path / 'nan.npy')
    np.save(path, array)
    with pytest.raises(ValueError, match='NaN or inf heights in valid cells'):
        LoadLaneHeightMap(bev_grid=BEV_GRID)(dict(height_map_path=path))
    with pytest.raises(KeyError, match='height_map_path'):
        LoadLaneHeightMap(bev_grid=BEV_GRID)(dict(height_map_path=None))


def test_height_map_block_average_onto_a_coarser_grid(tmp_path):
    file_grid = dict(forward_range=(3.0, 5.0), lateral_range=(-1.0, 1.0), resolution=0.5)
    coarse_grid = dict(forward_range=(3.0, 5.0), lateral_range=(-1.0, 1.0), resolution=1.0)
    height = np.arange(16, dtype=np.float64).reshape(4, 4)
    mask = np.ones((4, 4))
    mask[0, 0] = 0  # top-left block: 3 of 4 valid
    mask[2:, 2:] = 0
    mask[3, 3] = 1  # bottom-right block: 1 of 4 valid -> invalid
    path = tmp_path / 'map.npy'
    np.save(path, np.stack((height * mask, mask)))
    loader = LoadLaneHeightMap(bev_grid=coarse_grid, file_bev_grid=file_grid)
    out = loader.transform(dict(height_map_path=str(path)))['gt_height_map']
    np.testing.assert_allclose(out['mask'][0], [[1, 1], [1, 0]])
    # (1 + 4 + 5) / 3, (2 + 3 + 6 + 7) / 4, (8 + 9 + 12 + 13) / 4
    np.testing.assert_allclose(out['height'][0], [[10 / 3, 4.5], [10.5, 0.0]], rtol=1e-6)
    with pytest.raises(ValueError, match='integer multiple'):
        LoadLaneHeightMap(bev_grid=dict(coarse_grid, resolution=0.4), file_bev_grid=file_grid)
