"""Straight stair flights (optionally U-turns with a half-height landing) as boxes, in any of 4 directions.

A flight is built in a canonical frame (u along the first run, v to its left, origin at the first riser's
left end) and then rotated by a multiple of 90 degrees and shifted so its footprint lands where asked.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.constants import DIRECTIONS
from app.synth.geometry import LANDING, OBSTACLE, STEP, BoxList, Rect

CLOSED_STEP_WAIST_M = 0.15  # solid step depth below the riser's foot, so risers join without gaps
OPEN_TREAD_THICKNESS_M = 0.04
LANDING_THICKNESS_M = 0.2
RUN_GAP_M = 0.2  # well between the two runs of a U-turn
RAIL_HEIGHT_M = 0.9
RAIL_SIZE_M = 0.04
APPROACH_M = 0.6  # walking line starts/ends this far before/after the flight


@dataclass(frozen=True)
class Run:
    """One straight run of treads."""

    direction: str
    footprint: Rect
    z_bottom: float
    z_top: float
    n_treads: int


@dataclass(frozen=True)
class Flight:
    """A staircase between ``storey`` and ``storey + 1`` (local frame)."""

    id: int
    storey: int
    direction: str
    landing: bool
    open_risers: bool
    riser_m: float
    tread_m: float
    n_risers: int
    width_m: float
    footprint: Rect
    z_bottom: float
    z_top: float
    runs: tuple[Run, ...]
    landing_footprint: Rect | None
    landing_z: float | None
    #: (p, 3) walking line: approach on the lower floor, tread centres, exit on the upper floor; z = surface
    walk_line: np.ndarray


def _canonical_map(direction: str) -> np.ndarray:
    """2x2 matrix taking canonical (u, v) to local (x, y) for a run direction (a rotation)."""
    dx, dy = DIRECTIONS[direction].unit_xy
    return np.array([[dx, -dy], [dy, dx]], float)


def flight_extent(n_risers: int, tread_m: float, width_m: float, landing: bool) -> tuple[float, float]:
    """Length along the first run and width across it of a flight's footprint."""
    if not landing:
        return (n_risers - 1) * tread_m, width_m
    n1 = n_risers // 2
    n2 = n_risers - n1
    return (max(n1, n2) - 1) * tread_m + width_m, 2 * width_m + RUN_GAP_M


def build_flight(boxes: BoxList, flight_id: int, storey: int, direction: str, z_bottom: float,
                 height_m: float, n_risers: int, tread_m: float, width_m: float, landing: bool,
                 open_risers: bool, target_min_xy: tuple[float, float]) -> Flight:
    """Add the boxes of one flight (steps, landing, rails) to ``boxes``; return its description.

    The flight is drawn in its canonical frame (:func:`_sketch_straight`, :func:`_sketch_u_turn`), then
    turned to ``direction`` and shifted so that the footprint's minimum corner lies at ``target_min_xy`` in
    the local frame (:class:`_Placement`).
    """
    riser = height_m / n_risers
    thickness = OPEN_TREAD_THICKNESS_M if open_risers else riser + CLOSED_STEP_WAIST_M
    sketch = _Sketch(riser_m=riser, tread_m=tread_m, width_m=width_m, step_thickness_m=thickness)
    if landing:
        _sketch_u_turn(sketch, n_risers, z_bottom, height_m)
    else:
        _sketch_straight(sketch, n_risers, z_bottom, height_m)
    all_uv = np.array([p.rect[:2] for p in sketch.parts] + [p.rect[2:] for p in sketch.parts])
    place = _Placement.of(all_uv, direction, target_min_xy)
    for part in sketch.parts:
        boxes.add(place.rect(part.rect), part.z0, part.z1, part.kind, storey, flight_id,
                  _face_mask(part, place.matrix, open_risers))
    walk_xy = place.points(np.array([w[:2] for w in sketch.walk]))
    walk_line = np.column_stack([walk_xy, [w[2] for w in sketch.walk]])
    footprint = place.rect((float(all_uv[:, 0].min()), float(all_uv[:, 1].min()),
                            float(all_uv[:, 0].max()), float(all_uv[:, 1].max())))
    runs = tuple(Run(direction if r.sign > 0 else _opposite(direction), place.rect(r.rect), r.z_bottom,
                     r.z_top, r.n_treads) for r in sketch.runs)
    landing_footprint = None if sketch.landing_rect is None else place.rect(sketch.landing_rect)
    return Flight(flight_id, storey, direction, landing, open_risers, riser, tread_m, n_risers, width_m,
                  footprint, z_bottom, z_bottom + height_m, runs, landing_footprint, sketch.landing_z,
                  walk_line)


