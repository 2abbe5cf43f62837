# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import copy

import pytest
import torch
from mmcv.ops.multi_scale_deform_attn import (MultiScaleDeformableAttnFunction,
                                              multi_scale_deformable_attn_pytorch)

from projects.HSDF_Lane.hsdf_lane.models.layers import HeightGuidedTransformerLayer
from projects.HSDF_Lane.hsdf_lane.registry import MODELS


def _num_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def _layer_inputs(batch_size, bev_shape, level_shapes, embed_dims, seed=0, device='cpu'):
    generator = torch.Generator().manual_seed(seed)
    num_rows, num_cols = bev_shape
    num_cells = num_rows * num_cols
    rows, cols = torch.meshgrid(torch.arange(num_rows, dtype=torch.float32),
                                torch.arange(num_cols, dtype=torch.float32),
                                indexing='ij')
    level_sizes = [h * w for h, w in level_shapes]
    starts = [sum(level_sizes[:i]) for i in range(len(level_sizes))]
    inputs = dict(query=torch.randn(batch_size, num_cells, embed_dims, generator=generator),
                  query_pos=torch.randn(batch_size, num_cells, embed_dims, generator=generator),
                  bev_reference_points=torch.stack(
                      ((cols + 0.5) / num_cols, (rows + 0.5) / num_rows),
                      -1).view(1, num_cells, 1, 2),
                  bev_spatial_shapes=torch.tensor([list(bev_shape)], dtype=torch.long),
                  bev_level_start_index=torch.zeros(1, dtype=torch.long),
                  img_value=torch.randn(batch_size,
                                        sum(level_sizes),
                                        embed_dims,
                                        generator=generator),
                  img_reference_points=torch.rand(batch_size,
                                                  num_cells,
                                                  len(level_shapes),
                                                  2,
                                                  generator=generator),
                  img_spatial_shapes=torch.tensor(level_shapes, dtype=torch.long),
                  img_level_start_index=torch.tensor(starts, dtype=torch.long))
    return {key: value.to(device) for key, value in inputs.items()}


def test_parameter_count_base_layer():
    layer = HeightGuidedTransformerLayer(embed_dims=1024, feedforward_channels=1024)
    assert _num_params(layer.self_attn) == 2_296_000
    assert _num_params(layer.cross_attn) == 2_148_400
    assert _num_params(layer.ffn) == 2_099_200
    assert sum(_num_params(norm) for norm in (layer.norm1, layer.norm2, layer.norm3)) == 6_144
    assert _num_params(layer) == 6_549_744


def test_parameter_count_fpn_layer():
    layer = MODELS.build(
        dict(type='HeightGuidedTransformerLayer',
             embed_dims=256,
             feedforward_channels=512,
             num_levels=3))
    assert _num_params(layer) == 613_968


def test_official_attention_settings():
    layer = HeightGuidedTransformerLayer(embed_dims=32, feedforward_channels=64, num_levels=3)
    assert (layer.self_attn.num_heads, layer.self_attn.num_points) == (8, 8)
    assert layer.self_attn.num_levels == 1
    assert (layer.cross_attn.num_heads, layer.cross_attn.num_points) == (4, 4)
    assert layer.cross_attn.num_levels == 3
    assert layer.self_attn.batch_first and layer.cross_attn.batch_first
    assert layer.self_attn.dropout.p == 0.1 and layer.cross_attn.dropout.p == 0.1
    # Deformable-DETR init: zero offset weights and attention weights.
    assert torch.equal(layer.cross_attn.sampling_offsets.weight,
                       torch.zeros_like(layer.cross_attn.sampling_offsets.weight))
    assert torch.equal(layer.self_attn.attention_weights.weight,
                       torch.zeros_like(layer.self_attn.attention_weights.weight))


def test_official_order_and_residuals():
    torch.manual_seed(0)
    layer = HeightGuidedTransformerLayer(embed_dims=32, feedforward_channels=64, num_levels=2)
    with torch.no_grad():
        for param in layer.parameters():  # leave the init so every branch matters
            param.add_(0.05 * torch.randn_like(param))
    layer.eval()
    inputs = _layer_inputs(2, (20, 8), [(6, 10), (3, 5)], 32)
    out = layer(**inputs)
    assert tuple(out.shape) == (2, 160, 32)

    query, pos = inputs['query'], inputs['query_pos']
    self_out = layer.self_attn(query=query,
                               value=query,
                               identity=query,
                               query_pos=pos,
                               reference_points=inputs['bev_reference_points'].expand(
                                   2, -1, -1, -1),
                               spatial_shapes=inputs['bev_spatial_shapes'],
                               level_start_index=inputs['bev_level_start_index'])

    def finish(residual):
        cross = layer.cross_attn(query=layer.norm1(self_out),
                                 value=inputs['img_value'],
                                 identity=residual,
                                 reference_points=inputs['img_reference_points'],
                                 spatial_shapes=inputs['img_spatial_shapes'],
                                 level_start_index=inputs['img_level_start_index'])
        return layer.norm3(layer.ffn(layer.norm2(cross)))

    # The cross-attention residual is the un-normalised self-attention output.
    assert torch.allclose(out, finish(self_out), atol=1e-5)
    assert not torch.allclose(out, finish(layer.norm1(self_out)), atol=1e-3)


