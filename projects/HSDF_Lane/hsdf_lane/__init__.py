# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF-Lane: an mmdet3d plugin for monocular 3D lane detection with height-aligned SDFs.

Importing this package registers every class into mmdet3d's registries and applies the
mmengine/torch compatibility fixes of :mod:`.engine.mmengine_compat`.
"""
from . import datasets, engine, evaluation, models, structures
from .engine import apply_mmengine_compat

apply_mmengine_compat()

__all__ = ['datasets', 'engine', 'evaluation', 'models', 'structures']
