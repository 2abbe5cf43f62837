# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Single import point for the registries the plugin registers into.

Every module of the plugin imports its registry from here, so the plugin has one place that
decides where its classes live. We register into mmdet3d's registries (children of mmengine's
root registries), so any mmdet3d config can build our classes with
``custom_imports=dict(imports=['projects.HSDF_Lane.hsdf_lane'], allow_failed_imports=False)`` and
``default_scope='mmdet3d'``.
"""
from mmdet3d.registry import (DATASETS, HOOKS, METRICS, MODEL_WRAPPERS, MODELS,
                              TASK_UTILS, TRANSFORMS, VISUALIZERS, WEIGHT_INITIALIZERS)

__all__ = [
    'DATASETS', 'HOOKS', 'METRICS', 'MODEL_WRAPPERS', 'MODELS', 'TASK_UTILS', 'TRANSFORMS',
    'VISUALIZERS', 'WEIGHT_INITIALIZERS'
]
