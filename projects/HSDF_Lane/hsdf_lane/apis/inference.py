# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Inference on one's own images and cameras (mmdet3d's ``init_model`` / ``inference_*`` style).

``init_lane_model`` builds a detector from a config (and a checkpoint); ``inference_lane3d``
runs it on images of any size with the intrinsics ``K`` of those images and the camera pose
in OpenLane's convention (the JSON ``extrinsic``, Waymo camera -> vehicle) or as an OpenCV
``ground2cam``. The image and ``K`` go through the config's test pipeline (the very resize of
``LaneResize``), so results equal what ``tools/test.py`` computes for the same frame. See
``docs/inference_and_visualization.md``.
"""
import copy
import logging
import os.path as osp
from contextlib import contextmanager
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Union

import numpy as np
import torch
from mmcv.transforms import Compose
from mmengine.config import Config
from mmengine.dataset import pseudo_collate
from mmengine.logging import print_log
from mmengine.registry import init_default_scope
from mmengine.runner import load_checkpoint
from mmengine.structures import PixelData
from torch import nn

from ..datasets.lane_parsing import check_intrinsic
from ..registry import MODELS, TRANSFORMS
from ..structures.camera_frames import check_rigid, openlane_ground2cam
from ..structures.lane_data_sample import LaneDataSample

ImageInput = Union[str, Path, np.ndarray]
#: Test-pipeline steps that read annotations; inference has none, so they are left out.
ANNOTATION_TRANSFORMS = ('LoadLaneHeightMap', 'GenerateBEVLaneTargets', 'GenerateImageLaneTargets')
#: The step that reads the image file; left out when the image is given as an array.
IMAGE_LOADING_TRANSFORM = 'LoadLaneImageFromFile'
CAMERA_CONVENTIONS = ('openlane', 'ground2cam')


def init_lane_model(config: Union[str, Path, Config],
                    checkpoint: Optional[str] = None,
                    device: str = 'cpu',
                    cfg_options: Optional[dict] = None) -> nn.Module:
    """Build an HSDF-Lane detector from a config, load a checkpoint and put it in eval mode.

    Args:
        config (str | Path | Config): config file or object (its ``custom_imports`` are
            imported when it is read from a file).
        checkpoint (str, optional): checkpoint file. Without it the weights keep PyTorch's
            default initialisation (random; ``init_cfg`` is not applied, it may name
            pretrained weights to download): only for smoke runs and timing.
        device (str): ``'cpu'``, ``'cuda'`` or ``'cuda:N'``.
        cfg_options (dict, optional): overrides merged into the config.

    Returns:
        nn.Module: the detector, with the config as ``model.cfg``.
    """
    if isinstance(config, (str, Path)):
        if not osp.isfile(str(config)):
            raise FileNotFoundError(f'init_lane_model: config file {config} does not exist')
        config = Config.fromfile(str(config))
    elif not isinstance(config, Config):
        raise TypeError(f'init_lane_model: config must be a path or Config, got {type(config)}')
    config = copy.deepcopy(config)
    if cfg_options:
        config.merge_from_dict(cfg_options)
    if device.startswith('cuda') and not torch.cuda.is_available():
        raise RuntimeError(f'init_lane_model: device {device!r} requested but CUDA is not '
                           'available; use device="cpu"')
    init_default_scope(config.get('default_scope', 'mmdet3d'))
    model = MODELS.build(config.model)
    if checkpoint is None:
        print_log('init_lane_model: no checkpoint given, the weights are random',
                  logger='current', level=logging.WARNING)
    else:
        if not osp.isfile(checkpoint):
            raise FileNotFoundError(f'init_lane_model: checkpoint {checkpoint} does not exist')
        meta = load_checkpoint(model, checkpoint, map_location='cpu').get('meta', {})
        if 'dataset_meta' in meta:  # written by the Runner (classes, category ids)
            model.dataset_meta = meta['dataset_meta']
    model.cfg = config
    return model.to(device).eval()


def _test_pipeline(cfg: Config, from_array: bool) -> Compose:
    """The config's test pipeline without annotation steps (and without image loading)."""
    if 'test_dataloader' in cfg:
        steps = cfg.test_dataloader.dataset.pipeline
    elif 'test_pipeline' in cfg:
        steps = cfg.test_pipeline
    else:
        raise KeyError('inference_lane3d: the model config has neither test_dataloader.dataset'
                       '.pipeline nor test_pipeline')
    skip = ANNOTATION_TRANSFORMS + ((IMAGE_LOADING_TRANSFORM, ) if from_array else ())
    return Compose([TRANSFORMS.build(step) for step in steps if step['type'] not in skip])


