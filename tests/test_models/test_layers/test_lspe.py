# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.layers import LSPE
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

PAPER_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
# 20 rows (forward 3..13 m) x 8 columns (lateral -2..2 m).
SMALL_GRID = dict(forward_range=(3., 13.), lateral_range=(-2., 2.), resolution=0.5)


def test_learned_parameter_count_matches_official():
    lspe = LSPE(PAPER_GRID, embed_dims=1024, geo_encoding='learned', detach_heatmap=True)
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
    lspe = LSPE(PAPER_GRID, embed_dims=1024, geo_encoding='learned')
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
    lspe = MODELS.build(
        dict(type='LSPE', bev_grid=SMALL_GRID, embed_dims=32, geo_encoding='learned'))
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
    lspe = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='learned')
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
        LSPE(SMALL_GRID, embed_dims=31, geo_encoding='learned')
    with pytest.raises(ValueError, match='semantic_encoding'):
        LSPE(SMALL_GRID, embed_dims=32, semantic_encoding='add')
    lspe = LSPE(SMALL_GRID, embed_dims=32)
    with pytest.raises(ValueError, match='heatmap must have shape'):
        lspe(torch.rand(1, 1, 8, 20))
    height_lspe = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='height')
    with pytest.raises(ValueError, match='batch size'):
        height_lspe(torch.rand(2, 1, 20, 8), torch.zeros(1, 1, 20, 8))


def test_defaults_follow_the_paper():
    lspe = LSPE(SMALL_GRID, embed_dims=32)
    assert (lspe.geo_encoding, lspe.detach_heatmap, lspe.semantic_encoding) == ('height', False,
                                                                                 'vector')
    assert lspe.uses_heatmap


def _geo_only(lspe, height):
    """p_geo of a height-encoding LSPE, computed through its own projection."""
    return lspe._height_encoding(height)


def test_semantic_none_is_the_geometric_encoding_alone():
    torch.manual_seed(5)
    lspe = LSPE(SMALL_GRID, embed_dims=32, semantic_encoding='none')
    assert not lspe.uses_heatmap
    # Linear(39 -> 32) only: no semantic parameters
    assert sum(p.numel() for p in lspe.parameters()) == 39 * 32 + 32
    height = torch.randn(2, 1, 20, 8)
    out = lspe(None, height)
    assert tuple(out.shape) == (2, 160, 32)
    assert torch.equal(out, _geo_only(lspe, height))
    assert torch.equal(out, lspe(torch.rand(2, 1, 20, 8), height))  # heatmap not read
    learned = LSPE(SMALL_GRID, embed_dims=32, geo_encoding='learned', semantic_encoding='none')
    assert tuple(learned(None, height).shape) == (2, 160, 32)


def test_semantic_mlp_is_a_per_cell_mlp_of_the_heatmap():
    torch.manual_seed(6)
    lspe = LSPE(SMALL_GRID, embed_dims=4, semantic_encoding='mlp')
    first, second = lspe.semantic_mlp[0], lspe.semantic_mlp[2]
    with torch.no_grad():
        first.weight.copy_(torch.tensor([[1.], [-1.], [2.], [0.5]]))
        first.bias.copy_(torch.tensor([0., 0.5, -1., 0.]))
        second.weight.copy_(torch.eye(4))
        second.bias.zero_()
    heatmap = torch.zeros(1, 1, 20, 8)
    heatmap[0, 0, 3, 2] = 0.8
    height = torch.zeros(1, 1, 20, 8)
    p_sem = (lspe(heatmap, height) - _geo_only(lspe, height)).detach()
    # relu([0.8, -0.8 + 0.5, 1.6 - 1, 0.4]) = [0.8, 0, 0.6, 0.4]; M = 0 -> relu([0, .5, -1, 0])
    torch.testing.assert_close(p_sem[0, 3 * 8 + 2], torch.tensor([0.8, 0.0, 0.6, 0.4]))
    torch.testing.assert_close(p_sem[0, 0], torch.tensor([0.0, 0.5, 0.0, 0.0]))
    assert sum(p.numel() for p in lspe.semantic_mlp.parameters()) == (4 + 4) + (16 + 4)


def test_semantic_concat_projects_geo_and_heatmap():
    torch.manual_seed(7)
    lspe = LSPE(SMALL_GRID, embed_dims=4, semantic_encoding='concat')
    heatmap = torch.rand(2, 1, 20, 8, requires_grad=True)
    height = torch.randn(2, 1, 20, 8)
    out = lspe(heatmap, height)
    geo = _geo_only(lspe, height).detach()
    weight = lspe.concat_projection.weight.detach()  # (4, 5)
    bias = lspe.concat_projection.bias.detach()
    cell = 7 * 8 + 5
    expected = weight[:, :4] @ geo[1, cell] + weight[:, 4] * heatmap[1, 0, 7, 5].detach() + bias
    torch.testing.assert_close(out[1, cell].detach(), expected)
    out.sum().backward()  # not detached: the gradient reaches the heatmap
    torch.testing.assert_close(heatmap.grad,
                               weight[:, 4].sum().expand(2, 1, 20, 8), rtol=1e-5, atol=1e-6)
