# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluation: the official OpenLane protocol, Apollo-Sim (Gen-LaneNet) and height maps.

``functional`` is the NumPy + OR-Tools core (no torch); ``metrics`` wraps it as mmengine
metrics.
"""
from .metrics import ApolloLaneMetric, HeightMapMetric, OpenLaneMetric

__all__ = ['ApolloLaneMetric', 'HeightMapMetric', 'OpenLaneMetric']
