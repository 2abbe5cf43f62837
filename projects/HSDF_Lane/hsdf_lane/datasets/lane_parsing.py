# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Parsing of OpenLane / Apollo-Sim lane annotations into raw infos.

Shared by the datasets (scan mode) and the info-file converters. The field rules are those of
the torch-free core, which the evaluation applies to its GT files too, so the datasets, the
converters and the evaluation accept and reject exactly the same files with the same message:
:mod:`projects.HSDF_Lane.hsdf_lane_core.openlane_annotation` (OpenLane JSON) and
:mod:`projects.HSDF_Lane.hsdf_lane_core.apollo_jsonl` (Gen-LaneNet JSONL lines). Every problem
raises :class:`LaneDataError` (defined there, in ``hsdf_lane_core.input_errors``) whose message
starts with the file (and JSONL line) and names the offending field. This module adds what
only the datasets need: the frame path must look like ``<folder>/<file>.jpg`` (it gives the
segment and the height-map path) and, when scanning, match the annotation's location.

One parsed frame (a *raw info*, the unit stored in the info files) holds ground-frame lanes in
a packed form, one array for all points of the frame, which keeps the info file and mmengine's
serialised ``data_list`` small and fast:

* ``file_path`` (str): evaluation join key (OpenLane ``<split>/<segment>/<ts>.jpg``, Apollo
  ``raw_file``); ``img_path`` and ``height_map_path`` (str): relative to the dataset's image and
  height-map prefixes; ``segment``, ``timestamp`` (str).
* ``intrinsic`` (3, 3) float64 K of the original image; ``ground2cam`` (4, 4) float64;
  ``extrinsic`` (4, 4) float64 (OpenLane only, the raw Waymo camera -> vehicle matrix).
* ``lane_points_packed`` (M, 3) float32 ground-frame points (x right, y forward, z up) of all
  lanes, ``lane_visibility_packed`` (M,) float32, ``lane_point_counts`` (N,) int64,
  ``lane_labels`` (N,) int64 raw category ids.

:func:`unpack_lanes` turns the packed arrays into the per-lane lists the pipeline reads.
"""
import os.path as osp
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from ...hsdf_lane_core.apollo_jsonl import ApolloGTLine, convert_apollo_record, decode_apollo_line
from ...hsdf_lane_core.input_errors import LaneDataError, LaneFileMissingError
from ...hsdf_lane_core.openlane_annotation import (OPENLANE_CATEGORIES, OPENLANE_UNKNOWN_CATEGORY,
                                                   OpenLaneAnnotation, check_intrinsic,
                                                   read_openlane_annotation,
                                                   validate_openlane_annotation)
from ..structures.camera_frames import (apollo_ground2cam, openlane_ground2cam,
                                        openlane_lane_to_ground)

__all__ = [
    'OPENLANE_CATEGORIES', 'OPENLANE_UNKNOWN_CATEGORY', 'CURB_MERGE_SOURCE', 'CURB_MERGE_TARGET',
    'APOLLO_LANE_CATEGORY', 'APOLLO_INTRINSIC', 'INFO_VERSION', 'LaneDataError',
    'LaneFileMissingError', 'check_intrinsic', 'pack_lanes', 'unpack_lanes', 'merge_curb_labels',
    'parse_openlane_annotation', 'load_openlane_json', 'parse_apollo_record', 'parse_apollo_line'
]

#: ``merge_curb_categories``: right curb (21) becomes left curb (20), as PersFormer/LATR do.
CURB_MERGE_SOURCE, CURB_MERGE_TARGET = 21, 20

#: Apollo-Sim has one lane-line class; its lanes get this label.
APOLLO_LANE_CATEGORY = 1
#: Fixed Apollo-Sim intrinsics of the 1920 x 1080 images (docs/frames_and_cameras.md "Apollo-Sim").
APOLLO_INTRINSIC = np.array([[2015., 0., 960.], [0., 2015., 540.], [0., 0., 1.]])

#: Version of the raw-info layout written into info files (``metainfo['info_version']``).
INFO_VERSION = 1


def pack_lanes(points: Sequence[np.ndarray],
               visibility: Sequence[np.ndarray],
               labels: Sequence[int],
               drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Pack per-lane arrays into the raw-info layout (see the module docstring).

    Args:
        points (Sequence[np.ndarray]): N arrays (n_i, 3), ground frame.
        visibility (Sequence[np.ndarray]): N arrays (n_i,).
        labels (Sequence[int]): N category ids.
        drop_invisible_points (bool): drop points with visibility <= 0 (the points the
            evaluator and the target generators never read). A lane without visible points is
            kept, with 0 points. Defaults to False.

    Returns:
        dict: ``lane_points_packed`` (M, 3) float32, ``lane_visibility_packed`` (M,) float32,
        ``lane_point_counts`` (N,) int64, ``lane_labels`` (N,) int64.
    """
    if drop_invisible_points:
        keep = [vis > 0 for vis in visibility]
        points = [pts[k] for pts, k in zip(points, keep)]
        visibility = [vis[k] for vis, k in zip(visibility, keep)]
    counts = np.array([len(pts) for pts in points], dtype=np.int64)
    if len(points):
        packed_points = np.concatenate(points).astype(np.float32).reshape(-1, 3)
        packed_vis = np.concatenate(visibility).astype(np.float32)
    else:
        packed_points = np.zeros((0, 3), np.float32)
        packed_vis = np.zeros((0, ), np.float32)
    return dict(lane_points_packed=packed_points,
                lane_visibility_packed=packed_vis,
                lane_point_counts=counts,
                lane_labels=np.asarray(labels, np.int64).reshape(-1))


