# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 4b, paint coverage: which pixels the painted lines and curbs cover and by how much.

Paint is a function of road coordinates: a stripe of width ``w`` centred ``o`` metres from its
line covers the surface where ``|d - d_line(s) - o| < w / 2`` (and, when dashed, where
``(s - phase) mod period < dash``). The renderer's buffers give ``(s, d)`` for every pixel, so the
coverage is exact and anti-aliased by the pixel footprint, and occluded paint can never show
(the buffers hold the nearest surface).

Evaluating every line at every pixel would be wasteful, so each line first rasterises a
conservative ribbon (its projected outline widened by a few pixels) with ``cv2.fillPoly``;
coverage is then evaluated only inside the ribbon. Ribbon samples that the surface hides are
left out, so a hidden part of one line cannot claim the pixels of a visible part of another.
"""
from typing import List

import cv2
import numpy as np

from .frame_geometry import FrameGeometry
from .lane_layout import LaneLineSpec
from .ray_casting import SurfaceBuffers
from .segment_sampling import SegmentScene

#: Distances ahead of the camera where ribbon outlines are sampled (m): dense near, sparse far.
_RIBBON_DISTANCES = np.cumsum(np.concatenate([[0.3], np.full(40, 0.5), np.geomspace(0.6, 8.0, 80)]))
CURB_FACE_WIDTH = 0.14


def _ribbon_polygons(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
                     line: LaneLineSpec, camera_station: float) -> List[np.ndarray]:
    """Pixel outlines (list of (m, 2) int32) of the visible runs of a line's ribbon."""
    width, height = scene.image_size
    focal = geom.intrinsic[0, 0]
    s = camera_station + _RIBBON_DISTANCES
    s = s[(s >= line.s_begin - 1.0) & (s <= line.s_end + 1.0) &
          (s <= camera_station + scene.config.render_range)]
    if len(s) < 2:
        return []
    distance = s - camera_station
    half = line.total_half_width() + (CURB_FACE_WIDTH if line.is_curb else 0.0)
    half = half + 2.5 * distance / focal + 0.03
    centre = line.offset_at(scene.road, s)
    points = scene.road.road_to_world(np.concatenate([s, s, s]),
                                      np.concatenate([centre + half, centre - half, centre]))
    camera = points @ geom.map_to_opencv[:3, :3].T + geom.map_to_opencv[:3, 3]
    depth = camera[:, 2]
    safe = np.maximum(depth, 1e-3)
    u = geom.intrinsic[0, 0] * camera[:, 0] / safe + geom.intrinsic[0, 2]
    v = geom.intrinsic[1, 1] * camera[:, 1] / safe + geom.intrinsic[1, 2]
    count = len(s)
    keep = depth.reshape(3, count).min(axis=0) > 0.2
    cu, cv_, cd = u[2 * count:], v[2 * count:], depth[2 * count:]
    col = np.clip(np.round(cu).astype(np.int64), 0, width - 1)
    row = np.round(cv_).astype(np.int64) - buffers.top
    inside = (row >= 0) & (row < buffers.depth.shape[0]) & (cu >= 0) & (cu < width)
    seen = buffers.depth[np.clip(row, 0, buffers.depth.shape[0] - 1), col]
    hidden = inside & (seen < 0.9 * cd - 0.5)
    keep &= ~hidden
    polygons = []
    limit = 4.0 * (width + height)
    pixels = np.clip(np.stack([u, v], axis=1), -limit, limit)
    left, right = pixels[:count], pixels[count:2 * count]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2]):
        if stop - start < 2:
            continue
        outline = np.concatenate([left[start:stop], right[start:stop][::-1]])
        polygons.append(np.round(outline * 4.0).astype(np.int32))
    return polygons


