# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 1b, the road's cross-section: lane lines, their paint and offsets, then the road surface.

A layout is built across the road from left to right in road coordinates (``d`` left positive).
Two families are sampled: a divided carriageway (yellow left edge, white separators, white right
edge, optional curbs) and a two-way road (opposing lanes left of a yellow centre line). Merge and
split events shift the edge lines and curbs by one lane width over a taper and start or end a
separator line, so lanes appear or disappear. The bank, crown and side terrain that complete the
road surface (:class:`RoadModel`) are drawn after the layout, on the alignment's tables
(:func:`build_road`).

Category ids are OpenLane's (docs/data_preparation.md, "OpenLane").
"""
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .road_model import RoadModel, RoadProfile
from .road_sampling import TABLE_START, RoadAlignment
from .scene_config import SyntheticSceneConfig

#: Stripe pattern per OpenLane category: (number of stripes, left dashed, right dashed, colour).
CATEGORY_PAINT: Dict[int, Tuple[int, bool, bool, str]] = {
    1: (1, True, True, 'white'),
    2: (1, False, False, 'white'),
    3: (2, True, True, 'white'),
    4: (2, False, False, 'white'),
    5: (2, True, False, 'white'),
    6: (2, False, True, 'white'),
    7: (1, True, True, 'yellow'),
    8: (1, False, False, 'yellow'),
    9: (2, True, True, 'yellow'),
    10: (2, False, False, 'yellow'),
    11: (2, True, False, 'yellow'),
    12: (2, False, True, 'yellow'),
    20: (1, False, False, 'curb'),
    21: (1, False, False, 'curb'),
}
CURB_CATEGORIES = (20, 21)


@dataclass
class LaneLineSpec:
    """One annotated line of a segment.

    Args:
        track_id (int): id, unique and stable within the segment.
        category (int): OpenLane category id.
        offset (np.ndarray): (n,) lateral offset of the line centre on the road ``s`` grid.
        s_begin (float): first arc length where the line exists.
        s_end (float): last arc length where the line exists.
        stripe_width (float): width of one painted stripe (curb: width of the curb top).
        stripe_gap (float): gap between the two stripes of a double line (0 for single).
        dash_length (float): painted length of a dash (m).
        dash_period (float): dash + gap length (m).
        dash_phase (float): arc length of the start of a dash.
        brightness (float): paint reflectance scale in (0, 1] (worn paint is lower).
    """

    track_id: int
    category: int
    offset: np.ndarray
    s_begin: float
    s_end: float
    stripe_width: float
    stripe_gap: float
    dash_length: float
    dash_period: float
    dash_phase: float
    brightness: float = 1.0

    @property
    def is_curb(self) -> bool:
        """Whether the line is a curb (category 20/21)."""
        return self.category in CURB_CATEGORIES

    @property
    def colour(self) -> str:
        """'white', 'yellow' or 'curb'."""
        return CATEGORY_PAINT[self.category][3]

    def stripes(self) -> List[Tuple[float, bool]]:
        """(offset from the line centre, dashed) per stripe; left stripe first."""
        count, left_dashed, right_dashed, _ = CATEGORY_PAINT[self.category]
        if count == 1:
            return [(0.0, left_dashed)]
        half = 0.5 * (self.stripe_gap + self.stripe_width)
        return [(half, left_dashed), (-half, right_dashed)]

    def offset_at(self, road: RoadModel, s: np.ndarray) -> np.ndarray:
        """Lateral offset of the line at arc lengths ``s`` (constant lines skip the lookup)."""
        if self.offset[0] == self.offset[-1] and np.ptp(self.offset) == 0.0:
            return np.full(np.shape(s), self.offset[0], dtype=np.float64)
        return road.sample(self.offset, s)

    def total_half_width(self) -> float:
        """Half of the painted width across all stripes (m)."""
        if CATEGORY_PAINT[self.category][0] == 1:
            return 0.5 * self.stripe_width
        return self.stripe_width + 0.5 * self.stripe_gap


@dataclass
class LaneLayout:
    """All lines of a segment plus the paved and corridor boundaries.

    Args:
        lines (list[LaneLineSpec]): annotated lines (painted lines and curbs).
        pave_left (np.ndarray): (n,) left edge of the paved surface.
        pave_right (np.ndarray): (n,) right edge of the paved surface.
        corridor_left (np.ndarray): (n,) left edge of the modelled corridor (height-map mask).
        corridor_right (np.ndarray): (n,) right edge of the modelled corridor.
        sidewalk_left (float): width of concrete beyond the left pavement edge (0: none).
        sidewalk_right (float): same on the right.
        ego_lane_centre (np.ndarray): (n,) lateral offset of the ego lane centre.
        lane_centres (np.ndarray): (k, n) offsets of every driving-lane centre (tyre tracks).
        divided (bool): divided carriageway (True) or two-way road with a centre line.
        events (list[dict]): merge/split events ``dict(kind, s, taper)``.
    """

    lines: List[LaneLineSpec]
    pave_left: np.ndarray
    pave_right: np.ndarray
    corridor_left: np.ndarray
    corridor_right: np.ndarray
    sidewalk_left: float
    sidewalk_right: float
    ego_lane_centre: np.ndarray
    lane_centres: np.ndarray
    divided: bool = True
    events: List[dict] = field(default_factory=list)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Cubic ease 0 -> 1 on [0, 1], clamped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _choose(rng: np.random.Generator, weights: Dict):
    """A key of ``weights`` drawn with probability proportional to its weight."""
    options = list(weights)
    probs = np.asarray([weights[k] for k in options], dtype=np.float64)
    return options[int(rng.choice(len(options), p=probs / probs.sum()))]


class _LineFactory:
    """Creates the segment's lines with shared paint parameters and per-line dash phases."""

    def __init__(self, rng: np.random.Generator, cfg, n: int) -> None:
        self.rng, self.cfg, self.n = rng, cfg, n
        self.dash_length = rng.uniform(*cfg.dash_length_range)
        self.dash_period = self.dash_length + rng.uniform(*cfg.dash_gap_range)
        self.stripe_width = rng.uniform(*cfg.stripe_width_range)
        self.stripe_gap = rng.uniform(*cfg.stripe_gap_range)
        self.lines: List[LaneLineSpec] = []

    def add(self,
            category: int,
            offset: float,
            begin: float = -np.inf,
            end: float = np.inf,
            width: Optional[float] = None) -> LaneLineSpec:
        """Append a line at a constant ``offset`` existing on ``[begin, end]``; returns it."""
        line = LaneLineSpec(track_id=len(self.lines) + 1,
                            category=category,
                            offset=np.full(self.n, float(offset)),
                            s_begin=begin,
                            s_end=end,
                            stripe_width=self.stripe_width if width is None else width,
                            stripe_gap=self.stripe_gap,
                            dash_length=self.dash_length,
                            dash_period=self.dash_period,
                            dash_phase=self.rng.uniform(0, self.dash_period),
                            brightness=self.rng.uniform(*self.cfg.line_brightness_range))
        self.lines.append(line)
        return line


