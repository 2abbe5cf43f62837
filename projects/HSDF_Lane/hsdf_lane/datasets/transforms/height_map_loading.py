# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LoadLaneHeightMap``: read the dense (2, H, W) height-map GT of a frame."""
import io
from typing import Optional

import numpy as np
from mmcv.transforms import BaseTransform
from mmengine.fileio import get

from ...registry import TRANSFORMS
from ...structures.bev_grid import BEVGrid


@TRANSFORMS.register_module()
class LoadLaneHeightMap(BaseTransform):
    """Load ``results['height_map_path']``: channel 0 height (m), channel 1 valid mask.

    Files: OpenLane ``heightmap_<split>/<segment>/<ts>.npy`` and Apollo ``map/<folder>/<id>.npy``
    (DATA_AND_EVALUATION.md 4), (2, H, W) float64 or float32 on the BEV grid (row 0 farthest,
    column 0 leftmost). The height is cast to float32 and the mask to float32 {0, 1}
    (``channel 1 > 0.5``); heights of masked-out cells are set to 0. A missing file, a file that
    is not an ``.npy`` array, a shape other than (2, H, W) of ``bev_grid`` or a non-finite height
    in a valid cell raise an error naming the file (and the shape).

    Required keys: ``height_map_path``. Added keys: ``gt_height_map`` dict with ``height``
    (1, H, W) float32 and ``mask`` (1, H, W) float32.

    Args:
        bev_grid (dict): BEV grid config; the file must have shape (2, H, W) of this grid.
        backend_args (dict, optional): mmengine fileio backend arguments.
    """

    def __init__(self, bev_grid: dict, backend_args: Optional[dict] = None) -> None:
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        self.backend_args = None if backend_args is None else dict(backend_args)

    def load(self, path: str) -> dict:
        """Read and check one height-map file.

        Args:
            path (str): the ``.npy`` file.

        Returns:
            dict: ``height`` and ``mask``, (1, H, W) float32 each.
        """
        try:
            content = get(path, backend_args=self.backend_args)
        except FileNotFoundError:
            raise FileNotFoundError(f'{path}: height map file (field "height_map_path") does '
                                    'not exist') from None
        try:
            array = np.load(io.BytesIO(content), allow_pickle=False)
        except (ValueError, OSError, EOFError) as err:
            raise ValueError(f'{path}: height map file is not a valid .npy array ({err})') from None
        expected = (2, *self.bev_grid.shape)
        if array.shape != expected:
            raise ValueError(f'{path}: height map has shape {array.shape}, expected {expected}')
        mask = (np.nan_to_num(array[1], nan=0.0) > 0.5).astype(np.float32)
        height = array[0].astype(np.float32)
        if not np.isfinite(height[mask > 0]).all():
            raise ValueError(f'{path}: height map has NaN or inf heights in valid cells')
        height[mask == 0] = 0.0
        return dict(height=height[None], mask=mask[None])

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
                f'backend_args={self.backend_args})')
