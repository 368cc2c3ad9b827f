"""What every family lays out: :class:`Layout` (levels, slabs, walls, stairs, rooms, shell) and its helpers.

A family fills a :class:`Layout` in the building's own frame (x along its main axis, metres, ground floor
near z = 0); :func:`app.sim.plans.assemble.assemble` turns it into a :class:`~app.sim.scene.Scene`.
"""

from __future__ import annotations

import functools
from collections import defaultdict
from dataclasses import dataclass, replace

import numpy as np
from shapely.geometry import Polygon, box
from shapely.geometry.base import BaseGeometry

from app.errors import InvalidConfig
from app.sim.plans.furniture import Room
from app.sim.plans.parts import RAIL_M, BoxBatch, Door, Wall, add_railing, draw_door
from app.sim.plans.spec import PlanSpec
from app.sim.stairs import StairLayout, StairSpec
from app.sim.stairs import layout_stair as _layout_stair

#: stair types tried, in order, when the plan's type cannot climb a storey
FALLBACK_TYPES = ("dog_leg", "three_flight", "l_shaped", "straight")
#: walkable ring left round a stair inside its stairwell (and kept free of furniture in a hall)
WELL_MARGIN_M = 0.9


@dataclass
class Level:
    """A walkable level: floor top and the underside above it (local z); ``footprint`` for partial ones."""

    key: str
    floor_z_m: float
    ceiling_z_m: float
    partial: bool = False
    name: str = ""
    footprint: Polygon | None = None


@dataclass
class Slab:
    """A floor slab (or roof, ``top`` None) whose top is at ``z_top_m``; ``below`` the level under it."""

    polygon: Polygon
    z_top_m: float
    thickness_m: float
    top: str | None
    below: str | None


@dataclass(frozen=True)
class StairPlace:
    """A stair from level ``bottom`` to ``top``; ``door_dir`` (unit xy) is the side its stairwell opens to."""

    spec: StairSpec
    bottom: str
    top: str
    door_dir: tuple[float, float] | None


@dataclass(frozen=True)
class RoomPlace:
    room: Room
    dropped_ceiling: bool


