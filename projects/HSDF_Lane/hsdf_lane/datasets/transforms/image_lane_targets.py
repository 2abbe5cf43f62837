# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``GenerateImageLaneTargets``: 2D lane segmentation / instance maps of the auxiliary head."""
from typing import List, Optional, Sequence, Tuple

import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.camera_frames import check_matrix, check_rigid, project_to_image
from .lane_target_utils import draw_lane_polylines


@TRANSFORMS.register_module()
class GenerateImageLaneTargets(BaseTransform):
    """Project the GT lanes into the image and draw them at the target resolution.

    The visible points (visibility >= ``visibility_threshold``) of every lane are projected with
    the ORIGINAL image's K (``ori_intrinsic``, set by :class:`LaneResize`; ``intrinsic`` when the
    image was not resized) and ``ground2cam``. Points closer than ``min_depth`` to the camera
    plane are dropped. The pixel coordinates are mapped to the ``output_size`` map (pixel-centre
    convention ``(u + 0.5) * s - 0.5``) and each lane is drawn there with ``cv2.polylines``,
    ``thickness`` pixels wide, value = instance id, segments clipped to the map.

    Deviation from the official loader (documented): it draws at full resolution (3 px wide
    at 1920 x 1280) and resizes to 256 x 144 with nearest neighbour, which keeps only every
    ~7.5th column so thin lanes come out broken; drawing at the target resolution gives
    continuous lanes 3 px wide there. Instance ids are contiguous 1..M over the drawn lanes (at
    least two visible points in front of the camera) instead of the JSON index + 1; short lanes
    are drawn, as officially (the BEV length filter does not apply). They are independent of
    the BEV instance ids (separate embedding losses).

    Required keys: ``lanes_3d``, ``lane_visibility``, ``ground2cam`` (4, 4), ``intrinsic``
    (3, 3) (or ``ori_intrinsic``), ``ori_shape`` (or ``img_shape``) of that image.
    Added keys: ``gt_image_targets`` dict with ``seg`` (1, h, w) float32 and ``instance``
    (1, h, w) int64.

    Args:
        output_size (tuple[int, int]): (h, w) of the maps. Defaults to (144, 256).
        thickness (int): line thickness in output pixels. Defaults to 3.
        visibility_threshold (float): visibility of the used points. Defaults to 0.5.
        min_depth (float): minimum camera depth (m) of a projected point. Defaults to 0.1.
    """

    def __init__(self,
                 output_size: Sequence[int] = (144, 256),
                 thickness: int = 3,
                 visibility_threshold: float = 0.5,
                 min_depth: float = 0.1) -> None:
        if len(output_size) != 2 or min(output_size) < 1:
            raise ValueError(f'GenerateImageLaneTargets: output_size must be (h, w) > 0, got '
                             f'{output_size}')
        if int(thickness) != thickness or thickness < 1:
            raise ValueError(f'GenerateImageLaneTargets: thickness must be an integer >= 1, '
                             f'got {thickness}')
        self.output_size = (int(output_size[0]), int(output_size[1]))
        self.thickness = int(thickness)
        self.visibility_threshold = float(visibility_threshold)
        self.min_depth = float(min_depth)

    def project_lanes(self, lanes: List[np.ndarray], visibility: List[np.ndarray],
                      intrinsic: np.ndarray, ground2cam: np.ndarray,
                      image_shape: Tuple[int, int]) -> List[np.ndarray]:
        """Visible lane points in output-map pixel coordinates.

        Args:
            lanes (list[np.ndarray]): (n_i, 3) ground-frame points.
            visibility (list[np.ndarray]): (n_i,) visibilities.
            intrinsic (np.ndarray): (3, 3) K of the image of ``image_shape``.
            ground2cam (np.ndarray): (4, 4) ground -> OpenCV camera.
            image_shape (tuple[int, int]): (H, W) of that image.

        Returns:
            list[np.ndarray]: (k_i, 2) float64 (x, y) per lane with k_i >= 2 (lanes with fewer
            usable points are left out).
        """
        scale_y = self.output_size[0] / float(image_shape[0])
        scale_x = self.output_size[1] / float(image_shape[1])
        usable = []
        for points, vis in zip(lanes, visibility):
            points = np.asarray(points, np.float64).reshape(-1, 3)
            points = points[(np.asarray(vis).reshape(-1) >= self.visibility_threshold)
                            & np.isfinite(points).all(1)]
            if len(points) >= 2:
                usable.append(points)
        if not usable:
            return []
        uv, depth = project_to_image(np.concatenate(usable), intrinsic, ground2cam)
        splits = np.cumsum([len(points) for points in usable])[:-1]
        polylines = []
        for lane_uv, lane_depth in zip(np.split(uv, splits), np.split(depth, splits)):
            lane_uv = lane_uv[lane_depth > self.min_depth]
            if len(lane_uv) >= 2:
                polylines.append(
                    np.stack([(lane_uv[:, 0] + 0.5) * scale_x - 0.5,
                              (lane_uv[:, 1] + 0.5) * scale_y - 0.5],
                             axis=1))
        return polylines

    def generate(self, lanes: List[np.ndarray], visibility: List[np.ndarray], intrinsic: np.ndarray,
                 ground2cam: np.ndarray, image_shape: Tuple[int, int]) -> dict:
        """Targets of one frame (arguments as :meth:`project_lanes`).

        Returns:
            dict: ``seg`` (1, h, w) float32 and ``instance`` (1, h, w) int64.
        """
        intrinsic = check_matrix(intrinsic, (3, 3), 'intrinsic')
        ground2cam = check_rigid(ground2cam, 'ground2cam')
        polylines = self.project_lanes(lanes, visibility, intrinsic, ground2cam, image_shape)
        if len(polylines) >= np.iinfo(np.uint16).max:
            raise ValueError(f'GenerateImageLaneTargets: too many lanes ({len(polylines)})')
        canvas = np.zeros(self.output_size, np.uint16)
        draw_lane_polylines(canvas, polylines, range(1, len(polylines) + 1), self.thickness)
        instance = canvas.astype(np.int64)[None]
        return dict(seg=(instance > 0).astype(np.float32), instance=instance)

    def transform(self, results: dict) -> Optional[dict]:
        """Add ``gt_image_targets`` to ``results``."""
        for key in ('lanes_3d', 'lane_visibility', 'ground2cam'):
            if key not in results:
                raise KeyError(f'GenerateImageLaneTargets needs results["{key}"]')
        intrinsic = results.get('ori_intrinsic', results.get('intrinsic'))
        image_shape = results.get('ori_shape', results.get('img_shape'))
        if intrinsic is None or image_shape is None:
            raise KeyError('GenerateImageLaneTargets needs results["intrinsic"] and '
                           'results["ori_shape"] (from LoadLaneImageFromFile)')
        results['gt_image_targets'] = self.generate(results['lanes_3d'], results['lane_visibility'],
                                                    intrinsic, results['ground2cam'],
                                                    image_shape[:2])
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(output_size={self.output_size}, '
                f'thickness={self.thickness}, visibility_threshold={self.visibility_threshold}, '
                f'min_depth={self.min_depth})')