def test_forward_backward_reaches_attention_and_inputs():
    torch.manual_seed(1)
    layer = HeightGuidedTransformerLayer(embed_dims=32, feedforward_channels=64)
    # query_pos and norm1 only feed the offset/weight projections, which start at zero
    # (Deformable-DETR init); move them off zero as after a training step.
    with torch.no_grad():
        for attn in (layer.self_attn, layer.cross_attn):
            attn.sampling_offsets.weight.normal_(std=0.01)
            attn.attention_weights.weight.normal_(std=0.01)
    inputs = _layer_inputs(2, (20, 8), [(6, 10)], 32)
    for key in ('query', 'query_pos', 'img_value', 'img_reference_points'):
        inputs[key].requires_grad_(True)
    layer(**inputs).square().sum().backward()
    for name in ('self_attn.sampling_offsets.weight', 'self_attn.attention_weights.weight',
                 'cross_attn.sampling_offsets.weight', 'cross_attn.attention_weights.weight',
                 'cross_attn.value_proj.weight', 'ffn.layers.1.weight', 'norm1.weight'):
        grad = dict(layer.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name
    for key in ('query', 'query_pos', 'img_value', 'img_reference_points'):
        assert inputs[key].grad.abs().sum() > 0, key


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match='num_levels'):
        HeightGuidedTransformerLayer(embed_dims=32, feedforward_channels=64, num_levels=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason='requires CUDA')
def test_cuda_kernel_matches_pytorch_reference():
    torch.manual_seed(2)
    level_shapes = [(12, 16), (6, 8), (3, 4)]
    batch_size, num_queries, num_heads, head_dims, num_points = 2, 50, 4, 8, 4
    shapes = torch.tensor(level_shapes, dtype=torch.long)
    sizes = shapes.prod(1)
    starts = torch.cat((sizes.new_zeros(1), sizes.cumsum(0)[:-1]))
    value = torch.randn(batch_size, int(sizes.sum()), num_heads, head_dims)
    locations = torch.rand(batch_size, num_queries, num_heads, len(level_shapes), num_points, 2)
    locations = locations * 1.2 - 0.1  # some points fall outside the map
    weights = torch.rand(batch_size, num_queries, num_heads, len(level_shapes),
                         num_points).flatten(-2).softmax(-1).view_as(locations[..., 0])
    grad_out = torch.randn(batch_size, num_queries, num_heads * head_dims)

    results = []
    for device in ('cpu', 'cuda'):
        tensors = [t.to(device).requires_grad_(True) for t in (value, locations, weights)]
        if device == 'cpu':
            out = multi_scale_deformable_attn_pytorch(tensors[0], shapes, tensors[1], tensors[2])
        else:
            out = MultiScaleDeformableAttnFunction.apply(tensors[0], shapes.cuda(), starts.cuda(),
                                                         tensors[1], tensors[2], 64)
        out.backward(grad_out.to(device))
        results.append([out.detach().cpu()] + [t.grad.cpu() for t in tensors])
    for cpu_result, cuda_result in zip(*results):
        assert torch.allclose(cpu_result, cuda_result, rtol=1e-4, atol=1e-4)


@pytest.mark.skipif(not torch.cuda.is_available(), reason='requires CUDA')
def test_layer_cuda_matches_cpu():
    torch.manual_seed(3)
    layer = HeightGuidedTransformerLayer(embed_dims=32, feedforward_channels=64, num_levels=2)
    layer.eval()
    cuda_layer = copy.deepcopy(layer).cuda()
    cpu_out = layer(**_layer_inputs(2, (20, 8), [(6, 10), (3, 5)], 32))
    cuda_out = cuda_layer(**_layer_inputs(2, (20, 8), [(6, 10), (3, 5)], 32, device='cuda'))
    assert torch.allclose(cpu_out, cuda_out.cpu(), rtol=1e-4, atol=1e-4)
