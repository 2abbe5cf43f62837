# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Work-arounds for two measured breakages of mmengine 0.10.x with torch >= 2.6.

Importing the plugin calls :func:`apply_mmengine_compat`, which applies each fix **only when
the installed versions need it** (see :func:`needed_fixes`), logs once which fixes it applied,
and applies none when the environment variable ``HSDF_LANE_MMENGINE_COMPAT=0`` is set.

1. **Checkpoint loading** (``checkpoint_weights_only``; torch >= 2.6 with mmengine < 0.11).
   torch >= 2.6 defaults ``torch.load(weights_only=True)``; mmengine's local-file loader then
   fails on its own checkpoints, whose message hub holds ``HistoryBuffer`` objects and NumPy
   arrays. We replace mmengine's loader for local paths (``CheckpointLoader`` scheme ``''``;
   it serves ``load_from``, ``resume`` and ``load_checkpoint``) with one that **keeps
   ``weights_only=True``** and allow-lists exactly the classes mmengine writes into a
   checkpoint (``HistoryBuffer``, NumPy array reconstruction and dtypes, and ``getattr``, see
   :func:`checkpoint_safe_globals`). A plain state dict therefore loads as before, and a full
   training state resumes without ever unpickling arbitrary code. A checkpoint that needs
   any other class is refused with an error naming it; set the environment variable
   ``HSDF_LANE_TRUST_CHECKPOINTS=1`` to load such a file with ``weights_only=False``, which
   runs the file's pickled code: only do it for files you trust.
2. **CPU distributed training** (``cpu_dist_init`` and ``cpu_ddp_wrapper``; mmengine < 0.11).
   With ``torchrun`` + ``backend='gloo'`` on a machine without CUDA, mmengine calls
   ``torch.cuda.set_device`` and passes ``device_ids`` to ``DistributedDataParallel``. We
   initialise the process group without touching CUDA when CUDA is unavailable (with CUDA
   mmengine's own function runs), and make :class:`LaneDistributedDataParallel` (registered
   in ``MODEL_WRAPPERS`` in any case), which drops ``device_ids`` for CPU modules, the
   Runner's default DDP wrapper.

