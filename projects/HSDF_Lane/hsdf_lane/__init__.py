# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF-Lane: an mmdet3d plugin for monocular 3D lane detection with height-aligned SDFs.

Importing this package registers every class into mmdet3d's registries (what
``custom_imports=dict(imports=['projects.HSDF_Lane.hsdf_lane'])`` in the configs relies on) and
applies the mmengine/torch compatibility fixes that the installed versions need
(:mod:`.engine.mmengine_compat`). It imports torch, mmengine and mmdet3d. The NumPy-only
evaluation core, camera frames and file readers live in the sibling package
:mod:`projects.HSDF_Lane.hsdf_lane_core`, which imports none of them (the evaluation CLIs use
it directly); ``evaluation.functional`` and ``structures.camera_frames`` re-export it.
"""
from . import apis, datasets, engine, evaluation, models, structures, visualization
from .engine import apply_mmengine_compat

apply_mmengine_compat()

__all__ = ['apis', 'datasets', 'engine', 'evaluation', 'models', 'structures', 'visualization']
