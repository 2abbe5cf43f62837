# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Differentiable projection of ground-frame points onto image feature maps.

Used by the dense vertical sampler (features for the HSDF volume) and by the height-guided
cross-attention (reference points), so both read the image at exactly the same place.

Two pixel conventions are supported (``convention``):

* ``'paper'`` (default): pixel ``u`` of the network input (OpenCV convention: pixel ``i`` has its
  centre at ``u = i``) maps to the feature map of stride ``s`` as ``u_f = (u + 0.5) / s - 0.5``.
  The normalised location is ``(u_f + 0.5) / W_f`` in [0, 1], the ``align_corners=False``
  convention of ``F.grid_sample`` and of mmcv's deformable attention.
* ``'official'`` (released checkpoints, docs/frames_and_cameras.md "Pixel conventions"): ``K``
  is scaled by
  ``W_f / W_in`` and ``H_f / H_in`` and the location normalised as ``u / (W_f - 1)``, the
  ``align_corners=True`` convention. It differs from ``'paper'`` by up to half a feature pixel.
"""
import math
from typing import Sequence, Tuple

import torch
from torch import Tensor

CONVENTIONS = ('paper', 'official')


def check_camera(intrinsic: Tensor, ground2cam: Tensor, batch_size: int) -> None:
    """Validate batched camera matrices; raise ValueError naming the bad argument.

    Args:
        intrinsic (Tensor): (B, 3, 3) camera matrices for the network input.
        ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera transforms.
        batch_size (int): expected B.
    """
    for name, value, shape in (('intrinsic', intrinsic, (3, 3)),
                               ('ground2cam', ground2cam, (4, 4))):
        if not isinstance(value, Tensor):
            raise ValueError(f'{name} must be a torch.Tensor, got {type(value).__name__}')
        if value.dim() != 3 or tuple(value.shape[1:]) != shape or value.shape[0] != batch_size:
            raise ValueError(f'{name} must have shape ({batch_size}, {shape[0]}, {shape[1]}), '
                             f'got {tuple(value.shape)}')
        if not bool(torch.isfinite(value).all()):
            raise ValueError(f'{name} contains NaN or inf values')
    det = torch.linalg.det(ground2cam[:, :3, :3].double())
    if bool((det.abs() < 1e-6).any()):
        raise ValueError('ground2cam is not invertible (rotation block has determinant ~0)')
    if bool((intrinsic[:, 0, 0].abs() < 1e-9).any() or (intrinsic[:, 1, 1].abs() < 1e-9).any()):
        raise ValueError('intrinsic has a zero focal length')


def project_to_feature(points: Tensor,
                       intrinsic: Tensor,
                       ground2cam: Tensor,
                       input_size: Sequence[int],
                       feat_size: Sequence[int],
                       convention: str = 'paper',
                       min_depth: float = 1e-3) -> Tuple[Tensor, Tensor, Tensor]:
    """Project ground points to normalised feature-map locations.

    Args:
        points (Tensor): (B, N, 3) or (N, 3) ground-frame points (x right, y forward, z up).
            An unbatched (N, 3) tensor is shared by every sample.
        intrinsic (Tensor): (B, 3, 3) K for the network input image.
        ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.
        input_size (Sequence[int]): (H_in, W_in) of the network input.
        feat_size (Sequence[int]): (H_f, W_f) of the feature map.
        convention (str): ``'paper'`` or ``'official'`` (see the module docstring).
        min_depth (float): depth below which a point counts as behind the camera.

    Returns:
        tuple[Tensor, Tensor, Tensor]:

        - ``loc`` (B, N, 2): (u, v) normalised to [0, 1] over the feature map, float32.
        - ``depth`` (B, N): camera-frame depth in metres.
        - ``valid`` (B, N) bool: in front of the camera and inside the feature map.
    """
    if convention not in CONVENTIONS:
        raise ValueError(f'convention must be one of {CONVENTIONS}, got {convention!r}')
    if points.dim() == 2:
        points = points.unsqueeze(0).expand(intrinsic.shape[0], -1, -1)
    if points.dim() != 3 or points.shape[-1] != 3:
        raise ValueError(f'points must have shape (B, N, 3) or (N, 3), got {tuple(points.shape)}')
    batch_size = points.shape[0]
    check_camera(intrinsic, ground2cam, batch_size)
    in_h, in_w = (float(v) for v in input_size)
    feat_h, feat_w = (float(v) for v in feat_size)
    with torch.autocast(device_type=points.device.type, enabled=False):
        points = points.float()
        rot = ground2cam[:, :3, :3].float()
        trans = ground2cam[:, :3, 3].float()
        cam = torch.einsum('bij,bnj->bni', rot, points) + trans[:, None, :]
        depth = cam[..., 2]
        safe_depth = depth.clamp(min=min_depth)
        pix = torch.einsum('bij,bnj->bni', intrinsic.float(), cam)
        u = pix[..., 0] / safe_depth
        v = pix[..., 1] / safe_depth
        if convention == 'paper':
            # Feature pixel f covers input pixels [f*s - 0.5, (f+1)*s - 0.5]; for non-divisible
            # sizes (600 / 16 = 37.5 -> 38 rows) the stride of the backbone is what matters.
            stride_w, stride_h = _nominal_stride(in_w, feat_w), _nominal_stride(in_h, feat_h)
            loc_u = (u + 0.5) / (stride_w * feat_w)
            loc_v = (v + 0.5) / (stride_h * feat_h)
        else:
            loc_u = u * (feat_w / in_w) / (feat_w - 1)
            loc_v = v * (feat_h / in_h) / (feat_h - 1)
        loc = torch.stack((loc_u, loc_v), dim=-1)
    valid = (depth > min_depth) & (loc >= 0).all(-1) & (loc <= 1).all(-1)
    return loc, depth, valid


def _nominal_stride(in_len: float, feat_len: float) -> float:
    """Backbone stride from input and feature lengths: the power of two nearest the ratio.

    ResNet-style backbones pad, so 600 rows at stride 16 give 38 (not 37.5) feature rows; the
    stride, not the ratio 600 / 38, maps input pixels to feature pixels.
    """
    ratio = in_len / feat_len
    stride = 2.0**round(math.log2(ratio))
    if abs(stride - ratio) / ratio > 0.1:
        return ratio
    return stride
