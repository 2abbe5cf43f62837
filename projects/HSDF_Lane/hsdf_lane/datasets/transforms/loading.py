# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LoadLaneImageFromFile``: read the camera image of a lane frame with mmcv / mmengine fileio."""
from typing import Optional

import cv2
import mmcv
import numpy as np
from mmcv.transforms import BaseTransform
from mmengine.fileio import get

from ...registry import TRANSFORMS
from ..lane_parsing import LaneDataError, LaneFileMissingError

#: JPEG start-of-image and end-of-image markers.
JPEG_SOI, JPEG_EOI = b'\xff\xd8', b'\xff\xd9'
#: Bytes at the end of a JPEG searched for the end-of-image marker (writers may pad after it).
JPEG_TAIL_BYTES = 1024


def read_frame_file(path: str, field: str, what: str, backend_args: Optional[dict]) -> bytes:
    """Bytes of a file a frame names, or a :class:`LaneDataError` naming file and field.

    Args:
        path (str): file path (any mmengine fileio backend).
        field (str): the results key holding ``path``, e.g. ``'img_path'``.
        what (str): what the file is, for the message, e.g. ``'image file'``.
        backend_args (dict, optional): mmengine fileio backend arguments.

    Returns:
        bytes: the non-empty content.
    """
    try:
        content = get(path, backend_args=backend_args)
    except FileNotFoundError:
        raise LaneFileMissingError(f'{path}: {what} (field "{field}") does not exist') from None
    except OSError as err:
        raise LaneDataError(f'{path}: {what} (field "{field}") cannot be read ({err})') from None
    if len(content) == 0:
        raise LaneDataError(f'{path}: {what} (field "{field}") is empty (0 bytes)')
    return content


@TRANSFORMS.register_module()
class LoadLaneImageFromFile(BaseTransform):
    """Load ``results['img_path']`` as a BGR uint8 image (mmcv's channel order).

    Every fault raises :class:`LaneDataError` naming the file and the ``img_path`` field
    (docs/robustness.md): a missing file (:class:`LaneFileMissingError`, also a
    ``FileNotFoundError``), an unreadable or empty (0-byte) file, content that does not decode,
    and a JPEG without its end-of-image marker (a truncated file, which OpenCV would otherwise
    decode into a partly grey image with only a warning on stderr).

    Required keys: ``img_path``. Added keys: ``img`` (H, W, 3) uint8 (float32 with
    ``to_float32``), ``img_shape`` and ``ori_shape`` (H, W).

    Args:
        to_float32 (bool): convert the image to float32. Defaults to False.
        color_type (str): ``mmcv.imfrombytes`` flag. Defaults to ``'color'``.
        imdecode_backend (str): ``mmcv.imfrombytes`` backend. Defaults to ``'cv2'``.
        check_jpeg_end (bool): reject JPEG data without an end-of-image marker in its last
            kilobyte. Defaults to True.
        backend_args (dict, optional): mmengine fileio backend arguments.
    """

    def __init__(self,
                 to_float32: bool = False,
                 color_type: str = 'color',
                 imdecode_backend: str = 'cv2',
                 check_jpeg_end: bool = True,
                 backend_args: Optional[dict] = None) -> None:
        self.to_float32 = to_float32
        self.color_type = color_type
        self.imdecode_backend = imdecode_backend
        self.check_jpeg_end = check_jpeg_end
        self.backend_args = None if backend_args is None else dict(backend_args)

    def decode(self, content: bytes, path: str) -> np.ndarray:
        """Decode image bytes; :class:`LaneDataError` naming ``path`` when they are invalid.

        Returns:
            np.ndarray: (H, W, 3) or (H, W) image.
        """
        if (self.check_jpeg_end and content[:2] == JPEG_SOI
                and JPEG_EOI not in content[-JPEG_TAIL_BYTES:]):
            raise LaneDataError(f'{path}: image file (field "img_path") is a truncated JPEG '
                                '(no end-of-image marker)')
        try:
            img = mmcv.imfrombytes(content, flag=self.color_type, backend=self.imdecode_backend)
        except (cv2.error, ValueError, OSError, SyntaxError) as err:
            raise LaneDataError(f'{path}: image file (field "img_path") cannot be decoded '
                                f'({str(err).strip().splitlines()[-1]})') from None
        if img is None or img.size == 0:
            raise LaneDataError(f'{path}: image file (field "img_path") cannot be decoded')
        return img

    def transform(self, results: dict) -> Optional[dict]:
        """Add ``img``, ``img_shape`` and ``ori_shape``."""
        path = results.get('img_path')
        if path is None:
            raise KeyError('LoadLaneImageFromFile needs results["img_path"]')
        img = self.decode(read_frame_file(path, 'img_path', 'image file', self.backend_args),
                          path)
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
                f'check_jpeg_end={self.check_jpeg_end}, backend_args={self.backend_args})')
