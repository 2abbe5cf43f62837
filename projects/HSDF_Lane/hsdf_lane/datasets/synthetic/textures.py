# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Per-segment render assets: surface textures, cast shadows, sky and sensor noise.

Assets are drawn from the segment's own generator (seed words ``seed_key + (2,)``) and cached on
the :class:`SegmentScene`, so every frame of a segment shares them and the result does not depend
on which worker renders which frame.

* ``fine``: a tileable (256, 256) grain texture addressed by road coordinates (asphalt grain,
  paint wear).
* ``coarse``: a (n_s, n_d, 2) raster over road coordinates: channel 0 albedo variation (patches,
  repairs, tyre tracks), channel 1 the cast-shadow multiplier (trees and poles beside the road).
* ``sky``: (H, W, 3) BGR sky with clouds.
* ``noise``: (H + 16, W + 16, 3) sensor noise, cropped at a random offset per frame.
"""
from typing import Dict

import cv2
import numpy as np

from .scene_sampler import SegmentScene

FINE_TEXELS_PER_METRE = 40.0
FINE_SIZE = 256
COARSE_LATERAL_RESOLUTION = 0.25
COARSE_LATERAL_RANGE = (-40.0, 40.0)
NOISE_MARGIN = 16
HILL_SAMPLES = 4096
SENSOR_NOISE = dict(day=2.0, dusk=3.0, night=5.0, fog=2.0, rain=3.5)


def _smooth_noise(rng: np.random.Generator, shape, cells) -> np.ndarray:
    """Band-limited noise of ``shape`` (rows, cols) with about ``cells`` blobs per axis."""
    small = rng.standard_normal((max(2, int(cells[0])), max(2, int(cells[1])))).astype(np.float32)
    return cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def _fine_texture(rng: np.random.Generator) -> np.ndarray:
    grain = rng.standard_normal((FINE_SIZE, FINE_SIZE)).astype(np.float32)
    pad = 8
    grain = cv2.GaussianBlur(np.pad(grain, pad, mode='wrap'), (0, 0), 0.8)[pad:-pad, pad:-pad]
    tiles = np.tile(rng.standard_normal((8, 8)).astype(np.float32), (3, 3))
    blotch = cv2.resize(tiles, (FINE_SIZE * 3, FINE_SIZE * 3), interpolation=cv2.INTER_CUBIC)
    texture = grain / grain.std() + 0.6 * blotch[FINE_SIZE:2 * FINE_SIZE, FINE_SIZE:2 * FINE_SIZE]
    return (texture / texture.std()).astype(np.float32)


def _coarse_raster(rng: np.random.Generator, scene: SegmentScene) -> np.ndarray:
    road, layout, materials = scene.road, scene.layout, scene.materials
    n_s = road.size
    lateral = np.arange(COARSE_LATERAL_RANGE[0], COARSE_LATERAL_RANGE[1], COARSE_LATERAL_RESOLUTION)
    n_d = len(lateral)
    length = road.s_end - road.s_start
    albedo = (_smooth_noise(rng, (n_s, n_d), (length / 12.0, n_d * 0.25 / 3.0)) * 0.6 +
              _smooth_noise(rng, (n_s, n_d), (length / 3.0, n_d * 0.25 / 1.0)) * 0.4)
    albedo *= materials['patch_strength']
    for _ in range(int(rng.poisson(length / 60.0))):
        row = int(rng.integers(0, n_s))
        col = int(rng.integers(0, n_d))
        half_s = int(rng.uniform(1.0, 6.0) / road.step)
        half_d = int(rng.uniform(0.5, 2.0) / COARSE_LATERAL_RESOLUTION)
        cv2.rectangle(albedo, (col - half_d, row - half_s), (col + half_d, row + half_s),
                      float(rng.uniform(-0.12, 0.08)), -1)
    tracks = np.zeros(n_d, dtype=np.float32)
    for centre in layout.lane_centres[:, 0]:
        for side in (-0.85, 0.85):
            tracks += np.exp(-((lateral - centre - side) / 0.35)**2).astype(np.float32)
    albedo += tracks[None, :] * rng.uniform(-0.07, 0.04)
    occupancy = np.zeros((n_s, n_d), dtype=np.float32)
    strength = scene.weather.sun_shadows
    if strength > 0:
        sun = rng.uniform(0, 2 * np.pi)
        reach = rng.uniform(0.5, 2.5)
        direction = np.array([np.cos(sun), np.sin(sun)])
        for edge, outward in ((layout.pave_left, 1.0), (layout.pave_right, -1.0)):
            for _ in range(int(rng.poisson(rng.uniform(0.0, 8.0) * length / 100.0))):
                row = int(rng.integers(0, n_s))
                base_d = edge[row] + outward * rng.uniform(0.5, 7.0)
                radius = rng.uniform(1.5, 4.5)
                shift = direction * radius * reach
                centre = (int(
                    (base_d + shift[1] - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION),
                          int(row + shift[0] / road.step))
                axes = (max(1, int(radius / COARSE_LATERAL_RESOLUTION)),
                        max(1, int(radius * (1.0 + 0.5 * reach) / road.step)))
                cv2.ellipse(occupancy, centre, axes, 0.0, 0.0, 360.0, 1.0, -1)
            for _ in range(int(rng.poisson(rng.uniform(0.0, 3.0) * length / 100.0))):
                row = int(rng.integers(0, n_s))
                base_d = edge[row] + outward * rng.uniform(0.3, 2.0)
                tip = direction * rng.uniform(6.0, 16.0)
                start = (int((base_d - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION), row)
                end = (int((base_d + tip[1] - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION),
                       int(row + tip[0] / road.step))
                cv2.line(occupancy, start, end, 1.0, max(1, int(0.25 / COARSE_LATERAL_RESOLUTION)))
        occupancy = cv2.GaussianBlur(occupancy, (0, 0),
                                     0.3 / COARSE_LATERAL_RESOLUTION,
                                     sigmaY=0.3 / road.step)
    shadow = 1.0 - strength * np.clip(occupancy, 0.0, 1.0)
    return np.ascontiguousarray(np.stack([albedo, shadow], axis=-1).astype(np.float32))


def _sky(rng: np.random.Generator, scene: SegmentScene) -> np.ndarray:
    width, height = scene.image_size
    weather = scene.weather
    rows = np.arange(height, dtype=np.float32)
    horizon = scene.intrinsic[1, 2]
    t = np.clip((horizon - rows) / (0.55 * height), 0.0, 1.0)**0.8
    top = np.asarray(weather.sky_top, dtype=np.float32)
    bottom = np.asarray(weather.sky_horizon, dtype=np.float32)
    sky = (bottom[None, :] * (1 - t[:, None]) + top[None, :] * t[:, None])[:, None, :]
    sky = np.repeat(sky, width, axis=1)
    if weather.kind in ('day', 'dusk'):
        # Two octaves of noise, flattened horizontally like stratus/cumulus banks.
        clouds = (_smooth_noise(rng, (height, width),
                                (6, 5)) + 0.5 * _smooth_noise(rng, (height, width), (18, 14)))
        cover = rng.uniform(0.0, 1.0)
        alpha = np.clip((clouds - 1.2 + cover) * 0.9, 0.0, 0.9) * np.sqrt(t)[:, None]
        cloud_colour = 0.45 * bottom + 0.25 * top + np.float32(70.0)
        sky = sky * (1 - alpha[..., None]) + cloud_colour * alpha[..., None]
    return sky.astype(np.float32)


def _hill_profile(rng: np.random.Generator, amplitude: float) -> np.ndarray:
    """Periodic skyline elevation (rad) over HILL_SAMPLES azimuths: hills plus a treeline."""
    azimuth = np.linspace(0.0, 2 * np.pi, HILL_SAMPLES, endpoint=False)
    hills = sum(
        rng.uniform(0.3, 1.0) * (0.5 + 0.5 * np.sin(n * azimuth + rng.uniform(0, 6.3)))
        for n in rng.integers(2, 12, 4))
    hills = hills / np.max(hills)
    treeline = np.convolve(np.concatenate([rng.standard_normal(HILL_SAMPLES)] * 3),
                           np.ones(3) / 3.0,
                           mode='same')[HILL_SAMPLES:2 * HILL_SAMPLES]
    return (amplitude * hills + rng.uniform(0.0, 0.006) * np.abs(treeline)).astype(np.float32)


def segment_assets(scene: SegmentScene) -> Dict[str, np.ndarray]:
    """Build (once) and return the segment's render assets.

    Args:
        scene (SegmentScene): the segment; its ``assets`` dict caches the result.

    Returns:
        dict: ``fine`` (256, 256), ``coarse`` (n_s, n_d, 2), ``sky`` (H, W, 3),
        ``noise`` (H + 16, W + 16, 3) float32 arrays and ``hills`` (HILL_SAMPLES,) the
        elevation angle (rad) of the distant skyline over the full circle of azimuths.
    """
    if 'fine' in scene.assets:
        return scene.assets
    rng = np.random.default_rng(scene.seed_key + (2, ))
    width, height = scene.image_size
    sigma = SENSOR_NOISE[scene.weather.kind]
    scene.assets.update(fine=_fine_texture(rng),
                        coarse=_coarse_raster(rng, scene),
                        sky=_sky(rng, scene),
                        noise=(rng.standard_normal(
                            (height + NOISE_MARGIN, width + NOISE_MARGIN, 3)) * sigma).astype(
                                np.float32),
                        hills=_hill_profile(rng, scene.materials['horizon_hills']))
    return scene.assets
