# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 4c, render assets: a segment's surface textures, cast shadows, sky and sensor noise.

Assets are drawn from the segment's own generator (seed words ``seed_key + (2,)``) and cached on
the :class:`SegmentScene`, so every frame of a segment shares them and the result does not depend
on which worker renders which frame.

* ``fine``: a tileable (256, 256) grain texture addressed by road coordinates (asphalt grain,
  paint wear).
* ``coarse``: a (n_s, n_d, 2) raster over road coordinates: channel 0 albedo variation (patches,
  repairs, tyre tracks), channel 1 the cast-shadow multiplier (trees and poles beside the road).
* ``sky``: (H, W, 3) BGR sky with clouds.
* ``noise``: (H + 16, W + 16, 3) sensor noise, cropped at a random offset per frame.

The distributions of the random draws (repair patches, tyre tracks, tree and pole shadows,
cloud cover, skyline, sensor noise) are fields of :class:`SyntheticSceneConfig` (the "render
assets" group, read from ``scene.config``); the constants below fix the raster layouts that
the shading code addresses.
"""
from typing import Dict

import cv2
import numpy as np

from .scene_config import SyntheticSceneConfig
from .segment_sampling import SegmentScene

FINE_TEXELS_PER_METRE = 40.0
FINE_SIZE = 256
COARSE_LATERAL_RESOLUTION = 0.25
COARSE_LATERAL_RANGE = (-40.0, 40.0)
NOISE_MARGIN = 16
HILL_SAMPLES = 4096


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
    road, layout, materials, cfg = scene.road, scene.layout, scene.materials, scene.config
    n_s = road.size
    lateral = np.arange(COARSE_LATERAL_RANGE[0], COARSE_LATERAL_RANGE[1], COARSE_LATERAL_RESOLUTION)
    n_d = len(lateral)
    length = road.s_end - road.s_start
    blobs = (length / cfg.albedo_blob_size,
             n_d * COARSE_LATERAL_RESOLUTION / cfg.albedo_blob_width)
    details = (length / cfg.albedo_detail_size,
               n_d * COARSE_LATERAL_RESOLUTION / cfg.albedo_detail_width)
    albedo = (_smooth_noise(rng, (n_s, n_d), blobs) * 0.6 +
              _smooth_noise(rng, (n_s, n_d), details) * 0.4)
    albedo *= materials['patch_strength']
    for _ in range(int(rng.poisson(length / cfg.repair_patch_spacing))):
        row = int(rng.integers(0, n_s))
        col = int(rng.integers(0, n_d))
        half_s = int(rng.uniform(*cfg.repair_patch_half_length_range) / road.step)
        half_d = int(rng.uniform(*cfg.repair_patch_half_width_range) / COARSE_LATERAL_RESOLUTION)
        cv2.rectangle(albedo, (col - half_d, row - half_s), (col + half_d, row + half_s),
                      float(rng.uniform(*cfg.repair_patch_albedo_range)), -1)
    tracks = np.zeros(n_d, dtype=np.float32)
    for centre in layout.lane_centres[:, 0]:
        for side in (-cfg.tyre_track_offset, cfg.tyre_track_offset):
            tracks += np.exp(-((lateral - centre - side) / cfg.tyre_track_width)**2).astype(
                np.float32)
    albedo += tracks[None, :] * rng.uniform(*cfg.tyre_track_albedo_range)
    occupancy = np.zeros((n_s, n_d), dtype=np.float32)
    strength = scene.weather.sun_shadows
    if strength > 0:
        sun = rng.uniform(0, 2 * np.pi)  # sun azimuth: any direction
        reach = rng.uniform(*cfg.shadow_reach_range)
        direction = np.array([np.cos(sun), np.sin(sun)])
        for edge, outward in ((layout.pave_left, 1.0), (layout.pave_right, -1.0)):
            for _ in range(int(rng.poisson(rng.uniform(*cfg.tree_density_range) * length / 100.0))):
                row = int(rng.integers(0, n_s))
                base_d = edge[row] + outward * rng.uniform(*cfg.tree_offset_range)
                radius = rng.uniform(*cfg.tree_radius_range)
                shift = direction * radius * reach
                centre = (int(
                    (base_d + shift[1] - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION),
                          int(row + shift[0] / road.step))
                axes = (max(1, int(radius / COARSE_LATERAL_RESOLUTION)),
                        max(1, int(radius * (1.0 + 0.5 * reach) / road.step)))
                cv2.ellipse(occupancy, centre, axes, 0.0, 0.0, 360.0, 1.0, -1)
            for _ in range(int(rng.poisson(rng.uniform(*cfg.pole_density_range) * length / 100.0))):
                row = int(rng.integers(0, n_s))
                base_d = edge[row] + outward * rng.uniform(*cfg.pole_offset_range)
                tip = direction * rng.uniform(*cfg.pole_shadow_length_range)
                start = (int((base_d - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION), row)
                end = (int((base_d + tip[1] - COARSE_LATERAL_RANGE[0]) / COARSE_LATERAL_RESOLUTION),
                       int(row + tip[0] / road.step))
                cv2.line(occupancy, start, end, 1.0,
                         max(1, int(cfg.pole_shadow_width / COARSE_LATERAL_RESOLUTION)))
        occupancy = cv2.GaussianBlur(occupancy, (0, 0),
                                     cfg.shadow_blur / COARSE_LATERAL_RESOLUTION,
                                     sigmaY=cfg.shadow_blur / road.step)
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
        cover = rng.uniform(*scene.config.cloud_cover_range)
        alpha = np.clip((clouds - 1.2 + cover) * 0.9, 0.0, 0.9) * np.sqrt(t)[:, None]
        cloud_colour = 0.45 * bottom + 0.25 * top + np.float32(70.0)
        sky = sky * (1 - alpha[..., None]) + cloud_colour * alpha[..., None]
    return sky.astype(np.float32)


def _hill_profile(rng: np.random.Generator, amplitude: float,
                  cfg: SyntheticSceneConfig) -> np.ndarray:
    """Periodic skyline elevation (rad) over HILL_SAMPLES azimuths: hills plus a treeline."""
    azimuth = np.linspace(0.0, 2 * np.pi, HILL_SAMPLES, endpoint=False)
    hills = sum(  # each component: a random weight, harmonic and phase (any phase)
        rng.uniform(*cfg.hill_weight_range) *
        (0.5 + 0.5 * np.sin(n * azimuth + rng.uniform(0, 6.3)))
        for n in rng.integers(*cfg.hill_harmonic_range, cfg.hill_count))
    hills = hills / np.max(hills)
    treeline = np.convolve(np.concatenate([rng.standard_normal(HILL_SAMPLES)] * 3),
                           np.ones(3) / 3.0,
                           mode='same')[HILL_SAMPLES:2 * HILL_SAMPLES]
    roughness = rng.uniform(*cfg.treeline_amplitude_range)
    return (amplitude * hills + roughness * np.abs(treeline)).astype(np.float32)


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
    sigma = scene.config.sensor_noise[scene.weather.kind]
    scene.assets.update(fine=_fine_texture(rng),
                        coarse=_coarse_raster(rng, scene),
                        sky=_sky(rng, scene),
                        noise=(rng.standard_normal(
                            (height + NOISE_MARGIN, width + NOISE_MARGIN, 3)) * sigma).astype(
                                np.float32),
                        hills=_hill_profile(rng, scene.materials['horizon_hills'], scene.config))
    return scene.assets
