# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.view_transforms import HSDFField
from projects.HSDF_Lane.hsdf_lane.models.utils import fourier_encode

PAPER_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)


def _count(module):
    return sum(p.numel() for p in module.parameters())


def test_official_parameter_counts():
    base = HSDFField(PAPER_GRID, in_channels=1024)
    assert _count(base) == 578817
    assert _count(base.feature_proj) == 262912
    assert _count(base.layer1) == 141568
    assert _count(base.layer2) == 174337
    fpn = HSDFField(PAPER_GRID, in_channels=256, compress_channels=None, layer1_norm=True)
    assert _count(fpn) == 316929


def test_fourier_encoding_layout_and_values():
    coords = torch.tensor([[0.5, -0.25, 1.0]])
    enc = fourier_encode(coords, 6)
    assert enc.shape == (1, 39)
    torch.testing.assert_close(enc[0, :3], coords[0])
    # octave 0: sin(pi c) for the 3 coordinates, then cos(pi c)
    torch.testing.assert_close(enc[0, 3:6], torch.sin(math.pi * coords[0]))
    torch.testing.assert_close(enc[0, 6:9], torch.cos(math.pi * coords[0]))
    # octave 5: sin(32 pi c), cos(32 pi c)
    torch.testing.assert_close(enc[0, 33:36], torch.sin(32 * math.pi * coords[0]))
    torch.testing.assert_close(enc[0, 36:39], torch.cos(32 * math.pi * coords[0]))


def test_normalized_coords_map_grid_to_unit_range():
    field = HSDFField(PAPER_GRID, in_channels=8, compress_channels=4, hidden_channels=8,
                      last_hidden_channels=4)
    points = torch.tensor([[-11.75, 102.75, 0.0], [0.0, 53.0, 0.0]])
    coords = field.normalized_coords(points, torch.tensor([-1.0, 0.3]))
    torch.testing.assert_close(coords, torch.tensor([[0.995, -11.75 / 12, -1.0],
                                                     [0.0, 0.0, 0.3]]))


def test_forward_shape_and_bad_input():
    field = HSDFField(PAPER_GRID, in_channels=8, compress_channels=4, hidden_channels=8,
                      last_hidden_channels=4)
    out = field(torch.randn(2, 5, 8), torch.rand(2, 5, 3))
    assert out.shape == (2, 5)
    with pytest.raises(ValueError, match='features'):
        field(torch.randn(2, 5, 7), torch.rand(2, 5, 3))
    with pytest.raises(ValueError, match='coords'):
        field(torch.randn(2, 5, 8), torch.rand(2, 4, 3))
