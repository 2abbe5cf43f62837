# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Analytic road: centreline with curvature, vertical profile, camber and terrain.

The road lives in a local, right-handed, z-up *world* frame (the synthetic segment's map frame).
Points on and around the road are addressed by curvilinear coordinates ``(s, d)``: ``s`` is the
arc length along the horizontal centreline and ``d`` the signed horizontal offset along the left
normal (left positive). The road surface is the height field

    z(s, d) = Z(s) + bank(s) * d + crown * d**2 + terrain(s, d)

where ``Z`` integrates the grade profile (straight grades joined by parabolic vertical curves, so
crests and dips, plus a small longitudinal unevenness), ``bank`` is the superelevation (lateral
camber), ``crown`` the parabolic cross-fall and ``terrain`` the side slopes that start at the edges
of the modelled corridor. Every table is sampled on one uniform ``s`` grid and linearly
interpolated, so ``road_to_world`` and ``world_to_road`` are exact inverses of each other (to
the Newton tolerance) and everything built on them agrees.
"""
from dataclasses import dataclass
from typing import Tuple

import cv2
import numpy as np


@dataclass
class RoadProfile:
    """Tabulated road description on a uniform ``s`` grid.

    Args:
        s_start (float): arc length of the first table entry (m).
        step (float): spacing of the table (m).
        curvature (np.ndarray): (n,) signed horizontal curvature (1/m, left turns positive).
        grade (np.ndarray): (n,) longitudinal grade dZ/ds.
        unevenness (np.ndarray): (n,) small height offset added to the integrated grade (m).
        bank (np.ndarray): (n,) lateral slope dz/dd at the centreline.
        crown (float): parabolic cross-fall coefficient (1/m), negative for a crowned road.
        corridor_left (np.ndarray): (n,) left edge offset of the modelled corridor (m).
        corridor_right (np.ndarray): (n,) right edge offset of the modelled corridor (m).
        side_slope_left (float): terrain slope beyond the left corridor edge (rise per metre).
        side_slope_right (float): terrain slope beyond the right corridor edge.
        side_rise_limit (float): the terrain rise saturates smoothly at this height (m).
        start_xy (tuple[float, float]): world position of the centreline at ``s_start``.
        start_heading (float): centreline heading at ``s_start`` (rad).
        start_z (float): height of the centreline at ``s_start``.
    """

    s_start: float
    step: float
    curvature: np.ndarray
    grade: np.ndarray
    unevenness: np.ndarray
    bank: np.ndarray
    crown: float
    corridor_left: np.ndarray
    corridor_right: np.ndarray
    side_slope_left: float = 0.0
    side_slope_right: float = 0.0
    side_rise_limit: float = 6.0
    start_xy: Tuple[float, float] = (0.0, 0.0)
    start_heading: float = 0.0
    start_z: float = 0.0


def _cumulative_trapezoid(values: np.ndarray, step: float) -> np.ndarray:
    """Running integral of tabulated ``values`` (n,) with spacing ``step``, starting at 0."""
    out = np.zeros_like(values, dtype=np.float64)
    out[1:] = np.cumsum(0.5 * (values[1:] + values[:-1])) * step
    return out


class RoadModel:
    """The road surface as functions of ``(s, d)`` and of world ``(x, y)``.

    Args:
        profile (RoadProfile): the tabulated description.
    """

    def __init__(self, profile: RoadProfile) -> None:
        tables = [
            profile.curvature, profile.grade, profile.unevenness, profile.bank,
            profile.corridor_left, profile.corridor_right
        ]
        sizes = {np.asarray(t).shape for t in tables}
        if len(sizes) != 1 or len(next(iter(sizes))) != 1 or next(iter(sizes))[0] < 2:
            raise ValueError(f'RoadProfile tables must be 1-D of one length >= 2, got {sizes}')
        if not profile.step > 0:
            raise ValueError(f'RoadProfile.step must be > 0, got {profile.step}')
        self.profile = profile
        self._tables = {}
        self.s_start = float(profile.s_start)
        self.step = float(profile.step)
        self.size = len(profile.curvature)
        self.s_end = self.s_start + self.step * (self.size - 1)
        self.curvature = np.asarray(profile.curvature, dtype=np.float64)
        heading = profile.start_heading + _cumulative_trapezoid(self.curvature, self.step)
        self.tangent_x, self.tangent_y = np.cos(heading), np.sin(heading)
        self.heading = heading
        # Positions integrate the heading exactly per step for a linearly varying heading
        # closely enough (midpoint rule on the chord direction).
        mid = 0.5 * (heading[1:] + heading[:-1])
        self.centre_x = profile.start_xy[0] + np.concatenate([[0.0],
                                                              np.cumsum(np.cos(mid) * self.step)])
        self.centre_y = profile.start_xy[1] + np.concatenate([[0.0],
                                                              np.cumsum(np.sin(mid) * self.step)])
        self.grade = np.asarray(profile.grade, dtype=np.float64)
        self.centre_z = (profile.start_z + _cumulative_trapezoid(self.grade, self.step) +
                         np.asarray(profile.unevenness, dtype=np.float64))
        self.centre_slope = np.gradient(self.centre_z, self.step)
        self.bank = np.asarray(profile.bank, dtype=np.float64)
        self.crown = float(profile.crown)
        self.corridor_left = np.asarray(profile.corridor_left, dtype=np.float64)
        self.corridor_right = np.asarray(profile.corridor_right, dtype=np.float64)

    # ------------------------------------------------------------------ tables
    def table_index(self, s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Integer index and fraction of ``s`` (any shape) in the tables, clipped to range.

        float32 input stays float32 (the fast rendering path); anything else is float64.
        """
        s = np.asarray(s)
        if s.dtype != np.float32:
            s = s.astype(np.float64, copy=False)
        position = np.clip((s - self.s_start) * (1.0 / self.step), 0.0, self.size - 1)
        index = position.astype(np.intp)
        return index, position - index

    def lerp(self, table: np.ndarray, index: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """Linear interpolation of a (n,) ``table`` at precomputed ``index``/``frac``.

        The result has the dtype of ``frac``.
        """
        key = (id(table), frac.dtype.char)
        entry = self._tables.get(key)
        if entry is None or entry[0] is not table:
            values = np.asarray(table, dtype=frac.dtype)
            entry = (table, values, np.append(np.diff(values), 0.0).astype(frac.dtype))
            self._tables[key] = entry
        # ndarray.take is several times faster than fancy indexing on large index arrays.
        return entry[1].take(index) + frac * entry[2].take(index)

    def sample(self, table: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Interpolate any (n,) table on the road's ``s`` grid at ``s`` (any shape)."""
        index, frac = self.table_index(s)
        return self.lerp(table, index, frac)

    # ------------------------------------------------------------- geometry
    def centreline(self, s: np.ndarray) -> Tuple[np.ndarray, ...]:
        """Centreline position, unit tangent and curvature at ``s``.

        Returns:
            tuple[np.ndarray, ...]: ``x, y, tangent_x, tangent_y, curvature``, each shaped
            like ``s``.
        """
        index, frac = self.table_index(s)
        tx = self.lerp(self.tangent_x, index, frac)
        ty = self.lerp(self.tangent_y, index, frac)
        norm = np.sqrt(tx * tx + ty * ty)
        return (self.lerp(self.centre_x, index, frac), self.lerp(self.centre_y, index,
                                                                 frac), tx / norm, ty / norm,
                self.lerp(self.curvature, index, frac))

    def surface_height(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Road/terrain height ``z(s, d)`` (world z), broadcast over ``s`` and ``d``."""
        index, frac = self.table_index(s)
        d = np.asarray(d)
        if d.dtype != np.float32:
            d = d.astype(np.float64, copy=False)
        height = (self.lerp(self.centre_z, index, frac) + self.lerp(self.bank, index, frac) * d +
                  self.crown * d * d)
        return height + self.terrain_offset(index, frac, d)

    def surface_slopes(self, s: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Approximate surface slopes ``(dz/ds, dz/dd)`` for shading, shaped like ``s``."""
        index, frac = self.table_index(s)
        slope_s = self.lerp(self.centre_slope, index, frac)
        step = 0.25
        slope_d = (self.lerp(self.bank, index, frac) + 2.0 * self.crown * d +
                   (self.terrain_offset(index, frac, d + step) -
                    self.terrain_offset(index, frac, d - step)) / (2.0 * step))
        return slope_s, slope_d

    def terrain_offset(self, index: np.ndarray, frac: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Side-slope terrain height added beyond the corridor edges (0 inside the corridor)."""
        profile = self.profile
        outside_left = np.maximum(d - self.lerp(self.corridor_left, index, frac), 0.0)
        outside_right = np.maximum(self.lerp(self.corridor_right, index, frac) - d, 0.0)
        offset = (profile.side_slope_left * _soft_ramp(outside_left) +
                  profile.side_slope_right * _soft_ramp(outside_right))
        limit = profile.side_rise_limit
        return limit * np.tanh(offset / limit)

    def in_corridor(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Boolean mask of points inside the modelled corridor and the tabulated ``s`` range."""
        s = np.asarray(s, dtype=np.float64)
        index, frac = self.table_index(s)
        inside = ((d <= self.lerp(self.corridor_left, index, frac)) &
                  (d >= self.lerp(self.corridor_right, index, frac)))
        return inside & (s >= self.s_start) & (s <= self.s_end)

    def road_to_world(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """World points of road coordinates.

        Args:
            s (np.ndarray): (n,) arc lengths.
            d (np.ndarray): (n,) lateral offsets (left positive).

        Returns:
            np.ndarray: (n, 3) world points on the surface.
        """
        s = np.asarray(s, dtype=np.float64)
        d = np.broadcast_to(np.asarray(d, dtype=np.float64), s.shape)
        x, y, tx, ty, _ = self.centreline(s)
        return np.stack([x - d * ty, y + d * tx, self.surface_height(s, d)], axis=-1)

    def world_to_road(self,
                      x: np.ndarray,
                      y: np.ndarray,
                      s_init: np.ndarray,
                      iterations: int = 4,
                      final_offset: bool = True) -> Tuple[np.ndarray, np.ndarray]:
        """Road coordinates of world points by Newton's method on the foot-point condition.

        Args:
            x (np.ndarray): world x, any shape.
            y (np.ndarray): world y, same shape.
            s_init (np.ndarray): initial arc lengths (same shape), e.g. from
                :meth:`coarse_station`.
            iterations (int): Newton steps. Defaults to 4.
            final_offset (bool): recompute ``d`` at the final ``s`` (exact); when False the
                offset of the last step is returned (rendering, error ~ curvature * step**2).
                Defaults to True.

        Returns:
            tuple[np.ndarray, np.ndarray]: ``s`` and ``d`` shaped like ``x``.
        """
        s = np.asarray(s_init, dtype=np.float64)
        for _ in range(iterations):
            cx, cy, tx, ty, kappa = self.centreline(s)
            dx, dy = x - cx, y - cy
            along = dx * tx + dy * ty
            d = dy * tx - dx * ty
            s = s + along / np.maximum(1.0 - kappa * d, 0.25)
        if not final_offset:
            return s, d
        cx, cy, tx, ty, _ = self.centreline(s)
        return s, (y - cy) * tx - (x - cx) * ty

    def coarse_station(self, x: np.ndarray, y: np.ndarray, s_low: float, s_high: float,
                       spacing: float) -> np.ndarray:
        """Arc length of the nearest centreline sample in ``[s_low, s_high]`` (brute force).

        Args:
            x (np.ndarray): world x, any shape.
            y (np.ndarray): world y, same shape.
            s_low (float): first candidate arc length.
            s_high (float): last candidate arc length.
            spacing (float): candidate spacing (m).

        Returns:
            np.ndarray: candidate ``s`` nearest to each point, shaped like ``x``.
        """
        candidates = np.arange(max(s_low, self.s_start), min(s_high, self.s_end), spacing)
        cx, cy, _, _, _ = self.centreline(candidates)
        x = np.asarray(x, dtype=np.float64)
        flat_x, flat_y = x.reshape(-1, 1), np.asarray(y, dtype=np.float64).reshape(-1, 1)
        distance = (flat_x - cx[None])**2 + (flat_y - cy[None])**2
        return candidates[np.argmin(distance, axis=1)].reshape(x.shape)

    def locate(self,
               x: np.ndarray,
               y: np.ndarray,
               s_low: float,
               s_high: float,
               spacing: float = 4.0,
               subsample: int = 1) -> Tuple[np.ndarray, np.ndarray]:
        """Robust world -> road coordinates: coarse nearest sample, then Newton.

        Args:
            x (np.ndarray): world x; 2-D when ``subsample > 1``.
            y (np.ndarray): world y, same shape.
            s_low (float): first candidate arc length.
            s_high (float): last candidate arc length.
            spacing (float): candidate spacing (m). Defaults to 4.
            subsample (int): search the nearest sample only on every n-th point of a smooth
                2-D point grid and interpolate the initial guesses. Defaults to 1.

        Returns:
            tuple[np.ndarray, np.ndarray]: ``s`` and ``d`` shaped like ``x``.
        """
        if subsample > 1:
            coarse = self.coarse_station(x[::subsample, ::subsample], y[::subsample, ::subsample],
                                         s_low, s_high, spacing)
            s_init = cv2.resize(coarse.astype(np.float32), (x.shape[1], x.shape[0]),
                                interpolation=cv2.INTER_LINEAR).astype(x.dtype)
        else:
            s_init = self.coarse_station(x, y, s_low, s_high, spacing)
        return self.world_to_road(x, y, s_init)


def _soft_ramp(distance: np.ndarray, knee: float = 2.0) -> np.ndarray:
    """C1 ramp: quadratic for ``distance < knee``, linear (slope 1) beyond."""
    return np.where(distance < knee, distance * distance / (2.0 * knee), distance - 0.5 * knee)
