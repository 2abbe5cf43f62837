# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LoadLaneHeightMap``: read the dense (2, H, W) height-map GT of a frame."""
import io
from typing import Optional

import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.bev_grid import BEVGrid
from ..lane_parsing import LaneDataError
from .loading import read_frame_file


@TRANSFORMS.register_module()
class LoadLaneHeightMap(BaseTransform):
    """Load ``results['height_map_path']``: channel 0 height (m), channel 1 valid mask.

    Files: OpenLane ``heightmap_<split>/<segment>/<ts>.npy`` and Apollo ``map/<folder>/<id>.npy``,
    (2, H, W) float64 or float32 on the BEV grid (row 0 farthest,
    column 0 leftmost). The height is cast to float32 and the mask to float32 {0, 1}
    (the file's channel 1 must hold only 0 and 1); heights of masked-out cells are set to 0.
    Every fault raises :class:`LaneDataError` naming the file (docs/robustness.md): a missing
    file (:class:`LaneFileMissingError`, also a ``FileNotFoundError``), an unreadable, empty or
    truncated file, content that is not an ``.npy`` array, a non-numeric dtype, a shape other
    than (2, H, W) of ``file_bev_grid``, a mask value other than 0 or 1 (NaN included) and a
    NaN or inf height in a valid cell.

    Files on a finer grid than the model's (``file_bev_grid``, e.g. the released 0.5 m maps
    for a 1.0 m model) are block-averaged: each model cell takes the mean height of the valid
    file cells inside it and is valid when at least half of them are. Both grids must cover the
    same window, the model resolution being an integer multiple of the file resolution.

    Required keys: ``height_map_path``. Added keys: ``gt_height_map`` dict with ``height``
    (1, H, W) float32 and ``mask`` (1, H, W) float32 on ``bev_grid``.

    Args:
        bev_grid (dict): BEV grid config of the model and the targets.
        file_bev_grid (dict, optional): grid of the files; defaults to ``bev_grid``.
        backend_args (dict, optional): mmengine fileio backend arguments.
    """

    def __init__(self, bev_grid: dict, file_bev_grid: Optional[dict] = None,
                 backend_args: Optional[dict] = None) -> None:
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        self.file_bev_grid = (self.bev_grid if file_bev_grid is None else
                              BEVGrid.from_cfg(file_bev_grid))
        self.block = self._block_size(self.file_bev_grid, self.bev_grid)
        self.backend_args = None if backend_args is None else dict(backend_args)

    @staticmethod
    def _block_size(file_grid: BEVGrid, grid: BEVGrid) -> int:
        """Cells of the file grid per model cell along each axis (1 when they are equal)."""
        ratio = grid.resolution / file_grid.resolution
        block = int(round(ratio))
        if (abs(ratio - block) > 1e-6 or block < 1
                or file_grid.forward_range != grid.forward_range
                or file_grid.lateral_range != grid.lateral_range):
            raise ValueError(f'LoadLaneHeightMap: bev_grid {grid.to_cfg()} must cover the '
                             f'window of file_bev_grid {file_grid.to_cfg()} with a resolution '
                             'that is an integer multiple of it')
        return block

    def load(self, path: str) -> dict:
        """Read and check one height-map file.

        Args:
            path (str): the ``.npy`` file.

        Returns:
            dict: ``height`` and ``mask``, (1, H, W) float32 each.
        """
        content = read_frame_file(path, 'height_map_path', 'height map file', self.backend_args)
        try:
            array = np.load(io.BytesIO(content), allow_pickle=False)
        except (ValueError, OSError, EOFError) as err:
            raise LaneDataError(f'{path}: height map file (field "height_map_path") is not a '
                                f'valid .npy array ({err})') from None
        expected = (2, *self.file_bev_grid.shape)
        if array.shape != expected:
            raise LaneDataError(f'{path}: height map has shape {array.shape}, expected '
                                f'{expected}')
        if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)
                or array.dtype == np.bool_):
            raise LaneDataError(f'{path}: height map has dtype {array.dtype}, expected a '
                                'numeric array')
        mask = self._check_mask(array[1], path)
        height = array[0].astype(np.float32)
        if not np.isfinite(height[mask > 0]).all():
            bad = int((~np.isfinite(height[mask > 0])).sum())
            raise LaneDataError(f'{path}: height map has NaN or inf heights in valid cells '
                                f'(channel 0, {bad} cells where the channel-1 mask is 1)')
        height[mask == 0] = 0.0
        if self.block > 1:
            height, mask = self._block_average(height, mask)
        return dict(height=height[None], mask=mask[None])

    @staticmethod
    def _check_mask(channel: np.ndarray, path: str) -> np.ndarray:
        """Channel 1 as a float32 {0, 1} mask; :class:`LaneDataError` for any other value."""
        mask = channel.astype(np.float32)
        if not np.isfinite(mask).all():
            bad = int((~np.isfinite(mask)).sum())
            raise LaneDataError(f'{path}: height map valid mask (channel 1) has {bad} NaN or '
                                'inf values, expected 0 or 1')
        outside = (mask != 0) & (mask != 1)
        if outside.any():
            raise LaneDataError(f'{path}: height map valid mask (channel 1) has {int(outside.sum())}'
                                f' values outside {{0, 1}} (e.g. {mask[outside][0]:g})')
        return mask

    def _block_average(self, height: np.ndarray, mask: np.ndarray):
        """(H_f, W_f) file maps -> (H, W) model maps by masked block means."""
        rows, cols = self.bev_grid.shape
        shape = (rows, self.block, cols, self.block)
        valid = mask.reshape(shape).sum((1, 3))
        total = height.reshape(shape).sum((1, 3))
        coarse = np.where(valid > 0, total / np.maximum(valid, 1), 0.0).astype(np.float32)
        coarse_mask = (valid >= 0.5 * self.block * self.block).astype(np.float32)
        coarse[coarse_mask == 0] = 0.0
        return coarse, coarse_mask

    def transform(self, results: dict) -> Optional[dict]:
        """Add ``gt_height_map``."""
        path = results.get('height_map_path')
        if path is None:
            raise KeyError('LoadLaneHeightMap needs results["height_map_path"] (the dataset was '
                           'built with with_height_map=False?)')
        results['gt_height_map'] = self.load(path)
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(bev_grid={self.bev_grid.to_cfg()}, '
                f'file_bev_grid={self.file_bev_grid.to_cfg()}, '
                f'backend_args={self.backend_args})')
