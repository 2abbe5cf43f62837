# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The NumPy evaluation core, as seen from the plugin.

The implementation lives in the torch-free package
:mod:`projects.HSDF_Lane.hsdf_lane_core.evaluation` (so that the evaluation CLIs can import it
without torch, mmengine or mmdet3d); this module re-exports its public names for the metrics.
"""
from ....hsdf_lane_core.evaluation import *  # noqa: F401,F403
from ....hsdf_lane_core.evaluation import __all__  # noqa: F401
