"""Atrium family: an atrium through every storey above the ground floor, galleries round it (full storeys
with a hole, balustrades on its edges), rooms off the galleries on the long sides, stairs at the ends."""

from __future__ import annotations

import numpy as np
from shapely.geometry import box

from app.sim.plans.core import Layout, partition, place, probe_wells, room_kinds, stack_levels
from app.sim.plans.furniture import Room
from app.sim.plans.parts import Wall
from app.sim.plans.spec import uniform


def draw(rng: np.random.Generator, common: dict) -> dict:
    heights = common["storey_heights_m"]
    if len(heights) < 2:
        heights = (*heights, uniform(rng, 2.8, 3.8))
    return {"storey_heights_m": heights, "length_m": uniform(rng, 22, 44),
            "depth_m": uniform(rng, 16, 32),
            "atrium_fraction": (uniform(rng, 0.25, 0.45), uniform(rng, 0.3, 0.5)),
            "gallery_m": uniform(rng, 2.0, 3.5), "band_m": uniform(rng, 3.5, 6.0)}


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    well_x, well_y = probe_wells(p, p.storey_heights_m, 90.0)
    fx, fy = prm["atrium_fraction"]
    gallery, band = prm["gallery_m"], prm["band_m"]
    # the gallery ends hold a stairwell each beside the atrium
    atrium_w = fx * prm["length_m"]
    length = max(prm["length_m"], atrium_w + 2 * (well_x + 1.5))
    depth = max(prm["depth_m"], well_y + 2.0, 2 * (band + gallery) + 4.0)
    atrium_d = min(fy * depth, depth - 2 * (band + gallery))
    ax0, ay0 = (length - atrium_w) / 2, (depth - atrium_d) / 2
    hole = box(ax0, ay0, ax0 + atrium_w, ay0 + atrium_d)
    keys = stack_levels(lay, box(0, 0, length, depth), p.storey_heights_m)
    for slab in lay.slabs:
        if slab.top is not None and slab.top != keys[0]:
            slab.polygon = slab.polygon.difference(hole)
    lay.params.update(length_m=length, depth_m=depth, atrium_xy=[ax0, ay0, ax0 + atrium_w, ay0 + atrium_d])

    end_x, well_y0 = (ax0 - well_x) / 2, (depth - well_y) / 2
    corners = [(end_x, well_y0), (ax0 + atrium_w + end_x, well_y0)]
    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        lay.add_stair(place(lay.stair_spec(a, b, heading_deg=90.0), corners[i % 2]), a, b,
                      enclosed=p.stair_enclosed, door_dir=(1.0, 0.0) if i % 2 == 0 else (-1.0, 0.0))

    t = p.interior_wall_m
    for k, key in enumerate(keys):
        lv = lay.levels[key]
        z0, z1 = lv.floor_z_m, lv.ceiling_z_m
        if k > 0:
            lay.railing(hole.exterior, z0, key, solid=bool(rng.random() < 0.4))
        else:
            lay.keepout[key].append(hole.centroid.buffer(1.5))
            lay.add_room(Room(hole.centroid.coords[0], (atrium_w, atrium_d), 0.0, key, z0,
                              ("table", "chair", "sofa"), n_items=int(rng.integers(3, 9))),
                         dropped_ceiling=False)
        for y_wall, y_room, y_far in ((band, band / 2, 0.0), (depth - band, depth - band / 2, depth)):
            cuts = ax0 + partition(rng, atrium_w, 2.8, 5.5)
            doors = []
            for x0, x1 in zip(cuts[:-1], cuts[1:], strict=True):
                doors.append(lay.door((x0 + x1) / 2 - ax0 + float(rng.uniform(-0.3, 0.3)), x1 - x0, key))
                lay.add_room(Room(((x0 + x1) / 2, y_room), (x1 - x0 - t, band - t), 0.0, key, z0,
                                  room_kinds(rng),
                                  n_items=int(rng.integers(2, 7))))
            lay.walls.append(Wall((ax0, y_wall), (ax0 + atrium_w, y_wall), t, z0, z1, key, tuple(doors),
                                  transmit=lay.transmit()))
            for x in cuts:
                lay.walls.append(Wall((x, y_far), (x, y_wall), t, z0, z1, key))
