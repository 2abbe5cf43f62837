# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The ONNX export of HSDF-Lane and its onnxruntime check (docs/deployment.md).

``tools/deployment/pytorch2onnx.py`` is the command line; this module holds what it runs:

* :class:`LaneOnnxWrapper`: the network of ``HSDFLane.predict`` as a function of tensors
  only, the training graph ``HSDFLane._forward`` by default or the exact inference path
  (``HSDFLane.forward_inference``, ``inference_path='exact'``), the graph
  that :func:`export_onnx` writes (inputs ``images`` (B, 3, H, W), ``intrinsic`` (B, 3, 3),
  ``ground2cam`` (B, 4, 4); outputs ``seg``, ``embedding``, ``offset``, ``height``, each
  (B, k, H_bev, W_bev));
* :class:`OnnxLaneDetector`: the exported model in onnxruntime + the config's NumPy
  ``LanePostProcessor``;
* :func:`verify`: onnxruntime against PyTorch on seeded inputs, lanes after post-processing
  and latencies.
"""
import contextlib
import statistics
import time
from typing import Dict, Iterator, List, Sequence, Tuple

import numpy as np
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import load_checkpoint
from mmengine.structures import InstanceData
from torch import nn

from projects.HSDF_Lane.hsdf_lane.registry import MODELS, TASK_UTILS
from projects.HSDF_Lane.hsdf_lane.testing import forward_camera

INPUT_NAMES = ('images', 'intrinsic', 'ground2cam')
OUTPUT_NAMES = ('seg', 'embedding', 'offset', 'height')
MIN_OPSET = 16  # GridSample
RELATIVE_TOLERANCE = 1e-4
EXPORT_PATHS = ('training_graph', 'exact')


class _CameraSample:
    """What ``HSDFLane`` reads from a data sample to build the cameras: ``metainfo`` with
    ``intrinsic`` and ``ground2cam`` (kept as traced tensors; ``LaneDataSample`` would
    deep-copy them, which ``torch.export`` cannot do with its fake tensors)."""

    def __init__(self, intrinsic: torch.Tensor, ground2cam: torch.Tensor) -> None:
        self.metainfo = dict(intrinsic=intrinsic, ground2cam=ground2cam)


class LaneOnnxWrapper(nn.Module):
    """``HSDFLane`` as a function of tensors only: (images, intrinsic, ground2cam) -> BEV maps.

    Args:
        model (nn.Module): an ``HSDFLane`` in eval mode.
        inference_path (str): ``'training_graph'`` (``_forward``, the default) or ``'exact'``
            (``forward_inference``, what ``predict`` runs); equal up to float rounding.
    """

    def __init__(self, model: nn.Module, inference_path: str = 'training_graph') -> None:
        super().__init__()
        if inference_path not in EXPORT_PATHS:
            raise ValueError(f'inference_path must be one of {EXPORT_PATHS}, got '
                             f'{inference_path!r}')
        self.model = model
        self.inference_path = inference_path

    def forward(self, images: torch.Tensor, intrinsic: torch.Tensor,
                ground2cam: torch.Tensor) -> Tuple[torch.Tensor, ...]:
        """Args: (B, 3, H, W) images, (B, 3, 3) K, (B, 4, 4) ground2cam. Returns the 4 maps."""
        samples = [_CameraSample(k, t) for k, t in zip(intrinsic, ground2cam)]
        if self.inference_path == 'exact':
            outputs = self.model.forward_inference(images, samples)
        else:
            outputs = self.model._forward(images, samples)
        return tuple(outputs[name] for name in OUTPUT_NAMES)


@contextlib.contextmanager
def camera_cache_off(model: nn.Module) -> Iterator[None]:
    """``test_cfg.camera_cache=False`` inside: a trace must compute the camera geometry from
    its inputs, not bake in a cached camera's."""
    saved = model.test_cfg
    model.test_cfg = dict(saved or {}, camera_cache=False)
    try:
        yield
    finally:
        model.test_cfg = saved


def build_model(config: str, checkpoint: str, cfg_options: dict = None) -> Tuple[nn.Module, Config]:
    """The config's model with the checkpoint's weights, on the CPU in eval mode."""
    cfg = Config.fromfile(config)
    if cfg_options:
        cfg.merge_from_dict(cfg_options)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    model = MODELS.build(cfg.model)
    load_checkpoint(model, checkpoint, map_location='cpu', logger='silent')
    return model.eval(), cfg


