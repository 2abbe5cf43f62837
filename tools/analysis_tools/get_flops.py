# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""MACs ("FLOPs" as the paper counts them) and parameters of any HSDF-Lane config.

The model is built from ``CONFIG`` (``model.input_size`` and ``model.bev_grid`` decide the
input); the count uses mmengine's ``get_model_complexity_info`` (its ``FlopAnalyzer``: one
fused multiply-add = one "flop", the convention of the paper's efficiency table) on
``model._forward`` through the wrapper of ``tools/benchmarks/model_macs.py``. By default
the inference graph is counted (no 2D auxiliary head, as ``predict`` runs);
``--with-aux-head`` counts the training graph. Parameters are printed in full, without the 2D
head, without ``nn.Embedding`` tables, and thop-style (what ``thop.profile`` counts: weights of
built-in torch layers, no embeddings and no bare ``nn.Parameter``), the paper's "# of Params".

Usage:
    python tools/analysis_tools/get_flops.py CONFIG [--with-aux-head] [--table]
        [--cfg-options key=value ...]

torch is imported by the functions that need it, not at module level, so ``--help`` answers
at once.
"""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Dict


from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, parse_cfg_options

if TYPE_CHECKING:
    import torch
    from torch import nn


def _is_torch_layer(module: nn.Module) -> bool:
    """A built-in torch layer (``torch.nn.modules``) or a subclass of one (e.g. mmcv's
    ``Linear`` wrapper), other than ``nn.Module`` itself and ``nn.Embedding``."""
    from torch import nn
    if isinstance(module, nn.Embedding):
        return False
    return any(cls is not nn.Module and cls.__module__.startswith('torch.nn.modules')
               for cls in type(module).__mro__)


def thop_style_parameters(module: nn.Module) -> int:
    """Parameters that ``thop.profile`` counts on the official models: those held directly by
    torch layers (:func:`_is_torch_layer`); ``nn.Embedding`` tables and bare ``nn.Parameter``
    of custom modules (e.g. the LSPE vector, the renderer's tau) are not counted."""
    return sum(p.numel() for child in module.modules() if _is_torch_layer(child)
               for p in child.parameters(recurse=False))


def parameter_counts(model: nn.Module) -> Dict[str, int]:
    """``total``, ``inference`` (without the 2D head), ``without_embeddings`` (no
    ``nn.Embedding``), ``thop`` and ``thop_inference`` (thop-style with / without the 2D head).
    """
    from torch import nn
    total = sum(p.numel() for p in model.parameters())
    aux_head = getattr(model, 'aux_head_2d', None)
    aux = sum(p.numel() for p in aux_head.parameters()) if aux_head is not None else 0
    embedding = sum(p.numel() for m in model.modules() if isinstance(m, nn.Embedding)
                    for p in m.parameters())
    thop = thop_style_parameters(model)
    thop_aux = thop_style_parameters(aux_head) if aux_head is not None else 0
    return dict(total=total, inference=total - aux, without_embeddings=total - embedding,
                thop=thop, thop_inference=thop - thop_aux)


def build_model_and_inputs(config: str, cfg_options=None, device: str = 'cpu'):
    """The detector of ``config`` (random weights, eval mode) and one synthetic frame."""
    from mmengine.config import Config
    from mmengine.registry import init_default_scope

    cfg = Config.fromfile(config)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    if 'model' not in cfg:
        raise KeyError(f'{config}: no "model" in the config')
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    from projects.HSDF_Lane.hsdf_lane.registry import MODELS
    from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs
    model = MODELS.build(cfg.model).to(device).eval()
    for key in ('bev_grid', 'input_size'):
        if not hasattr(model, key):
            raise TypeError(f'{config}: the model ({type(model).__name__}) has no {key}; '
                            'get_flops counts 3D lane detectors built like HSDFLane')
    images, samples = create_lane_inputs(model.bev_grid, model.input_size, batch_size=1,
                                         image_target_size=None)
    return cfg, model, images.to(device), samples


def complexity(model: nn.Module, images: torch.Tensor, samples, with_aux: bool = False,
               show_table: bool = False) -> dict:
    """mmengine's ``get_model_complexity_info`` on the forward (MACs in ``flops``)."""
    import torch
    from model_macs import TensorForward
    from mmengine.analysis import get_model_complexity_info

    with torch.no_grad():
        return get_model_complexity_info(TensorForward(model, samples, with_aux),
                                         inputs=(images, ), show_table=show_table,
                                         show_arch=False)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='MACs and parameters of a config')
    parser.add_argument('config', help='config file path')
    parser.add_argument('--with-aux-head', action='store_true',
                        help='count the training graph (with the 2D auxiliary head)')
    parser.add_argument('--table', action='store_true', help='print the per-module table')
    add_config_args(parser, data_root=False)
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    _, model, images, samples = build_model_and_inputs(args.config,
                                                       parse_cfg_options(args.cfg_options))
    info = complexity(model, images, samples, args.with_aux_head, args.table)
    params = parameter_counts(model)
    graph = 'training graph (with the 2D head)' if args.with_aux_head else \
        'inference graph (no 2D head)'
    if args.table:
        print(info['out_table'])
    print(f'config: {args.config}')
    print(f'input: 1 x 3 x {model.input_size[0]} x {model.input_size[1]}, BEV grid '
          f'{model.bev_grid}')
    print(f'MACs ("FLOPs" as in the paper), {graph}: {info["flops"] / 1e9:.3f} G')
    print(f'parameters: total {params["total"]:,}; without the 2D head {params["inference"]:,}; '
          f'without nn.Embedding {params["without_embeddings"]:,}')
    print(f'parameters thop-style (paper "# of Params"): {params["thop"]:,} with the 2D head, '
          f'{params["thop_inference"]:,} without')
    return dict(macs=int(info['flops']), params=params)


if __name__ == '__main__':
    main()
