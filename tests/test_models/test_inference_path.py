# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The exact inference path equals the training graph up to float rounding.

``HSDFLane.forward_inference`` (what ``predict`` runs in eval mode) computes only what
``predict`` returns, with rewritten stages (view transform without the dense volume, compression
before sampling, gather-based deformable attention, the BEV head's upsampled block at native
resolution; docs/deployment.md "Exact inference path"). Every output it returns must equal the
training-graph forward ``_forward`` (the same eval-mode weights) within 1e-5 of that output's
max |value|, for small base and FPN models under the paper and the official switches, with
random weights that make every refinement non-trivial.
"""
import copy

import pytest
import torch
import torch.nn.functional as F
from mmcv.ops.multi_scale_deform_attn import multi_scale_deformable_attn_pytorch
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.models.detectors.fast_inference import (
    fast_autocast, fast_inference_context, fast_mode_description)
from projects.HSDF_Lane.hsdf_lane.models.heads.lane_head_blocks import LaneResidualBlock
from projects.HSDF_Lane.hsdf_lane.models.layers import height_guided_transformer_layer
from projects.HSDF_Lane.hsdf_lane.models.layers.deformable_attention_inference import (
    deformable_attention_core, deformable_attention_inference)
from projects.HSDF_Lane.hsdf_lane.models.view_transforms import hsdf_view_transform
from projects.HSDF_Lane.hsdf_lane.models.utils.bilinear_taps import bilinear_taps, gather_taps
from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs, get_model_cfg

init_default_scope('mmdet3d')

RELATIVE_TOLERANCE = 1e-5
OUTPUT_KEYS = ('seg', 'embedding', 'offset', 'height', 'heatmap')


def small_cfg(model_base: str, official: bool):
    """The base / FPN architecture scaled down: ResNet-18, 48 x 16 grid, 96 x 128 input."""
    cfg = get_model_cfg(model_base, official=official)
    cfg.bev_grid = dict(forward_range=(3.0, 27.0), lateral_range=(-4.0, 4.0), resolution=0.5)
    cfg.input_size = (96, 128)
    cfg.backbone.depth = 18
    if model_base == 'hsdf-lane_r50-fpn.py':
        channels = 32
        cfg.neck.in_channels = [128, 256, 512]
        cfg.neck.out_channels = channels
        cfg.transformer.num_layers = 2
    else:
        channels = 256  # ResNet-18 layer3
        cfg.view_transform.field.compress_channels = 32
    cfg.view_transform.in_channels = channels
    cfg.view_transform.field.hidden_channels = 32
    cfg.view_transform.field.last_hidden_channels = 16
    cfg.heatmap_head.in_channels = channels
    cfg.heatmap_head.feat_channels = 16
    cfg.lspe.embed_dims = channels
    cfg.transformer.embed_dims = channels
    cfg.transformer.layer_cfg.feedforward_channels = 64
    cfg.lane_head.in_channels = channels
    cfg.lane_head.channels = (16, 32)
    cfg.aux_head_2d.in_channels = channels
    cfg.aux_head_2d.output_size = (24, 32)
    return cfg


def randomise(model: torch.nn.Module, seed: int = 0) -> None:
    """Random values for the zero-initialised refinements and the BN statistics."""
    gen = torch.Generator().manual_seed(seed)
    renderer = model.view_transform.renderer
    for weight in (renderer.height_smooth.weight, renderer.feature_smooth[1].weight):
        weight.data.copy_(torch.randn(weight.shape, generator=gen) * 0.1)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            count = module.num_features
            module.running_mean.copy_(torch.randn(count, generator=gen) * 0.1)
            module.running_var.copy_(torch.rand(count, generator=gen) + 0.5)
            module.weight.data.copy_(torch.rand(count, generator=gen) + 0.5)
            module.bias.data.copy_(torch.randn(count, generator=gen) * 0.1)


@pytest.fixture(scope='module', params=[
    ('hsdf-lane_r50.py', False), ('hsdf-lane_r50.py', True),
    ('hsdf-lane_r50-fpn.py', False), ('hsdf-lane_r50-fpn.py', True)
], ids=['base-paper', 'base-official', 'fpn-paper', 'fpn-official'])
def built(request):
    model_base, official = request.param
    torch.manual_seed(0)
    cfg = small_cfg(model_base, official)
    model = MODELS.build(cfg)
    randomise(model)
    model.eval()
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=2,
                                         image_target_size=None)
    # two different cameras in one batch: pitch the second one down by ~2 degrees
    tilt = torch.eye(4, dtype=torch.float64)
    angle = torch.tensor(0.035, dtype=torch.float64)
    tilt[1, 1], tilt[1, 2], tilt[2, 1], tilt[2, 2] = (angle.cos(), -angle.sin(), angle.sin(),
                                                      angle.cos())
    second = tilt.numpy() @ samples[1].metainfo['ground2cam']
    samples[1].set_metainfo(dict(ground2cam=second))
    return model, images, samples


def relative_errors(reference: dict, candidate: dict) -> dict:
    """max |a - b| / max |a| for every compared output."""
    errors = {}
    for key in OUTPUT_KEYS:
        scale = reference[key].abs().max().clamp(min=1e-12)
        errors[key] = float((reference[key] - candidate[key]).abs().max() / scale)
    return errors


@pytest.fixture(scope='module')
def graph_and_exact(built):
    """(training graph outputs, exact inference path outputs) of the built model's batch."""
    model, images, samples = built
    with torch.no_grad():
        return model._forward(images, samples), model.forward_inference(images, samples)


