# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.layers import LSPE
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

PAPER_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
# 20 rows (forward 3..13 m) x 8 columns (lateral -2..2 m).
SMALL_GRID = dict(forward_range=(3., 13.), lateral_range=(-2., 2.), resolution=0.5)


def test_learned_parameter_count_matches_official():
    lspe = LSPE(PAPER_GRID, embed_dims=1024)
    assert tuple(lspe.column_embedding.weight.shape) == (48, 512)
    assert tuple(lspe.row_embedding.weight.shape) == (200, 512)
    geo = lspe.column_embedding.weight.numel() + lspe.row_embedding.weight.numel()
    assert geo == 126_976  # (200 + 48) * 512
    assert lspe.semantic_vector.numel() == 1_024
    assert sum(p.numel() for p in lspe.parameters()) == 128_000


def test_height_encoding_parameter_count():
    lspe = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='height', num_frequencies=6)
    # semantic vector 32 + Linear(3 + 6 * 6 -> 32) = 39 * 32 + 32
    assert sum(p.numel() for p in lspe.parameters()) == 32 + 39 * 32 + 32


def test_init_statistics():
    torch.manual_seed(0)
    lspe = LSPE(PAPER_GRID, embed_dims=1024)
    vector = lspe.semantic_vector.detach()
    assert tuple(vector.shape) == (1, 1, 1024)
    # std of the sample std of 1024 N(0, 0.02^2) draws is 0.02 / sqrt(2048) ~ 4.4e-4.
    assert abs(vector.std().item() - 0.02) < 2e-3
    assert abs(vector.mean().item()) < 2.5e-3
    for table in (lspe.column_embedding.weight, lspe.row_embedding.weight):
        assert table.min().item() >= 0.0 and table.max().item() < 1.0
        assert abs(table.mean().item() - 0.5) < 0.01


def test_semantic_term_is_heatmap_times_vector_exactly():
    torch.manual_seed(1)
    lspe = MODELS.build(dict(type='LSPE', bev_grid=SMALL_GRID, embed_dims=32))
    with torch.no_grad():
        lspe.column_embedding.weight.zero_()
        lspe.row_embedding.weight.zero_()
    heatmap = torch.rand(2, 1, 20, 8)
    out = lspe(heatmap, torch.zeros(2, 1, 20, 8))
    assert tuple(out.shape) == (2, 160, 32)
    vector = lspe.semantic_vector.detach().view(32)
    for batch, row, col in ((0, 0, 0), (1, 7, 3), (1, 19, 7)):
        cell = row * 8 + col  # row-major cell order
        assert torch.equal(out[batch, cell].detach(), heatmap[batch, 0, row, col] * vector)


def test_learned_geo_layout_and_height_is_ignored():
    torch.manual_seed(2)
    lspe = LSPE(SMALL_GRID, embed_dims=32)
    heatmap = torch.zeros(1, 1, 20, 8)
    flat = lspe(heatmap, torch.zeros(1, 1, 20, 8))
    hilly = lspe(heatmap, torch.randn(1, 1, 20, 8) * 5)
    assert torch.equal(flat, hilly)
    assert torch.equal(flat, lspe(heatmap, None))
    row, col = 13, 5
    cell = flat[0, row * 8 + col].detach()
    assert torch.equal(cell[:16], lspe.column_embedding.weight[col].detach())
    assert torch.equal(cell[16:], lspe.row_embedding.weight[row].detach())


def test_height_geo_depends_on_height():
    torch.manual_seed(3)
    lspe = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='height')
    heatmap = torch.zeros(1, 1, 20, 8)
    height = torch.zeros(1, 1, 20, 8)
    base = lspe(heatmap, height).detach()
    bumped = height.clone()
    bumped[0, 0, 4, 6] = 0.8
    changed = lspe(heatmap, bumped).detach()
    diff = (changed - base).abs().amax(-1).view(20, 8)
    assert diff[4, 6] > 1e-3
    diff[4, 6] = 0
    assert torch.equal(diff, torch.zeros(20, 8))
    # Cells differ by their planar position too.
    assert not torch.allclose(base[0, 0], base[0, 1])
    with pytest.raises(ValueError, match='height map'):
        lspe(heatmap, None)


@pytest.mark.parametrize('geo_encoding', ['learned', 'height'])
def test_gradients_and_detach_switch(geo_encoding):
    torch.manual_seed(4)
    for detach in (True, False):
        lspe = LSPE(SMALL_GRID, embed_dims=16, geo_encoding=geo_encoding, detach_heatmap=detach)
        heatmap = torch.rand(2, 1, 20, 8, requires_grad=True)
        height = torch.randn(2, 1, 20, 8, requires_grad=True)
        lspe(heatmap, height).sum().backward()
        assert lspe.semantic_vector.grad.abs().sum() > 0
        if detach:
            assert heatmap.grad is None
        else:
            # d sum(M * v) / dM = sum_c v_c at every cell.
            expected = lspe.semantic_vector.detach().sum().expand(2, 1, 20, 8)
            assert torch.allclose(heatmap.grad, expected, atol=1e-6)
        if geo_encoding == 'height':
            assert height.grad.abs().sum() > 0
        else:
            assert height.grad is None


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match='geo_encoding'):
        LSPE(SMALL_GRID, embed_dims=32, geo_encoding='sine')
    with pytest.raises(ValueError, match='even embed_dims'):
        LSPE(SMALL_GRID, embed_dims=31)
    lspe = LSPE(SMALL_GRID, embed_dims=32)
    with pytest.raises(ValueError, match='heatmap must have shape'):
        lspe(torch.rand(1, 1, 8, 20))
    height_lspe = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='height')
    with pytest.raises(ValueError, match='batch size'):
        height_lspe(torch.rand(2, 1, 20, 8), torch.zeros(1, 1, 20, 8))
