# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import copy

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.layers import LSPE, HeightGuidedTransformer
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

PAPER_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
# 20 rows (forward 3..13 m) x 8 columns (lateral -2..2 m).
SMALL_GRID = dict(forward_range=(3., 13.), lateral_range=(-2., 2.), resolution=0.5)
INPUT_SIZE = (96, 128)
FOCAL, CX, CY, CAM_HEIGHT = 64.0, 64.0, 48.0, 1.5


def _camera(batch_size):
    """Forward-looking pinhole camera 1.5 m above the ground, no rotation besides the axes."""
    intrinsic = torch.tensor([[FOCAL, 0., CX], [0., FOCAL, CY], [0., 0., 1.]])
    # OpenCV camera: x_c = x (right), y_c = 1.5 - z (down), z_c = y (forward).
    ground2cam = torch.tensor([[1., 0., 0., 0.], [0., 0., -1., CAM_HEIGHT], [0., 1., 0., 0.],
                               [0., 0., 0., 1.]])
    return intrinsic.expand(batch_size, 3, 3), ground2cam.expand(batch_size, 4, 4)


def _small_transformer(num_levels=2, convention='paper', embed_dims=32, **kwargs):
    return MODELS.build(
        dict(type='HeightGuidedTransformer',
             bev_grid=SMALL_GRID,
             embed_dims=embed_dims,
             num_layers=2,
             layer_cfg=dict(feedforward_channels=2 * embed_dims, num_levels=num_levels),
             projection_convention=convention,
             **kwargs))


def _num_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_parameter_counts_base_and_fpn():
    base = HeightGuidedTransformer(PAPER_GRID,
                                   embed_dims=1024,
                                   num_layers=2,
                                   layer_cfg=dict(feedforward_channels=1024))
    assert base.query_embedding.weight.numel() == 9_830_400  # 9600 x 1024
    assert _num_params(base) == 9_830_400 + 2 * 6_549_744
    fpn = HeightGuidedTransformer(PAPER_GRID,
                                  embed_dims=256,
                                  num_layers=4,
                                  layer_cfg=dict(feedforward_channels=512, num_levels=3))
    assert fpn.query_embedding.weight.numel() == 2_457_600
    assert _num_params(fpn) == 2_457_600 + 4 * 613_968


@pytest.mark.parametrize(
    'convention, expected_u, expected_v',
    [
        # u = 64 * 1.25 / 10.75 + 64 = 71.44186, v = 64 * (1.5 - 0.5) / 10.75 + 48 = 53.95349;
        # paper: (u + 0.5) / (16 * 8), (v + 0.5) / (16 * 6); official: u / 16 / (8 - 1), v / 16 / 5.
        ('paper', 71.94186 / 128, 54.45349 / 96),
        ('official', 71.44186 / 16 / 7, 53.95349 / 16 / 5),
    ])
def test_reference_points_hand_computed(convention, expected_u, expected_v):
    transformer = _small_transformer(convention=convention)
    row, col, height_value = 4, 6, 0.5  # cell centre: x = -2 + 6.5 * 0.5 = 1.25, y = 10.75
    height = torch.zeros(2, 1, 20, 8)
    height[1, 0, row, col] = height_value
    intrinsic, ground2cam = _camera(2)
    points = transformer.reference_points(height, intrinsic, ground2cam, INPUT_SIZE, (6, 8))
    assert tuple(points.shape) == (2, 160, 2)
    u, v = points[1, row * 8 + col].tolist()
    assert u == pytest.approx(expected_u, abs=1e-5)
    assert v == pytest.approx(expected_v, abs=1e-5)
    # Same cell on the flat road of sample 0: v = 64 * 1.5 / 10.75 + 48 lies lower in the image.
    assert points[0, row * 8 + col, 1].item() > v


def test_forward_shapes_levels_and_gradients():
    torch.manual_seed(0)
    transformer = _small_transformer(num_levels=2)
    # Deformable-DETR init zeroes the offset and weight projections, the only consumers of
    # query_pos, so the encoding gets no gradient at step 0; move them off zero like training.
    with torch.no_grad():
        for layer in transformer.layers:
            layer.self_attn.sampling_offsets.weight.normal_(std=0.01)
            layer.self_attn.attention_weights.weight.normal_(std=0.01)
    lspe = LSPE(SMALL_GRID, embed_dims=32, detach_heatmap=False)
    img_feats = [torch.randn(2, 32, 6, 8, requires_grad=True), torch.randn(2, 32, 3, 4)]
    height = (0.2 * torch.randn(2, 1, 20, 8)).requires_grad_(True)
    heatmap = torch.rand(2, 1, 20, 8, requires_grad=True)
    intrinsic, ground2cam = _camera(2)

    captured = {}

    def capture(module, args, kwargs):
        captured['points'] = kwargs['img_reference_points']
        captured['shapes'] = kwargs['img_spatial_shapes']
        captured['starts'] = kwargs['img_level_start_index']

    handle = transformer.layers[0].register_forward_pre_hook(capture, with_kwargs=True)
    bev_pos = lspe(heatmap, height)
    out = transformer(img_feats, height, bev_pos, intrinsic, ground2cam, INPUT_SIZE)
    handle.remove()
    assert tuple(out.shape) == (2, 32, 20, 8)
    assert captured['shapes'].tolist() == [[6, 8], [3, 4]]
    assert captured['starts'].tolist() == [0, 48]
    assert captured['shapes'].dtype == torch.long and captured['starts'].dtype == torch.long
    points = captured['points']
    assert tuple(points.shape) == (2, 160, 2, 2)
    assert torch.equal(points[:, :, 0], points[:, :, 1])
    expected = transformer.reference_points(height, intrinsic, ground2cam, INPUT_SIZE, (6, 8))
    assert torch.equal(points[:, :, 0], expected)

    out.square().mean().backward()
    assert transformer.query_embedding.weight.grad.abs().sum() > 0
    for layer in transformer.layers:
        for attn in (layer.self_attn, layer.cross_attn):
            assert attn.attention_weights.weight.grad.abs().sum() > 0
            assert attn.sampling_offsets.weight.grad.abs().sum() > 0
    assert lspe.semantic_vector.grad.abs().sum() > 0
    assert lspe.geo_projection.weight.grad.abs().sum() > 0  # paper p_geo: encoding of (x, y, H)
    assert heatmap.grad.abs().sum() > 0  # detach_heatmap=False
    assert img_feats[0].grad.abs().sum() > 0
    # The height map is not detached: the gradient comes back through the reference points.
    assert height.grad is not None and height.grad.abs().sum() > 0


