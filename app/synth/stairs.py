"""Straight stair flights (optionally U-turns with a half-height landing) as boxes, in any of 4 directions.

A flight is built in a canonical frame (u along the first run, v to its left, origin at the first riser's
left end) and then rotated by a multiple of 90 degrees and shifted so its footprint lands where asked.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    ``target_min_xy`` is where the footprint's minimum corner goes in the local frame.
    """
    riser = height_m / n_risers
    # canonical boxes: (u0, v0, u1, v1, z0, z1, kind, front_sign) with front_sign = riser face along u
    parts: list[tuple[float, float, float, float, float, float, int, int]] = []
    walk: list[tuple[float, float, float]] = []
    thickness = OPEN_TREAD_THICKNESS_M if open_risers else riser + CLOSED_STEP_WAIST_M

    def run(u_start: float, sign: int, v0: float, n_treads: int, z0: float) -> None:
        for k in range(n_treads):
            a, b = u_start + sign * k * tread_m, u_start + sign * (k + 1) * tread_m
            top = z0 + (k + 1) * riser
            parts.append((min(a, b), v0, max(a, b), v0 + width_m, top - thickness, top, STEP, -sign))
            walk.append(((a + b) / 2, v0 + width_m / 2, top))
            for v_rail in (v0, v0 + width_m - RAIL_SIZE_M):
                parts.append((min(a, b), v_rail, max(a, b), v_rail + RAIL_SIZE_M,
                              top + RAIL_HEIGHT_M, top + RAIL_HEIGHT_M + RAIL_SIZE_M, OBSTACLE, 0))
                if k % 2 == 0:  # baluster under the handrail every other tread
                    mid = (a + b) / 2
                    parts.append((mid - RAIL_SIZE_M / 2, v_rail, mid + RAIL_SIZE_M / 2, v_rail + RAIL_SIZE_M,
                                  top, top + RAIL_HEIGHT_M, OBSTACLE, 0))

    runs_canonical: list[tuple[int, Rect, float, float, int]] = []
    walk.append((-APPROACH_M, width_m / 2, z_bottom))
    landing_rect_c: Rect | None = None
    landing_z = None
    if not landing:
        run(0.0, 1, 0.0, n_risers - 1, z_bottom)
        end_u = (n_risers - 1) * tread_m
        runs_canonical.append((1, (0.0, 0.0, end_u, width_m), z_bottom, z_bottom + height_m, n_risers - 1))
        walk.append((end_u + APPROACH_M, width_m / 2, z_bottom + height_m))
    else:
        n1, n2 = n_risers // 2, n_risers - n_risers // 2
        run_len = (max(n1, n2) - 1) * tread_m
        u_land = run_len  # both runs end at the landing's near edge
        run(u_land - (n1 - 1) * tread_m, 1, 0.0, n1 - 1, z_bottom)
        landing_z = z_bottom + n1 * riser
        walk[0] = (u_land - (n1 - 1) * tread_m - APPROACH_M, width_m / 2, z_bottom)
        landing_rect_c = (u_land, 0.0, u_land + width_m, 2 * width_m + RUN_GAP_M)
        parts.append((*landing_rect_c[:2], *landing_rect_c[2:], landing_z - LANDING_THICKNESS_M, landing_z,
                      LANDING, 0))
        walk.append((u_land + width_m / 2, width_m / 2, landing_z))
        walk.append((u_land + width_m / 2, 1.5 * width_m + RUN_GAP_M, landing_z))
        v2 = width_m + RUN_GAP_M
        run(u_land, -1, v2, n2 - 1, landing_z)
        # a rail along the landing's far edge stops people walking into the wall or the well
        parts.append((u_land + width_m - RAIL_SIZE_M, 0.0, u_land + width_m, 2 * width_m + RUN_GAP_M,
                      landing_z + RAIL_HEIGHT_M, landing_z + RAIL_HEIGHT_M + RAIL_SIZE_M, OBSTACLE, 0))
        u_end = u_land - (n2 - 1) * tread_m
        runs_canonical.append((1, (u_land - (n1 - 1) * tread_m, 0.0, u_land, width_m), z_bottom, landing_z,
                               n1 - 1))
        runs_canonical.append((-1, (u_end, v2, u_land, v2 + width_m), landing_z, z_bottom + height_m, n2 - 1))
        walk.append((u_end - APPROACH_M, v2 + width_m / 2, z_bottom + height_m))

    matrix = _canonical_map(direction)
    all_uv = np.array([[p[0], p[1]] for p in parts] + [[p[2], p[3]] for p in parts])
    corners_xy = all_uv @ matrix.T
    shift = np.asarray(target_min_xy) - corners_xy.min(axis=0)

    def to_local(rect: Rect) -> Rect:
        xy = np.array([[rect[0], rect[1]], [rect[2], rect[3]]]) @ matrix.T + shift
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    for u0, v0, u1, v1, z0, z1, kind, front_sign in parts:
        mask = [True] * 6
        if kind == STEP:
            # the riser is the face against the walking direction; the back face and underside lie under
            # the stair (a hand-held scanner does not see them); open risers have no riser face either
            front = matrix @ np.array([front_sign, 0.0])
            axis = int(np.argmax(np.abs(front)))
            front_face = 2 * axis + (1 if front[axis] > 0 else 0)
            back_face = 2 * axis + (0 if front[axis] > 0 else 1)
            mask[back_face] = False
            mask[4] = False
            if open_risers:
                mask[front_face] = False
        if kind == LANDING:
            mask[4] = False
        boxes.add(to_local((u0, v0, u1, v1)), z0, z1, kind, storey, flight_id, tuple(mask))

    walk_xy = np.array([[w[0], w[1]] for w in walk]) @ matrix.T + shift
    walk_line = np.column_stack([walk_xy, [w[2] for w in walk]])
    footprint = to_local((float(all_uv[:, 0].min()), float(all_uv[:, 1].min()),
                          float(all_uv[:, 0].max()), float(all_uv[:, 1].max())))
    runs = tuple(Run(direction if sign > 0 else _opposite(direction), to_local(rect), z0, z1, n)
                 for sign, rect, z0, z1, n in runs_canonical)
    return Flight(flight_id, storey, direction, landing, open_risers, riser, tread_m, n_risers, width_m,
                  footprint, z_bottom, z_bottom + height_m, runs,
                  None if landing_rect_c is None else to_local(landing_rect_c), landing_z, walk_line)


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
