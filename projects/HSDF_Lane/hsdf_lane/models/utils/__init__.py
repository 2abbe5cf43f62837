# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .fourier_encoding import fourier_encode
from .projection import project_to_feature

__all__ = ['fourier_encode', 'project_to_feature']