def unpack_lanes(info: Dict[str, Any]) -> Dict[str, Any]:
    """Replace the packed lane arrays of ``info`` (in place) by per-lane lists.

    Args:
        info (dict): a raw info or data info holding the packed keys.

    Returns:
        dict: the same dict with ``lanes_3d`` (list of (n_i, 3) float32), ``lane_visibility``
        (list of (n_i,) float32) and ``lane_labels`` (N,) int64, packed keys removed.
    """
    points = info.pop('lane_points_packed')
    visibility = info.pop('lane_visibility_packed')
    splits = np.cumsum(info.pop('lane_point_counts'))[:-1]
    info['lanes_3d'] = np.split(points, splits) if len(info['lane_labels']) else []
    info['lane_visibility'] = (np.split(visibility, splits) if len(info['lane_labels']) else [])
    return info


def merge_curb_labels(labels: np.ndarray) -> np.ndarray:
    """Map right-curb (21) to left-curb (20) labels, returning a new (N,) int64 array."""
    labels = np.array(labels, dtype=np.int64)
    labels[labels == CURB_MERGE_SOURCE] = CURB_MERGE_TARGET
    return labels


def _split_frame_path(file_path: str, source: str) -> List[str]:
    """Components of ``<...>/<segment>/<name>.jpg``, LaneDataError when too short."""
    parts = file_path.replace('\\', '/').split('/')
    if len(parts) < 2 or not parts[-1]:
        raise LaneDataError(f'{source}: frame path "{file_path}" must look like '
                            '<folder>/<file>.jpg')
    return parts


def _openlane_info(annotation: OpenLaneAnnotation, source: str, expected_file_path: Optional[str],
                   drop_invisible_points: bool) -> Dict[str, Any]:
    """The raw info of a validated annotation (lanes converted to the ground frame)."""
    file_path = annotation.file_path
    if expected_file_path is not None and file_path != expected_file_path:
        raise LaneDataError(f'{source}: field "file_path" is "{file_path}" but the annotation '
                            f'location implies "{expected_file_path}"')
    parts = _split_frame_path(file_path, source)
    extrinsic = annotation.extrinsic
    info = dict(file_path=file_path,
                img_path=file_path,
                height_map_path=osp.join(f'heightmap_{parts[0]}', *parts[1:-1],
                                         osp.splitext(parts[-1])[0] + '.npy'),
                segment=parts[-2],
                timestamp=osp.splitext(parts[-1])[0],
                intrinsic=annotation.intrinsic,
                extrinsic=extrinsic,
                ground2cam=openlane_ground2cam(extrinsic))
    info.update(
        pack_lanes([openlane_lane_to_ground(xyz, extrinsic) for xyz in annotation.xyz],
                   annotation.visibility, annotation.categories, drop_invisible_points))
    return info