@dataclass(frozen=True)
class _Part:
    """One box of a flight in its canonical frame."""

    rect: Rect
    """(u0, v0, u1, v1) [m]."""
    z0: float
    z1: float
    kind: int
    front_sign: int = 0
    """The way along u the riser face looks (against the walking direction), -1 or 1; 0 for no step."""


@dataclass(frozen=True)
class _CanonicalRun:
    """One straight run of treads in the canonical frame."""

    sign: int
    """1 along the first run, -1 back."""
    rect: Rect
    z_bottom: float
    z_top: float
    n_treads: int


@dataclass
class _Sketch:
    """A flight in its canonical frame as it is drawn: boxes, walking line, runs and landing [m]."""

    riser_m: float
    tread_m: float
    width_m: float
    step_thickness_m: float
    """Depth of a step's box below its tread."""
    parts: list[_Part] = field(default_factory=list)
    walk: list[tuple[float, float, float]] = field(default_factory=list)
    """The walking line (u, v, z = surface): approach, tread centres, exit."""
    runs: list[_CanonicalRun] = field(default_factory=list)
    landing_rect: Rect | None = None
    landing_z: float | None = None

    def add_treads(self, u_start: float, sign: int, v0: float, n_treads: int, z0: float) -> None:
        """``n_treads`` steps from ``u_start`` going ``sign`` along u, from ``z0`` up, across ``[v0, v0 +
        width]``, with their centres on the walking line and a handrail on both sides (a baluster under it
        every other tread)."""
        tread, width = self.tread_m, self.width_m
        for k in range(n_treads):
            a, b = u_start + sign * k * tread, u_start + sign * (k + 1) * tread
            top = z0 + (k + 1) * self.riser_m
            self.parts.append(_Part((min(a, b), v0, max(a, b), v0 + width), top - self.step_thickness_m, top,
                                    STEP, -sign))
            self.walk.append(((a + b) / 2, v0 + width / 2, top))
            for v_rail in (v0, v0 + width - RAIL_SIZE_M):
                self.parts.append(_Part((min(a, b), v_rail, max(a, b), v_rail + RAIL_SIZE_M),
                                        top + RAIL_HEIGHT_M, top + RAIL_HEIGHT_M + RAIL_SIZE_M, OBSTACLE))
                if k % 2 == 0:
                    mid = (a + b) / 2
                    self.parts.append(_Part((mid - RAIL_SIZE_M / 2, v_rail, mid + RAIL_SIZE_M / 2,
                                             v_rail + RAIL_SIZE_M), top, top + RAIL_HEIGHT_M, OBSTACLE))


def _sketch_straight(sketch: _Sketch, n_risers: int, z_bottom: float, height_m: float) -> None:
    """One run from the first riser at u = 0."""
    width, z_top = sketch.width_m, z_bottom + height_m
    sketch.walk.append((-APPROACH_M, width / 2, z_bottom))
    sketch.add_treads(0.0, 1, 0.0, n_risers - 1, z_bottom)
    end_u = (n_risers - 1) * sketch.tread_m
    sketch.runs.append(_CanonicalRun(1, (0.0, 0.0, end_u, width), z_bottom, z_top, n_risers - 1))
    sketch.walk.append((end_u + APPROACH_M, width / 2, z_top))


def _sketch_u_turn(sketch: _Sketch, n_risers: int, z_bottom: float, height_m: float) -> None:
    """Two runs, up along u and back beside it across a well, and the half-height landing between them."""
    tread, width, z_top = sketch.tread_m, sketch.width_m, z_bottom + height_m
    n1, n2 = n_risers // 2, n_risers - n_risers // 2
    u_land = (max(n1, n2) - 1) * tread  # both runs end at the landing's near edge
    u_start = u_land - (n1 - 1) * tread
    sketch.walk.append((u_start - APPROACH_M, width / 2, z_bottom))
    sketch.add_treads(u_start, 1, 0.0, n1 - 1, z_bottom)
    landing_z = z_bottom + n1 * sketch.riser_m
    sketch.landing_z = landing_z
    sketch.landing_rect = (u_land, 0.0, u_land + width, 2 * width + RUN_GAP_M)
    sketch.parts.append(_Part(sketch.landing_rect, landing_z - LANDING_THICKNESS_M, landing_z, LANDING))
    sketch.walk.append((u_land + width / 2, width / 2, landing_z))
    sketch.walk.append((u_land + width / 2, 1.5 * width + RUN_GAP_M, landing_z))
    v2 = width + RUN_GAP_M
    sketch.add_treads(u_land, -1, v2, n2 - 1, landing_z)
    # a rail along the landing's far edge stops people walking into the wall or the well
    sketch.parts.append(_Part((u_land + width - RAIL_SIZE_M, 0.0, u_land + width, 2 * width + RUN_GAP_M),
                              landing_z + RAIL_HEIGHT_M, landing_z + RAIL_HEIGHT_M + RAIL_SIZE_M, OBSTACLE))
    u_end = u_land - (n2 - 1) * tread
    sketch.runs.append(_CanonicalRun(1, (u_start, 0.0, u_land, width), z_bottom, landing_z, n1 - 1))
    sketch.runs.append(_CanonicalRun(-1, (u_end, v2, u_land, v2 + width), landing_z, z_top, n2 - 1))
    sketch.walk.append((u_end - APPROACH_M, v2 + width / 2, z_top))