def _lane_edges(rng: np.random.Generator, cfg) -> Tuple[bool, np.ndarray, float, int, int]:
    """Road type and lane boundaries, left to right.

    The centreline (d = 0) is the middle of our lanes for a divided road and the yellow centre
    line for a two-way road.

    Returns:
        tuple: divided, (lanes + 1,) boundary offsets, the segment's lane width, the number of
        opposing lanes and the ego lane index.
    """
    divided = rng.random() < cfg.divided_road_probability
    lanes_total = int(rng.integers(cfg.lane_count_range[0], cfg.lane_count_range[1] + 1))
    base_width = rng.uniform(*cfg.lane_width_range)
    widths = np.clip(base_width + rng.uniform(-cfg.lane_width_jitter, cfg.lane_width_jitter,
                                              lanes_total), *cfg.lane_width_range)
    opposing = 0 if divided else int(rng.integers(1, max(1, lanes_total // 2) + 1))
    edges = np.concatenate([[0.0], -np.cumsum(widths)])
    edges = edges + 0.5 * np.sum(widths) if divided else edges - edges[opposing]
    ego_index = int(rng.integers(opposing, lanes_total))
    return divided, edges, base_width, opposing, ego_index


def _painted_lines(rng: np.random.Generator, cfg, lines: _LineFactory, divided: bool,
                   edges: np.ndarray, opposing: int):
    """Left edge line, separators (boundary index -> line) and right edge line."""
    left_edge = right_edge = None
    if divided:
        if rng.random() < cfg.edge_line_probability:
            left_edge = lines.add(_choose(rng, cfg.divided_left_edge_categories), edges[0])
    elif rng.random() < cfg.two_way_left_edge_factor * cfg.edge_line_probability:
        left_edge = lines.add(2, edges[0])
    separators: Dict[int, LaneLineSpec] = {}
    for boundary in range(1, len(edges) - 1):
        if not divided and boundary == opposing:
            category = _choose(rng, cfg.centre_line_categories)
        else:
            category = _choose(rng, cfg.separator_categories)
        separators[boundary] = lines.add(category, edges[boundary])
    if rng.random() < cfg.edge_line_probability:
        right_edge = lines.add(2, edges[-1])
    return left_edge, separators, right_edge


def _road_sides(rng: np.random.Generator, cfg, lines: _LineFactory, edges: np.ndarray,
                edge_lines: Tuple) -> dict:
    """Shoulders, curbs (categories 20/21), sidewalks and verges on both sides."""
    n = lines.n
    shoulder_left = rng.uniform(*cfg.shoulder_range) if edge_lines[0] else \
        cfg.no_edge_line_shoulder
    shoulder_right = rng.uniform(*cfg.shoulder_range) if edge_lines[1] else \
        cfg.no_edge_line_shoulder
    pave_left = np.full(n, edges[0] + shoulder_left)
    pave_right = np.full(n, edges[-1] - shoulder_right)
    curb_width = rng.uniform(*cfg.curb_width_range)
    curb_left = lines.add(20, pave_left[0], width=curb_width) \
        if rng.random() < cfg.curb_probability else None
    curb_right = lines.add(21, pave_right[0], width=curb_width) \
        if rng.random() < cfg.curb_probability else None
    sidewalk_left = rng.uniform(*cfg.sidewalk_range) if curb_left else 0.0
    sidewalk_right = rng.uniform(*cfg.sidewalk_range) if curb_right else 0.0
    return dict(pave_left=pave_left,
                pave_right=pave_right,
                curb_left=curb_left,
                curb_right=curb_right,
                sidewalk_left=sidewalk_left,
                sidewalk_right=sidewalk_right,
                verge_left=sidewalk_left + rng.uniform(*cfg.verge_range),
                verge_right=sidewalk_right + rng.uniform(*cfg.verge_range))


def _merge_split(rng: np.random.Generator, s_grid: np.ndarray, cfg, feature_window: Tuple[float,
                                                                                          float],
                 divided: bool, opposing: int, ego_index: int, width: float, edges: np.ndarray,
                 separators: Dict[int, LaneLineSpec], sides: Dict[str, list],
                 lines: _LineFactory):
    """Apply one merge/split event in place: a lane is added or dropped on one side.

    Adding a lane shifts that side's edge line and curb outwards by one lane width over a taper
    and starts a dashed separator at the old edge; dropping a lane ends the outermost separator
    and shifts the edge inwards. The line that starts or ends lies in ``feature_window``.

    Returns:
        tuple: the event ``dict(kind, s, taper)``, the (possibly moved) ego lane index and the
        (n,) lateral shift of that side's pavement edge.
    """
    lanes_total = len(edges) - 1
    kinds = {kind: (weight if divided or kind.endswith('right') else 0.0)
             for kind, weight in cfg.merge_split_kinds.items()}
    kind = _choose(rng, kinds)
    right = kind.endswith('right')
    side_lanes = lanes_total - opposing if right else lanes_total
    if kind.startswith('drop') and side_lanes < 2:
        kind = kind.replace('drop', 'add')
    feature_s = rng.uniform(*feature_window)
    taper = rng.uniform(*cfg.taper_length_range)
    adding = kind.startswith('add')
    event_s = feature_s - 0.8 * taper if adding else feature_s
    outward = -1.0 if right else 1.0
    ramp = smoothstep((s_grid - event_s) / taper)
    if adding:
        shift = outward * width * ramp
        lines.add(1, edges[-1] if right else edges[0], begin=feature_s)
    else:
        shift = -outward * width * ramp
        separators[lanes_total - 1 if right else 1].s_end = event_s
        if right and ego_index == lanes_total - 1:
            ego_index -= 1
        if not right and ego_index == opposing:
            ego_index += 1
    for line in sides['right' if right else 'left']:
        if line is not None:
            line.offset = line.offset + shift
    return dict(kind=kind, s=float(event_s), taper=float(taper)), ego_index, shift


def build_layout(rng: np.random.Generator, s_grid: np.ndarray, cfg,
                 feature_window: Tuple[float, float]) -> LaneLayout:
    """Sample a lane layout on the road ``s`` grid: lanes, paint, road sides, merge/split.

    Args:
        rng (np.random.Generator): the segment's generator.
        s_grid (np.ndarray): (n,) arc lengths of the road tables.
        cfg (SyntheticSceneConfig): lane counts, widths, probabilities.
        feature_window (tuple[float, float]): ``s`` range where the line that starts (lane
            added) or ends (lane dropped) in a merge/split event begins or ends.

    Returns:
        LaneLayout: lines and boundaries.
    """
    n = len(s_grid)
    divided, edges, base_width, opposing, ego_index = _lane_edges(rng, cfg)
    lines = _LineFactory(rng, cfg, n)
    left_edge, separators, right_edge = _painted_lines(rng, cfg, lines, divided, edges, opposing)
    sides = _road_sides(rng, cfg, lines, edges, (left_edge, right_edge))
    pave_left, pave_right = sides['pave_left'], sides['pave_right']
    centres = 0.5 * (edges[:-1] + edges[1:])
    events: List[dict] = []
    if rng.random() < cfg.merge_split_probability:
        moved = dict(left=[left_edge, sides['curb_left']], right=[right_edge, sides['curb_right']])
        event, ego_index, shift = _merge_split(rng, s_grid, cfg, feature_window, divided,
                                               opposing, ego_index, base_width, edges,
                                               separators, moved, lines)
        events.append(event)
        if event['kind'].endswith('right'):
            pave_right = pave_right + shift
        else:
            pave_left = pave_left + shift
    return LaneLayout(lines=lines.lines,
                      pave_left=pave_left,
                      pave_right=pave_right,
                      corridor_left=pave_left + sides['verge_left'],
                      corridor_right=pave_right - sides['verge_right'],
                      sidewalk_left=sides['sidewalk_left'],
                      sidewalk_right=sides['sidewalk_right'],
                      ego_lane_centre=np.full(n, centres[ego_index]),
                      lane_centres=np.repeat(centres[:, None], n, axis=1),
                      divided=divided,
                      events=events)


def road_cross_section(rng: np.random.Generator, cfg: SyntheticSceneConfig,
                       alignment: RoadAlignment, layout: LaneLayout) -> RoadProfile:
    """Bank, crown and side terrain around a sampled alignment, for its lane layout.

    Args:
        rng (np.random.Generator): the segment's generator.
        cfg (SyntheticSceneConfig): ranges.
        alignment (RoadAlignment): the curvature, grade and unevenness tables.
        layout (LaneLayout): the lane layout (corridor and divided/two-way).

    Returns:
        RoadProfile: the road's tables.
    """
    divided = layout.divided
    gain = rng.uniform(*cfg.bank_gain_range)
    cross_fall = rng.uniform(*cfg.cross_fall_range) if divided else 0.0
    bank = np.clip(cross_fall - gain * alignment.curvature, -cfg.max_bank, cfg.max_bank)
    crown = (rng.uniform(*cfg.divided_crown_range)
             if divided else rng.uniform(*cfg.two_way_crown_range))
    return RoadProfile(s_start=TABLE_START,
                       step=alignment.step,
                       curvature=alignment.curvature,
                       grade=alignment.grade,
                       unevenness=alignment.unevenness,
                       bank=bank,
                       crown=crown,
                       corridor_left=layout.corridor_left,
                       corridor_right=layout.corridor_right,
                       side_slope_left=rng.uniform(*cfg.side_slope_range),
                       side_slope_right=rng.uniform(*cfg.side_slope_range),
                       side_rise_limit=rng.uniform(*cfg.side_rise_limit_range))


def build_road(rng: np.random.Generator, cfg: SyntheticSceneConfig, alignment: RoadAlignment,
               travel: float) -> Tuple[RoadModel, LaneLayout]:
    """The lane layout on the alignment's grid, then the road surface around it.

    Args:
        rng (np.random.Generator): the segment's generator.
        cfg (SyntheticSceneConfig): ranges.
        alignment (RoadAlignment): from ``road_sampling.sample_alignment``.
        travel (float): distance the ego car drives over the segment (m); a merge or split
            happens where the drive sees it.

    Returns:
        tuple[RoadModel, LaneLayout]: the road surface and its lines.
    """
    layout = build_layout(rng, alignment.s_grid, cfg, (0.3 * travel + 15.0, travel + 60.0))
    return RoadModel(road_cross_section(rng, cfg, alignment, layout)), layout