def test_query_content_learned_only_by_default_hsdf_as_option():
    torch.manual_seed(2)
    learned = _small_transformer(num_levels=1).eval()
    assert learned.query_content == 'embedding'
    with_hsdf = _small_transformer(num_levels=1, query_content='embedding+hsdf').eval()
    with_hsdf.load_state_dict(learned.state_dict())
    feats = [torch.randn(1, 32, 6, 8)]
    height = torch.zeros(1, 1, 20, 8)
    pos = torch.randn(1, 160, 32)
    intrinsic, ground2cam = _camera(1)
    hsdf_feat = torch.randn(1, 32, 20, 8, requires_grad=True)
    args = (feats, height, pos, intrinsic, ground2cam, INPUT_SIZE)
    plain = learned(*args)
    # the default ignores F_hsdf; the option adds it to the learned embedding (same parameters)
    assert torch.equal(learned(*args, hsdf_feat=hsdf_feat), plain)
    added = with_hsdf(*args, hsdf_feat=hsdf_feat)
    assert not torch.allclose(added, plain)
    added.square().mean().backward()
    assert hsdf_feat.grad.abs().sum() > 0
    with pytest.raises(ValueError, match='needs hsdf_feat'):
        with_hsdf(*args)
    with pytest.raises(ValueError, match='query_content'):
        HeightGuidedTransformer(SMALL_GRID, embed_dims=32, num_layers=1,
                                layer_cfg=dict(feedforward_channels=32), query_content='hsdf')


def test_bad_inputs_raise_value_error():
    transformer = _small_transformer(num_levels=2)
    intrinsic, ground2cam = _camera(1)
    feats = [torch.randn(1, 32, 6, 8), torch.randn(1, 32, 3, 4)]
    height = torch.zeros(1, 1, 20, 8)
    pos = torch.zeros(1, 160, 32)
    with pytest.raises(ValueError, match='img_feats must be a list of 2'):
        transformer(feats[:1], height, pos, intrinsic, ground2cam, INPUT_SIZE)
    with pytest.raises(ValueError, match='height must have shape'):
        transformer(feats, torch.zeros(1, 1, 8, 20), pos, intrinsic, ground2cam, INPUT_SIZE)
    with pytest.raises(ValueError, match='bev_pos'):
        transformer(feats, height, pos[:, :10], intrinsic, ground2cam, INPUT_SIZE)
    with pytest.raises(ValueError, match=r'img_feats\[1\]'):
        transformer([feats[0], torch.randn(1, 16, 3, 4)], height, pos, intrinsic, ground2cam,
                    INPUT_SIZE)
    with pytest.raises(ValueError, match='projection_convention'):
        _small_transformer(convention='opencv')
    with pytest.raises(ValueError, match='layer_cfg.embed_dims'):
        HeightGuidedTransformer(SMALL_GRID,
                                embed_dims=32,
                                num_layers=1,
                                layer_cfg=dict(embed_dims=16, feedforward_channels=32))


@pytest.mark.skipif(not torch.cuda.is_available(), reason='requires CUDA')
def test_cuda_matches_cpu_including_height_gradient():
    torch.manual_seed(1)
    transformer = _small_transformer(num_levels=2).eval()
    cuda_transformer = copy.deepcopy(transformer).cuda()
    feats = [torch.randn(2, 32, 6, 8), torch.randn(2, 32, 3, 4)]
    height = 0.2 * torch.randn(2, 1, 20, 8)
    pos = torch.randn(2, 160, 32)
    intrinsic, ground2cam = _camera(2)
    results = []
    for model, device in ((transformer, 'cpu'), (cuda_transformer, 'cuda')):
        height_in = height.to(device).requires_grad_(True)
        out = model([f.to(device) for f in feats], height_in, pos.to(device), intrinsic.to(device),
                    ground2cam.to(device), INPUT_SIZE)
        out.square().mean().backward()
        results.append((out.detach().cpu(), height_in.grad.cpu()))
    assert torch.allclose(results[0][0], results[1][0], rtol=1e-4, atol=1e-4)
    assert torch.allclose(results[0][1], results[1][1], rtol=1e-3, atol=1e-5)