def test_exact_path_equals_training_graph(graph_and_exact):
    reference, exact = graph_and_exact
    assert set(exact) == set(OUTPUT_KEYS)
    for key in OUTPUT_KEYS:
        assert exact[key].shape == reference[key].shape, key
    errors = relative_errors(reference, exact)
    print('relative max |diff|:', {k: f'{v:.2e}' for k, v in errors.items()})
    assert max(errors.values()) <= RELATIVE_TOLERANCE, errors
    # the outputs really vary (a constant map would hide a wrong path)
    assert reference['height'].std() > 0 and reference['seg'].std() > 0


def test_chunked_inference_equals_one_chunk(built, graph_and_exact, monkeypatch):
    """Query chunks of the transformer layers and sample chunks of the field: same outputs."""
    model, images, samples = built
    reference, whole = graph_and_exact
    with torch.no_grad():
        monkeypatch.setattr(height_guided_transformer_layer, 'INFERENCE_CHUNK_BYTES', 40_000)
        monkeypatch.setattr(hsdf_view_transform, 'INFERENCE_CHUNK_BYTES', 300_000)
        chunked = model.forward_inference(images, samples)
    assert max(relative_errors(whole, chunked).values()) <= RELATIVE_TOLERANCE
    assert max(relative_errors(reference, chunked).values()) <= RELATIVE_TOLERANCE


def test_camera_cache_hits_and_follows_camera_changes(built):
    model, images, samples = built
    cache = model.view_transform.camera_cache
    cache.clear()
    with torch.no_grad():
        first = model.forward_inference(images, samples)
        assert (cache.misses, cache.hits, len(cache)) == (2, 0, 2)
        again = model.forward_inference(images, samples)
        assert (cache.misses, cache.hits) == (2, 2)
        for key in OUTPUT_KEYS:
            assert torch.equal(first[key], again[key]), key
        moved = [sample.clone() for sample in samples]
        ground2cam = moved[0].metainfo['ground2cam'].copy()
        ground2cam[1, 3] += 0.3  # camera 0.3 m higher
        moved[0].set_metainfo(dict(ground2cam=ground2cam))
        changed = model.forward_inference(images, moved)
        assert cache.misses == 3
        reference = model._forward(images, moved)
    assert max(relative_errors(reference, changed).values()) <= RELATIVE_TOLERANCE
    assert not torch.allclose(changed['height'][0], first['height'][0])


