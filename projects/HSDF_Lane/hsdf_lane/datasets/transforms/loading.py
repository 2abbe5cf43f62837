# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LoadLaneImageFromFile``: read the camera image of a lane frame with mmcv / mmengine fileio."""
from typing import Optional

import mmcv
import numpy as np
from mmcv.transforms import BaseTransform
from mmengine.fileio import get

from ...registry import TRANSFORMS


@TRANSFORMS.register_module()
class LoadLaneImageFromFile(BaseTransform):
    """Load ``results['img_path']`` as a BGR uint8 image (mmcv's channel order).

    A missing file raises ``FileNotFoundError`` and an undecodable one ``ValueError``, both
    naming the file and the ``img_path`` field.

    Required keys: ``img_path``. Added keys: ``img`` (H, W, 3) uint8 (float32 with
    ``to_float32``), ``img_shape`` and ``ori_shape`` (H, W).

    Args:
        to_float32 (bool): convert the image to float32. Defaults to False.
        color_type (str): ``mmcv.imfrombytes`` flag. Defaults to ``'color'``.
        imdecode_backend (str): ``mmcv.imfrombytes`` backend. Defaults to ``'cv2'``.
        backend_args (dict, optional): mmengine fileio backend arguments.
    """

    def __init__(self,
                 to_float32: bool = False,
                 color_type: str = 'color',
                 imdecode_backend: str = 'cv2',
                 backend_args: Optional[dict] = None) -> None:
        self.to_float32 = to_float32
        self.color_type = color_type
        self.imdecode_backend = imdecode_backend
        self.backend_args = None if backend_args is None else dict(backend_args)

    def transform(self, results: dict) -> Optional[dict]:
        """Add ``img``, ``img_shape`` and ``ori_shape``."""
        path = results.get('img_path')
        if path is None:
            raise KeyError('LoadLaneImageFromFile needs results["img_path"]')
        try:
            content = get(path, backend_args=self.backend_args)
        except FileNotFoundError:
            raise FileNotFoundError(
                f'{path}: image file (field "img_path") does not exist') from None
        img = mmcv.imfrombytes(content, flag=self.color_type, backend=self.imdecode_backend)
        if img is None or img.size == 0:
            raise ValueError(f'{path}: image file (field "img_path") cannot be decoded')
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        if self.to_float32:
            img = img.astype(np.float32)
        results['img'] = img
        results['img_shape'] = img.shape[:2]
        results['ori_shape'] = img.shape[:2]
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(to_float32={self.to_float32}, '
                f"color_type='{self.color_type}', imdecode_backend='{self.imdecode_backend}', "
                f'backend_args={self.backend_args})')
