"""Mezzanine family: a double-height hall with a mezzanine (a partial storey on 20–70 % of the footprint,
balustrade along its open edge, columns under it) reached by a stair; full storeys may sit above the hall."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, box

from app.sim.plans.core import (
    WELL_MARGIN_M,
    Layout,
    Slab,
    partition,
    place,
    probe_wells,
    stack_levels,
    stair_box_polygon,
)
from app.sim.plans.furniture import Room
from app.sim.plans.rooms import add_dais, grid_rooms, ramp_run_m
from app.sim.plans.spec import uniform
from app.sim.scene import WALL


def draw(rng: np.random.Generator, common: dict) -> dict:
    n_upper = int(rng.integers(0, 3))
    hall_m = uniform(rng, 5.9, 8.0)
    return {"storey_heights_m": (hall_m, *common["storey_heights_m"][:n_upper]),
            "mezzanine_fraction": uniform(rng, 0.25, 0.65),
            "mezzanine_z_m": uniform(rng, 2.95, hall_m - 2.9),  # tall shelving fits under it
            "length_m": uniform(rng, 16, 42), "depth_m": uniform(rng, 12, 30),
            "dais_rise_m": uniform(rng, 0.3, 0.45),
            "room_m": (uniform(rng, 2.8, 3.6), uniform(rng, 4.2, 6.5))}


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    heights, frac, mezz_z = p.storey_heights_m, prm["mezzanine_fraction"], prm["mezzanine_z_m"]
    # every stair stands on or under the mezzanine, which must be deep enough to hold it with its landing room
    well_x, well_y = probe_wells(p, (mezz_z, heights[0] - mezz_z, *heights[1:]), 0.0)
    depth = max(prm["depth_m"], (well_y + 1.0) / frac)
    run = ramp_run_m(prm["dais_rise_m"], p.ramp_slope) if p.ramp else 0.0
    length = max(prm["length_m"], 2 * well_x + 2.0, run + 10.0)
    keys = stack_levels(lay, box(0, 0, length, depth), heights)
    hall = lay.levels[keys[0]]
    hall.name = "hall"
    mezz_d = frac * depth
    mezz = box(0, 0, length, mezz_d)
    lay.add_level("M", mezz_z, hall.ceiling_z_m, partial=True, name="mezzanine", footprint=mezz)
    lay.slabs.append(Slab(mezz, mezz_z, p.slab_m, "M", keys[0]))
    lay.params.update(length_m=length, depth_m=depth, mezzanine_depth_m=mezz_d)

    chain = [keys[0], "M", *keys[1:]]
    corners = [(0.0, 0.0), (well_x + 0.5, 0.0)]
    for i, (a, b) in enumerate(zip(chain[:-1], chain[1:], strict=True)):
        lay.add_stair(place(lay.stair_spec(a, b), corners[i % 2]), a, b,
                      enclosed=p.stair_enclosed and i > 0, door_dir=(0.0, 1.0))

    edge = LineString([(0.0, mezz_d - 0.1), (length, mezz_d - 0.1)])
    lay.railing(edge, mezz_z, "M", partial=True, solid=bool(rng.random() < 0.5))
    n_cols = max(2, int(length // rng.uniform(4.0, 6.0)))
    col = 0.15
    for x in np.linspace(0, length, n_cols + 1)[1:-1]:
        lay.batch.add((float(x), mezz_d - 0.3, (hall.floor_z_m + mezz_z - p.slab_m) / 2),
                      (col, col, (mezz_z - p.slab_m - hall.floor_z_m) / 2), top=WALL, storey=keys[0])
        lay.keepout[keys[0]].append(box(x - 0.6, mezz_d - 0.9, x + 0.6, mezz_d + 0.3))

    if p.ramp:
        dais_w = float(rng.uniform(3.0, 5.0))
        top = depth - 0.4
        bottom = max(mezz_d + 1.0, top - rng.uniform(4, 7))
        add_dais(lay, keys[0], (length - dais_w, bottom, length - 0.2, top),
                 prm["dais_rise_m"])
    lay.add_room(Room((length / 2, depth / 2), (length, depth), 0.0, keys[0], hall.floor_z_m,
                      ("table", "chair", "shelving", "counter", "sofa", "cabinet"),
                      n_items=int(rng.integers(8, 20))),
                 dropped_ceiling=False)
    lay.add_room(Room((length / 2, mezz_d / 2), (length, mezz_d - 0.3), 0.0, "M", mezz_z,
                      ("desk", "chair", "shelving", "cabinet"), n_items=int(rng.integers(3, 10))),
                 dropped_ceiling=False)
    lo, hi = prm["room_m"]
    for key in keys[1:]:  # the storeys over the hall are divided into rooms, clear of the stairs
        stairs = [stair_box_polygon(st.spec).buffer(WELL_MARGIN_M + 0.9) for st in lay.stairs
                  if key in (st.bottom, st.top)]
        grid_rooms(lay, key, box(0, 0, length, depth), (0.0, 0.0), 0.0, partition(rng, length, lo, hi),
                   partition(rng, depth, lo, hi), avoid=shapely.union_all(stairs) if stairs else None)