class Layout:
    """The pieces one family lays out; every z is local (the world offset is added at the end)."""

    def __init__(self, plan: PlanSpec, rng: np.random.Generator) -> None:
        self.plan, self.rng = plan, rng
        self.levels: dict[str, Level] = {}
        self.slabs: list[Slab] = []
        self.walls: list[Wall] = []
        self.stairs: list[StairPlace] = []
        self.rooms: list[RoomPlace] = []
        #: exterior walls: footprint, (z0, z1, level) bands, and the part of the ring they hold (None: all)
        self.shells: list[tuple[Polygon, list[tuple[float, float, str]], Polygon | None]] = []
        self.sloped: list[tuple[tuple[float, float, float, float], float, float, str]] = []
        self.keepout: dict[str, list] = defaultdict(list)
        #: what doorways and their leaves keep clear of besides walls, stairs and the shell (railings)
        self.barriers: dict[str, list] = defaultdict(list)
        self.batch = BoxBatch()
        self.params: dict = {}

    def add_level(self, key: str, floor_z_m: float, ceiling_z_m: float, **kw: object) -> Level:
        level = Level(key, floor_z_m, ceiling_z_m, **kw)  # type: ignore[arg-type]
        self.levels[key] = level
        return level

    def add_room(self, room: Room, *, dropped_ceiling: bool = True) -> None:
        self.rooms.append(RoomPlace(room, dropped_ceiling))

    def railing(self, line: BaseGeometry, floor_z_m: float, level: str, **kw: object) -> None:
        """A balustrade (:func:`~app.sim.plans.parts.add_railing`); doorways on ``level`` keep clear of it."""
        add_railing(self.batch, line, floor_z_m, level, **kw)  # type: ignore[arg-type]
        if not line.is_empty:
            self.barriers[level].append(line.buffer(RAIL_M / 2))

    def door(self, offset_m: float, room_m: float, level: str, *, may_shut: bool = True) -> Door:
        """A drawn door for a wall on ``level`` (its clear height limits the lintel)."""
        lv = self.levels[level]
        return draw_door(self.rng, offset_m, room_m, lv.ceiling_z_m - lv.floor_z_m, may_shut=may_shut,
                         shut_p=self.plan.shut_fraction)

    def transmit(self) -> float:
        """Glass-like transmission for a new interior wall: 0 for most, the plan's glass value for some."""
        return self.plan.glass_transmit if self.rng.random() < self.plan.glass_fraction else 0.0

    def stair_spec(self, bottom: str, top: str, *, heading_deg: float = 0.0, stair_type: str | None = None,
                   **kw: object) -> StairSpec:
        """The plan's stair between two levels, at the origin (see :func:`place`).

        A type that cannot climb the height with legal risers (a straight stair up a 6 m hall, a small
        spiral without headroom) gives way to a wider spiral, then to the first of :data:`FALLBACK_TYPES`
        that can.
        """
        p = self.plan
        wanted = stair_type or p.stair_type
        tries = [(wanted, p.spiral_diameter_m)]
        if wanted == "spiral":
            tries += [("spiral", 2.6), ("spiral", 3.2)]
        tries += [(t, p.spiral_diameter_m) for t in FALLBACK_TYPES if t != wanted]
        for kind, diameter in tries:
            values = {"stair_type": kind, "origin_xy": (0.0, 0.0), "heading_deg": heading_deg,
                          "z_bottom_m": self.levels[bottom].floor_z_m, "z_top_m": self.levels[top].floor_z_m,
                          "width_m": p.stair_width_m, "going_m": p.going_m, "turn": p.stair_turn,
                          "open_risers": p.open_risers and kind != "ramp", "diameter_m": diameter,
                          "ramp_slope": p.ramp_slope, "winder_turn_deg": p.winder_turn_deg}
            values.update(kw)
            spec = StairSpec(**values)  # type: ignore[arg-type]
            try:
                layout_stair(spec)
            except InvalidConfig:
                continue
            return spec
        raise InvalidConfig(f"no stair type climbs from {bottom} to {top} in plan {p.seed}")

    def add_stair(self, spec: StairSpec, bottom: str, top: str, *, enclosed: bool,
                  door_dir: tuple[float, float] = (0.0, 1.0)) -> None:
        self.stairs.append(StairPlace(spec, bottom, top, door_dir if enclosed else None))
        # a stairwell's door leaf swings out of it: keep furniture clear of that too
        clear_m = WELL_MARGIN_M + (1.4 if enclosed else 0.3)
        for key in (bottom, top):
            self.keepout[key].append(stair_box_polygon(spec).buffer(clear_m))

    def well_size(self, keys: list[str], heading_deg: float) -> tuple[float, float]:
        """Largest stairwell (x, y) over the stairs joining consecutive levels of ``keys``."""
        sizes = [well_extent(self.stair_spec(a, b, heading_deg=heading_deg))
                 for a, b in zip(keys[:-1], keys[1:], strict=True)]
        return (max(s[0] for s in sizes), max(s[1] for s in sizes)) if sizes else (0.0, 0.0)


@functools.lru_cache(maxsize=512)
def layout_stair(spec: StairSpec) -> StairLayout:
    """:func:`app.sim.stairs.layout_stair`, remembered: placing a stair asks for its layout several times."""
    return _layout_stair(spec)


def stair_box(spec: StairSpec) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper plan corner of a stair's footprint together with its two standing points."""
    lay = layout_stair(spec)
    xy = np.concatenate([np.asarray(lay.footprint_xy)[:, :2], np.asarray(lay.bottom_xyz)[None, :2],
                         np.asarray(lay.top_xyz)[None, :2]])
    return xy.min(axis=0), xy.max(axis=0)