def check_ground2cam(matrix, name: str) -> np.ndarray:
    """Validate a rigid 4 x 4 transform: homogeneous, rotation block orthonormal, det +1."""
    matrix = check_rigid(matrix, name)
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or \
            np.linalg.det(rotation) < 0:
        raise ValueError(f'{name} is not a rigid transform: its rotation block is not '
                         'orthonormal with determinant +1')
    return matrix


def _camera(intrinsic, extrinsic, convention: str, where: str) -> Dict[str, np.ndarray]:
    camera = dict(intrinsic=check_intrinsic(intrinsic, where))
    if convention == 'openlane':
        camera['extrinsic'] = check_ground2cam(extrinsic, f'{where}: extrinsic')
        camera['ground2cam'] = openlane_ground2cam(camera['extrinsic'])
    else:
        camera['ground2cam'] = check_ground2cam(extrinsic, f'{where}: ground2cam')
    return camera


def _frame(image: ImageInput, index: int, file_path: Optional[str]) -> dict:
    """Pipeline input for one image (a path, or an (H, W, 3) uint8 BGR array)."""
    if isinstance(image, (str, Path)):
        path = str(image)
        if not osp.isfile(path):
            raise FileNotFoundError(f'inference_lane3d: image file {path} does not exist')
        return dict(img_path=path, file_path=file_path or osp.basename(path))
    if not isinstance(image, np.ndarray):
        raise TypeError(f'inference_lane3d: image {index} must be a path or an (H, W, 3) '
                        f'uint8 array, got {type(image).__name__}')
    if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
        raise ValueError(f'inference_lane3d: image {index} must have shape (H, W, 3), got '
                         f'{image.shape}')
    if image.dtype != np.uint8:
        raise TypeError(f'inference_lane3d: image {index} must be uint8 (0..255, BGR as '
                        f'mmcv.imread returns it), got {image.dtype}')
    return dict(img=image, img_shape=image.shape[:2], ori_shape=image.shape[:2],
                file_path=file_path or f'image_{index:04d}.jpg')


@contextmanager
def _capture_bev_maps(model: nn.Module) -> Iterator[dict]:
    """Record the lane-head (seg, embedding, offset) and heatmap outputs of one forward."""
    captured: dict = {}
    handles = [model.lane_head.register_forward_hook(
        lambda module, args, output: captured.update(output))]
    if getattr(model, 'heatmap_head', None) is not None:
        handles.append(model.heatmap_head.register_forward_hook(
            lambda module, args, output: captured.update(heatmap=output)))
    try:
        yield captured
    finally:
        for handle in handles:
            handle.remove()


def _as_list(value, count: int, name: str) -> list:
    """Per-image list of ``value``: a list of ``count`` items, or one matrix shared by all."""
    if isinstance(value, (list, tuple)) and len(value) and not np.isscalar(value[0]) and \
            np.asarray(value[0]).ndim == 2:
        if len(value) != count:
            raise ValueError(f'inference_lane3d: {count} images but {len(value)} {name} '
                             'matrices')
        return list(value)
    return [value] * count


