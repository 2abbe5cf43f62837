# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneRandomFlip``: horizontal flip of image, lanes, labels, height map and camera."""
from typing import Dict, Optional, Sequence

import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.bev_grid import BEVGrid
from ...structures.camera_frames import check_matrix, check_rigid
from .geometric_aug_utils import check_placement, image_shape, update_intrinsics

#: OpenLane category ids that swap under a left-right mirror (docs/data_preparation.md,
#: "OpenLane"): white ldash-rsolid <-> lsolid-rdash, the yellow pair, and the curbs.
MIRRORED_LINE_CATEGORIES = ((5, 6), (11, 12))
MIRRORED_CURB_CATEGORIES = (20, 21)
#: Mirror of the ground frame (x right) and of the OpenCV camera frame (x right): x -> -x.
MIRROR_X = np.diag([-1.0, 1.0, 1.0, 1.0])
#: Mirror of the vehicle and Waymo camera frames (y left): y -> -y.
MIRROR_Y = np.diag([1.0, -1.0, 1.0, 1.0])


@TRANSFORMS.register_module()
class LaneRandomFlip(BaseTransform):
    """Mirror a frame left-right with probability ``prob``: the result is again a valid frame.

    * **Image**: ``img[:, ::-1]``, pixel ``u`` -> ``W - 1 - u`` (OpenCV centres).
    * **Lanes** (ground frame, x right): ``x -> -x``; point order and visibility are kept.
    * **Labels**: ids that encode a side swap, ``5 <-> 6`` (white ldash-rsolid / lsolid-rdash)
      and ``11 <-> 12`` (yellow); the curbs ``20 <-> 21`` unless ``merge_curb_categories``
      (the datasets' default: 20 then means "curb" on either side and stays 20; a 21 in the
      input is an error, because the dataset did not merge).
    * **Height map** (``gt_height_map`` ``height`` and ``mask``, (1, H, W), column 0 leftmost):
      columns reversed. This is the mirror ``x -> -x`` only on a grid whose lateral range is
      symmetric about 0 (``bev_grid``; the paper's (-12, 12) m): any other grid is refused.
    * **Camera**: with ``F = diag(-1, 1, 1, 1)`` (x -> -x in both the ground and the OpenCV
      camera frame), ``ground2cam' = F @ ground2cam @ F``, a proper rigid transform again (two
      reflections; its rotation's determinant is checked to be +1), and
      ``K' = A @ K @ diag(-1, 1, 1)`` with ``A`` the image flip: ``fx, fy, cy`` kept, the skew
      negated, ``cx' = W - 1 - cx``. A ground point the old camera sees at ``u`` is seen by the
      new camera, mirrored, at ``W - 1 - u``. ``ori_intrinsic`` (after :class:`LaneResize`)
      gets ``cx' = W_ori - 1 - cx`` of its own image width; the OpenLane ``extrinsic`` (Waymo
      camera -> vehicle, y left in both) becomes ``diag(1, -1, 1, 1) @ E @ diag(1, -1, 1, 1)``,
      so ``openlane_ground2cam(E')`` equals the new ``ground2cam``.

    Flipping twice gives the input back exactly. Place it after :class:`LoadLaneHeightMap`
    and before the target generators (checked); before or after :class:`LaneResize`.

    Required keys: ``img`` (H, W[, C]), ``intrinsic`` (3, 3), ``ground2cam`` (4, 4).
    Modified keys (when present): ``img``, ``intrinsic``, ``ori_intrinsic``, ``ground2cam``,
    ``extrinsic``, ``lanes_3d``, ``lane_labels``, ``gt_height_map``.
    Added keys: ``flip`` (bool), ``flip_direction`` (``'horizontal'`` or None).

    Args:
        bev_grid (dict): the BEV grid of ``gt_height_map`` (``BEVGrid.from_cfg``).
        prob (float): flip probability. Defaults to 0.5.
        merge_curb_categories (bool): the dataset's setting of the same name. Defaults to True.
    """

    def __init__(self,
                 bev_grid: dict,
                 prob: float = 0.5,
                 merge_curb_categories: bool = True) -> None:
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f'LaneRandomFlip: prob must be in [0, 1], got {prob}')
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        low, high = self.bev_grid.lateral_range
        if abs(low + high) > 1e-9:
            raise ValueError(f'LaneRandomFlip: bev_grid lateral_range {self.bev_grid.lateral_range}'
                             ' is not symmetric about x = 0, so reversing the height-map columns'
                             ' would not mirror it; use a grid with lateral_range (-a, a)')
        self.prob = float(prob)
        self.merge_curb_categories = bool(merge_curb_categories)
        pairs = list(MIRRORED_LINE_CATEGORIES)
        if not self.merge_curb_categories:
            pairs.append(MIRRORED_CURB_CATEGORIES)
        self.label_swaps: Dict[int, int] = {}
        for left, right in pairs:
            self.label_swaps[left], self.label_swaps[right] = right, left

    def flip_labels(self, labels: Sequence[int]) -> np.ndarray:
        """Swapped category ids.

        Args:
            labels (Sequence[int]): (N,) category ids.

        Returns:
            np.ndarray: (N,) int64.
        """
        labels = np.asarray(labels, np.int64).reshape(-1)
        if self.merge_curb_categories and np.any(labels == MIRRORED_CURB_CATEGORIES[1]):
            raise ValueError('LaneRandomFlip: results["lane_labels"] holds 21 (right-curbside) '
                             'but merge_curb_categories=True assumes the dataset merged it into '
                             '20; set merge_curb_categories=False as in the dataset')
        flipped = labels.copy()
        for source, target in self.label_swaps.items():
            flipped[labels == source] = target
        return flipped

    def flip_height_map(self, height_map: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
        """Reverse the columns of every (1, H, W) map of ``gt_height_map``."""
        flipped = {}
        for key, value in height_map.items():
            value = np.asarray(value)
            if value.ndim < 2 or value.shape[-2:] != self.bev_grid.shape:
                raise ValueError(f'LaneRandomFlip: results["gt_height_map"]["{key}"] has shape '
                                 f'{value.shape}, expected (..., {self.bev_grid.num_rows}, '
                                 f'{self.bev_grid.num_cols}) of bev_grid')
            flipped[key] = np.ascontiguousarray(value[..., ::-1])
        return flipped

    @staticmethod
    def flip_camera(ground2cam: np.ndarray) -> np.ndarray:
        """``F @ ground2cam @ F`` with ``F = diag(-1, 1, 1, 1)``; (4, 4) float64."""
        ground2cam = check_rigid(ground2cam, 'results["ground2cam"]')
        flipped = MIRROR_X @ ground2cam @ MIRROR_X
        det = float(np.linalg.det(flipped[:3, :3]))
        if abs(det - 1.0) > 1e-6:
            raise ValueError(f'LaneRandomFlip: results["ground2cam"] rotation has determinant '
                             f'{det:g} after the flip, expected +1 (not a rotation?)')
        return flipped

    def apply(self, results: dict) -> dict:
        """Flip ``results`` (always; :meth:`transform` draws whether to)."""
        check_placement(results, type(self).__name__, ('img', 'intrinsic', 'ground2cam'))
        if results.get('height_map_path') is not None and 'gt_height_map' not in results:
            raise RuntimeError('LaneRandomFlip must come after LoadLaneHeightMap: the frame has '
                               'a height_map_path but no gt_height_map yet, which would be '
                               'loaded unflipped')
        _, width = image_shape(results, type(self).__name__)
        flip_map = np.array([[-1., 0., width - 1.], [0., 1., 0.], [0., 0., 1.]])
        results['img'] = np.ascontiguousarray(results['img'][:, ::-1])
        update_intrinsics(results, flip_map, mirror_x=True)
        results['ground2cam'] = self.flip_camera(results['ground2cam'])
        if results.get('extrinsic') is not None:
            extrinsic = check_matrix(results['extrinsic'], (4, 4), 'results["extrinsic"]')
            results['extrinsic'] = MIRROR_Y @ extrinsic @ MIRROR_Y
        if 'lanes_3d' in results:
            lanes = []
            for points in results['lanes_3d']:
                points = np.array(points, copy=True)
                points[..., 0] = -points[..., 0]
                lanes.append(points)
            results['lanes_3d'] = lanes
        if 'lane_labels' in results:
            results['lane_labels'] = self.flip_labels(results['lane_labels'])
        if 'gt_height_map' in results:
            results['gt_height_map'] = self.flip_height_map(results['gt_height_map'])
        return results

    def transform(self, results: dict) -> Optional[dict]:
        """Flip with probability ``prob``; sets ``flip`` and ``flip_direction``."""
        flip = bool(np.random.rand() < self.prob)
        if flip:
            results = self.apply(results)
        results['flip'] = flip
        results['flip_direction'] = 'horizontal' if flip else None
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(bev_grid={self.bev_grid.to_cfg()}, prob={self.prob}, '
                f'merge_curb_categories={self.merge_curb_categories})')
