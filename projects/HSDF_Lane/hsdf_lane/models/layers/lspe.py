# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Lane-aware Semantic Positional Encoding (LSPE, paper Sec. 3.4 and the supplement).

``p_bev = p_geo + p_sem`` with ``p_sem(x, y) = M(x, y) * v``: the predicted lane heatmap ``M``
modulates a single learned vector ``v`` in R^C, initialised N(0, 0.02^2). The alternatives of the
supplement's LSPE design table (rows A-C) are selectable with ``semantic_encoding``; see
``docs/paper_experiments.md``.
"""
import math
from typing import Mapping, Optional, Union

import torch
from mmengine.model import BaseModule
from torch import Tensor, nn

from ...registry import MODELS
from ...structures.bev_grid import BEVGrid
from ..utils.fourier_encoding import fourier_encode

GEO_ENCODINGS = ('learned', 'height')
SEMANTIC_ENCODINGS = ('vector', 'none', 'mlp', 'concat')


@MODELS.register_module()
class LSPE(BaseModule):
    """Lane-aware Semantic Positional Encoding of the BEV queries.

    Two geometric encodings ``p_geo`` are available (``geo_encoding``):

    * ``'learned'`` (the official code, docs/paper_vs_official.md "Transformer and LSPE"): two
      learned tables,
      ``column_embedding`` with W rows and ``row_embedding`` with H rows, each C/2 wide and
      initialised U[0, 1). Channel ``[:C/2]`` of a cell is its column's entry and ``[C/2:]`` its
      row's entry. The height map is **not** read. (Official names: ``row_embed`` (48 entries)
      holds our ``column_embedding`` and ``col_embed`` (200 entries) our ``row_embedding``.)
      It has ``(H + W) * C / 2`` parameters, 126,976 for the 200 x 48 grid at C = 1024.
    * ``'height'`` (the paper's text: ``p_geo`` is derived from the height map ``H``): NeRF-style
      Fourier features of the cell's normalised ``(x, y, H(x, y))``, i.e. the raw coordinates
      followed by ``sin(pi 2^l c)`` and ``cos(pi 2^l c)`` for ``l < num_frequencies``, mapped to C
      channels by one learned ``Linear``. We chose a learned projection over a fixed split of the
      C channels among the three coordinates because (a) C = 1024 or 256 is not divisible by 3
      (or by 6 for sin/cos pairs), (b) the projection lets training weight height against the
      planar position instead of fixing a 1/3 share, and (c) it costs only
      ``(3 + 6 * num_frequencies + 1) * C`` parameters (40,960 at C = 1024 with 6 frequencies,
      the frequency count of the HSDF MLP's own encoding). ``x`` and ``y`` are normalised to
      [-1, 1] over the grid window and the height is divided by ``height_scale``. The height
      map is not detached here, so the encoding also back-propagates into it.

    The semantic term (``semantic_encoding``, the supplement's LSPE design table):

    * ``'vector'`` (paper, row D): ``p_bev = p_geo + M * v``, one learned vector ``v``.
    * ``'none'`` (row A, no LSPE): ``p_bev = p_geo``; the heatmap is not read (the detector
      then needs no heatmap head, so its loss L_hm disappears too).
    * ``'mlp'`` (row B, "a full learnable MLP"): ``p_bev = p_geo + MLP(M)`` with a per-cell MLP
      ``Linear(1 -> C), ReLU, Linear(C -> C)``.
    * ``'concat'`` (row C, "concatenating the heatmap"): ``p_bev = Linear([p_geo, M])``, the
      heatmap appended as one extra channel to the C channels of ``p_geo`` and a
      ``Linear(C + 1 -> C)`` mapping the concatenation back to C channels (the supplement gives
      no further detail; a projection is needed to keep C channels).

    The heatmap is used detached (``detach_heatmap=True``, official) or not (``False``, the
    default: the paper does not say it is detached, so the LSPE gradient reaches the heatmap
    head).

    Args:
        bev_grid (dict | BEVGrid): the shared BEV grid (H rows x W columns).
        embed_dims (int): channels C of the encoding.
        geo_encoding (str): ``'learned'`` (official) or ``'height'`` (paper). Defaults to
            ``'height'``.
        detach_heatmap (bool): detach the heatmap in ``p_sem`` (official). Defaults to False.
        semantic_encoding (str): ``'vector'`` (paper), ``'none'``, ``'mlp'`` or ``'concat'``.
            Defaults to ``'vector'``.
        num_frequencies (int): Fourier frequencies per coordinate for ``'height'``.
            Defaults to 6.
        height_scale (float): metres mapped to 1 for ``'height'``. Defaults to 10.0.
        init_cfg (dict, optional): mmengine init config. Defaults to None.
    """

    def __init__(self,
                 bev_grid: Union[Mapping, BEVGrid],
                 embed_dims: int,
                 geo_encoding: str = 'height',
                 detach_heatmap: bool = False,
                 semantic_encoding: str = 'vector',
                 num_frequencies: int = 6,
                 height_scale: float = 10.0,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if geo_encoding not in GEO_ENCODINGS:
            raise ValueError(f'LSPE: geo_encoding must be one of {GEO_ENCODINGS}, '
                             f'got {geo_encoding!r}')
        if semantic_encoding not in SEMANTIC_ENCODINGS:
            raise ValueError(f'LSPE: semantic_encoding must be one of {SEMANTIC_ENCODINGS}, '
                             f'got {semantic_encoding!r}')
        if embed_dims <= 0:
            raise ValueError(f'LSPE: embed_dims must be positive, got {embed_dims}')
        self.grid = BEVGrid.from_cfg(bev_grid)
        self.embed_dims = embed_dims
        self.geo_encoding = geo_encoding
        self.detach_heatmap = detach_heatmap
        self.semantic_encoding = semantic_encoding
        num_rows, num_cols = self.grid.shape
        self._build_semantic(embed_dims)
        if geo_encoding == 'learned':
            if embed_dims % 2:
                raise ValueError(f'LSPE: geo_encoding="learned" needs an even embed_dims, '
                                 f'got {embed_dims}')
            self.column_embedding = nn.Embedding(num_cols, embed_dims // 2)
            self.row_embedding = nn.Embedding(num_rows, embed_dims // 2)
            nn.init.uniform_(self.column_embedding.weight)
            nn.init.uniform_(self.row_embedding.weight)
        else:
            if num_frequencies < 0:
                raise ValueError(f'LSPE: num_frequencies must be >= 0, got {num_frequencies}')
            if not (math.isfinite(height_scale) and height_scale > 0):
                raise ValueError(f'LSPE: height_scale must be > 0, got {height_scale}')
            self.height_scale = float(height_scale)
            x, y = self.grid.cell_centers()
            (x_lo, x_hi), (y_lo, y_hi) = self.grid.lateral_range, self.grid.forward_range
            x_norm = (torch.from_numpy(x) - 0.5 * (x_lo + x_hi)) / (0.5 * (x_hi - x_lo))
            y_norm = (torch.from_numpy(y) - 0.5 * (y_lo + y_hi)) / (0.5 * (y_hi - y_lo))
            self.register_buffer('planar_coords',
                                 torch.stack((x_norm, y_norm), -1).float(),
                                 persistent=False)
            self.num_frequencies = int(num_frequencies)
            self.geo_projection = nn.Linear(3 + 6 * num_frequencies, embed_dims)

    def _build_semantic(self, embed_dims: int) -> None:
        """Parameters of the semantic term for ``self.semantic_encoding``."""
        if self.semantic_encoding == 'vector':
            self.semantic_vector = nn.Parameter(torch.empty(1, 1, embed_dims))
            nn.init.normal_(self.semantic_vector, mean=0.0, std=0.02)
        elif self.semantic_encoding == 'mlp':
            self.semantic_mlp = nn.Sequential(
                nn.Linear(1, embed_dims), nn.ReLU(inplace=True), nn.Linear(embed_dims, embed_dims))
        elif self.semantic_encoding == 'concat':
            self.concat_projection = nn.Linear(embed_dims + 1, embed_dims)

    @property
    def uses_heatmap(self) -> bool:
        """Whether :meth:`forward` reads the heatmap (False for ``semantic_encoding='none'``)."""
        return self.semantic_encoding != 'none'

    def forward(self, heatmap: Optional[Tensor], height: Optional[Tensor] = None) -> Tensor:
        """Build ``p_bev`` for every BEV cell.

        Args:
            heatmap (Tensor, optional): (B, 1, H, W) predicted lane probabilities ``M``;
                ignored (may be None) for ``semantic_encoding='none'``.
            height (Tensor, optional): (B, 1, H, W) predicted height map in metres. Required for
                ``geo_encoding='height'``, ignored for ``'learned'``.

        Returns:
            Tensor: (B, H * W, C) positional encoding, cells in row-major order.
        """
        grid_shape = self.grid.shape
        batch_size = None
        if self.uses_heatmap:
            self._check_map('heatmap', heatmap, grid_shape)
            batch_size = heatmap.shape[0]
        if self.geo_encoding == 'learned':
            p_geo = self._learned_encoding().unsqueeze(0)
        else:
            if height is None:
                raise ValueError('LSPE.forward: geo_encoding="height" needs the height map')
            self._check_map('height', height, grid_shape, batch_size)
            p_geo = self._height_encoding(height)
        if not self.uses_heatmap:
            if p_geo.shape[0] == 1 and height is not None:
                p_geo = p_geo.expand(height.shape[0], -1, -1)
            return p_geo
        weight = (heatmap.detach() if self.detach_heatmap else heatmap).flatten(1).unsqueeze(-1)
        if self.semantic_encoding == 'vector':
            return p_geo + weight * self.semantic_vector
        if self.semantic_encoding == 'mlp':
            return p_geo + self.semantic_mlp(weight.to(p_geo.dtype))
        p_geo = p_geo.expand(batch_size, -1, -1)
        return self.concat_projection(torch.cat((p_geo, weight.to(p_geo.dtype)), dim=-1))

    def _learned_encoding(self) -> Tensor:
        """(H * W, C) learned column/row encoding, channels [column, row]."""
        num_rows, num_cols = self.grid.shape
        device = self.column_embedding.weight.device
        column = self.column_embedding(torch.arange(num_cols, device=device))
        row = self.row_embedding(torch.arange(num_rows, device=device))
        half = self.embed_dims // 2
        column = column.unsqueeze(0).expand(num_rows, num_cols, half)
        row = row.unsqueeze(1).expand(num_rows, num_cols, half)
        encoding = torch.cat((column, row), dim=-1)
        return encoding.reshape(num_rows * num_cols, self.embed_dims)

    def _height_encoding(self, height: Tensor) -> Tensor:
        """(B, H * W, C) Fourier encoding of normalised (x, y, height) plus a Linear."""
        batch_size = height.shape[0]
        planar = self.planar_coords.unsqueeze(0).expand(batch_size, -1, -1, -1)
        scaled_height = height.permute(0, 2, 3, 1) / self.height_scale
        coords = torch.cat((planar.to(height.dtype), scaled_height), dim=-1).flatten(1, 2)
        features = fourier_encode(coords, self.num_frequencies).to(height.dtype)
        return self.geo_projection(features)

    @staticmethod
    def _check_map(name: str,
                   value: Tensor,
                   grid_shape: tuple,
                   batch_size: Optional[int] = None) -> None:
        """Raise ValueError unless ``value`` is a (B, 1, H, W) tensor on the BEV grid."""
        if not isinstance(value, Tensor) or value.dim() != 4 or value.shape[1] != 1 or tuple(
                value.shape[2:]) != tuple(grid_shape):
            shape = tuple(value.shape) if isinstance(value, Tensor) else type(value).__name__
            raise ValueError(f'LSPE.forward: {name} must have shape (B, 1, {grid_shape[0]}, '
                             f'{grid_shape[1]}), got {shape}')
        if batch_size is not None and value.shape[0] != batch_size:
            raise ValueError(f'LSPE.forward: {name} has batch size {value.shape[0]}, '
                             f'expected {batch_size}')