def stair_box_polygon(spec: StairSpec) -> Polygon:
    lo, hi = stair_box(spec)
    return box(lo[0], lo[1], hi[0], hi[1])


def well_extent(spec: StairSpec) -> tuple[float, float]:
    lo, hi = stair_box(spec)
    return float(hi[0] - lo[0] + 2 * WELL_MARGIN_M), float(hi[1] - lo[1] + 2 * WELL_MARGIN_M)


def place(spec: StairSpec, well_lo_xy: tuple[float, float]) -> StairSpec:
    """The same stair moved so its stairwell's lower corner is at ``well_lo_xy``."""
    lo, _ = stair_box(spec)
    shift = np.asarray(well_lo_xy) + WELL_MARGIN_M - lo
    return replace(spec, origin_xy=(float(spec.origin_xy[0] + shift[0]), float(spec.origin_xy[1] + shift[1])))


def stack_levels(layout: Layout, footprint: Polygon, heights_m: tuple[float, ...], *, z0_m: float = 0.0,
                 prefix: str = "L", pitched_rise_m: float = 0.0, shell: bool = True) -> list[str]:
    """Full storeys of ``heights_m`` (floor to floor) over ``footprint``: slabs, roof and exterior walls.

    ``pitched_rise_m`` > 0 gives the top storey a pitched ceiling (ridge along x) that rises that much above
    its walls; the flat roof then sits over the ridge and closes the attic. Returns the level keys bottom-up.
    """
    slab = layout.plan.slab_m
    floors = z0_m + np.concatenate([[0.0], np.cumsum(heights_m)])
    keys = [f"{prefix}{k}" for k in range(len(heights_m))]
    bands = []
    for k, key in enumerate(keys):
        ceiling = float(floors[k + 1] - slab)
        layout.add_level(key, float(floors[k]), ceiling, name=key)
        layout.slabs.append(Slab(footprint, float(floors[k]), slab, key, keys[k - 1] if k else None))
        bands.append((float(floors[k] - slab), ceiling, key))
    roof_top = float(floors[-1] + pitched_rise_m + (0.3 if pitched_rise_m else 0.0))
    layout.slabs.append(Slab(footprint, roof_top, slab, None, keys[-1]))
    bands[-1] = (bands[-1][0], roof_top, keys[-1])
    if pitched_rise_m:
        eaves = layout.levels[keys[-1]].ceiling_z_m
        layout.sloped.append((footprint.bounds, eaves, eaves + pitched_rise_m, keys[-1]))
    if shell:
        layout.shells.append((footprint, bands, None))
    return keys


def partition(rng: np.random.Generator, length_m: float, lo_m: float, hi_m: float) -> np.ndarray:
    """Cut points 0 … ``length_m`` into pieces of about ``lo_m``–``hi_m`` (the last piece takes the rest)."""
    cuts = [0.0]
    while length_m - cuts[-1] > hi_m + lo_m:
        cuts.append(cuts[-1] + float(rng.uniform(lo_m, hi_m)))
    cuts.append(length_m)
    return np.array(cuts)


#: what a room of each use holds
ROOM_KINDS = {
    "office": ("desk", "chair", "shelving", "cabinet"),
    "bedroom": ("bed", "cabinet", "locker", "chair"),
    "kitchen": ("counter", "table", "chair", "cabinet"),
    "store": ("shelving", "locker", "cabinet"),
    "meeting": ("table", "chair", "chair", "cabinet", "sofa"),
}


def room_kinds(rng: np.random.Generator) -> tuple[str, ...]:
    return ROOM_KINDS[str(rng.choice(list(ROOM_KINDS)))]


def probe_wells(plan: PlanSpec, heights_m: tuple[float, ...], heading_deg: float) -> tuple[float, float]:
    """Stairwell size (x, y) for the stairs between storeys of ``heights_m``, before a footprint is known."""
    probe = Layout(plan, np.random.default_rng(0))
    keys = stack_levels(probe, box(0, 0, 1, 1), heights_m)
    return probe.well_size(keys, heading_deg)
