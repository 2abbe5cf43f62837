# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .fourier_encoding import fourier_encode
from .projection import project_to_feature
from .torch_default_init import TorchDefaultInit

__all__ = ['TorchDefaultInit', 'fourier_encode', 'project_to_feature']
