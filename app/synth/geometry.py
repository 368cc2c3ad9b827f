"""A synthetic building as labelled axis-aligned boxes in a local frame (x along the footprint's length).

The plan is the same on every storey: exterior walls, a corridor along x with rooms on both sides, and a
stair hall at the +x end holding one flight per pair of consecutive storeys. Slabs carry a stairwell hole
over the flight that arrives on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.errors import InvalidConfig
from app.synth.spec import BuildingSpec

# box kinds: they decide each face's class in sampling.box_faces
SLAB, WALL, PILLAR, STEP, LANDING, OBSTACLE, CEILING_PANEL, PLENUM = range(8)
KIND_NAMES = ("slab", "wall", "pillar", "step", "landing", "obstacle", "ceiling_panel", "plenum")

EXTERIOR_WALL_M = 0.3
INTERIOR_WALL_M = 0.2
CORRIDOR_WIDTH_M = 1.8
DOOR_WIDTH_M = 0.9
HALL_DOOR_WIDTH_M = 1.2
DOOR_HEIGHT_M = 2.1
STAIR_CLEARANCE_M = 1.2  # free floor before the first and after the last riser
ROOM_TARGET_WIDTH_M = 4.5

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1


@dataclass
class BoxList:
    """Growing list of labelled boxes; ``face_mask`` columns are the faces -x, +x, -y, +y, -z, +z."""

    lo: list[tuple[float, float, float]] = field(default_factory=list)
    hi: list[tuple[float, float, float]] = field(default_factory=list)
    kind: list[int] = field(default_factory=list)
    storey: list[int] = field(default_factory=list)
    flight: list[int] = field(default_factory=list)
    face_mask: list[tuple[bool, ...]] = field(default_factory=list)

    def add(self, rect: Rect, z0: float, z1: float, kind: int, storey: int, flight: int = -1,
            face_mask: tuple[bool, ...] = (True,) * 6) -> None:
        x0, y0, x1, y1 = rect
        if x1 - x0 <= 1e-6 or y1 - y0 <= 1e-6 or z1 - z0 <= 1e-6:
            return  # degenerate pieces appear when an opening touches a wall end
        self.lo.append((x0, y0, z0))
        self.hi.append((x1, y1, z1))
        self.kind.append(kind)
        self.storey.append(storey)
        self.flight.append(flight)
        self.face_mask.append(tuple(face_mask))


@dataclass(frozen=True)
class Boxes:
    """Labelled boxes as arrays: ``lo``/``hi`` (k, 3) float64 local metres, the rest (k,)."""

    lo: np.ndarray
    hi: np.ndarray
    kind: np.ndarray  # uint8, one of SLAB .. PLENUM
    storey: np.ndarray  # int16
    flight: np.ndarray  # int16, -1 unless part of a flight
    face_mask: np.ndarray  # (k, 6) bool, faces that may be sampled at all

    @staticmethod
    def from_list(boxes: BoxList) -> Boxes:
        return Boxes(np.array(boxes.lo, float).reshape(-1, 3), np.array(boxes.hi, float).reshape(-1, 3),
                     np.array(boxes.kind, np.uint8), np.array(boxes.storey, np.int16),
                     np.array(boxes.flight, np.int16), np.array(boxes.face_mask, bool).reshape(-1, 6))


@dataclass(frozen=True)
class Plan:
    """The storey-independent floor plan in the local frame."""

    footprint: Rect
    hall: Rect
    corridor: Rect
    rooms: tuple[Rect, ...]
    #: per room the door centre x and width in the corridor wall
    room_doors: tuple[tuple[float, float], ...]


def subtract_rect(rect: Rect, hole: Rect) -> list[Rect]:
    """Cover ``rect`` minus ``hole`` with at most four rectangles (hole clipped to rect).

    >>> subtract_rect((0, 0, 4, 4), (1, 1, 2, 2))
    [(0, 0, 4, 1), (0, 2, 4, 4), (0, 1, 1, 2), (2, 1, 4, 2)]
    """
    x0, y0, x1, y1 = rect
    hx0, hy0, hx1, hy1 = max(hole[0], x0), max(hole[1], y0), min(hole[2], x1), min(hole[3], y1)
    if hx0 >= hx1 or hy0 >= hy1:
        return [rect]
    pieces = [(x0, y0, x1, hy0), (x0, hy1, x1, y1), (x0, hy0, hx0, hy1), (hx1, hy0, x1, hy1)]
    return [p for p in pieces if p[2] - p[0] > 1e-9 and p[3] - p[1] > 1e-9]


def add_wall_with_doors(boxes: BoxList, along_x: bool, across: tuple[float, float], span: tuple[float, float],
                        doors: list[tuple[float, float]], z0: float, z1: float, storey: int) -> None:
    """A straight wall from ``span[0]`` to ``span[1]`` with door openings (centre, width) and lintels."""
    def rect(a: float, b: float) -> Rect:
        return (a, across[0], b, across[1]) if along_x else (across[0], a, across[1], b)

    cursor = span[0]
    for centre, width in sorted(doors):
        a, b = centre - width / 2, centre + width / 2
        boxes.add(rect(cursor, a), z0, z1, WALL, storey)
        boxes.add(rect(a, b), z0 + DOOR_HEIGHT_M, z1, WALL, storey)
        cursor = b
    boxes.add(rect(cursor, span[1]), z0, z1, WALL, storey)


def make_plan(spec: BuildingSpec, hall_depth_m: float, rng: np.random.Generator) -> Plan:
    """Place hall, corridor and rooms; room widths vary a little with the seed.

    Raises
    ------
    InvalidConfig
        If the footprint leaves less than 6 m beside the stair hall for rooms.
    """
    length, width = spec.footprint_m
    te, wi = EXTERIOR_WALL_M, INTERIOR_WALL_M
    hall = (length - te - hall_depth_m, te, length - te, width - te)
    rooms_x1 = hall[0] - wi
    if rooms_x1 - te < 6.0:
        raise InvalidConfig(f"BuildingSpec: footprint_m x = {length} leaves {rooms_x1 - te:.1f} m for rooms "
                            f"beside a {hall_depth_m:.1f} m stair hall; make it at least "
                            f"{length + 6.0 - (rooms_x1 - te):.1f} m")
    cy0, cy1 = width / 2 - CORRIDOR_WIDTH_M / 2, width / 2 + CORRIDOR_WIDTH_M / 2
    corridor = (te, cy0, rooms_x1, cy1)
    n_rooms = max(1, round((rooms_x1 - te) / ROOM_TARGET_WIDTH_M))
    rooms: list[Rect] = []
    doors: list[tuple[float, float]] = []
    for y0, y1 in ((te, cy0 - wi), (cy1 + wi, width - te)):
        cuts = np.linspace(te, rooms_x1, n_rooms + 1)
        cuts[1:-1] += rng.uniform(-0.5, 0.5, n_rooms - 1)
        for k in range(n_rooms):
            x0 = cuts[k] + (wi / 2 if k > 0 else 0.0)
            x1 = cuts[k + 1] - (wi / 2 if k < n_rooms - 1 else 0.0)
            rooms.append((float(x0), y0, float(x1), y1))
            door_width = DOOR_WIDTH_M
            if not doors and spec.narrow_door_width_m is not None:
                door_width = spec.narrow_door_width_m
            centre = float(rng.uniform(x0 + 0.3 + door_width / 2, x1 - 0.3 - door_width / 2))
            doors.append((centre, door_width))
    return Plan((0.0, 0.0, length, width), hall, corridor, tuple(rooms), tuple(doors))


def add_storey_walls(boxes: BoxList, plan: Plan, z0: float, z1: float, storey: int,
                     entrance_width_m: float | None = None) -> None:
    """Exterior walls (the -x one with an entrance at the corridor's end when ``entrance_width_m`` is
    given), corridor walls with room doors, room partitions and the hall wall of one storey."""
    length, width = plan.footprint[2], plan.footprint[3]
    te, wi = EXTERIOR_WALL_M, INTERIOR_WALL_M
    boxes.add((0, 0, length, te), z0, z1, WALL, storey)
    boxes.add((0, width - te, length, width), z0, z1, WALL, storey)
    entrance = [(width / 2, entrance_width_m)] if entrance_width_m else []
    add_wall_with_doors(boxes, False, (0, te), (te, width - te), entrance, z0, z1, storey)
    boxes.add((length - te, te, length, width - te), z0, z1, WALL, storey)
    cx0, cy0, cx1, cy1 = plan.corridor
    south = [(c, w) for (c, w), r in zip(plan.room_doors, plan.rooms, strict=True) if r[3] <= cy0]
    north = [(c, w) for (c, w), r in zip(plan.room_doors, plan.rooms, strict=True) if r[1] >= cy1]
    add_wall_with_doors(boxes, True, (cy0 - wi, cy0), (te, cx1), south, z0, z1, storey)
    add_wall_with_doors(boxes, True, (cy1, cy1 + wi), (te, cx1), north, z0, z1, storey)
    for _, y0, x1, y1 in plan.rooms:
        if x1 < cx1 - 1e-6:  # partition on the room's +x side
            boxes.add((x1, y0, x1 + wi, y1), z0, z1, WALL, storey)
    hall_door = [((cy0 + cy1) / 2, HALL_DOOR_WIDTH_M)]
    add_wall_with_doors(boxes, False, (cx1, cx1 + wi), (te, width - te), hall_door, z0, z1, storey)


def add_slab(boxes: BoxList, plan: Plan, z_top: float, thickness: float, storey: int,
             hole: Rect | None) -> None:
    """A floor slab over the whole footprint; its top is the floor of ``storey``."""
    pieces = [plan.footprint] if hole is None else subtract_rect(plan.footprint, hole)
    for piece in pieces:
        boxes.add(piece, z_top - thickness, z_top, SLAB, storey)


def rotation_matrix(rotation_deg: float) -> np.ndarray:
    """3x3 rotation about z, counter-clockwise by ``rotation_deg``."""
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
