# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .lane3d_local_visualizer import Lane3DLocalVisualizer
from .lane_drawing import draw_lanes_on_image, intrinsic_for_image, lane_color, project_lane
from .lane_figure import height_range, plot_3d_lanes, plot_bev_lanes, plot_height_maps

__all__ = [
    'Lane3DLocalVisualizer', 'draw_lanes_on_image', 'intrinsic_for_image', 'lane_color',
    'project_lane', 'height_range', 'plot_3d_lanes', 'plot_bev_lanes', 'plot_height_maps'
]
