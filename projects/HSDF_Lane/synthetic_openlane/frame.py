# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""One frame of a segment, made step by step: geometry, annotations, image, height map, tags.

:func:`render_frame` calls the steps in the order of the package's files (``__init__``): the
frame's pose (``frame_geometry.py``), its lanes and OpenLane JSON (``annotations.py``), its
image (``ray_casting.py``, ``paint_coverage.py``, ``render_assets.py``, ``shading.py``), its
height map (``height_map.py``) and its scenario tags (``scenarios.py``). ``split_writer.py``
writes the result.
"""
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional

import numpy as np

from .annotations import FrameLane, annotate_frame
from .frame_geometry import FrameGeometry, frame_geometry
from .height_map import compute_height_map
from .paint_coverage import paint_layers
from .ray_casting import SurfaceBuffers, cast_surface
from .render_assets import segment_assets
from .scenarios import ScenarioThresholds, scenario_flags
from .segment_sampling import SegmentScene
from .shading import shade_frame


@dataclass
class SyntheticFrame:
    """One rendered frame, kept in memory (the files hold the same content).

    Args:
        scene (SegmentScene): its segment.
        geom (FrameGeometry): poses and camera.
        buffers (SurfaceBuffers): the ray-cast surface (per-pixel road coordinates and depth).
        lanes (list[FrameLane]): lanes, including the generator's own ground-frame points.
        image (np.ndarray): (H, W, 3) uint8 BGR image.
        height_map (np.ndarray): (2, H_bev, W_bev) float32.
        annotation (dict): the OpenLane JSON content.
        timestamp (str): the frame's timestamp (file stem).
        scenarios (dict[str, bool]): scenario flags.
    """

    scene: SegmentScene
    geom: FrameGeometry
    buffers: SurfaceBuffers
    lanes: List[FrameLane]
    image: np.ndarray
    height_map: np.ndarray
    annotation: dict
    timestamp: str
    scenarios: Dict[str, bool]

    @property
    def file_path(self) -> str:
        """``<split>/<segment>/<timestamp>.jpg``, the OpenLane join key."""
        return self.annotation['file_path']


def render_frame(scene: SegmentScene,
                 frame_index: int,
                 bev_grid: Optional[Mapping] = None,
                 thresholds: Optional[ScenarioThresholds] = None) -> SyntheticFrame:
    """Render and annotate one frame in memory.

    Args:
        scene (SegmentScene): the segment.
        frame_index (int): frame index within the segment.
        bev_grid (dict, optional): BEV grid of the height map; the paper grid when None.
        thresholds (ScenarioThresholds, optional): scenario thresholds.

    Returns:
        SyntheticFrame: image, annotation, height map and the in-process extras.
    """
    geom = frame_geometry(scene, frame_index)
    lanes, timestamp, annotation = annotate_frame(scene, geom)
    buffers = cast_surface(scene, geom)
    layers = paint_layers(scene, geom, buffers)
    assets = segment_assets(scene)
    # the frame's own draws (noise offsets, rain); the segment's assets have their own seeds
    rng = np.random.default_rng(scene.seed_key + (3, int(frame_index)))
    image = shade_frame(scene, geom, buffers, layers, assets, rng)
    height_map = compute_height_map(scene, geom, bev_grid)
    flags = scenario_flags(annotation, height_map, scene.weather.kind, thresholds, bev_grid)
    return SyntheticFrame(scene=scene,
                          geom=geom,
                          buffers=buffers,
                          lanes=lanes,
                          image=image,
                          height_map=height_map,
                          annotation=annotation,
                          timestamp=timestamp,
                          scenarios=flags)
