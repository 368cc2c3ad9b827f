"""Open-plan family: an open office of desk groups behind low partitions (1.2–1.8 m), rows of tall shelving
(2.0–2.4 m), a glass meeting room and a kitchen counter; stairs at one end, free or in stairwells."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from shapely.geometry import box

from app.sim.plans.core import Layout, place, probe_wells, stack_levels
from app.sim.plans.furniture import Room
from app.sim.plans.parts import Wall
from app.sim.plans.rooms import add_dais, ramp_run_m
from app.sim.plans.spec import uniform
from app.sim.scene import OBSTACLE


def draw(rng: np.random.Generator, common: dict) -> dict:
    return {"length_m": uniform(rng, 18, 48), "depth_m": uniform(rng, 11, 28),
            "partition_m": uniform(rng, 1.2, 1.8), "shelf_m": uniform(rng, 2.0, 2.4),
            "desks_per_row": int(rng.integers(2, 5)), "dais_rise_m": uniform(rng, 0.3, 0.45)}


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    pitch = float(rng.uniform(1.0, 2.5)) if p.sloped_roof else 0.0
    well_x, well_y = probe_wells(p, p.storey_heights_m, 0.0)
    run = ramp_run_m(prm["dais_rise_m"], p.ramp_slope) if p.ramp else 0.0
    length = max(prm["length_m"], well_x + run + 12.0)
    depth = max(prm["depth_m"], 2 * well_y + 2.0, 9.0)
    keys = stack_levels(lay, box(0, 0, length, depth), p.storey_heights_m, pitched_rise_m=pitch)
    lay.params.update(length_m=length, depth_m=depth)
    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        corner = (0.0, 0.0) if i % 2 == 0 else (0.0, depth - well_y)
        lay.add_stair(place(lay.stair_spec(a, b), corner), a, b, enclosed=p.stair_enclosed,
                      door_dir=(1.0, 0.0))

    x_free = well_x + 0.8  # the office starts past the stairs
    for k, key in enumerate(keys):
        lv = lay.levels[key]
        x_end = length
        if k == 0 and p.ramp:
            dais_w = float(rng.uniform(3.0, 5.0))
            dais_y1 = min(depth - 0.4, 0.4 + rng.uniform(4, 7))
            add_dais(lay, key, (length - dais_w, 0.4, length - 0.2, dais_y1),
                     prm["dais_rise_m"])
            x_end = length - dais_w - run - 1.0
        meet_w, meet_d = float(rng.uniform(3.5, 5.5)), float(rng.uniform(3.0, 4.5))
        avoid = list(lay.keepout[key])
        meet_w = min(meet_w, x_end - x_free - 2.5)
        if meet_w >= 2.5:
            _meeting_room(lay, key, (x_end - meet_w, depth - meet_d, x_end, depth))
            # desks stay clear of the meeting room's walls and of its door leaf's swing
            avoid.append(box(x_end - meet_w, depth - meet_d, x_end, depth).buffer(1.5))
        _desk_groups(lay, key, (x_free + 1.2, 1.2, x_end - 1.0, depth - 1.2), prm, avoid)
        lay.add_room(Room(((x_free + x_end) / 2, depth / 2), (x_end - x_free, depth), 0.0, key, lv.floor_z_m,
                          ("counter", "cabinet", "locker", "shelving"), n_items=4), dropped_ceiling=False)


def _meeting_room(lay: Layout, key: str, rect: tuple[float, float, float, float]) -> None:
    """A glass-walled room in a corner of the office (two sides are the exterior walls)."""
    x0, y0, x1, y1 = rect
    lv, t, glass = lay.levels[key], lay.plan.interior_wall_m, lay.plan.glass_transmit
    door = lay.door((x1 - x0) / 2, x1 - x0, key)
    lay.walls.append(Wall((x0, y0), (x1, y0), t, lv.floor_z_m, lv.ceiling_z_m, key, (door,), glass))
    lay.walls.append(Wall((x0, y0), (x0, y1), t, lv.floor_z_m, lv.ceiling_z_m, key, (), glass))
    lay.add_room(Room(((x0 + x1) / 2, (y0 + y1) / 2), (x1 - x0 - t, y1 - y0 - t), 0.0, key, lv.floor_z_m,
                      ("table", "chair", "chair", "cabinet"), n_items=5))


def _desk_groups(lay: Layout, key: str, area: tuple[float, float, float, float], prm: dict,
                 avoid: list) -> None:
    """Rows of facing desk pairs with a low partition between them; shelving every few rows."""
    x0, y0, x1, y1 = area
    rng, lv = lay.rng, lay.levels[key]
    z = lv.floor_z_m
    n = int(prm["desks_per_row"])
    desk_w, desk_d = 1.6, 0.8
    group_w, group_d = n * desk_w, 2 * desk_d + 0.05
    keep = shapely.union_all(avoid) if avoid else None
    x = x0
    while x + group_w <= x1:
        y = y0
        row = 0
        while y + group_d + 1.6 <= y1:
            foot = box(x - 0.9, y - 0.9, x + group_w + 0.9, y + group_d + 0.9)
            if keep is None or not foot.intersects(keep):
                if row % 3 == 2:  # a row of tall shelving instead of desks
                    lay.batch.add((x + group_w / 2, y + 0.2, z + prm["shelf_m"] / 2),
                                  (group_w / 2, 0.2, prm["shelf_m"] / 2), top=OBSTACLE, storey=key)
                else:
                    _group(lay, key, x, y, n, desk_w, desk_d, prm["partition_m"])
            y += group_d + 1.8
            row += 1
        x += group_w + 2.0 + float(rng.uniform(0, 0.6))


def _group(lay: Layout, key: str, x: float, y: float, n: int, desk_w: float, desk_d: float,
           partition_m: float) -> None:
    z = lay.levels[key].floor_z_m
    truth: dict[str, Any] = {"top": OBSTACLE, "storey": key}
    mid = y + desk_d + 0.025
    lay.batch.add((x + n * desk_w / 2, mid, z + partition_m / 2), (n * desk_w / 2, 0.025, partition_m / 2),
                  **truth)
    for k in range(n):
        for side in (-1, 1):
            cx, cy = x + (k + 0.5) * desk_w, mid + side * (desk_d / 2 + 0.025)
            lay.batch.add((cx, cy, z + 0.735), (desk_w / 2 - 0.02, desk_d / 2, 0.015), **truth)
            lay.batch.add((cx - desk_w / 2 + 0.1, cy, z + 0.36), (0.02, desk_d / 2 - 0.05, 0.36), **truth)
            lay.batch.add((cx + desk_w / 2 - 0.1, cy, z + 0.36), (0.02, desk_d / 2 - 0.05, 0.36), **truth)
            chair_y = cy + side * (desk_d / 2 + 0.35 + lay.rng.uniform(0, 0.2))
            lay.batch.add((cx, chair_y, z + 0.23), (0.24, 0.24, 0.23), float(lay.rng.uniform(0, 90)), **truth)