def inference_lane3d(model: nn.Module,
                     image: Union[ImageInput, Sequence[ImageInput]],
                     intrinsic,
                     extrinsic,
                     *,
                     camera_convention: str = 'openlane',
                     file_path: Optional[Union[str, Sequence[str]]] = None
                     ) -> Union[LaneDataSample, List[LaneDataSample]]:
    """Detect 3D lanes in one image or a list of images.

    Args:
        model (nn.Module): a detector from :func:`init_lane_model` (needs ``model.cfg``).
        image (str | Path | np.ndarray | list): image path(s) or (H, W, 3) uint8 BGR array(s)
            of any size (as ``mmcv.imread`` returns them).
        intrinsic (array-like | list): (3, 3) K **of that image** (one per image, or one
            shared by all).
        extrinsic (array-like | list): (4, 4) camera pose: with ``camera_convention=
            'openlane'`` the OpenLane JSON ``extrinsic`` (Waymo camera -> vehicle), with
            ``'ground2cam'`` the ground -> OpenCV camera transform (x right, y down, z
            forward; ground x right, y forward, z up).
        camera_convention (str): ``'openlane'`` (default) or ``'ground2cam'``.
        file_path (str | list, optional): frame names for the prediction JSON (OpenLane
            ``<split>/<segment>/<timestamp>.jpg``); defaults to the image file names.

    Returns:
        LaneDataSample | list[LaneDataSample]: (a list for list input) with ``pred_lanes_3d``
        (``points`` list of (n, 3) ground-frame arrays, ``labels`` OpenLane categories,
        ``scores``), ``pred_height_map.height`` (1, H, W) metres, ``pred_bev_maps``
        (``seg`` and ``offset`` logits (1, H, W), ``embedding`` (D, H, W), ``heatmap``
        probabilities (1, H, W) when the model has a heatmap head) and the camera metainfo
        (``intrinsic`` of the network input, ``ori_intrinsic``, ``ground2cam``).
    """
    if camera_convention not in CAMERA_CONVENTIONS:
        raise ValueError(f'inference_lane3d: camera_convention must be one of '
                         f'{CAMERA_CONVENTIONS}, got {camera_convention!r}')
    if not hasattr(model, 'cfg'):
        raise AttributeError('inference_lane3d: model.cfg is missing; build the model with '
                             'init_lane_model')
    batched = isinstance(image, (list, tuple))
    images = list(image) if batched else [image]
    if not images:
        raise ValueError('inference_lane3d: the image list is empty')
    if file_path is None or isinstance(file_path, str):
        if isinstance(file_path, str) and len(images) > 1:
            raise ValueError('inference_lane3d: give one file_path per image for a batch')
        names = [file_path] * len(images)
    else:
        names = list(file_path)
        if len(names) != len(images):
            raise ValueError(f'inference_lane3d: {len(images)} images but {len(names)} '
                             'file paths')
    intrinsics = _as_list(intrinsic, len(images), 'intrinsic')
    extrinsics = _as_list(extrinsic, len(images), 'extrinsic')
    frames, pipelines = [], {}
    for index, item in enumerate(images):
        results = _frame(item, index, names[index])
        results.update(_camera(intrinsics[index], extrinsics[index], camera_convention,
                               f'inference_lane3d: image {index}'))
        results['sample_idx'] = index
        from_array = 'img' in results
        if from_array not in pipelines:
            pipelines[from_array] = _test_pipeline(model.cfg, from_array)
        frames.append(pipelines[from_array](results))
    for index, data in enumerate(frames):
        shape = tuple(data['inputs']['img'].shape[-2:])
        if shape != tuple(model.input_size):
            raise ValueError(f'inference_lane3d: the test pipeline gives image {index} the size '
                             f'{shape}, the model needs {tuple(model.input_size)} (add a '
                             'LaneResize to the test pipeline)')
    with torch.no_grad(), _capture_bev_maps(model) as maps:
        samples = model.test_step(pseudo_collate(frames))
    for index, sample in enumerate(samples):
        sample.pred_bev_maps = PixelData(
            **{key: value[index].detach().cpu() for key, value in maps.items()})
    return samples if batched else samples[0]