def _coverage(value: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Box-filtered coverage of a signed distance (positive inside) by a pixel footprint."""
    return np.clip(value / footprint + 0.5, 0.0, 1.0)


def _line_coverage(line, s: np.ndarray, rel: np.ndarray, lateral_fp: np.ndarray,
                   along_fp: np.ndarray) -> np.ndarray:
    """(k,) paint coverage of one line's stripes and dashes, cut at its begin and end.

    Args:
        line (LaneLineSpec): the line.
        s (np.ndarray): (k,) stations of the candidate pixels.
        rel (np.ndarray): (k,) lateral offsets from the line centre.
        lateral_fp (np.ndarray): (k,) pixel footprint across the road (m).
        along_fp (np.ndarray): (k,) pixel footprint along the road (m).
    """
    half = 0.5 * line.stripe_width
    coverage = np.zeros(len(s), dtype=np.float64)
    for stripe_offset, dashed in line.stripes():
        stripe = _coverage(half - np.abs(rel - stripe_offset), lateral_fp)
        if dashed:
            phase = np.mod(s - line.dash_phase, line.dash_period)
            phase = np.where(phase > 0.5 * (line.dash_length + line.dash_period),
                             phase - line.dash_period, phase)
            stripe = stripe * _coverage(np.minimum(phase, line.dash_length - phase), along_fp)
        coverage = np.maximum(coverage, stripe)
    if np.isfinite(line.s_begin):
        coverage *= _coverage(s - line.s_begin, along_fp)
    if np.isfinite(line.s_end):
        coverage *= _coverage(line.s_end - s, along_fp)
    return coverage


def paint_layers(scene: SegmentScene, geom: FrameGeometry,
                 buffers: SurfaceBuffers) -> List[dict]:
    """Coverage of every line's paint (and curb) on the pixels of the surface buffers.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses (and the arc length below the camera).
        buffers (SurfaceBuffers): the ray-cast surface.

    Returns:
        list[dict]: per painted layer ``indices`` (k,) into the flattened buffers,
        ``coverage`` (k,) float32 in [0, 1], ``material`` ('white', 'yellow', 'curb' or
        'curb_face') and ``brightness`` (float).
    """
    width, height = scene.image_size
    labels = np.zeros((height, width), dtype=np.uint8)
    for number, line in enumerate(scene.layout.lines, start=1):
        polygons = _ribbon_polygons(scene, geom, buffers, line, geom.camera_station)
        if polygons:
            cv2.fillPoly(labels, polygons, number, lineType=cv2.LINE_8, shift=2)
    flat_labels = labels[buffers.top:].ravel()
    candidates = np.flatnonzero(flat_labels)
    candidates = candidates[~buffers.sky.ravel()[candidates]]
    candidate_labels = flat_labels[candidates]
    station, offset = buffers.station.ravel(), buffers.offset.ravel()
    depth = buffers.depth.ravel()
    fx, fy = geom.intrinsic[0, 0], geom.intrinsic[1, 1]
    camera_height = scene.extrinsic[2, 3]
    layers = []
    for number, line in enumerate(scene.layout.lines, start=1):
        indices = candidates[candidate_labels == number]
        if len(indices) == 0:
            continue
        s = station[indices].astype(np.float64)
        rel = offset[indices] - line.offset_at(scene.road, s)
        z = depth[indices]
        lateral_fp = z / fx
        along_fp = np.maximum(lateral_fp, z * z / (fy * camera_height))
        half = 0.5 * line.stripe_width
        coverage = _line_coverage(line, s, rel, lateral_fp, along_fp)
        material = line.colour
        layers.append(
            dict(indices=indices,
                 coverage=coverage.astype(np.float32),
                 material=material,
                 brightness=line.brightness))
        if line.is_curb:
            side = -1.0 if line.category == 20 else 1.0
            face_centre = side * (half + 0.5 * CURB_FACE_WIDTH)
            face = _coverage(0.5 * CURB_FACE_WIDTH - np.abs(rel - face_centre), lateral_fp)
            layers.append(
                dict(indices=indices,
                     coverage=face.astype(np.float32),
                     material='curb_face',
                     brightness=1.0))
    return layers
