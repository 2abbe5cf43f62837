# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 7, writing a split: the frames' files, the frame and scenario lists, the workers.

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
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import cv2
import numpy as np

from .frame import SyntheticFrame, render_frame
from .scenarios import SCENARIO_NAMES, ScenarioThresholds
from .scene_config import SyntheticSceneConfig
from .segment_sampling import sample_segment, split_code
from .set_record import record_splits, split_entry

SPLITS = ('training', 'validation')
#: one scene config, or a mixture of them (segment i drawn with config i mod n)
SceneConfigs = Union[SyntheticSceneConfig, Sequence[SyntheticSceneConfig]]
JPEG_QUALITY = 90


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


class LineProgress:
    """Progress lines: ``synthetic frames: 450/900 (50%), 12.3 frames/s`` every tenth of the work.

    Args:
        total (int): number of frames.
        name (str): what is counted, first words of each line.
        steps (int): number of lines over the whole task. Defaults to 10.
    """

    def __init__(self, total: int, name: str = 'synthetic frames', steps: int = 10) -> None:
        self.total, self.name, self.steps = int(total), name, max(int(steps), 1)
        self.completed = self.reported = 0
        self.start = time.perf_counter()

    def update(self, count: int = 1) -> None:
        """Count ``count`` more frames; print a line when another tenth is done."""
        self.completed += count
        reached = min(self.steps, self.completed * self.steps // max(self.total, 1))
        if reached > self.reported:
            self.reported = reached
            rate = self.completed / max(time.perf_counter() - self.start, 1e-9)
            print(f'{self.name}: {self.completed}/{self.total} '
                  f'({100 * self.completed // max(self.total, 1)}%), {rate:.1f} frames/s',
                  flush=True)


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


def planned_splits(num_train: int,
                   num_val: int,
                   seed: int = 0,
                   image_size: Sequence[int] = (960, 640),
                   scene_config: Optional[SceneConfigs] = None,
                   bev_grid: Optional[Mapping] = None,
                   thresholds: Optional[ScenarioThresholds] = None,
                   val_split: str = 'validation',
                   val_scene_config: Optional[SceneConfigs] = None,
                   val_seed_split: Optional[str] = None) -> Dict[str, dict]:
    """The record entries (``set_record.split_entry``) of the splits that
    :func:`generate_synthetic_openlane` writes with these arguments (those with frames)."""
    train_configs = _config_mixture(scene_config, 'scene_config')
    val_configs = (train_configs if val_scene_config is None else
                   _config_mixture(val_scene_config, 'val_scene_config'))
    return {
        split: split_entry(count, seed, image_size, configs, seed_split, bev_grid, thresholds)
        for split, seed_split, count, configs in ((SPLITS[0], None, num_train, train_configs),
                                                  (val_split, val_seed_split, num_val,
                                                   val_configs)) if count}


def generate_synthetic_openlane(out_dir: str,
                                num_train: int,
                                num_val: int,
                                seed: int = 0,
                                image_size: Sequence[int] = (960, 640),
                                workers: int = 0,
                                scene_config: Optional[SceneConfigs] = None,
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
        progress (bool): print progress lines and a summary. Defaults to True.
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

    The scenario and frame lists of the validation split are written when it has frames; each
    split with frames gets its entry in the root's record (``set_record.py``), written last.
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
    bar = LineProgress(total) if progress and total else None
    results = _run_tasks(tasks, workers, bar)
    seconds = time.perf_counter() - start
    counts = {}
    if num_val:
        counts = write_scenario_lists(out_dir, results, val_split)
        write_split_list(out_dir, val_split, results)
    record_splits(
        out_dir,
        planned_splits(num_train, num_val, seed, image_size, scene_config, bev_grid, thresholds,
                       val_split, val_scene_config, val_seed_split))
    summary = dict(frames={SPLITS[0]: num_train, val_split: num_val},
                   scenarios=counts,
                   seconds=seconds,
                   frames_per_second=total / seconds if seconds > 0 else 0.0)
    if progress:
        print(f'synthetic OpenLane: {total} frames in {seconds:.1f} s '
              f'({summary["frames_per_second"]:.1f} frames/s); {val_split} scenarios {counts}',
              flush=True)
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
