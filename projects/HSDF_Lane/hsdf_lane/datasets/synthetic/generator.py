# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Synthetic OpenLane-format dataset generator: orchestration, files and workers.

Output layout (OpenLane's, plus the HSDF-Lane height maps; docs/data_preparation.md)::

    <out>/images/<split>/segment-<id>_with_camera_labels/<timestamp>.jpg
    <out>/lane3d_1000/<split>/segment-<id>_with_camera_labels/<timestamp>.json
    <out>/heightmap_<split>/segment-<id>_with_camera_labels/<timestamp>.npy   (2, H, W) float32
    <out>/lane3d_1000/test/1000_<case>.txt                                   validation frames
    <out>/lane3d_1000/test/validation.txt                      every validation frame (list)

A validation split under another name (``val_split``, e.g. ``validation_shifted``) has its own
folders (``images/<name>/``, ``lane3d_1000/<name>/``, ``heightmap_<name>/``), frame list
(``lane3d_1000/test/<name>.txt``) and scenario lists (``lane3d_1000/test/<name>/1000_<case>.txt``),
so it can be added to an existing root without touching the other splits.

Frames are grouped into segments of ``frames_per_segment`` consecutive frames of one drive. A
segment is drawn from ``default_rng((seed, split, segment))`` and each frame's own randomness
(noise offsets, rain) from ``default_rng((seed, split, segment, 3, frame))``, so the output does
not depend on the number of workers or on the order in which tasks run.
"""
import json
import multiprocessing
import os
import os.path as osp
import time
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import cv2
import numpy as np
from mmengine.logging import print_log

from ..progress import finish_progress, make_progress
from .annotations import FrameLane, camera_station, frame_lanes, openlane_json
from .frame_geometry import FrameGeometry, frame_geometry
from .heightmap import compute_height_map
from .markings import paint_layers
from .renderer import SurfaceBuffers, cast_surface
from .scenarios import SCENARIO_NAMES, ScenarioThresholds, scenario_flags
from .scene_config import SyntheticSceneConfig
from .scene_sampler import SegmentScene, sample_segment, split_code
from .shading import shade_frame

SPLITS = ('training', 'validation')
#: one scene config, or a mixture of them (segment i drawn with config i mod n)
SceneConfigs = Union[SyntheticSceneConfig, Sequence[SyntheticSceneConfig]]
JPEG_QUALITY = 90


@dataclass
class SyntheticFrame:
    """One rendered frame, kept in memory (the files hold the same content).

    Args:
        scene (SegmentScene): its segment.
        geom (FrameGeometry): poses and camera.
        buffers (SurfaceBuffers): the ray-cast surface (per-pixel road coordinates and depth).
        lanes (list[FrameLane]): lanes, including the generator's own ground-frame points.
        image (np.ndarray): (H, W, 3) uint8 BGR image.
        height_map (np.ndarray): (2, H_bev, W_bev) float32.
        annotation (dict): the OpenLane JSON content.
        timestamp (str): the frame's timestamp (file stem).
        scenarios (dict[str, bool]): scenario flags.
    """

    scene: SegmentScene
    geom: FrameGeometry
    buffers: SurfaceBuffers
    lanes: List[FrameLane]
    image: np.ndarray
    height_map: np.ndarray
    annotation: dict
    timestamp: str
    scenarios: Dict[str, bool]

    @property
    def file_path(self) -> str:
        """``<split>/<segment>/<timestamp>.jpg``, the OpenLane join key."""
        return self.annotation['file_path']


def frame_timestamp(scene: SegmentScene, frame_index: int) -> str:
    """OpenLane-style timestamp (18 digits, units of 1e-8 s) of a frame, with capture jitter."""
    step = int(round(scene.config.frame_interval * 1e8))
    jitter = int(
        np.random.default_rng(scene.seed_key + (4, int(frame_index))).integers(
            -step // 50, step // 50 + 1))
    return str(scene.base_timestamp + frame_index * step + jitter)


def render_frame(scene: SegmentScene,
                 frame_index: int,
                 bev_grid: Optional[Mapping] = None,
                 thresholds: Optional[ScenarioThresholds] = None) -> SyntheticFrame:
    """Render and annotate one frame in memory.

    Args:
        scene (SegmentScene): the segment.
        frame_index (int): frame index within the segment.
        bev_grid (dict, optional): BEV grid of the height map; the paper grid when None.
        thresholds (ScenarioThresholds, optional): scenario thresholds.

    Returns:
        SyntheticFrame: image, annotation, height map and the in-process extras.
    """
    geom = frame_geometry(scene, frame_index)
    rng = np.random.default_rng(scene.seed_key + (3, int(frame_index)))
    buffers = cast_surface(scene, geom)
    layers = paint_layers(scene, geom, buffers, camera_station(scene, geom))
    image = shade_frame(scene, geom, buffers, layers, rng)
    lanes = frame_lanes(scene, geom)
    height_map = compute_height_map(scene, geom, bev_grid)
    timestamp = frame_timestamp(scene, frame_index)
    file_path = f'{scene.split}/{scene.name}/{timestamp}.jpg'
    annotation = openlane_json(scene, geom, lanes, file_path)
    flags = scenario_flags(annotation, height_map, scene.weather.kind, thresholds, bev_grid)
    return SyntheticFrame(scene=scene,
                          geom=geom,
                          buffers=buffers,
                          lanes=lanes,
                          image=image,
                          height_map=height_map,
                          annotation=annotation,
                          timestamp=timestamp,
                          scenarios=flags)


def frame_paths(out_dir: str, split: str, segment: str, timestamp: str) -> Dict[str, str]:
    """Image, annotation and height-map paths of a frame under ``out_dir``."""
    return dict(image=osp.join(out_dir, 'images', split, segment, f'{timestamp}.jpg'),
                annotation=osp.join(out_dir, 'lane3d_1000', split, segment, f'{timestamp}.json'),
                height_map=osp.join(out_dir, f'heightmap_{split}', segment, f'{timestamp}.npy'))


def write_frame(frame: SyntheticFrame, out_dir: str) -> None:
    """Write a frame's JPEG, JSON and height map."""
    paths = frame_paths(out_dir, frame.scene.split, frame.scene.name, frame.timestamp)
    for path in paths.values():
        os.makedirs(osp.dirname(path), exist_ok=True)
    if not cv2.imwrite(paths['image'], frame.image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
        raise OSError(f'{paths["image"]}: cv2.imwrite failed')
    with open(paths['annotation'], 'w') as handle:
        handle.write(json.dumps(frame.annotation, separators=(',', ':')))
    np.save(paths['height_map'], frame.height_map)


def _segment_task(task: Tuple) -> List[Tuple[str, Dict[str, bool]]]:
    """Worker: build one segment and write the given frames; returns (file_path, flags)."""
    (seed, split, seed_split, segment, frames, config, image_size, out_dir, bev_grid,
     thresholds) = task
    scene = sample_segment(seed, split, segment, config, image_size, seed_split=seed_split)
    results = []
    for frame_index in frames:
        frame = render_frame(scene, frame_index, bev_grid, thresholds)
        write_frame(frame, out_dir)
        results.append((frame.file_path, frame.scenarios))
    return results


def _worker_init() -> None:
    cv2.setNumThreads(1)


def plan_tasks(num_frames: int, frames_per_segment: int) -> List[Tuple[int, List[int]]]:
    """(segment index, frame indices) covering ``num_frames`` frames, segment by segment."""
    if num_frames < 0:
        raise ValueError(f'the number of frames must be >= 0, got {num_frames}')
    if frames_per_segment < 1:
        raise ValueError(f'frames_per_segment must be >= 1, got {frames_per_segment}')
    tasks = []
    for segment, start in enumerate(range(0, num_frames, frames_per_segment)):
        tasks.append((segment, list(range(min(frames_per_segment, num_frames - start)))))
    return tasks


def _config_mixture(configs: Optional[SceneConfigs], name: str) -> List[SyntheticSceneConfig]:
    """The configs of a split's segments (one, or a mixture drawn in turn)."""
    if configs is None:
        return [SyntheticSceneConfig()]
    if isinstance(configs, SyntheticSceneConfig):
        return [configs]
    configs = list(configs)
    if not configs or not all(isinstance(c, SyntheticSceneConfig) for c in configs):
        raise TypeError(f'{name} must be a SyntheticSceneConfig or a non-empty sequence of them')
    lengths = sorted({c.frames_per_segment for c in configs})
    if len(lengths) > 1:
        raise ValueError(f'{name}: the configs of a mixture must have the same '
                         f'frames_per_segment, got {lengths}')
    return configs


def _check_arguments(num_train: int, num_val: int, image_size: Sequence[int],
                     workers: int) -> Tuple[int, int]:
    """Validate the generator's arguments; returns the (width, height) as ints."""
    if workers < 0:
        raise ValueError(f'workers must be >= 0 (0: in this process), got {workers}')
    if num_train < 0 or num_val < 0:
        raise ValueError(f'num_train and num_val must be >= 0, got {num_train} and {num_val}')
    if len(image_size) != 2 or min(int(v) for v in image_size) < 64:
        raise ValueError(f'image_size must be (width, height) of at least 64 x 64, got '
                         f'{tuple(image_size)}')
    return int(image_size[0]), int(image_size[1])


def _run_tasks(tasks: List[Tuple], workers: int, bar) -> List[Tuple[str, Dict[str, bool]]]:
    """Run the segment tasks in this process (``workers=0``) or in a pool of processes."""
    results: List[Tuple[str, Dict[str, bool]]] = []
    threads = cv2.getNumThreads()
    pool = None
    try:
        if workers == 0:
            iterator = map(_segment_task, tasks)
        else:
            # OpenCV's thread pool does not survive fork(): a child that inherits it hangs in
            # its first parallel call. Forking from a single-threaded OpenCV avoids that.
            cv2.setNumThreads(1)
            pool = multiprocessing.get_context('fork').Pool(workers, initializer=_worker_init)
            iterator = pool.imap(_segment_task, tasks)
        for task_results in iterator:
            results.extend(task_results)
            if bar is not None:
                bar.update(len(task_results))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        cv2.setNumThreads(threads)
    return results


def generate_synthetic_openlane(out_dir: str,
                                num_train: int,
                                num_val: int,
                                seed: int = 0,
                                image_size: Sequence[int] = (960, 640),
                                workers: int = 0,
                                scene_config: Optional[SyntheticSceneConfig] = None,
                                bev_grid: Optional[Mapping] = None,
                                thresholds: Optional[ScenarioThresholds] = None,
                                progress: bool = True,
                                val_split: str = 'validation',
                                val_scene_config: Optional[SceneConfigs] = None,
                                val_seed_split: Optional[str] = None) -> dict:
    """Generate a synthetic OpenLane-format dataset with height maps.

    Args:
        out_dir (str): output root (created).
        num_train (int): number of training frames.
        num_val (int): number of validation frames.
        seed (int): dataset seed. Defaults to 0.
        image_size (Sequence[int]): (width, height). Defaults to (960, 640).
        workers (int): worker processes; 0 renders in this process. Defaults to 0. The output
            does not depend on it.
        scene_config (SyntheticSceneConfig | Sequence[SyntheticSceneConfig], optional): scene
            ranges; defaults when None. A sequence is a mixture: segment ``i`` of a split is
            drawn with config ``i % len(sequence)`` (every config must have the same
            ``frames_per_segment``).
        bev_grid (dict, optional): BEV grid of the height maps; the paper grid when None.
        thresholds (ScenarioThresholds, optional): scenario thresholds.
        progress (bool): show progress (a bar on a terminal, log lines otherwise).
            Defaults to True.
        val_split (str): name of the validation split (module docstring). Defaults to
            ``'validation'``.
        val_scene_config (SyntheticSceneConfig | Sequence[SyntheticSceneConfig], optional):
            the validation split's scene ranges when they differ from the training split's
            (e.g. a training set of mixed styles beside the default validation split);
            ``scene_config`` when None.
        val_seed_split (str, optional): draw the validation split's segments from the seeds of
            this split name (``sample_segment(seed_split=...)``), e.g. ``'validation'`` for a
            split of the validation drives with other ranges; its own seeds when None.

    Returns:
        dict: ``frames`` per split, ``scenarios`` (name -> count of validation frames),
        ``seconds`` and ``frames_per_second``.
    """
    image_size = _check_arguments(num_train, num_val, image_size, workers)
    split_code(val_split)  # a valid split name
    if val_split == SPLITS[0]:
        raise ValueError(f'val_split must not be "{SPLITS[0]}"')
    train_configs = _config_mixture(scene_config, 'scene_config')
    val_configs = (train_configs if val_scene_config is None else
                   _config_mixture(val_scene_config, 'val_scene_config'))
    tasks = []
    if val_seed_split is not None:
        split_code(val_seed_split)
    for split, seed_split, count, configs in zip((SPLITS[0], val_split), (None, val_seed_split),
                                                 (num_train, num_val),
                                                 (train_configs, val_configs)):
        for segment, frames in plan_tasks(count, configs[0].frames_per_segment):
            tasks.append((seed, split, seed_split, segment, frames,
                          configs[segment % len(configs)], image_size, out_dir,
                          None if bev_grid is None else dict(bev_grid), thresholds))
    total = num_train + num_val
    os.makedirs(out_dir, exist_ok=True)
    start = time.perf_counter()
    bar = make_progress(total, 'synthetic frames') if progress and total else None
    results = _run_tasks(tasks, workers, bar)
    finish_progress(bar)
    seconds = time.perf_counter() - start
    counts = write_scenario_lists(out_dir, results, val_split)
    write_split_list(out_dir, val_split, results)
    summary = dict(frames={SPLITS[0]: num_train, val_split: num_val},
                   scenarios=counts,
                   seconds=seconds,
                   frames_per_second=total / seconds if seconds > 0 else 0.0)
    if progress:
        print_log(
            f'synthetic OpenLane: {total} frames in {seconds:.1f} s '
            f'({summary["frames_per_second"]:.1f} frames/s); {val_split} scenarios '
            f'{counts}',
            logger='current')
    return summary


def write_split_list(out_dir: str, split: str, results: List[Tuple[str, Dict[str, bool]]]) -> str:
    """Write ``lane3d_1000/test/<split>.txt``: every frame of a split, in OpenLane's list format.

    It selects the frames of one split for ``tools/eval_openlane.py --test-list`` when the GT
    root holds both splits.

    Args:
        out_dir (str): output root.
        split (str): the split's name.
        results (list): (file_path, flags) per generated frame.

    Returns:
        str: the path of the list file.
    """
    path = osp.join(out_dir, 'lane3d_1000', 'test', f'{split}.txt')
    os.makedirs(osp.dirname(path), exist_ok=True)
    frames = sorted(file for file, _ in results if file.startswith(f'{split}/'))
    with open(path, 'w') as handle:
        handle.write(''.join(f'{frame}\n' for frame in frames))
    return path


def write_scenario_lists(out_dir: str,
                         results: List[Tuple[str, Dict[str, bool]]],
                         split: str = 'validation') -> dict:
    """Write ``lane3d_1000/test/1000_<case>.txt`` for the validation frames (for another
    split name ``lane3d_1000/test/<split>/1000_<case>.txt``).

    Args:
        out_dir (str): output root.
        results (list): (file_path, flags) per generated frame.
        split (str): the validation split's name. Defaults to ``'validation'``.

    Returns:
        dict: number of frames per scenario.
    """
    folder = osp.join(out_dir, 'lane3d_1000', 'test', *([] if split == 'validation' else [split]))
    os.makedirs(folder, exist_ok=True)
    counts = {}
    validation = sorted((path, flags) for path, flags in results if path.startswith(f'{split}/'))
    for name in SCENARIO_NAMES:
        lines = [path for path, flags in validation if flags[name]]
        with open(osp.join(folder, f'1000_{name}.txt'), 'w') as handle:
            handle.write(''.join(f'{line}\n' for line in lines))
        counts[name] = len(lines)
    return counts