@dataclass(frozen=True)
class _Placement:
    """The map from a flight's canonical frame to the local frame: a turn to its direction, then a shift."""

    matrix: np.ndarray
    """(2, 2) float64, canonical (u, v) to local (x, y) (:func:`_canonical_map`)."""
    shift: np.ndarray
    """(2,) float64 [m]."""

    @classmethod
    def of(cls, corners_uv: np.ndarray, direction: str, target_min_xy: tuple[float, float]) -> _Placement:
        """The placement turned to ``direction`` that takes the minimum corner of ``corners_uv`` ((k, 2)) to
        ``target_min_xy``."""
        matrix = _canonical_map(direction)
        return cls(matrix, np.asarray(target_min_xy) - (corners_uv @ matrix.T).min(axis=0))

    def points(self, uv: np.ndarray) -> np.ndarray:
        """(k, 2) float64, the local xy of canonical points ``uv`` ((k, 2))."""
        return uv @ self.matrix.T + self.shift

    def rect(self, rect: Rect) -> Rect:
        """The local rectangle of canonical ``rect``."""
        xy = self.points(np.array([[rect[0], rect[1]], [rect[2], rect[3]]]))
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _face_mask(part: _Part, matrix: np.ndarray, open_risers: bool) -> tuple[bool, ...]:
    """The faces of ``part`` (-x, +x, -y, +y, -z, +z, as :class:`~app.synth.geometry.BoxList`) a scan can
    see once ``matrix`` turned it."""
    mask = [True] * 6
    if part.kind == STEP:
        # the riser is the face against the walking direction; the back face and underside lie under
        # the stair (a hand-held scanner does not see them); open risers have no riser face either
        front = matrix @ np.array([part.front_sign, 0.0])
        axis = int(np.argmax(np.abs(front)))
        front_face = 2 * axis + (1 if front[axis] > 0 else 0)
        back_face = 2 * axis + (0 if front[axis] > 0 else 1)
        mask[back_face] = False
        mask[4] = False
        if open_risers:
            mask[front_face] = False
    if part.kind == LANDING:
        mask[4] = False
    return tuple(mask)


def _opposite(direction: str) -> str:
    return ("-" if direction[0] == "+" else "+") + direction[1]


def add_hole_railing(boxes: BoxList, flight: Flight, hall: Rect) -> None:
    """Balustrade around the stairwell hole on the upper floor, open where the last run arrives.

    Edges that lie on the hall's walls get none. Posts every metre carry a handrail 1 m above the floor.
    """
    x0, y0, x1, y1 = flight.footprint
    last = flight.runs[-1]
    dx, dy = DIRECTIONS[last.direction].unit_xy
    storey, z = flight.storey + 1, flight.z_top
    # (edge runs along x, its fixed coordinate, span start, span end, outward sign, hall walls there)
    edges = [(True, y0, x0, x1, -1, hall[1]), (True, y1, x0, x1, 1, hall[3]),
             (False, x0, y0, y1, -1, hall[0]), (False, x1, y0, y1, 1, hall[2])]
    for along_x, at, a, b, outward, wall in edges:
        if abs(at - wall) < 0.05:
            continue
        spans = [(a, b)]
        if (dy if along_x else dx) == outward:  # the last run arrives across this edge
            band = last.footprint[0::2] if along_x else last.footprint[1::2]
            spans = [(a, band[0]), (band[1], b)]
        c0, c1 = sorted((at, at + outward * RAIL_SIZE_M))
        for s0, s1 in spans:
            if s1 - s0 < 0.1:
                continue
            rail = (s0, c0, s1, c1) if along_x else (c0, s0, c1, s1)
            boxes.add(rail, z + 1.0 - RAIL_SIZE_M, z + 1.0, OBSTACLE, storey)
            for p in np.linspace(s0, s1 - RAIL_SIZE_M, max(2, int(np.ceil((s1 - s0) / 1.0)) + 1)):
                post = (p, c0, p + RAIL_SIZE_M, c1) if along_x else (c0, p, c1, p + RAIL_SIZE_M)
                boxes.add(post, z, z + 1.0 - RAIL_SIZE_M, OBSTACLE, storey)
