# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""BEV lane maps -> 3D lane polylines in the ground frame: the official post-processing
(docs/paper_vs_official.md, "Post-processing")."""
from typing import List, Mapping, Optional, Tuple, Union

import numpy as np
import torch
from mmengine.structures import InstanceData
from scipy.special import expit

from ...registry import TASK_UTILS
from ...structures import BEVGrid

ArrayOrTensor = Union[np.ndarray, torch.Tensor]
_ROW_COORDINATES = ('center', 'top_edge')
_CLUSTER_ORDERS = ('far_first', 'near_first')
_OUTPUT_KEYS = ('seg', 'embedding', 'offset', 'height')
# greedy_row_cluster: chunk sizes in pixels, and the largest pixels x touched-clusters product
_MIN_CHUNK, _MAX_CHUNK, _PASS_BUDGET = 32, 512, 4096


def greedy_row_cluster(embeddings: np.ndarray, rows: np.ndarray, margin: float) -> np.ndarray:
    """The official greedy sequential embedding clustering, computed a few BEV rows at a time.

    The official ``naive_cluster_nd`` visits the lane pixels one by one in raster order (row 0
    first, columns left to right): a pixel joins the nearest existing cluster centre if its
    Euclidean embedding distance is ``< margin`` (that centre's running mean then takes the
    pixel in), else it starts a new cluster. This function returns **the same clusters** without a
    Python loop over pixels; it works on chunks of whole rows (32 to 512 pixels, adapted to how
    fast the chunks converge and to the number of clusters they touch):

    * the decision of pixel ``i`` is a function ``f_i`` of the centres at the start of the
      chunk and of the decisions of the chunk's earlier pixels (they move centres and create
      clusters). :class:`_RowChunk` evaluates ``f`` for all pixels of the chunk at once from a
      candidate assignment (prefix sums give every pixel the centres it would see);
    * starting from the assignment against the chunk-start centres, ``labels <- f(labels)`` is
      iterated until it stops changing. A fixed point of ``f`` is the sequential result (by
      induction over ``i``), and after ``t`` passes the decisions up to the first one that
      changed are final, so a chunk that needs more than two passes is cut after its last
      final row and the next chunk starts there.

    The centres are ``sum / count`` with the sums rounded as a row-by-row evaluation forms them
    (the sums of the earlier rows accumulated pixel by pixel, plus the prefix sum inside the
    pixel's row), so the labels are identical, bit for bit, to a row-at-a-time fixed point
    (``tests/test_models/test_task_modules/test_lane_clustering_equivalence.py``). The only
    possible difference from the per-pixel code is floating-point rounding: an incremental mean
    there could flip a distance that ties with ``margin`` to within ~1e-15.

    Args:
        embeddings (np.ndarray): (N, D) embeddings of the lane pixels in raster order.
        rows (np.ndarray): (N,) BEV row of each pixel, non-decreasing (any non-decreasing row
            key works, e.g. the row of a vertically flipped map to visit the near rows first).
        margin (float): distance threshold (> 0).

    Returns:
        np.ndarray: (N,) int64 cluster id of each pixel, numbered 0.. in creation order.
    """
    if margin <= 0:
        raise ValueError(f'greedy_row_cluster: margin must be > 0, got {margin}')
    embeddings = np.asarray(embeddings, dtype=np.float64)
    rows = np.asarray(rows)
    num_pixels = embeddings.shape[0]
    labels = np.full(num_pixels, -1, dtype=np.int64)
    if num_pixels == 0:
        return labels
    if embeddings.ndim != 2 or rows.shape != (num_pixels, ) or np.any(np.diff(rows) < 0):
        raise ValueError('greedy_row_cluster: rows must be a non-decreasing (N,) array matching '
                         f'(N, D) embeddings, got {rows.shape} and {embeddings.shape}')
    clusters = _Clusters(embeddings.shape)
    bounds = np.r_[np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]]), num_pixels]
    first_row, chunk_size = 0, _MIN_CHUNK
    while first_row < bounds.size - 1:
        last_row = max(first_row + 1,
                       int(np.searchsorted(bounds, bounds[first_row] + chunk_size, 'right')) - 1)
        start, end = int(bounds[first_row]), int(bounds[last_row])
        chunk_labels, passes = _RowChunk(embeddings[start:end], rows[start:end],
                                         clusters).solve(margin)
        end = start + chunk_labels.size
        touched = clusters.commit(embeddings[start:end], chunk_labels)
        labels[start:end] = chunk_labels
        first_row = int(np.searchsorted(bounds, end))
        if passes == 1:
            chunk_size = min(2 * chunk_size, _MAX_CHUNK)
        elif passes > 2:
            chunk_size = max(chunk_size // 2, _MIN_CHUNK)
        # a pass costs ~ pixels x touched clusters: keep that product bounded
        chunk_size = max(_MIN_CHUNK, min(chunk_size, _PASS_BUDGET // touched))
    return labels


class _Clusters:
    """Embedding sums, member counts and centres of the clusters made so far.

    Args:
        shape (tuple): (N, D) of the embeddings (at most N clusters).
    """

    def __init__(self, shape: Tuple[int, int]) -> None:
        self.sums = np.zeros(shape)
        self.counts = np.zeros(shape[0])
        self.centres = np.zeros(shape)
        self.num = 0

    def commit(self, embeddings: np.ndarray, labels: np.ndarray) -> int:
        """Add (P, D) pixels with final (P,) labels; returns the number of clusters touched."""
        np.add.at(self.sums, labels, embeddings)  # pixel by pixel, in order
        np.add.at(self.counts, labels, 1.0)
        touched = np.unique(labels)
        self.centres[touched] = self.sums[touched] / self.counts[touched, None]
        self.num = max(self.num, int(touched[-1]) + 1)
        return touched.size


class _RowChunk:
    """Whole BEV rows of lane pixels clustered against the clusters made before them.

    Args:
        embeddings (np.ndarray): (P, D) embeddings of the chunk's pixels, in visiting order.
        rows (np.ndarray): (P,) their non-decreasing row keys.
        clusters (_Clusters): the clusters of the pixels before the chunk.
    """

    def __init__(self, embeddings: np.ndarray, rows: np.ndarray, clusters: _Clusters) -> None:
        self.emb, self.clusters, self.num_old = embeddings, clusters, clusters.num
        # (P, K) distances to the chunk-start centres (those of the untouched clusters stay)
        self.base_dist = np.linalg.norm(
            embeddings[:, None, :] - clusters.centres[None, :self.num_old], axis=2)
        new_row = np.r_[True, rows[1:] != rows[:-1]]
        self.row_starts = np.flatnonzero(new_row)
        self.row_id = np.cumsum(new_row) - 1
        self.row_start = self.row_starts[self.row_id]  # (P,) chunk index of the row's start
        self.column = np.arange(embeddings.shape[0]) - self.row_start
        self.padded_shape = (self.row_starts.size, int(self.column.max()) + 1)

    def solve(self, margin: float) -> Tuple[np.ndarray, int]:
        """Fixed-point iteration -> ((P',) final labels of the first P' <= P pixels, passes)."""
        candidate = self.decisions(None, margin)
        for passes in range(1, self.emb.shape[0] + 1):
            updated = self.decisions(candidate, margin)
            changed = np.flatnonzero(updated != candidate)
            if changed.size == 0:
                return candidate, passes
            candidate = updated
            if passes >= 2:  # updated[:changed[0] + 1] is final: cut at the last row start
                cut = self.row_starts[np.searchsorted(self.row_starts, changed[0] + 1,
                                                      'right') - 1]
                if cut > 0:
                    return candidate[:cut], passes
        return candidate, self.emb.shape[0]

    def decisions(self, candidate: Optional[np.ndarray], margin: float) -> np.ndarray:
        """``f(candidate)``: (P,) decision of every pixel given the earlier pixels' candidate
        decisions (None: the chunk-start centres only); new clusters are numbered ``K, K + 1,
        ...`` in creation order."""
        size = self.emb.shape[0]
        if candidate is None:
            dist, ids = self.base_dist, np.arange(self.num_old)
        else:
            dist, ids, created = self._distances(candidate)
        if dist.shape[1]:
            nearest = dist.argmin(axis=1)  # first minimum: the lowest cluster id on ties
            joined = dist[np.arange(size), nearest] < margin
            nearest = ids[nearest]
        else:
            nearest = np.zeros(size, dtype=np.int64)
            joined = np.zeros(size, dtype=bool)
        if candidate is None:
            created = ~joined
        created_before = np.zeros(size, dtype=np.int64)
        created_before[1:] = np.cumsum(created)[:-1]
        return np.where(joined, nearest, self.num_old + created_before)

    def _distances(self, candidate: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P, K + T_new) distances to every existing centre as each pixel sees it, the
        cluster id of every column and the (P,) mask of the pixels that create a cluster."""
        clusters, num_old = self.clusters, self.num_old
        touched, first, inverse = np.unique(candidate, return_index=True, return_inverse=True)
        old, old_ids = touched < num_old, touched[touched < num_old]
        base_sums = np.zeros((touched.size, self.emb.shape[1]))
        base_counts = np.zeros(touched.size)
        base_sums[old], base_counts[old] = clusters.sums[old_ids], clusters.counts[old_ids]
        member = inverse[:, None] == np.arange(touched.size)  # (P, T)
        added = np.where(member[:, :, None], self.emb[:, None, :], 0.0)  # (P, T, D)
        # sums at each row start, accumulated pixel by pixel (as _Clusters.commit does) ...
        running = np.cumsum(np.concatenate([base_sums[None], added]), axis=0)
        # ... plus the exclusive prefix sum inside the pixel's row
        padded = np.zeros(self.padded_shape + added.shape[1:])
        padded[self.row_id, self.column] = added
        within = np.zeros_like(padded)
        within[:, 1:] = np.cumsum(padded, axis=1)[:, :-1]
        sums = running[self.row_start] + within[self.row_id, self.column]
        counts = np.cumsum(np.concatenate([base_counts[None], member]), axis=0)[:-1]
        centres = sums / np.maximum(counts, 1.0)[:, :, None]
        touched_dist = np.where(counts > 0,
                                np.linalg.norm(self.emb[:, None, :] - centres, axis=2), np.inf)
        dist = self.base_dist.copy()
        dist[:, old_ids] = touched_dist[:, old]
        dist = np.concatenate([dist, touched_dist[:, ~old]], axis=1)
        created = np.zeros(candidate.shape, dtype=bool)
        created[first[~old]] = True
        return dist, np.r_[np.arange(num_old), touched[~old]], created


@TASK_UTILS.register_module()
class LanePostProcessor:
    """Cluster the BEV lane pixels and lift every cluster to a 3D polyline.

    Steps (docs/paper_vs_official.md "Post-processing"), for one sample:

    1. lane pixels: segmentation logit ``>= seg_threshold`` (on the logit, no sigmoid);
    2. clustering of their embeddings with :func:`greedy_row_cluster` (``embedding_margin``),
       visiting the rows far to near (``cluster_order='far_first'``, the official raster order:
       row 0 is the far edge) or near to far (``'near_first'``); clusters with fewer than
       ``min_cluster_size`` pixels dropped;
    3. per cluster and BEV row: continuous column ``mean(col + sigmoid(offset))`` (the offset is
       the position inside the cell, 0 = left edge, 1 = right edge) and ``z = mean(height)`` over
       the cluster's pixels in that row; ``x = lateral_min + column * resolution`` (the official
       ``y_left = 12 - 0.5 * (col + offset)`` with ``x = -y_left``), ``y`` from the row: cell
       centre ``forward_max - (row + 0.5) * resolution`` (``'center'``) or the official top edge
       ``forward_max - row * resolution`` (``'top_edge'``, 0.25 m farther on the paper grid);
    4. points sorted by increasing ``y``; lanes with fewer than 2 rows dropped.

    The model predicts no lane category, so every lane gets ``default_label``. The official
    BEV-LaneDet-style evaluator ignores categories; under the OpenLane kit's category accuracy a
    constant label only hits the GT lanes of that category, so that number will be low.
    ``scores`` is the mean sigmoid segmentation probability over the lane's pixels.

    Args:
        bev_grid (dict | BEVGrid): the BEV grid of the maps.
        seg_threshold (float): threshold on the segmentation logit. Defaults to -1.5 (official
            base config; FPN -2.5, Apollo -1.7).
        embedding_margin (float): clustering distance threshold. Defaults to 6.5 (official base;
            FPN / Apollo 6.0).
        min_cluster_size (int): smallest kept cluster in pixels. Defaults to 10 (OpenLane;
            Apollo 15).
        row_coordinate (str): ``'center'`` or ``'top_edge'``. Defaults to ``'center'``.
        cluster_order (str): ``'far_first'`` (official) or ``'near_first'``. The greedy
            clustering seeds its cluster centres with the first rows it visits; near rows are
            the sharpest part of a BEV prediction, so seeding there keeps far, blurred pixels
            from founding or dragging the centres (its effect on the CPU demo:
            docs/cpu_demo.md). Defaults to ``'far_first'``.
        default_label (int): category id given to every lane. Defaults to 1 (OpenLane
            white-dash).
    """

    def __init__(self,
                 bev_grid: Union[dict, BEVGrid],
                 seg_threshold: float = -1.5,
                 embedding_margin: float = 6.5,
                 min_cluster_size: int = 10,
                 row_coordinate: str = 'center',
                 cluster_order: str = 'far_first',
                 default_label: int = 1) -> None:
        if row_coordinate not in _ROW_COORDINATES:
            raise ValueError(f'LanePostProcessor: row_coordinate must be one of '
                             f'{_ROW_COORDINATES}, got {row_coordinate!r}')
        if cluster_order not in _CLUSTER_ORDERS:
            raise ValueError(f'LanePostProcessor: cluster_order must be one of '
                             f'{_CLUSTER_ORDERS}, got {cluster_order!r}')
        if embedding_margin <= 0:
            raise ValueError(f'LanePostProcessor: embedding_margin must be > 0, got '
                             f'{embedding_margin}')
        if min_cluster_size < 1:
            raise ValueError(f'LanePostProcessor: min_cluster_size must be >= 1, got '
                             f'{min_cluster_size}')
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        self.seg_threshold = float(seg_threshold)
        self.embedding_margin = float(embedding_margin)
        self.min_cluster_size = int(min_cluster_size)
        self.row_coordinate = row_coordinate
        self.cluster_order = cluster_order
        self.default_label = int(default_label)

    def __call__(self, outputs: Mapping[str, ArrayOrTensor]) -> List[InstanceData]:
        """Post-process a batch.

        Args:
            outputs (Mapping[str, Tensor | np.ndarray]): ``seg`` (B, 1, H, W) logits,
                ``embedding`` (B, D, H, W), ``offset`` (B, 1, H, W) logits and ``height``
                (B, 1, H, W) or (B, H, W) metres, on any device.

        Returns:
            list[InstanceData]: one per sample, see :meth:`process_single`.
        """
        missing = [key for key in _OUTPUT_KEYS if key not in outputs]
        if missing:
            raise ValueError(f'LanePostProcessor: outputs is missing {missing} '
                             f'(has {sorted(outputs)})')
        maps = {key: _to_numpy(outputs[key]) for key in _OUTPUT_KEYS}
        batch = maps['seg'].shape[0]
        for key, value in maps.items():
            if value.ndim < 3 or value.shape[0] != batch:
                raise ValueError(f'LanePostProcessor: outputs[{key!r}] must be batched like '
                                 f"outputs['seg'] {maps['seg'].shape}, got {value.shape}")
        return [
            self.process_single(maps['seg'][i], maps['embedding'][i], maps['offset'][i],
                                maps['height'][i]) for i in range(batch)
        ]

    def process_single(self, seg: ArrayOrTensor, embedding: ArrayOrTensor, offset: ArrayOrTensor,
                       height: ArrayOrTensor) -> InstanceData:
        """Post-process one sample.

        Args:
            seg (Tensor | np.ndarray): (1, H, W) or (H, W) segmentation logits.
            embedding (Tensor | np.ndarray): (D, H, W) embeddings.
            offset (Tensor | np.ndarray): (1, H, W) or (H, W) lateral offset logits.
            height (Tensor | np.ndarray): (1, H, W) or (H, W) height map in metres.

        Returns:
            InstanceData: ``points`` list of (n_i, 3) float64 ground-frame arrays (x right,
            y forward, z up, increasing y), ``scores`` (L,) float64, ``labels`` (L,) int64;
            lanes in the clusters' creation order (their first pixel in the visiting order).
        """
        grid_shape = self.bev_grid.shape
        seg = self._single_channel('seg', seg, grid_shape)
        offset = self._single_channel('offset', offset, grid_shape)
        height = self._single_channel('height', height, grid_shape)
        embedding = _to_numpy(embedding)
        if embedding.ndim != 3 or embedding.shape[1:] != grid_shape:
            raise ValueError(f'LanePostProcessor: embedding must be (D, {grid_shape[0]}, '
                             f'{grid_shape[1]}), got {embedding.shape}')
        # visit_rows: the row key of the visiting order (raster order of the map, or of the
        # row-flipped map for near-first)
        if self.cluster_order == 'near_first':
            visit_rows, cols = np.nonzero(seg[::-1] >= self.seg_threshold)
            rows = grid_shape[0] - 1 - visit_rows
        else:
            rows, cols = np.nonzero(seg >= self.seg_threshold)
            visit_rows = rows
        labels = greedy_row_cluster(embedding[:, rows, cols].T, visit_rows,
                                    self.embedding_margin)
        sizes = np.bincount(labels, minlength=1)
        keep = sizes[labels] >= self.min_cluster_size
        rows, cols, labels = rows[keep], cols[keep], labels[keep]
        columns = cols + expit(offset[rows, cols])
        lanes = self._lift(labels, rows, columns, height[rows, cols], expit(seg[rows, cols]))
        points = [lane[0] for lane in lanes]
        return InstanceData(points=points,
                            scores=np.array([lane[1] for lane in lanes], dtype=np.float64),
                            labels=np.full(len(points), self.default_label, dtype=np.int64))

    def _lift(self, labels: np.ndarray, rows: np.ndarray, columns: np.ndarray, heights: np.ndarray,
              probs: np.ndarray) -> List[Tuple[np.ndarray, float]]:
        """Per-row means of every cluster -> list of ((n, 3) points, score).

        Args:
            labels (np.ndarray): (P,) cluster id of every kept lane pixel.
            rows (np.ndarray): (P,) BEV row of every pixel.
            columns (np.ndarray): (P,) continuous column ``col + sigmoid(offset)``.
            heights (np.ndarray): (P,) height map value of every pixel.
            probs (np.ndarray): (P,) segmentation probability of every pixel.

        Returns:
            list[tuple[np.ndarray, float]]: per kept lane, its (n, 3) points in increasing y
            and its score.
        """
        if labels.size == 0:
            return []
        num_rows = self.bev_grid.num_rows
        lane_ids, lane_index = np.unique(labels, return_inverse=True)
        lane_scores = np.bincount(lane_index, probs) / np.bincount(lane_index)
        cell_keys, cell_index = np.unique(lane_index * num_rows + rows, return_inverse=True)
        cell_counts = np.bincount(cell_index)
        mean_column = np.bincount(cell_index, columns) / cell_counts
        mean_height = np.bincount(cell_index, heights) / cell_counts
        key_lane, key_row = np.divmod(cell_keys, num_rows)
        row_position = key_row + (0.5 if self.row_coordinate == 'center' else 0.0)
        x, y = self.bev_grid.grid_to_ground(row_position, mean_column)
        cell_points = np.stack([x, y, mean_height], axis=1)
        lanes = []
        bounds = np.searchsorted(key_lane, np.arange(lane_ids.size + 1))
        for lane, (start, end) in enumerate(zip(bounds[:-1], bounds[1:])):
            if end - start < 2:
                continue
            lanes.append((cell_points[start:end][::-1].copy(), float(lane_scores[lane])))
        return lanes

    @staticmethod
    def _single_channel(name: str, value: ArrayOrTensor, grid_shape: Tuple[int, int]) -> np.ndarray:
        """(1, H, W) or (H, W) map -> (H, W) float64 array, checked against the grid."""
        array = _to_numpy(value)
        if array.ndim == 3 and array.shape[0] == 1:
            array = array[0]
        if array.shape != grid_shape:
            raise ValueError(f'LanePostProcessor: {name} must be (1, {grid_shape[0]}, '
                             f'{grid_shape[1]}) to match bev_grid, got {tuple(value.shape)}')
        return array


def _to_numpy(value: ArrayOrTensor) -> np.ndarray:
    """Tensor on any device (or array) -> float64 NumPy array on the CPU."""
    if isinstance(value, torch.Tensor):
        value = value.detach().to(device='cpu', dtype=torch.float64).numpy()
    return np.asarray(value, dtype=np.float64)
