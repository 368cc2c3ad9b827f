"""Shaped-envelope family: an L-, T- or U-shaped outline of wings, divided into a grid of rooms that open
into each other (a doorway in every wall piece); stairwells along the main wing."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from app.sim.plans.core import Layout, partition, place, probe_wells, stack_levels
from app.sim.plans.rooms import grid_rooms
from app.sim.plans.spec import uniform

SHAPES = ("L", "T", "U")


def draw(rng: np.random.Generator, common: dict) -> dict:
    return {"shape": SHAPES[(common["seed"] // 48) % 3], "main_length_m": uniform(rng, 20, 42),
            "wing_m": uniform(rng, 7.0, 11.0), "arm_length_m": uniform(rng, 14, 28),
            "room_m": (uniform(rng, 2.8, 3.6), uniform(rng, 4.2, 6.5))}


def envelope(shape: str, length_m: float, wing_m: float, arm_m: float) -> Polygon:
    """The outline: a main wing along x on y ∈ [0, wing_m] with arms rising in +y to ``arm_m``."""
    main = box(0, 0, length_m, wing_m)
    if shape == "L":
        parts = [main, box(0, 0, wing_m, arm_m)]
    elif shape == "T":
        parts = [main, box((length_m - wing_m) / 2, 0, (length_m + wing_m) / 2, arm_m)]
    else:
        parts = [main, box(0, 0, wing_m, arm_m), box(length_m - wing_m, 0, length_m, arm_m)]
    return shapely.union_all(parts).simplify(1e-6)


def layout(lay: Layout) -> None:
    p, prm, rng = lay.plan, lay.plan.params, lay.rng
    well_x, well_y = probe_wells(p, p.storey_heights_m, 0.0)
    wing = max(prm["wing_m"], well_y + 1.8)
    length = max(prm["main_length_m"], 2 * well_x + 3 * wing)
    arm = max(prm["arm_length_m"], wing + 6.0)
    outline = envelope(prm["shape"], length, wing, arm)
    keys = stack_levels(lay, outline, p.storey_heights_m)
    lay.params.update(length_m=length, wing_m=wing, arm_m=arm, area_m2=outline.area)
    # stairwells in the main wing, clear of the arms so the door side always faces the wing's free strip
    corners = [(wing + 0.3, 0.3), (length - wing - well_x - 0.3, 0.3)]
    if prm["shape"] == "T":
        corners = [(0.3, 0.3), (length - well_x - 0.3, 0.3)]
    for i, (a, b) in enumerate(zip(keys[:-1], keys[1:], strict=True)):
        lay.add_stair(place(lay.stair_spec(a, b), corners[i % 2]), a, b, enclosed=p.stair_enclosed,
                      door_dir=(0.0, 1.0))
    wells = shapely.union_all([box(x, y, x + well_x, y + well_y).buffer(0.9) for x, y in corners])
    lo, hi = prm["room_m"]
    min_x, min_y, max_x, max_y = outline.bounds
    for key in keys:
        u_cuts = partition(rng, max_x - min_x, lo, hi)
        v_cuts = partition(rng, max_y - min_y, lo, hi)
        grid_rooms(lay, key, outline, (min_x, min_y), 0.0, u_cuts, v_cuts, avoid=wells)
