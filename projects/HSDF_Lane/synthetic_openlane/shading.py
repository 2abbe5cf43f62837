# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 4d, shading: the ray-cast surface's materials, paint, light, weather, sky and sensor.

Works on the :class:`SurfaceBuffers` of one frame. Surfaces are chosen by the lateral offset
(asphalt between the paved edges, concrete sidewalks behind curbs, verge beyond), textured by a
grain tile and a coarse raster addressed by road coordinates (so the texture sticks to the road
from frame to frame), lit by the sun (slope shading and cast shadows) or at night by headlights
and street lights (paint is retro-reflective), dimmed by atmospheric extinction, and finished with
sky, distant hills, rain streaks and sensor noise.
"""
from typing import Dict, List

import cv2
import numpy as np

from .frame_geometry import FrameGeometry
from .ray_casting import SurfaceBuffers
from .render_assets import (COARSE_LATERAL_RANGE, COARSE_LATERAL_RESOLUTION, FINE_SIZE,
                            FINE_TEXELS_PER_METRE, HILL_SAMPLES, NOISE_MARGIN)
from .segment_sampling import SegmentScene

Assets = Dict[str, np.ndarray]


def _edge(scene: SegmentScene, table: np.ndarray, station: np.ndarray):
    """A boundary table at the pixels' stations (a scalar when the table is constant)."""
    if np.ptp(table) == 0.0:
        return np.float32(table[0])
    return scene.road.sample(table, station).astype(np.float32)


def _inside(value: np.ndarray, inverse_footprint: np.ndarray) -> np.ndarray:
    """Coverage in [0, 1] of a signed distance (m, positive inside) over the pixel footprint."""
    coverage = value * inverse_footprint
    coverage += 0.5
    return np.clip(coverage, 0.0, 1.0, out=coverage)


def _fold(texel: np.ndarray) -> np.ndarray:
    """Texel coordinates folded into [0, FINE_SIZE) (float32)."""
    texel = texel.astype(np.float32)
    return texel - np.float32(FINE_SIZE) * np.floor(texel * np.float32(1.0 / FINE_SIZE))


def _hills(scene: SegmentScene, geom: FrameGeometry, horizon: np.ndarray,
           profile: np.ndarray) -> np.ndarray:
    """(W,) row of the distant skyline per column."""
    intrinsic = geom.intrinsic
    width = scene.image_size[0]
    forward = geom.vehicle_to_map[:3, 0]
    azimuth = np.arctan2(forward[1], forward[0]) - np.arctan(
        (np.arange(width) - intrinsic[0, 2]) / intrinsic[0, 0])
    index = (np.mod(azimuth, 2 * np.pi) / (2 * np.pi) * HILL_SAMPLES).astype(np.int64)
    return horizon - intrinsic[1, 1] * profile[index % HILL_SAMPLES]


def _light(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
           shadow: np.ndarray) -> np.ndarray:
    """(Hr, W) illumination of the surface pixels."""
    weather = scene.weather
    light = weather.ambient * buffers.shade
    if not weather.headlights:
        return light * shadow
    width = scene.image_size[0]
    intrinsic = geom.intrinsic
    angle = (np.arange(width, dtype=np.float32) - intrinsic[0, 2]) / intrinsic[0, 0]
    beam = np.exp(-(angle / 0.45)**2)
    light = light + 1.1 / (1.0 + (buffers.depth / 20.0)**2) * beam[None, :]
    spacing = weather.streetlight_spacing
    if spacing > 0:
        phase = np.mod(buffers.station, spacing)
        along = np.minimum(phase, spacing - phase)
        pole = _edge(scene, scene.layout.pave_right, buffers.station)
        light = light + 0.9 * np.exp(-(along * along + (buffers.offset - pole)**2) / 50.0)
    return light


def _background(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
                noise: np.ndarray, assets: Assets):
    """Sky and distant hills (float32, with noise) for rows ``first .. last - 1``.

    Rows above ``first`` are plain sky; rows from ``last`` down are all road surface.
    """
    height = scene.image_size[1]
    hills = _hills(scene, geom, buffers.horizon, assets['hills'])
    first = int(np.clip(np.floor(min(hills.min(), buffers.top)), 0, height))
    sky_rows = np.flatnonzero(buffers.sky.any(axis=1))
    last = buffers.top + (int(sky_rows[-1]) + 1 if len(sky_rows) else 0)
    rows = np.arange(first, last)
    background = assets['sky'][first:last] + noise[first:last]
    weather = scene.weather
    fog = np.asarray(weather.fog_colour, dtype=np.float32)
    ground = (np.asarray(scene.materials['verge'], dtype=np.float32) * 255.0 *
              min(weather.ambient, 1.0))
    # Distant terrain: hills above the horizon, far ground below it, both faded by the air.
    below = np.clip((rows[:, None] - buffers.horizon[None, :]) / (0.05 * height), 0.0, 1.0)
    haze = (0.75 - 0.3 * below)[..., None]
    terrain = (ground * (0.55 + 0.3 * below[..., None])) * (1.0 - haze) + fog * haze
    np.copyto(background,
              terrain + noise[first:last],
              where=(rows[:, None] >= hills[None, :])[..., None])
    return background, first, last


