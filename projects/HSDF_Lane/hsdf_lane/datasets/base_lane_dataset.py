# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Behaviour shared by the OpenLane and Apollo-Sim datasets (not registered).

* Two ways to start: ``ann_file`` (an info file from ``tools/create_data.py``: mmengine's
  ``{metainfo, data_list}`` with parsed ground-frame lanes, no JSON parsing at start-up) or a scan
  of the raw annotations (parsed with a progress bar, optionally in worker processes).
  ``ann_file='auto'`` (the real-data configs) takes the info file ``tools/create_data.py`` writes
  into the data root under its default name (:meth:`BaseLaneDataset.default_info_file`) when it
  is there and scans otherwise; the log says which.
* Bad data: every invalid frame raises :class:`LaneDataError` naming the file and field, or with
  ``skip_invalid=True`` is logged, counted in :attr:`skipped_frames` and reported at the end of
  loading. ``check_files=True`` also checks at start-up that each image exists and is not
  empty and that each height map exists with shape (2, H, W) (the npy header is read, not the
  array).
* Faults found while loading a frame (the pipeline raises :class:`LaneDataError`, e.g. a
  truncated image or a NaN height map): an error, or with ``skip_invalid=True`` the frame is
  logged, counted (:attr:`num_load_skipped`) and replaced, following mmengine's refetch
  convention (:meth:`prepare_data` returns None, at most ``max_refetch`` refetches): by a random
  frame in training, by the next frame in test mode. The replacement's data sample carries
  the skipped files in its ``skipped_frames`` metainfo, which ``LaneSkippedFramesHook`` reports
  per training epoch and the metrics report as frames they did not see (docs/robustness.md).
* The pipeline is built with the plugin's TRANSFORMS registry, so configs work without a
  ``default_scope``.