def test_predict_uses_the_exact_path_and_training_graph_on_request(built, monkeypatch):
    model, images, samples = built
    calls = []
    original = type(model).forward_inference

    def spy(self, *args, **kwargs):
        calls.append(kwargs.get('fast', False))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(type(model), 'forward_inference', spy)
    monkeypatch.setattr(model, 'test_cfg', None)
    with torch.no_grad():
        exact = model.predict(images, [s.clone() for s in samples])
        monkeypatch.setattr(model, 'test_cfg', dict(inference_path='training_graph'))
        graph = model.predict(images, [s.clone() for s in samples])
    assert calls == [False]
    for first, second in zip(exact, graph):
        height = second.pred_height_map.height
        diff = (first.pred_height_map.height - height).abs().max()
        assert diff <= RELATIVE_TOLERANCE * height.abs().max()


def test_fast_option_on_cpu_is_float32(built):
    """On every CPU the fast option only changes the memory format: float32 arithmetic."""
    model, images, samples = built
    with torch.no_grad():
        exact = model.forward_inference(images, samples)
        fast = model.forward_inference(images, samples, fast=True)
    errors = relative_errors(exact, fast)
    print('fast vs exact, relative max |diff|:', {k: f'{v:.2e}' for k, v in errors.items()})
    assert max(errors.values()) <= RELATIVE_TOLERANCE, errors
    for key in OUTPUT_KEYS:
        assert fast[key].dtype == torch.float32, key


@pytest.mark.filterwarnings('ignore:CUDA is not available')
def test_fast_context_branches():
    """Each device's branch, chosen by the device of the images (forced, not detected)."""
    images = torch.zeros(1, 3, 4, 6)
    with fast_inference_context(images) as fed:
        assert fed.is_contiguous(memory_format=torch.channels_last)
        assert not torch.is_autocast_enabled('cpu')
    with fast_inference_context(images, enabled=False) as fed:
        assert fed is images
    cuda = fast_autocast(torch.device('cuda'))
    assert isinstance(cuda, torch.autocast)
    assert (cuda.device, cuda.fast_dtype) == ('cuda', torch.float16)
    assert not isinstance(fast_autocast(torch.device('cpu')), torch.autocast)
    assert 'float32' in fast_mode_description(torch.device('cpu'))
    assert 'float16' in fast_mode_description(torch.device('cuda'))


@pytest.mark.skipif(not torch.cuda.is_available(), reason='needs CUDA (the float16 branch)')
def test_fast_option_on_cuda_moves_outputs_only_slightly(built):
    model, images, samples = built
    model = copy.deepcopy(model).cuda()
    images = images.cuda()
    with torch.no_grad():
        exact = model.forward_inference(images, samples)
        fast = model.forward_inference(images, samples, fast=True)
    errors = relative_errors(exact, fast)
    print('fast (CUDA) vs exact, relative max |diff|:', {k: f'{v:.2e}' for k, v in errors.items()})
    assert max(errors.values()) <= 1e-2, errors


def test_training_mode_keeps_the_training_graph(built):
    model, images, samples = built
    train_model = copy.deepcopy(model).train()
    with pytest.raises(RuntimeError, match='eval'):
        train_model.forward_inference(images, samples)
    losses = train_model.loss(images, create_lane_inputs(
        train_model.bev_grid, train_model.input_size, batch_size=2,
        image_target_size=(24, 32))[1])
    sum(losses.values()).backward()
    assert train_model.view_transform.field.layer2[-1].weight.grad.abs().sum() > 0


def test_bad_test_cfg_raises():
    cfg = small_cfg('hsdf-lane_r50.py', False)
    cfg.test_cfg = dict(inference_path='fastest')
    with pytest.raises(ValueError, match='inference_path'):
        MODELS.build(cfg)
    cfg.test_cfg = dict(fast='yes')
    with pytest.raises(ValueError, match='test_cfg.fast'):
        MODELS.build(cfg)