def _surface_masks(scene: SegmentScene, buffers: SurfaceBuffers, inverse_fp: np.ndarray):
    """(Hr, W) coverage of asphalt (between the paved edges) and concrete (sidewalks)."""
    layout, station, offset = scene.layout, buffers.station, buffers.offset
    pave_left = _edge(scene, layout.pave_left, station)
    pave_right = _edge(scene, layout.pave_right, station)
    inside_left = _inside(pave_left - offset, inverse_fp)
    inside_right = _inside(offset - pave_right, inverse_fp)
    asphalt = inside_left * inside_right
    concrete = np.zeros_like(asphalt)
    if layout.sidewalk_left > 0:
        concrete += (1 - inside_left) * _inside(pave_left + layout.sidewalk_left - offset,
                                                inverse_fp)
    if layout.sidewalk_right > 0:
        concrete += (1 - inside_right) * _inside(offset - pave_right + layout.sidewalk_right,
                                                 inverse_fp)
    return asphalt, concrete


def _road_textures(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
                   assets: Assets):
    """(Hr, W) fine grain and (Hr, W, 2) coarse raster (albedo, shadow) at the pixels."""
    station, offset = buffers.station, buffers.offset
    # Texture coordinates measured from a whole number of tiles near the camera keep the
    # grain fixed to the road; folding them into one tile keeps cv2.remap on its fast path.
    tile = FINE_SIZE / FINE_TEXELS_PER_METRE
    origin = np.floor(geom.station / tile) * tile
    grain = cv2.remap(assets['fine'],
                      _fold(offset * FINE_TEXELS_PER_METRE),
                      _fold((station - origin) * FINE_TEXELS_PER_METRE),
                      cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_WRAP)
    coarse = cv2.remap(assets['coarse'], ((offset - COARSE_LATERAL_RANGE[0]) /
                                          COARSE_LATERAL_RESOLUTION).astype(np.float32),
                       ((station - scene.road.s_start) / scene.road.step).astype(np.float32),
                       cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    return grain, coarse


def _surface_colour(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
                    assets: Assets) -> dict:
    """Lit, fogged colour of the bare surface and what the paint pass needs.

    Returns:
        dict: ``colour`` (Hr, W, 3) float32, ``paint_gain``, ``haze`` and ``grain`` (Hr, W).
    """
    materials, weather = scene.materials, scene.weather
    depth = buffers.depth
    inverse_fp = np.float32(geom.intrinsic[0, 0]) / depth
    asphalt, concrete = _surface_masks(scene, buffers, inverse_fp)
    grain, coarse = _road_textures(scene, geom, buffers, assets)
    strength = materials['texture_strength'] * (1.0 + 1.5 * (1.0 - asphalt - concrete))
    luminance = 1.0 + strength * grain * np.exp(depth * np.float32(-1.0 / 30.0)) + coarse[..., 0]
    light = _light(scene, geom, buffers, coarse[..., 1])
    transmit = np.exp(depth * np.float32(-1.0 / weather.fog_distance))
    haze = 1.0 - transmit
    if weather.wet > 0:
        sheen = np.clip((depth - 10.0) / 70.0, 0.0, 1.0) * (0.75 + 0.25 * grain)
        haze = haze + weather.wet * 0.3 * sheen * asphalt * transmit
    gain = luminance * light * transmit
    verge = np.asarray(materials['verge'], dtype=np.float32) * 255.0
    tarmac = np.asarray(materials['asphalt'], dtype=np.float32) * 255.0 * (1 - 0.35 * weather.wet)
    concrete_colour = np.asarray(materials['concrete'], dtype=np.float32) * 255.0
    fog = np.asarray(weather.fog_colour, dtype=np.float32)
    # colour = (verge + a (tarmac - verge) + c (concrete - verge)) * gain + fog * haze, in one
    # cv2.transform pass over the stacked per-pixel weights.
    mixing = np.stack([tarmac - verge, concrete_colour - verge, verge, fog], axis=1)
    colour = cv2.transform(cv2.merge([asphalt * gain, concrete * gain, gain, haze]), mixing)
    return dict(colour=colour, paint_gain=light * transmit, haze=haze, grain=grain)


def _paint(scene: SegmentScene, surface: dict, layers: List[dict]) -> None:
    """Blend the paint and curb layers into ``surface['colour']`` in place."""
    materials, weather = scene.materials, scene.weather
    flat = surface['colour'].reshape(-1, 3)
    paint_gain = surface['paint_gain'].ravel()
    flat_haze, flat_grain = surface['haze'].ravel(), surface['grain'].ravel()
    fog = np.asarray(weather.fog_colour, dtype=np.float32)
    concrete_colour = np.asarray(materials['concrete'], dtype=np.float32) * 255.0
    retro = 2.5 if weather.headlights else 1.0
    for layer in layers:
        indices, coverage = layer['indices'], layer['coverage'][:, None]
        material = layer['material']
        fogged = fog * flat_haze[indices, None]
        if material == 'curb_face':
            flat[indices] = (flat[indices] - fogged) * (1.0 - 0.55 * coverage) + fogged
            continue
        if material == 'curb':
            paint = concrete_colour * 1.12 * paint_gain[indices, None]
        else:
            wear = 1.0 - 0.2 * np.clip(flat_grain[indices], 0.0, 2.0)
            paint = (np.asarray(materials[material], dtype=np.float32) *
                     (255.0 * layer['brightness'] * retro) * (wear * paint_gain[indices])[:, None])
        flat[indices] = flat[indices] * (1.0 - coverage) + (paint + fogged) * coverage


def _compose(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
             colour: np.ndarray, assets: Assets, rng: np.random.Generator) -> np.ndarray:
    """Sensor noise, sky and hills above the road; returns the (H, W, 3) uint8 image."""
    width, height = scene.image_size
    top = buffers.top
    oy, ox = (int(v) for v in rng.integers(0, NOISE_MARGIN, 2))
    noise = assets['noise'][oy:oy + height, ox:ox + width]
    background, first, last = _background(scene, geom, buffers, noise, assets)
    colour += noise[top:]
    overlap = max(last - top, 0)
    np.copyto(colour[:overlap], background[top - first:], where=buffers.sky[:overlap, :, None])
    if 'sky_uint8' not in assets:
        assets['sky_uint8'] = cv2.convertScaleAbs(assets['sky'] + assets['noise'][:height, :width])
    image = np.empty((height, width, 3), dtype=np.uint8)
    image[:first] = assets['sky_uint8'][:first]
    if top > first:
        image[first:top] = cv2.convertScaleAbs(background[:top - first])
    image[top:] = cv2.convertScaleAbs(colour)
    return image


def shade_frame(scene: SegmentScene, geom: FrameGeometry, buffers: SurfaceBuffers,
                layers: List[dict], assets: Assets, rng: np.random.Generator) -> np.ndarray:
    """Colour image of one frame: surface, paint, sky and noise, then rain and blur.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.
        buffers (SurfaceBuffers): the ray-cast surface.
        layers (list[dict]): paint coverage from :func:`paint_coverage.paint_layers`.
        assets (dict): the segment's render assets (:func:`render_assets.segment_assets`; the
            composed sky is cached in it).
        rng (np.random.Generator): the frame's generator (noise offsets, rain).

    Returns:
        np.ndarray: (H, W, 3) uint8 BGR image.
    """
    surface = _surface_colour(scene, geom, buffers, assets)
    _paint(scene, surface, layers)
    image = _compose(scene, geom, buffers, surface['colour'], assets, rng)
    weather = scene.weather
    if weather.kind == 'rain':
        _rain_streaks(image, rng, weather, scene.config)
    if weather.kind in ('rain', 'fog'):
        image = cv2.GaussianBlur(image, (3, 3), 0.8)
    return image


def _rain_streaks(image: np.ndarray, rng: np.random.Generator, weather, cfg) -> None:
    """Draw thin, slanted rain streaks in place (count, length, slant from ``cfg``)."""
    height, width = image.shape[:2]
    count = int(rng.integers(*cfg.rain_streak_count_range))
    start = rng.uniform([0, 0], [width, height], (count, 2))
    length = rng.uniform(*cfg.rain_streak_length_range, count)
    slant = rng.uniform(*cfg.rain_streak_slant_range)
    end = start + np.stack([length * slant, length], axis=1)
    colour = tuple(float(c) + 22.0 for c in weather.fog_colour)
    for a, b in zip(start.astype(np.int32), end.astype(np.int32)):
        cv2.line(image, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, 1, cv2.LINE_AA)