def parse_openlane_annotation(data: Any,
                              source: str,
                              expected_file_path: Optional[str] = None,
                              drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Validate one OpenLane annotation JSON and convert its lanes to the ground frame.

    Args:
        data: the decoded JSON object.
        source (str): the JSON file, used in error messages.
        expected_file_path (str, optional): ``<split>/<segment>/<ts>.jpg`` derived from the
            JSON's location; the ``file_path`` field must equal it.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: a raw info (module docstring); ``height_map_path`` is
        ``heightmap_<split>/<segment>/<ts>.npy``.
    """
    return _openlane_info(validate_openlane_annotation(data, source), source, expected_file_path,
                          drop_invisible_points)


def load_openlane_json(json_path: str,
                       expected_file_path: Optional[str] = None,
                       drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Read and parse one OpenLane annotation file (see :func:`parse_openlane_annotation`).

    Args:
        json_path (str): path of the annotation JSON.
        expected_file_path (str, optional): the frame's ``<split>/<segment>/<ts>.jpg``.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: the raw info.
    """
    return _openlane_info(read_openlane_annotation(json_path), json_path, expected_file_path,
                          drop_invisible_points)


def _apollo_info(line: ApolloGTLine, source: str, drop_invisible_points: bool) -> Dict[str, Any]:
    """The raw info of a checked Apollo-Sim label line."""
    parts = _split_frame_path(line.raw_file, source)
    points = [np.array(lane, dtype=np.float64).reshape(-1, 3) for lane in line.laneLines]
    visibility = [np.array(vis, dtype=np.float64) for vis in line.laneLines_visibility]
    info = dict(file_path=line.raw_file,
                img_path=line.raw_file,
                height_map_path=osp.join(parts[-2], osp.splitext(parts[-1])[0] + '.npy'),
                segment=parts[-2],
                timestamp=osp.splitext(parts[-1])[0],
                intrinsic=APOLLO_INTRINSIC.copy(),
                ground2cam=apollo_ground2cam(line.cam_height, line.cam_pitch),
                cam_height=line.cam_height,
                cam_pitch=line.cam_pitch)
    info.update(
        pack_lanes(points, visibility, [APOLLO_LANE_CATEGORY] * len(points), drop_invisible_points))
    return info


def parse_apollo_record(record: Any,
                        source: str,
                        drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Validate one decoded Apollo-Sim JSONL record (``laneline_label.json`` / split-file line).

    Args:
        record: the decoded JSON object of one line.
        source (str): ``<file>:<line>``, used in error messages.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: a raw info; ``img_path`` is ``raw_file``, ``height_map_path`` is
        ``<folder>/<id>.npy`` (relative to the ``map`` prefix), ``segment`` the image folder,
        ``timestamp`` the image id, plus ``cam_height`` and ``cam_pitch``.
    """
    return _apollo_info(convert_apollo_record(record, source), source, drop_invisible_points)


def parse_apollo_line(line: Union[bytes, str],
                      source: str,
                      drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Decode one JSONL line (the core's reader, as the evaluation) into a raw info.

    Args:
        line (bytes | str): the line.
        source (str): ``<file>:<line>``, used in error messages.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: a raw info (see :func:`parse_apollo_record`).
    """
    return _apollo_info(decode_apollo_line(line, source), source, drop_invisible_points)
