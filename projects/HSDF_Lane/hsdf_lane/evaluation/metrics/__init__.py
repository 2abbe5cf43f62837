# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""mmengine metrics of the plugin (registered in METRICS)."""
from .apollo_metric import ApolloLaneMetric
from .height_map_metric import HeightMapMetric
from .openlane_metric import OpenLaneMetric

__all__ = ['ApolloLaneMetric', 'HeightMapMetric', 'OpenLaneMetric']
