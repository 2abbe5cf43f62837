# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""An mmengine weight initializer that restores PyTorch's own layer initialisation."""
from mmengine.model.weight_init import BaseInit, update_init_info
from torch import nn

from ...registry import WEIGHT_INITIALIZERS


@WEIGHT_INITIALIZERS.register_module()
class TorchDefaultInit(BaseInit):
    """Call ``reset_parameters()`` of the matching layers: PyTorch's default initialisation.

    For ``nn.Conv2d`` and ``nn.Linear`` that is ``kaiming_uniform_(weight, a=sqrt(5))`` (weights
    uniform in +-1/sqrt(fan_in)) and a bias uniform in +-1/sqrt(fan_in). mmengine's ``Kaiming``
    initializer reproduces the weights but sets the bias to a constant, and mmcv's
    ``ConvModule`` replaces the PyTorch init with a Kaiming-normal one at construction, so a
    module built from ``ConvModule`` (e.g. ``mmdet.FPN``) gets the PyTorch init back only from
    this initializer. The official FPN is written with plain ``nn.Conv2d`` layers:
    ``neck=dict(init_cfg=dict(type='TorchDefaultInit', layer='Conv2d'))`` gives the mmdet FPN
    the same initialisation.

    Args:
        layer (str | list[str], optional): class names (or base class names) of the layers to
            reset; None resets every submodule that has ``reset_parameters``. Defaults to None.
    """

    def __init__(self, **kwargs) -> None:
        if 'bias' in kwargs or 'bias_prob' in kwargs:
            raise ValueError('TorchDefaultInit: bias/bias_prob are not options (reset_parameters '
                             'sets the bias)')
        super().__init__(**kwargs)

    def __call__(self, module: nn.Module) -> None:
        # mmengine sets ``wholemodule`` for an ``override`` entry (which has no ``layer``)
        whole = getattr(self, 'wholemodule', False) or not self.layer

        def reset(m: nn.Module) -> None:
            if not hasattr(m, 'reset_parameters'):
                return
            names = {cls.__name__ for cls in type(m).__mro__}
            if whole or set(self.layer) & names:
                m.reset_parameters()

        module.apply(reset)
        if hasattr(module, '_params_init_info'):
            update_init_info(module, init_info=self._get_init_info())

    def _get_init_info(self) -> str:
        return f'{self.__class__.__name__}: reset_parameters() of {self.layer or "all layers"}'
