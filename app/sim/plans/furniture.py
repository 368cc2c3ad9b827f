"""Furniture of many kinds (OBSTACLE) placed in rooms, clear of door swings and stair access.

Each kind is a set of boxes in the item's own frame (u along its front, v into the room from its back);
items against a wall stand with their back on it, free items anywhere inside the room.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from app.sim.plans.parts import BoxBatch
from app.sim.scene import OBSTACLE


@dataclass(frozen=True)
class Room:
    """A room to furnish: a rectangle ``size_m`` (u, v) round ``centre_xy``, its u axis at ``angle_deg``."""

    centre_xy: tuple[float, float]
    size_m: tuple[float, float]
    angle_deg: float
    storey: str
    floor_z_m: float
    kinds: tuple[str, ...]
    n_items: int = 6

    def polygon(self, inset_m: float = 0.0) -> Polygon:
        return rect_polygon(self.centre_xy, (self.size_m[0] - 2 * inset_m, self.size_m[1] - 2 * inset_m),
                            self.angle_deg)


@dataclass(frozen=True)
class Kind:
    """Plan size ranges (metres) and whether the item stands against a wall."""

    width_m: tuple[float, float]
    depth_m: tuple[float, float]
    height_m: tuple[float, float]
    against_wall: bool
    legs: bool = False


KINDS = {
    "desk": Kind((1.2, 1.8), (0.7, 0.8), (0.72, 0.76), False, legs=True),
    "table": Kind((0.8, 2.4), (0.8, 1.2), (0.72, 0.76), False, legs=True),
    "chair": Kind((0.45, 0.55), (0.45, 0.55), (0.8, 1.0), False),
    "shelving": Kind((0.9, 2.4), (0.35, 0.5), (2.0, 2.4), True),
    "counter": Kind((1.8, 3.6), (0.6, 0.65), (0.88, 0.92), True),
    "bed": Kind((1.0, 1.6), (2.0, 2.1), (0.45, 0.55), True),
    "locker": Kind((0.6, 1.8), (0.45, 0.5), (1.8, 1.95), True),
    "cabinet": Kind((0.8, 1.6), (0.4, 0.5), (0.8, 1.2), True),
    "sofa": Kind((1.6, 2.2), (0.8, 0.95), (0.75, 0.85), True),
}


def rect_polygon(centre_xy: tuple[float, float], size_m: tuple[float, float], angle_deg: float) -> Polygon:
    """A rectangle ``size_m`` centred on ``centre_xy``, its first side at ``angle_deg``."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    hu, hv = size_m[0] / 2, size_m[1] / 2
    x, y = centre_xy
    # four corners in plain floats: this runs for every furniture candidate
    corners = ((-hu, -hv), (hu, -hv), (hu, hv), (-hu, hv))
    return Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in corners])


def furnish(batch: BoxBatch, rng: np.random.Generator, room: Room, keepout: BaseGeometry | None,
            max_height_m: float) -> int:
    """Place up to ``room.n_items`` items of ``room.kinds``; returns how many found room."""
    inside = room.polygon(0.05)
    shapely.prepare(inside)
    placed: list[Polygon] = []
    tries = 0
    while len(placed) < room.n_items and tries < 6 * room.n_items:
        tries += 1
        kind_name = str(rng.choice(room.kinds))
        kind = KINDS[kind_name]
        w, d = rng.uniform(*kind.width_m), rng.uniform(*kind.depth_m)
        h = min(rng.uniform(*kind.height_m), max_height_m - 0.05)
        centre, angle = _pose(rng, room, kind.against_wall, w, d)
        foot = rect_polygon(centre, (w, d), angle)
        if not inside.contains(foot) or (keepout is not None and foot.intersects(keepout)):
            continue
        if any(foot.intersects(p) for p in placed):
            continue
        placed.append(foot.buffer(0.15))
        _add_item(batch, kind, centre, angle, (w, d, h), room)
    return len(placed)


def _pose(rng: np.random.Generator, room: Room, against_wall: bool, w: float,
          d: float) -> tuple[tuple[float, float], float]:
    """Centre and angle of an item: back on a random room side, or free with a quarter-turn orientation."""
    su, sv = room.size_m
    if against_wall:
        # side k is the wall the item's back rests on, turned 90 k degrees from the room's -v side
        side = int(rng.integers(4))
        along, across = (su, sv) if side % 2 == 0 else (sv, su)
        t = rng.uniform(-(along - w) / 2, (along - w) / 2) if along > w else 0.0
        turn = 90.0 * side
        c, s = np.cos(np.radians(turn)), np.sin(np.radians(turn))
        back = -(across / 2 - 0.06 - d / 2)
        local = np.array([c * t - s * back, s * t + c * back])
    else:
        local = np.array([rng.uniform(-su / 2, su / 2), rng.uniform(-sv / 2, sv / 2)])
        turn = 90.0 * int(rng.integers(4)) + float(rng.normal(0, 4))
    a = np.radians(room.angle_deg)
    centre = (room.centre_xy[0] + np.cos(a) * local[0] - np.sin(a) * local[1],
              room.centre_xy[1] + np.sin(a) * local[0] + np.cos(a) * local[1])
    return (float(centre[0]), float(centre[1])), room.angle_deg + turn


def _add_item(batch: BoxBatch, kind: Kind, centre: tuple[float, float], angle: float,
              size: tuple[float, float, float], room: Room) -> None:
    w, d, h = size
    z0 = room.floor_z_m
    truth: dict[str, Any] = {"top": OBSTACLE, "storey": room.storey}
    if not kind.legs:
        batch.add_local(centre, angle, (-w / 2, w / 2), (-d / 2, d / 2), (z0, z0 + h), **truth)
        return
    batch.add_local(centre, angle, (-w / 2, w / 2), (-d / 2, d / 2), (z0 + h - 0.03, z0 + h), **truth)
    leg = 0.05
    for su in (-1, 1):
        for sv in (-1, 1):
            u0, v0 = su * (w / 2 - leg), sv * (d / 2 - leg)
            batch.add_local(centre, angle, (min(u0, u0 + su * leg), max(u0, u0 + su * leg)),
                            (min(v0, v0 + sv * leg), max(v0, v0 + sv * leg)), (z0, z0 + h - 0.03), **truth)
