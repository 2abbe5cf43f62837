# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""MAC counting of HSDF-Lane's network with mmengine's ``FlopAnalyzer``.

One fused multiply-add = one "flop", the convention of the paper's efficiency table. Used by
``tools/benchmarks/benchmark_model.py``, ``tools/analysis_tools/get_flops.py`` and
``tools/analysis_tools/benchmark.py``; it lives in its own module because
:class:`TensorForward` subclasses ``torch.nn.Module``, so importing it imports torch, which those
command lines do only after parsing their arguments.
"""
from typing import Dict, Tuple

import torch
from mmengine.analysis import FlopAnalyzer
from torch import nn


class TensorForward(nn.Module):
    """``model._forward`` as a module of images only, for the FLOP counter.

    Args:
        model (nn.Module): an ``HSDFLane``.
        samples (list[LaneDataSample]): the data samples (cameras) of the images.
        with_aux (bool): also run the 2D auxiliary head (the training graph).
    """

    def __init__(self, model: nn.Module, samples, with_aux: bool) -> None:
        super().__init__()
        self.model, self.samples, self.with_aux = model, samples, with_aux

    def forward(self, images: torch.Tensor):
        """(B, 3, H, W) images -> the BEV maps (and 2D maps with ``with_aux``) as a tuple."""
        out = self.model._forward(images, self.samples, with_aux=self.with_aux)
        keys = ['seg', 'embedding', 'offset', 'height', 'heatmap']
        keys += ['seg_2d', 'embedding_2d'] if self.with_aux else []
        return tuple(out[key] for key in keys)


def count_macs(model: nn.Module, images: torch.Tensor, samples,
               with_aux: bool) -> Tuple[int, Dict[str, int]]:
    """Total MACs of one forward of (B, 3, H, W) ``images`` and the MACs per child module."""
    analyzer = FlopAnalyzer(TensorForward(model, samples, with_aux), (images, ))
    analyzer.unsupported_ops_warnings(False)
    analyzer.uncalled_modules_warnings(False)
    by_module = analyzer.by_module()
    return analyzer.total(), {name: by_module.get(f'model.{name}', 0)
                              for name, _ in model.named_children()}