def example_inputs(model: nn.Module, batch_size: int = 1,
                   seed: int = 0) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Seeded N(0, 1) images and the Waymo-like front camera of ``hsdf_lane.testing``."""
    generator = torch.Generator().manual_seed(seed)
    images = torch.randn(batch_size, 3, *model.input_size, generator=generator)
    intrinsic, ground2cam = forward_camera(model.input_size)
    as_batch = lambda array: torch.from_numpy(array).float()[None].repeat(  # noqa: E731
        batch_size, 1, 1)
    return images, as_batch(intrinsic), as_batch(ground2cam)


def export_onnx(model: nn.Module, path: str, batch_size: int = 1, opset: int = 17,
                inference_path: str = 'training_graph') -> None:
    """Write the ONNX graph of :class:`LaneOnnxWrapper` (fixed batch size) to ``path``."""
    if opset < MIN_OPSET:
        raise ValueError(f'pytorch2onnx: opset must be >= {MIN_OPSET} (GridSample), got {opset}')
    wrapper = LaneOnnxWrapper(model, inference_path).eval()
    with torch.no_grad(), camera_cache_off(model):
        torch.onnx.export(wrapper, example_inputs(model, batch_size), path,
                          input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
                          opset_version=opset, dynamo=False)


class OnnxLaneDetector:
    """The exported model in onnxruntime + the config's ``LanePostProcessor``: images -> 3D lanes.

    The post-processing step is plain NumPy: the four output arrays of onnxruntime go straight into
    ``LanePostProcessor.__call__``, which returns one ``InstanceData`` per image (``points``
    list of (n, 3) ground-frame arrays, ``scores``, ``labels``), as ``pred_lanes_3d`` of
    ``HSDFLane.predict``.

    Args:
        onnx_path (str): the exported model.
        post_processor (dict): the ``model.post_processor`` config with ``bev_grid`` set.
        threads (int): onnxruntime intra-op threads (0: its default).
    """

    def __init__(self, onnx_path: str, post_processor: dict, threads: int = 0) -> None:
        import onnxruntime
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        self.runtime = onnxruntime.InferenceSession(onnx_path, options,
                                                    providers=['CPUExecutionProvider'])
        self.post_processor = TASK_UTILS.build(post_processor)

    def run_network(self, images: np.ndarray, intrinsic: np.ndarray,
                    ground2cam: np.ndarray) -> Dict[str, np.ndarray]:
        """The BEV maps {seg, embedding, offset, height} of a batch (float32 arrays)."""
        feeds = {name: np.ascontiguousarray(value, dtype=np.float32)
                 for name, value in zip(INPUT_NAMES, (images, intrinsic, ground2cam))}
        return dict(zip(OUTPUT_NAMES, self.runtime.run(list(OUTPUT_NAMES), feeds)))

    def __call__(self, images: np.ndarray, intrinsic: np.ndarray,
                 ground2cam: np.ndarray) -> List[InstanceData]:
        return self.post_processor(self.run_network(images, intrinsic, ground2cam))


def relative_errors(reference: Sequence[np.ndarray],
                    actual: Sequence[np.ndarray]) -> Dict[str, float]:
    """max |actual - reference| / max |reference| of every output."""
    return {name: float(np.abs(b - a).max() / max(np.abs(a).max(), 1e-12))
            for name, a, b in zip(OUTPUT_NAMES, reference, actual)}


def same_lanes(first: InstanceData, second: InstanceData, atol: float = 1e-3) -> bool:
    """Equal lane count, equal point counts and points within ``atol`` metres."""
    return len(first.points) == len(second.points) and all(
        a.shape == b.shape and np.allclose(a, b, atol=atol)
        for a, b in zip(first.points, second.points))


def _median_seconds(function, repeats: int) -> float:
    function()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def verify(model: nn.Module, cfg: Config, onnx_path: str, batch_size: int = 1,
           repeats: int = 5, threads: int = 0,
           inference_path: str = 'training_graph') -> Dict[str, object]:
    """Compare onnxruntime with PyTorch's ``inference_path`` on seeded inputs; time both (the
    PyTorch path as ``predict`` runs it, camera cache included; see the module doc)."""
    inputs = example_inputs(model, batch_size, seed=1)
    wrapper = LaneOnnxWrapper(model, inference_path).eval()
    with torch.no_grad():
        reference = [t.numpy() for t in wrapper(*inputs)]
    post_processor = dict(cfg.model.post_processor, bev_grid=model.bev_grid)
    detector = OnnxLaneDetector(onnx_path, post_processor, threads)
    arrays = [t.numpy() for t in inputs]
    outputs = detector.run_network(*arrays)
    errors = relative_errors(reference, [outputs[name] for name in OUTPUT_NAMES])
    lanes_torch = detector.post_processor(dict(zip(OUTPUT_NAMES, reference)))
    lanes_onnx = detector.post_processor(outputs)
    with torch.no_grad():
        torch_seconds = _median_seconds(lambda: wrapper(*inputs), repeats)
    onnx_seconds = _median_seconds(lambda: detector.run_network(*arrays), repeats)
    post_seconds = _median_seconds(lambda: detector.post_processor(outputs), repeats)
    return dict(errors=errors, passed=max(errors.values()) <= RELATIVE_TOLERANCE,
                lanes=[len(lanes.points) for lanes in lanes_onnx],
                same_lanes=all(map(same_lanes, lanes_torch, lanes_onnx)),
                torch_seconds=torch_seconds, onnx_seconds=onnx_seconds,
                post_seconds=post_seconds)
