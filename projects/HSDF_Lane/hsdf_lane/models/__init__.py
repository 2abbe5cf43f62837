# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Model components; importing a subpackage registers its classes."""
from . import losses, utils, view_transforms

__all__ = ['losses', 'utils', 'view_transforms']