"""
import logging
import os.path as osp
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
from mmengine.dataset import BaseDataset
from mmengine.fileio import load
from mmengine.logging import print_log

from ..registry import TRANSFORMS
from ..structures.bev_grid import BEVGrid
from .info_collection import SkippedFrames, record_invalid_frame, report_skipped
from .lane_parsing import INFO_VERSION, LaneDataError, merge_curb_labels, unpack_lanes

#: ``ann_file`` value that takes the default info file when present (module docstring).
AUTO_ANN_FILE = 'auto'


def read_npy_shape(path: str) -> Tuple[int, ...]:
    """Shape stored in an ``.npy`` header, without reading the array.

    Args:
        path (str): local ``.npy`` file.

    Returns:
        tuple[int, ...]: the array shape.
    """
    with open(path, 'rb') as handle:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            shape, _, _ = np.lib.format.read_array_header_1_0(handle)
        else:
            shape, _, _ = np.lib.format.read_array_header_2_0(handle)
    return tuple(shape)


class BaseLaneDataset(BaseDataset):
    """Common base of :class:`OpenLaneDataset` and :class:`ApolloLaneDataset`.

    Args:
        skip_invalid (bool): skip (log and count) invalid frames instead of raising, both when
            the dataset is built and when a frame fails to load (then it is replaced, see the
            module docstring). Defaults to False.
        check_files (bool): check at start-up that images and height maps exist and that height
            maps have shape (2, H, W) (local file system only). Defaults to True.
        with_height_map (bool): the frames have height maps (``height_map_path`` is set and,
            with ``check_files``, checked). Defaults to True.
        bev_grid (dict, optional): BEV grid config; when given the height-map check requires
            exactly (2, H, W) of this grid, otherwise any (2, H, W).
        merge_curb_categories (bool): label 21 (right curb) becomes 20. Defaults to True.
        drop_invisible_points (bool): when scanning raw annotations, drop lane points with
            visibility <= 0 (never read by the targets or the evaluator). Defaults to False.
        num_workers (int): processes used to scan raw annotations. Defaults to 0.
        **kwargs: :class:`mmengine.dataset.BaseDataset` arguments (``ann_file``: an info file,
            ``''`` to scan, or ``'auto'``, see the module docstring; ``data_root``,
            ``data_prefix``, ``pipeline``, ``test_mode``, ``indices``, ...).
    """

    #: ``metainfo['dataset']`` an info file must carry.
    DATASET_NAME = ''

    def __init__(self,
                 skip_invalid: bool = False,
                 check_files: bool = True,
                 with_height_map: bool = True,
                 bev_grid: Optional[Union[dict, BEVGrid]] = None,
                 merge_curb_categories: bool = True,
                 drop_invisible_points: bool = False,
                 num_workers: int = 0,
                 pipeline: Optional[List[Union[dict, Any]]] = None,
                 **kwargs) -> None:
        self.skip_invalid = skip_invalid
        self.check_files = check_files
        self.with_height_map = with_height_map
        self.bev_grid = None if bev_grid is None else BEVGrid.from_cfg(bev_grid)
        self.merge_curb_categories = merge_curb_categories
        self.drop_invisible_points = drop_invisible_points
        self.num_workers = num_workers
        self.skipped_frames: SkippedFrames = []
        self.num_load_skipped = 0
        self._load_failure: Optional[str] = None
        transforms = [TRANSFORMS.build(t) if isinstance(t, dict) else t for t in pipeline or []]
        if kwargs.get('ann_file') == AUTO_ANN_FILE:
            kwargs['ann_file'] = self._find_info_file(kwargs.get('data_root') or '')
        super().__init__(pipeline=transforms, **kwargs)
        # Metrics read it from dataset_meta (OpenLaneMetric resolves its lists against it).
        self._metainfo['data_root'] = self.data_root

    @property
    def num_skipped(self) -> int:
        """Number of frames skipped as invalid while loading."""
        return len(self.skipped_frames)

    def _find_info_file(self, data_root: str) -> str:
        """``ann_file='auto'``: the default info file (relative to ``data_root``, which
        mmengine joins) if it exists in ``data_root``, else ''."""
        name = self.default_info_file()
        path = osp.join(data_root, name)
        if osp.isfile(path):
            print_log(f'{self.describe()}: ann_file=auto: using the info file {path}',
                      logger='current')
            return name
        print_log(f'{self.describe()}: ann_file=auto: no info file {path} (make it with '
                  'tools/create_data.py): parsing the annotations', logger='current')
        return ''

    # ------------------------------------------------------------- subclass hooks
    def default_info_file(self) -> str:
        """Name of this dataset's info file as ``tools/create_data.py`` writes it (relative to
        the data root), which ``ann_file='auto'`` looks for."""
        raise NotImplementedError(f'{type(self).__name__} must implement default_info_file')

    def scan_raw_infos(self) -> Tuple[List[Dict[str, Any]], SkippedFrames]:
        """Parse the raw annotations (no info file); returns raw infos and skipped frames."""
        raise NotImplementedError(f'{type(self).__name__} must implement scan_raw_infos')

    def check_info_metainfo(self, metainfo: Dict[str, Any]) -> None:
        """Check that an info file's metainfo matches this dataset's arguments."""

    def select_raw_infos(self, raw_infos: List[Dict[str, Any]],
                         skipped: SkippedFrames) -> List[Dict[str, Any]]:
        """Subset of the raw infos to use (e.g. a scenario list); default all."""
        return raw_infos

    def describe(self) -> str:
        """Short name used in log messages."""
        return type(self).__name__

    # ------------------------------------------------------------------- loading
    def load_info_file(self) -> List[Dict[str, Any]]:
        """Read ``self.ann_file`` and check its format and metainfo.

        Returns:
            list[dict]: the raw infos.
        """
        if not osp.isfile(self.ann_file):
            raise FileNotFoundError(f'{self.describe()}: ann_file {self.ann_file} does not exist '
                                    f'(resolved to {osp.abspath(self.ann_file)})')
        content = load(self.ann_file)
        if (not isinstance(content, dict) or 'metainfo' not in content
                or 'data_list' not in content):
            raise LaneDataError(f'{self.ann_file}: an info file must be a dict with "metainfo" '
                                'and "data_list" (create it with tools/create_data.py)')
        metainfo = content['metainfo']
        if metainfo.get('dataset') != self.DATASET_NAME:
            raise LaneDataError(f'{self.ann_file}: field "metainfo.dataset" is '
                                f'{metainfo.get("dataset")!r}, expected {self.DATASET_NAME!r}')
        if metainfo.get('info_version') != INFO_VERSION:
            raise LaneDataError(f'{self.ann_file}: field "metainfo.info_version" is '
                                f'{metainfo.get("info_version")!r}, expected {INFO_VERSION}; '
                                'recreate it with tools/create_data.py')
        self.check_info_metainfo(metainfo)
        for key, value in metainfo.items():
            self._metainfo.setdefault(key, value)
        return content['data_list']

    def load_data_list(self) -> List[dict]:
        """Raw infos (info file or scan) -> validated data infos, skipping per ``skip_invalid``.

        Returns:
            list[dict]: data infos in the packed lane layout (unpacked by
            :meth:`get_data_info`).
        """
        if self.ann_file:
            raw_infos, skipped = self.load_info_file(), []
        else:
            raw_infos, skipped = self.scan_raw_infos()
        raw_infos = self.select_raw_infos(raw_infos, skipped)
        data_list = []
        for raw_info in raw_infos:
            data_info = self.parse_data_info(raw_info)
            problem = self.check_frame_files(data_info) if self.check_files else None
            if problem is not None:
                record_invalid_frame(problem, data_info['file_path'], self.skip_invalid, skipped)
                continue
            data_list.append(data_info)
        self.skipped_frames = skipped
        self._metainfo['merge_curb_categories'] = self.merge_curb_categories
        self._metainfo['skip_invalid'] = self.skip_invalid
        self._metainfo['num_invalid_frames'] = len(skipped) + int(
            self._metainfo.get('num_skipped', 0))
        report_skipped(self.describe(), len(data_list), skipped, self.skip_invalid)
        return data_list

    def parse_data_info(self, raw_data_info: dict) -> dict:
        """Join the relative paths with their prefixes and apply the label mapping.

        Args:
            raw_data_info (dict): a raw info (``lane_parsing`` module docstring).

        Returns:
            dict: the data info (still packed), with absolute ``img_path`` and
            ``height_map_path`` (None without height maps) and merged ``lane_labels``.
        """
        info = dict(raw_data_info)
        info['img_path'] = osp.join(self.data_prefix.get('img', ''), info['img_path'])
        if self.with_height_map:
            info['height_map_path'] = osp.join(self.data_prefix.get('height_map', ''),
                                               info['height_map_path'])
        else:
            info['height_map_path'] = None
        if self.merge_curb_categories:
            info['lane_labels'] = merge_curb_labels(info['lane_labels'])
        return info

    def check_frame_files(self, data_info: dict) -> Optional[str]:
        """Problem with a frame's files, or None when they are fine.

        Args:
            data_info (dict): a data info from :meth:`parse_data_info`.

        Returns:
            str or None: an error message naming the file and what is wrong.
        """
        if not osp.isfile(data_info['img_path']):
            return f'{data_info["img_path"]}: image file (field "img_path") does not exist'
        if osp.getsize(data_info['img_path']) == 0:
            return f'{data_info["img_path"]}: image file (field "img_path") is empty (0 bytes)'
        path = data_info['height_map_path']
        if path is None:
            return None
        if not osp.isfile(path):
            return f'{path}: height map file (field "height_map_path") does not exist'
        if osp.getsize(path) == 0:
            return f'{path}: height map file (field "height_map_path") is empty (0 bytes)'
        try:
            shape = read_npy_shape(path)
        except (OSError, ValueError) as err:
            return f'{path}: height map file is not a valid .npy file ({err})'
        if self.bev_grid is not None:
            expected_ok = shape == (2, *self.bev_grid.shape)
            expected = f'(2, {self.bev_grid.num_rows}, {self.bev_grid.num_cols})'
        else:
            expected_ok = len(shape) == 3 and shape[0] == 2
            expected = '(2, H, W)'
        if not expected_ok:
            return f'{path}: height map has shape {shape}, expected {expected}'
        return None

    def _serialize_data(self) -> Tuple[np.ndarray, np.ndarray]:
        """Serialise the data list, with the lane points in two dataset-wide arrays.

        mmengine pickles every data info into one byte buffer; pickling each frame's point
        arrays dominates the start-up of a large dataset, so the packed points and visibilities
        are concatenated into ``self._lane_points`` / ``self._lane_visibility`` first and each
        info keeps only its ``_lane_point_range`` (start, stop), which survives ``get_subset``.
        An empty data list (e.g. an empty scenario list) serialises to empty buffers.
        """
        if not self.data_list:
            self._lane_points = np.zeros((0, 3), np.float32)
            self._lane_visibility = np.zeros((0, ), np.float32)
            return np.zeros(0, np.uint8), np.zeros(0, np.int64)
        ranges, start = [], 0
        for info in self.data_list:
            stop = start + len(info['lane_points_packed'])
            ranges.append((start, stop))
            start = stop
        self._lane_points = np.concatenate([np.zeros(
            (0, 3), np.float32)] + [info.pop('lane_points_packed') for info in self.data_list])
        self._lane_visibility = np.concatenate([np.zeros(
            (0, ), np.float32)] + [info.pop('lane_visibility_packed') for info in self.data_list])
        for info, point_range in zip(self.data_list, ranges):
            info['_lane_point_range'] = point_range
        return super()._serialize_data()

    def get_data_info(self, idx: int) -> dict:
        """Data info of frame ``idx`` with per-lane lists.

        Returns:
            dict: keys ``img_path``, ``file_path``, ``intrinsic`` (3, 3) of the original image,
            ``ground2cam`` (4, 4), ``height_map_path``, ``lanes_3d`` (list of (n_i, 3) float32
            ground-frame points), ``lane_visibility`` (list of (n_i,) float32),
            ``lane_labels`` (N,) int64, ``segment``, ``timestamp``, ``sample_idx`` and the
            dataset-specific keys.
        """
        info = super().get_data_info(idx)
        if '_lane_point_range' in info:
            start, stop = info.pop('_lane_point_range')
            info['lane_points_packed'] = self._lane_points[start:stop].copy()
            info['lane_visibility_packed'] = self._lane_visibility[start:stop].copy()
        return unpack_lanes(info)

    # ---------------------------------------------------------- runtime faults
    def prepare_data(self, idx: int) -> Any:
        """The pipeline's output for frame ``idx``; None when it fails and is skipped.

        A :class:`LaneDataError` raised by the pipeline propagates unless ``skip_invalid``;
        then it is logged and counted, and None asks :meth:`__getitem__` for another frame.
        """
        try:
            return super().prepare_data(idx)
        except LaneDataError as err:
            if not self.skip_invalid:
                raise
            self.num_load_skipped += 1
            self._load_failure = str(err)
            print_log(f'{self.describe()}: skipping frame {idx} that failed to load '
                      f'(skip_invalid=True, {self.num_load_skipped} in this process): {err}',
                      logger='current', level=logging.WARNING)
            return None

    def __getitem__(self, idx: int) -> dict:
        """Frame ``idx`` after the pipeline, replacing frames that fail to load when skipping.

        Training draws a random replacement (mmengine's ``_rand_another``), test mode takes the
        next frame, so evaluation stays deterministic and the metrics, which drop repeated
        frames, count the skipped one as not seen. At most ``max_refetch`` replacements.

        Returns:
            dict: the pipeline output; its data sample's ``skipped_frames`` metainfo lists the
            ``file_path`` of every frame it replaces.
        """
        if not self._fully_initialized:
            self.full_init()
        skipped: List[str] = []
        failed = set()
        candidate = idx
        for _ in range(self.max_refetch + 1):
            self._load_failure = None
            data = self.prepare_data(candidate)
            if data is not None:
                if skipped:
                    self._mark_replacement(data, skipped)
                return data
            if self._load_failure is None:
                if self.test_mode:
                    raise RuntimeError(f'{self.describe()}: the test pipeline returned None for '
                                       f'frame {candidate}')
            else:
                failed.add(candidate)
                skipped.append(self.get_data_info(candidate)['file_path'])
            if len(failed) >= len(self):
                break
            candidate = ((candidate + 1) % len(self) if self.test_mode else
                         self._random_replacement(failed))
        raise LaneDataError(f'{self.describe()}: no frame could be loaded after '
                            f'{self.max_refetch} replacements (max_refetch); last error: '
                            f'{self._load_failure}')

    def _random_replacement(self, failed: set) -> int:
        """A random frame index (mmengine's ``_rand_another``) other than the frames that
        failed to load during this ``__getitem__`` call (``failed`` is smaller than the set)."""
        while True:
            candidate = self._rand_another()
            if candidate not in failed:
                return candidate

    @staticmethod
    def _mark_replacement(data: Any, skipped: List[str]) -> None:
        """Record the skipped frames in the data sample(s) of a replacement."""
        samples = data.get('data_samples') if isinstance(data, dict) else None
        for sample in samples if isinstance(samples, (list, tuple)) else [samples]:
            if hasattr(sample, 'set_metainfo'):
                sample.set_metainfo(dict(skipped_frames=list(skipped)))
