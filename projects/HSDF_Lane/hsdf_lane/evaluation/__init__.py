# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluation: the official OpenLane protocol, Apollo-Sim (Gen-LaneNet) and height maps.

``functional`` re-exports the NumPy + OR-Tools core, which lives in the torch-free package
:mod:`projects.HSDF_Lane.hsdf_lane_core.evaluation`; ``metrics`` wraps it as mmengine metrics.
"""
from .metrics import ApolloLaneMetric, HeightMapMetric, OpenLaneMetric

__all__ = ['ApolloLaneMetric', 'HeightMapMetric', 'OpenLaneMetric']