Both breakages are checked against mmengine 0.10.7, the newest 0.10 release; the fixes apply
to every mmengine below :data:`MMENGINE_FIXED`. For a later release, check whether it still
needs them and move that bound.
"""
import inspect
import os
import os.path as osp
from typing import Any, Callable, Dict, List, Optional

import numpy as np
import torch
import torch.distributed as torch_dist
import mmengine
from mmengine.dist import utils as dist_utils
from mmengine.logging import print_log
from mmengine.logging.history_buffer import HistoryBuffer
from mmengine.model import MMDistributedDataParallel
from mmengine.runner import checkpoint as mm_checkpoint
from mmengine.runner import runner as mm_runner
from mmengine.utils import digit_version

from ..registry import MODEL_WRAPPERS

TRUST_ENV = 'HSDF_LANE_TRUST_CHECKPOINTS'
COMPAT_ENV = 'HSDF_LANE_MMENGINE_COMPAT'
#: First mmengine version the fixes are not applied to (later releases are not checked).
MMENGINE_FIXED = '0.11.0'
_ORIGINAL_INIT_DIST_PYTORCH = dist_utils._init_dist_pytorch
_DDP_HAS_FORWARD_SYNC_BUFFERS = 'forward_sync_buffers' in inspect.signature(
    torch.nn.parallel.DistributedDataParallel.__init__).parameters


def checkpoint_safe_globals() -> List[Any]:
    """The classes and functions an mmengine checkpoint may contain besides tensors."""
    try:  # NumPy >= 2 moved the pickled helpers to numpy._core
        from numpy._core import multiarray
    except ImportError:
        from numpy.core import multiarray
    dtype_classes = [type(np.dtype(name)) for name in (
        'bool', 'int8', 'int16', 'int32', 'int64', 'uint8', 'uint16', 'uint32', 'uint64',
        'float16', 'float32', 'float64', 'complex64', 'complex128')]
    # HistoryBuffer pickles its statistics methods as getattr(HistoryBuffer, 'min'). Allowing
    # getattr is safe here: the weights-only unpickler only *calls* allow-listed callables, so
    # an attribute fetched from an allow-listed class can be stored but never invoked.
    return [HistoryBuffer, np.ndarray, np.dtype, multiarray._reconstruct, multiarray.scalar,
            getattr, *dtype_classes]


def load_local_checkpoint(filename: str, map_location: Optional[Any] = None) -> Any:
    """mmengine's local checkpoint loader, safe under torch's ``weights_only`` default.

    Args:
        filename (str): path of a local checkpoint file.
        map_location (optional): as in :func:`torch.load`.

    Returns:
        The unpickled checkpoint (a state dict or mmengine's checkpoint dict).
    """
    filename = osp.expanduser(filename)
    if not osp.isfile(filename):
        raise FileNotFoundError(f'{filename} can not be found.')
    if os.environ.get(TRUST_ENV) == '1':
        return torch.load(filename, map_location=map_location, weights_only=False)
    try:
        with torch.serialization.safe_globals(checkpoint_safe_globals()):
            return torch.load(filename, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises UnpicklingError wrapped in several types
        if 'weights_only' not in str(err) and 'Unsupported global' not in str(err):
            raise
        raise RuntimeError(
            f'Refusing to unpickle {filename}: it contains objects outside the allow-list of '
            f'mmengine checkpoint classes ({str(err).splitlines()[0]}). If you trust this '
            f'file, set {TRUST_ENV}=1 to load it with weights_only=False (this runs code '
            'stored in the file).') from None


def _init_dist_pytorch(backend: str, init_backend: str = 'torch', **kwargs) -> None:
    """mmengine's torchrun initialisation without CUDA calls on CPU-only machines."""
    if torch.cuda.is_available() or init_backend != 'torch':
        _ORIGINAL_INIT_DIST_PYTORCH(backend, init_backend=init_backend, **kwargs)
        return
    if backend != 'gloo':
        raise RuntimeError(f'CUDA is not available: distributed backend {backend!r} cannot '
                           "run on CPU; set env_cfg.dist_cfg.backend='gloo'")
    torch_dist.init_process_group(backend=backend, **kwargs)


@MODEL_WRAPPERS.register_module()
class LaneDistributedDataParallel(MMDistributedDataParallel):
    """``MMDistributedDataParallel`` that also wraps CPU modules (gloo).

    ``DistributedDataParallel`` rejects ``device_ids``/``output_device`` for CPU modules, and
    mmengine's Runner always passes ``device_ids``; they are dropped when the module's
    parameters live on the CPU. torch >= 2.13 deprecates ``broadcast_buffers`` (a
    FutureWarning on every rank; the Runner passes ``broadcast_buffers=False``): it is passed on
    as ``forward_sync_buffers``, which differs only in that the buffers are still broadcast from
    rank 0 once, when the wrapper is built (they are equal on every rank then anyway).
    """

    def __init__(self, module: torch.nn.Module, **kwargs) -> None:
        first = next(module.parameters(), None)
        if first is None or first.device.type == 'cpu':
            kwargs.pop('device_ids', None)
            kwargs.pop('output_device', None)
        if 'broadcast_buffers' in kwargs and _DDP_HAS_FORWARD_SYNC_BUFFERS:
            broadcast = kwargs.pop('broadcast_buffers')
            kwargs.setdefault('forward_sync_buffers', broadcast)
        super().__init__(module=module, **kwargs)


def needed_fixes(torch_version: str = torch.__version__,
                 mmengine_version: str = mmengine.__version__) -> List[str]:
    """Names of the fixes the given versions need (in the order they are applied).

    Args:
        torch_version (str): e.g. ``'2.13.0+cpu'``. Defaults to the installed torch.
        mmengine_version (str): e.g. ``'0.10.7'``. Defaults to the installed mmengine.

    Returns:
        list[str]: a subset of ``['checkpoint_weights_only', 'cpu_dist_init',
        'cpu_ddp_wrapper']``.
    """
    old_mmengine = digit_version(mmengine_version) < digit_version(MMENGINE_FIXED)
    fixes = []
    if old_mmengine and digit_version(torch_version) >= digit_version('2.6.0'):
        fixes.append('checkpoint_weights_only')
    if old_mmengine:
        fixes += ['cpu_dist_init', 'cpu_ddp_wrapper']
    return fixes


def _install_checkpoint_loader() -> None:
    mm_checkpoint.CheckpointLoader.register_scheme(prefixes='', loader=load_local_checkpoint,
                                                   force=True)


def _install_dist_init() -> None:
    dist_utils._init_dist_pytorch = _init_dist_pytorch


def _install_ddp_wrapper() -> None:
    mm_runner.MMDistributedDataParallel = LaneDistributedDataParallel


_INSTALLERS: Dict[str, Callable[[], None]] = dict(
    checkpoint_weights_only=_install_checkpoint_loader,
    cpu_dist_init=_install_dist_init,
    cpu_ddp_wrapper=_install_ddp_wrapper)
_applied: Optional[List[str]] = None


def apply_mmengine_compat() -> List[str]:
    """Apply the fixes the installed versions need, once per process, and log which.

    Nothing is applied when ``HSDF_LANE_MMENGINE_COMPAT=0``. Later calls return the first
    call's result without logging again.

    Returns:
        list[str]: the names of the applied fixes (see :func:`needed_fixes`).
    """
    global _applied
    if _applied is not None:
        return _applied
    if os.environ.get(COMPAT_ENV) == '0':
        _applied = []
        print_log(f'HSDF-Lane: mmengine compatibility fixes turned off ({COMPAT_ENV}=0)',
                  logger='current')
        return _applied
    _applied = needed_fixes()
    for name in _applied:
        _INSTALLERS[name]()
    if _applied:
        print_log(f'HSDF-Lane: applied mmengine compatibility fixes for mmengine '
                  f'{mmengine.__version__} / torch {torch.__version__}: {", ".join(_applied)} '
                  f'({COMPAT_ENV}=0 turns them off)', logger='current')
    return _applied
