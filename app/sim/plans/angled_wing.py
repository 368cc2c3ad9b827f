"""Angled-wing family: a main block with a wing turned 15–75° off its axes and a curved façade (an arc of
short wall pieces) at the block's far end; rooms on grids aligned with the block and with the wing."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from app.sim.plans.core import Layout, partition, place, probe_wells, stack_levels
from app.sim.plans.furniture import rect_polygon
from app.sim.plans.rooms import grid_rooms
from app.sim.plans.spec import uniform


def draw(rng: np.random.Generator, common: dict) -> dict:
    return {"block_m": (uniform(rng, 16, 32), uniform(rng, 10, 15)),
            "wing_m": (uniform(rng, 10, 22), uniform(rng, 7, 10)),
            "wing_deg": uniform(rng, 15, 75) * (1 if rng.random() < 0.5 else -1),
            "bulge_m": uniform(rng, 2.0, 5.0), "arc_pieces": int(rng.integers(10, 25)),
            "room_m": (uniform(rng, 2.8, 3.6), uniform(rng, 4.2, 6.5))}


def wing_polygon(block_m: tuple[float, float], wing_m: tuple[float, float], wing_deg: float) -> Polygon:
    """The wing: a rectangle from the block's east side, turned about the block corner it starts at."""
    length, depth = block_m
    wing_len, wing_w = wing_m
    pivot_y = 0.0 if wing_deg > 0 else depth
    v = (0.0, wing_w) if wing_deg > 0 else (-wing_w, 0.0)
    centre_local = np.array([wing_len / 2, (v[0] + v[1]) / 2])
    a = np.radians(wing_deg)
    centre = (length + np.cos(a) * centre_local[0] - np.sin(a) * centre_local[1],
              pivot_y + np.sin(a) * centre_local[0] + np.cos(a) * centre_local[1])
    return rect_polygon(centre, (wing_len, wing_w), wing_deg)


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    well_x, well_y = probe_wells(p, p.storey_heights_m, 0.0)
    length, depth = prm["block_m"]
    depth = max(depth, 2 * well_y + 1.5)
    length = max(length, well_x + 8.0)
    wing_len, wing_w = prm["wing_m"]
    wing_w = min(wing_w, 0.8 * depth / np.cos(np.radians(abs(prm["wing_deg"]))))
    # the curved façade bulges out of the block's west end as a circular arc
    bulge, n = prm["bulge_m"], prm["arc_pieces"]
    radius = (bulge ** 2 + (depth / 2) ** 2) / (2 * bulge)
    half = np.arcsin(min(1.0, (depth / 2) / radius))
    ang = np.linspace(np.pi - half, np.pi + half, n + 1)
    cx = -bulge + radius
    arc = np.c_[cx + radius * np.cos(ang), depth / 2 + radius * np.sin(ang)]
    block = Polygon(np.r_[[[length, 0.0], [length, depth]], arc])
    wing = wing_polygon((length, depth), (wing_len, wing_w), prm["wing_deg"])
    outline = shapely.union_all([block, wing]).simplify(1e-6)
    keys = stack_levels(lay, outline, p.storey_heights_m)
    lay.params.update(length_m=length, depth_m=depth, wing_width_m=wing_w, area_m2=outline.area)

    corners = [(0.3, 0.3), (0.3, depth - well_y - 0.3)]
    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        lay.add_stair(place(lay.stair_spec(a, b), corners[i % 2]), a, b, enclosed=p.stair_enclosed,
                      door_dir=(1.0, 0.0))
    wells = shapely.union_all([box(x, y, x + well_x, y + well_y).buffer(0.9) for x, y in corners])
    lo, hi = prm["room_m"]
    deg = prm["wing_deg"]
    corner = wing.exterior.coords[0]
    wing_only = wing.difference(box(-bulge, 0, length, depth))
    for key in keys:
        u_cuts = well_x + 0.9 + partition(rng, length - well_x - 0.9, lo, hi)
        u_cuts = np.r_[-bulge, u_cuts]
        v_cuts = partition(rng, depth, lo, hi)
        grid_rooms(lay, key, block, (0.0, 0.0), 0.0, u_cuts, v_cuts, avoid=wells)
        # the wing's own grid, in the wing's frame (its first corner, u along its length)
        w_u = partition(rng, wing_len + 1.0, lo, hi) - 0.5
        w_v = np.array([0.0, wing_w / 2, wing_w]) if wing_w > 7.5 else np.array([0.0, wing_w])
        origin = (float(corner[0]), float(corner[1]))
        grid_rooms(lay, key, wing_only, origin, deg, w_u, w_v)
        lay.params.setdefault("wing_frame", [float(origin[0]), float(origin[1]), deg])
