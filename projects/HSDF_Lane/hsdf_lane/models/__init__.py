# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Model components; importing a subpackage registers its classes."""
from . import (data_preprocessors, detectors, heads, layers, losses, task_modules, utils,
               view_transforms)

__all__ = [
    'data_preprocessors', 'detectors', 'heads', 'layers', 'losses', 'task_modules', 'utils',
    'view_transforms'
]
