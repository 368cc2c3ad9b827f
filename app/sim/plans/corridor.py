"""Corridor family: a central corridor with rooms either side (1–12 doors per corridor wall), stairwells
at one end in the two room bands."""

from __future__ import annotations

import numpy as np
from shapely.geometry import box

from app.sim.plans.core import Layout, partition, place, probe_wells, room_kinds, stack_levels
from app.sim.plans.furniture import Room
from app.sim.plans.parts import Wall
from app.sim.plans.spec import uniform

#: most doorways in one corridor wall
MAX_DOORS = 12


def draw(rng: np.random.Generator, common: dict) -> dict:
    return {"length_m": uniform(rng, 16, 55), "band_m": uniform(rng, 3.5, 7.0),
            "corridor_m": uniform(rng, 1.4, 2.4),
            "room_width_m": (uniform(rng, 2.6, 3.5), uniform(rng, 4.0, 6.5))}


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    heights = p.storey_heights_m
    # the wells' size is known only from the stair builder, so the bands grow to hold them
    well_x, well_y = probe_wells(p, heights, 0.0)
    band, corridor = max(prm["band_m"], well_y), prm["corridor_m"]
    depth = 2 * band + corridor
    room_lo, room_hi = prm["room_width_m"]
    length = float(np.clip(prm["length_m"], well_x + 2 * room_hi, well_x + 11 * room_hi))
    pitch = float(rng.uniform(1.0, 2.5)) if p.sloped_roof else 0.0
    keys = stack_levels(lay, box(0, 0, length, depth), heights, pitched_rise_m=pitch)
    lay.params.update(length_m=length, depth_m=depth, band_m=band)

    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        south = i % 2 == 0
        corner = (0.0, 0.0) if south else (0.0, depth - well_y)
        lay.add_stair(place(lay.stair_spec(a, b), corner), a, b, enclosed=True,
                      door_dir=(0.0, 1.0) if south else (0.0, -1.0))

    t = p.interior_wall_m
    for key in keys:
        lv = lay.levels[key]
        z0, z1 = lv.floor_z_m, lv.ceiling_z_m
        for y_wall, y_room, sign in ((band, band / 2, 1.0), (depth - band, depth - band / 2, -1.0)):
            cuts = well_x + partition(rng, length - well_x, room_lo, room_hi)
            while len(cuts) > MAX_DOORS + 1:  # rooms merge until the corridor wall has at most 12 doors
                cuts = np.delete(cuts, 1 + int(rng.integers(len(cuts) - 2)))
            spare = MAX_DOORS - (len(cuts) - 1)
            doors = []
            for x0, x1 in zip(cuts[:-1], cuts[1:], strict=True):
                n_doors = 2 if x1 - x0 > 5.0 and spare > 0 and rng.random() < 0.5 else 1
                spare -= n_doors - 1
                for k in range(n_doors):
                    centre = x0 + (x1 - x0) * (k + 1) / (n_doors + 1) - well_x + float(rng.uniform(-0.3, 0.3))
                    doors.append(lay.door(centre, (x1 - x0) / n_doors, key))
                room = Room(((x0 + x1) / 2, y_room), (x1 - x0 - t, band - t), 0.0, key, z0, room_kinds(rng),
                            n_items=int(rng.integers(3, 9)))
                lay.add_room(room)
            lay.walls.append(Wall((well_x, y_wall), (length, y_wall), t, z0, z1, key, tuple(doors),
                                  transmit=lay.transmit()))
            y_far = 0.0 if sign > 0 else depth
            for x in cuts[:-1]:
                lay.walls.append(Wall((x, y_far), (x, y_wall), t, z0, z1, key, transmit=lay.transmit()))