@pytest.mark.parametrize('align_corners', [False, True])
def test_bilinear_taps_match_grid_sample(align_corners):
    gen = torch.Generator().manual_seed(1)
    feature = torch.randn(1, 5, 7, 11, generator=gen)
    grid = torch.rand(1, 400, 1, 2, generator=gen) * 3.0 - 1.5  # partly outside the map
    grid[0, :4, 0] = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [1.05, 0.2]])
    reference = F.grid_sample(feature, grid, align_corners=align_corners)[0, :, :, 0].t()
    index, weight = bilinear_taps(grid[0, :, 0], (7, 11), align_corners)
    assert index.shape == weight.shape == (400, 4)
    assert int(index.max()) < 7 * 11 and int(index.min()) >= 0
    gathered = gather_taps(feature[0].flatten(1).t(), index, weight)
    torch.testing.assert_close(gathered, reference, atol=1e-5, rtol=0)
    outside = (grid[0, :, 0].abs() > 1.4).any(-1)  # every tap outside
    assert outside.any() and (gathered[outside] == 0).all()


def test_deformable_core_matches_mmcv_pytorch_reference():
    gen = torch.Generator().manual_seed(2)
    shapes = torch.tensor([[9, 12], [5, 6], [3, 3]])
    starts = torch.tensor([0, 108, 138])
    value = torch.randn(2, 147, 4, 8, generator=gen)
    locations = torch.rand(2, 30, 4, 3, 5, 2, generator=gen) * 1.3 - 0.15
    weights = torch.rand(2, 30, 4, 3, 5, generator=gen)
    weights = (weights / weights.sum((-1, -2), keepdim=True))
    reference = multi_scale_deformable_attn_pytorch(value, shapes, locations, weights)
    mine = deformable_attention_core(value, shapes, starts, locations, weights)
    torch.testing.assert_close(mine, reference, atol=1e-5, rtol=0)


def test_upsampled_block_matches_upsample_block_resize():
    torch.manual_seed(3)
    block = LaneResidualBlock(12, 8, 16)
    for module in block.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.normal_()
            module.running_var.uniform_(0.5, 1.5)
    block.eval()
    x = torch.randn(2, 12, 7, 5)
    with torch.no_grad():
        reference = F.interpolate(block(F.interpolate(x, scale_factor=2.0, mode='nearest')),
                                  size=(7, 5), mode='nearest')
        mine = block.forward_upsampled(x)
    torch.testing.assert_close(mine, reference, atol=1e-5, rtol=1e-5)
    with pytest.raises(RuntimeError, match='eval'):
        block.train().forward_upsampled(x)


def test_deformable_attention_inference_matches_the_mmcv_module():
    from mmcv.ops import MultiScaleDeformableAttention
    torch.manual_seed(4)
    attn = MultiScaleDeformableAttention(embed_dims=32, num_heads=4, num_levels=2, num_points=3,
                                         batch_first=True).eval()
    shapes = torch.tensor([[6, 8], [3, 4]])
    starts = torch.tensor([0, 48])
    query, pos, value = torch.randn(2, 20, 32), torch.randn(2, 20, 32), torch.randn(2, 60, 32)
    reference_points = torch.rand(2, 20, 2, 2)
    identity = torch.randn(2, 20, 32)
    with torch.no_grad():
        reference = attn(query=query, value=value, identity=identity, query_pos=pos,
                         reference_points=reference_points, spatial_shapes=shapes,
                         level_start_index=starts)
        mine = deformable_attention_inference(attn, query, value, identity, reference_points,
                                              shapes, starts, query_pos=pos)
    torch.testing.assert_close(mine, reference, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match='do not add up'):
        deformable_attention_inference(attn, query, value[:, :50], identity, reference_points,
                                       shapes, starts)

