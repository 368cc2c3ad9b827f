"""Basement-and-hall family: a basement of 2.3 m clear height and/or a hall of 6 m clear height, with
ordinary storeys over them; store rooms in the basement, an open hall, rooms above."""

from __future__ import annotations

import numpy as np
from shapely.geometry import box

from app.sim.plans.core import Layout, partition, place, probe_wells, stack_levels
from app.sim.plans.furniture import Room
from app.sim.plans.rooms import add_dais, grid_rooms, ramp_run_m
from app.sim.plans.spec import uniform

BASEMENT_CLEAR_M = 2.3
HALL_CLEAR_M = 6.0
VARIANTS = ("basement_hall", "basement", "hall")


def draw(rng: np.random.Generator, common: dict) -> dict:
    variant = VARIANTS[(common["seed"] // 48) % 3]
    slab = common["slab_m"]
    heights = list(common["storey_heights_m"])
    if variant in ("basement_hall", "hall"):
        heights[0] = HALL_CLEAR_M + slab  # the hall is the ground storey
    if variant in ("basement_hall", "basement"):
        heights = [BASEMENT_CLEAR_M + slab, *heights][:4]
    return {"variant": variant, "storey_heights_m": tuple(float(round(h, 3)) for h in heights),
            "length_m": uniform(rng, 16, 40), "depth_m": uniform(rng, 11, 26),
            "dais_rise_m": uniform(rng, 0.3, 0.45),
            "room_m": (uniform(rng, 2.8, 3.6), uniform(rng, 4.2, 6.5))}


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    well_x, well_y = probe_wells(p, p.storey_heights_m, 0.0)
    run = ramp_run_m(prm["dais_rise_m"], p.ramp_slope) if p.ramp else 0.0
    length = max(prm["length_m"], well_x + run + 10.0)
    depth = max(prm["depth_m"], 2 * well_y + 1.5)
    # the hall storey is marked by its clear height, the basement by being the lowest of a basement variant
    keys = stack_levels(lay, box(0, 0, length, depth), p.storey_heights_m, z0_m=0.0)
    lay.params.update(length_m=length, depth_m=depth)
    corners = [(0.3, 0.3), (0.3, depth - well_y - 0.3)]
    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        lay.add_stair(place(lay.stair_spec(a, b), corners[i % 2]), a, b, enclosed=p.stair_enclosed,
                      door_dir=(1.0, 0.0))
    lo, hi = prm["room_m"]
    x_free = well_x + 0.6
    for k, key in enumerate(keys):
        lv = lay.levels[key]
        clear = lv.ceiling_z_m - lv.floor_z_m
        if abs(clear - HALL_CLEAR_M) < 0.01:
            lv.name = "hall"
            x_end = length
            if p.ramp:
                dais_w = float(rng.uniform(3.0, 5.0))
                dais_y1 = min(depth - 0.4, 0.4 + rng.uniform(4, 8))
                add_dais(lay, key, (length - dais_w, 0.4, length - 0.2, dais_y1),
                         prm["dais_rise_m"])
                x_end = length - dais_w - run
            kinds = ("table", "chair", "shelving", "counter", "sofa")
            hall = Room(((x_free + x_end) / 2, depth / 2), (x_end - x_free, depth), 0.0, key, lv.floor_z_m,
                        kinds, n_items=int(rng.integers(8, 18)))
            lay.add_room(hall, dropped_ceiling=False)
            continue
        if k == 0 and prm["variant"] != "hall":
            lv.name = "basement"
        u_cuts = np.r_[0.0, x_free + partition(rng, length - x_free, lo, hi)]
        grid_rooms(lay, key, box(0, 0, length, depth), (0.0, 0.0), 0.0, u_cuts, partition(rng, depth, lo, hi),
                   avoid=box(0, 0, x_free + 0.05, depth))
