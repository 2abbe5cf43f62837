# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""A small per-camera cache for geometry that depends only on the camera (docs/deployment.md).

The inference path of the view transform projects its fixed 3D sample grid into the image for
every frame; with a fixed camera (a deployed car, a benchmark) the projection, the in-image
test and the bilinear taps are the same for every frame. :class:`CameraCache` keeps them keyed
by the *values* of the camera tensors (and any extra hashable key parts such as the feature
size and the device), so a changed camera simply misses the cache; the least recently used
entry is dropped beyond ``max_entries``. It is bypassed while tracing (ONNX export, TorchScript)
and when disabled.
"""
from collections import OrderedDict
from typing import Callable, Hashable, Tuple

import torch
from torch import Tensor


def camera_key(intrinsic: Tensor, ground2cam: Tensor, *extra: Hashable) -> Tuple:
    """A hashable key from the camera values (exact float64 bytes) and ``extra``.

    Args:
        intrinsic (Tensor): (3, 3) or (1, 3, 3) K.
        ground2cam (Tensor): (4, 4) or (1, 4, 4) ground -> camera transform.
        *extra (Hashable): further key parts (feature size, device, dtype, ...).

    Returns:
        tuple: the key.
    """
    values = [t.detach().to('cpu', torch.float64).contiguous().numpy().tobytes()
              for t in (intrinsic, ground2cam)]
    return (*values, *extra)


class CameraCache:
    """Least-recently-used cache of camera-dependent geometry.

    Args:
        max_entries (int): how many distinct cameras to keep. Defaults to 8.
    """

    def __init__(self, max_entries: int = 8) -> None:
        if max_entries < 1:
            raise ValueError(f'CameraCache: max_entries must be >= 1, got {max_entries}')
        self.max_entries = int(max_entries)
        self.enabled = True
        self._entries: 'OrderedDict[Tuple, object]' = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        """Drop every entry (and reset the hit/miss counters)."""
        self._entries.clear()
        self.hits = self.misses = 0

    def get(self, key: Tuple, compute: Callable[[], object]) -> object:
        """The cached value for ``key``, computing (and storing) it on a miss.

        While tracing or when ``enabled`` is False, ``compute()`` is called and nothing stored.
        """
        if not self.enabled or torch.jit.is_tracing() or torch.onnx.is_in_onnx_export():
            return compute()
        if key in self._entries:
            self.hits += 1
            self._entries.move_to_end(key)
            return self._entries[key]
        self.misses += 1
        value = compute()
        self._entries[key] = value
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)
        return value
