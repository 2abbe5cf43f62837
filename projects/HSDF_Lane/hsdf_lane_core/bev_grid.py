# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The BEV grid: the one definition of the bird's-eye-view raster every module shares.

Conventions (the OpenLane/HeightLane grid, docs/frames_and_cameras.md "The BEV grid"):

* Metric frame of the grid is the *ground frame* used by the OpenLane evaluation: ``x`` right,
  ``y`` forward, ``z`` up, origin on the ground plane straight below the camera.
* Row ``i`` runs along the forward axis, **row 0 is the farthest**: the centre of row ``i`` is at
  ``y = y_max - (i + 0.5) * resolution`` (forward).
* Column ``j`` runs along the lateral axis, **column 0 is the leftmost**: the centre of column
  ``j`` is at ``x = x_min + (j + 0.5) * resolution`` (right-positive), i.e. ``left = -x``.

With the paper's ranges (forward 3..103 m, lateral -12..12 m, 0.5 m) the grid is 200 x 48,
row 0 is centred at 102.75 m and row 199 at 3.25 m, column 0 at x = -11.75 m (11.75 m left).

It lives in the torch-free core so that the synthetic generator can use it
without torch; :mod:`projects.HSDF_Lane.hsdf_lane.structures.bev_grid` re-exports it for the
plugin. The grid is a plain value object (not registered): configs describe it once as
``bev_grid = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)`` and every
module builds it from that dict with :meth:`BEVGrid.from_cfg`.
"""
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Tuple, Union

import numpy as np

if TYPE_CHECKING:  # the conversions also take torch tensors; the module does not import torch
    import torch

ArrayLike = Union[np.ndarray, 'torch.Tensor']


@dataclass(frozen=True)
class BEVGrid:
    """Regular BEV raster over a forward x lateral window of the ground frame.

    Args:
        forward_range (tuple[float, float]): (min, max) forward distance in metres covered by the
            rows (ground-frame ``y``). Defaults to (3.0, 103.0).
        lateral_range (tuple[float, float]): (min, max) lateral coordinate in metres covered by
            the columns, right-positive (ground-frame ``x``). Defaults to (-12.0, 12.0).
        resolution (float): cell size in metres, the same along both axes. Defaults to 0.5.
    """

    forward_range: Tuple[float, float] = (3.0, 103.0)
    lateral_range: Tuple[float, float] = (-12.0, 12.0)
    resolution: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, 'forward_range', tuple(float(v) for v in self.forward_range))
        object.__setattr__(self, 'lateral_range', tuple(float(v) for v in self.lateral_range))
        object.__setattr__(self, 'resolution', float(self.resolution))
        for name in ('forward_range', 'lateral_range'):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise ValueError(f'BEVGrid.{name} must be a finite (min, max) with max > min, '
                                 f'got {getattr(self, name)}')
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f'BEVGrid.resolution must be > 0, got {self.resolution}')
        for name, (lo, hi) in (('forward_range', self.forward_range),
                               ('lateral_range', self.lateral_range)):
            cells = (hi - lo) / self.resolution
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(f'BEVGrid.{name} {(lo, hi)} is not a whole number of '
                                 f'{self.resolution} m cells')

    @classmethod
    def from_cfg(cls, cfg: Union['BEVGrid', Mapping]) -> 'BEVGrid':
        """Build a grid from a config dict (or pass an existing grid through)."""
        if isinstance(cfg, BEVGrid):
            return cfg
        if not isinstance(cfg, Mapping):
            raise TypeError(f'bev_grid must be a dict or BEVGrid, got {type(cfg).__name__}')
        unknown = set(cfg) - {'forward_range', 'lateral_range', 'resolution'}
        if unknown:
            raise ValueError(f'bev_grid has unknown keys {sorted(unknown)}; expected '
                             'forward_range, lateral_range, resolution')
        return cls(**dict(cfg))

    # ------------------------------------------------------------------ sizes
    @property
    def num_rows(self) -> int:
        """Number of rows H (forward axis)."""
        return int(round((self.forward_range[1] - self.forward_range[0]) / self.resolution))

    @property
    def num_cols(self) -> int:
        """Number of columns W (lateral axis)."""
        return int(round((self.lateral_range[1] - self.lateral_range[0]) / self.resolution))

    @property
    def shape(self) -> Tuple[int, int]:
        """(H, W) of the raster."""
        return self.num_rows, self.num_cols

    # ------------------------------------------------------------ cell centres
    def row_centers(self) -> np.ndarray:
        """Forward distance of each row centre, shape (H,), decreasing (row 0 farthest)."""
        rows = np.arange(self.num_rows, dtype=np.float64)
        return self.forward_range[1] - (rows + 0.5) * self.resolution

    def col_centers(self) -> np.ndarray:
        """Right-positive lateral coordinate of each column centre, shape (W,), increasing."""
        cols = np.arange(self.num_cols, dtype=np.float64)
        return self.lateral_range[0] + (cols + 0.5) * self.resolution

    def cell_centers(self) -> Tuple[np.ndarray, np.ndarray]:
        """Ground-frame (x, y) of every cell centre.

        Returns:
            tuple[np.ndarray, np.ndarray]: ``x`` (right) and ``y`` (forward), each (H, W) float64.
        """
        y, x = np.meshgrid(self.row_centers(), self.col_centers(), indexing='ij')
        return x, y

    # ------------------------------------------------------------ conversions
    def ground_to_grid(self, x: ArrayLike, y: ArrayLike) -> Tuple[ArrayLike, ArrayLike]:
        """Ground-frame metric (x right, y forward) -> continuous (row, col).

        The continuous coordinate of a cell's top-left corner is its integer index, so the
        centre of cell (i, j) is at (i + 0.5, j + 0.5) and ``floor`` gives the cell index.
        Works on NumPy arrays and torch tensors of any shape.
        """
        row = (self.forward_range[1] - y) / self.resolution
        col = (x - self.lateral_range[0]) / self.resolution
        return row, col

    def grid_to_ground(self, row: ArrayLike, col: ArrayLike) -> Tuple[ArrayLike, ArrayLike]:
        """Continuous (row, col) -> ground-frame metric (x right, y forward).

        Inverse of :meth:`ground_to_grid`; pass ``index + 0.5`` to get cell centres.
        """
        y = self.forward_range[1] - row * self.resolution
        x = self.lateral_range[0] + col * self.resolution
        return x, y

    def contains(self, x: ArrayLike, y: ArrayLike) -> ArrayLike:
        """Boolean mask of ground points inside the grid window (half-open on the max side)."""
        return ((y > self.forward_range[0]) & (y <= self.forward_range[1]) &
                (x >= self.lateral_range[0]) & (x < self.lateral_range[1]))

    def to_cfg(self) -> dict:
        """The config dict that rebuilds this grid."""
        return dict(forward_range=self.forward_range, lateral_range=self.lateral_range,
                    resolution=self.resolution)
