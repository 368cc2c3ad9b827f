"""Furniture (class obstacle) and pillars placed in rooms without overlapping each other or door zones."""

from __future__ import annotations

import numpy as np

from app.synth.geometry import OBSTACLE, PILLAR, BoxList, Rect

DOOR_ZONE_M = 1.5  # kept free inside a room in front of its door (the walker enters there)
WALL_ITEM_DEPTH_M = 0.5
TABLE_SIZE_M = (1.6, 0.8)
TABLE_HEIGHT_M = 0.76
CHAIR_SEAT_M = 0.45
PILLAR_SIDE_M = 0.4
FRONT_CLEARANCE_M = 0.6  # free floor in front of lockers and counters


def add_table(boxes: BoxList, top: Rect, z: float, storey: int) -> None:
    """A table top ``top`` on four legs."""
    boxes.add(top, z + TABLE_HEIGHT_M - 0.04, z + TABLE_HEIGHT_M, OBSTACLE, storey)
    leg = 0.05
    for lx in (top[0] + 0.05, top[2] - 0.05 - leg):
        for ly in (top[1] + 0.05, top[3] - 0.05 - leg):
            boxes.add((lx, ly, lx + leg, ly + leg), z, z + TABLE_HEIGHT_M - 0.04, OBSTACLE, storey)


def add_chair(boxes: BoxList, centre: tuple[float, float], back: tuple[int, int], z: float,
              storey: int) -> None:
    """A chair: seat on four legs and a backrest on the side ``back`` (a unit (dx, dy))."""
    h = CHAIR_SEAT_M / 2
    cx, cy = centre
    seat = (cx - h, cy - h, cx + h, cy + h)
    boxes.add(seat, z + 0.43, z + 0.47, OBSTACLE, storey)
    leg = 0.04
    for lx in (seat[0], seat[2] - leg):
        for ly in (seat[1], seat[3] - leg):
            boxes.add((lx, ly, lx + leg, ly + leg), z, z + 0.43, OBSTACLE, storey)
    bx0 = seat[2] - leg if back[0] > 0 else seat[0]
    by0 = seat[3] - leg if back[1] > 0 else seat[1]
    backrest = (bx0, seat[1], bx0 + leg, seat[3]) if back[0] else (seat[0], by0, seat[2], by0 + leg)
    boxes.add(backrest, z + 0.47, z + 0.9, OBSTACLE, storey)


def add_table_group(boxes: BoxList, centre: tuple[float, float], along_x: bool, z: float, storey: int,
                    rng: np.random.Generator) -> None:
    """A table with up to four chairs on its long sides."""
    long_m, short_m = TABLE_SIZE_M
    hx, hy = (long_m / 2, short_m / 2) if along_x else (short_m / 2, long_m / 2)
    cx, cy = centre
    add_table(boxes, (cx - hx, cy - hy, cx + hx, cy + hy), z, storey)
    for side in (-1, 1):
        for offset in (-0.4, 0.4):
            if rng.uniform() < 0.7:
                if along_x:
                    add_chair(boxes, (cx + offset, cy + side * (hy + 0.25)), (0, side), z, storey)
                else:
                    add_chair(boxes, (cx + side * (hx + 0.25), cy + offset), (side, 0), z, storey)


def furnish_room(boxes: BoxList, rect: Rect, door_centre_x: float, door_on_max_y: bool, z: float,
                 ceiling_z: float, storey: int, density: float, pillar: bool,
                 rng: np.random.Generator) -> None:
    """Fill a room: lockers, cupboards and counters along the back wall, tables with chairs in the middle.

    The back wall is the one opposite the door wall; a zone in front of the door stays free.
    """
    x0, y0, x1, y1 = rect
    back_lo = door_on_max_y  # the back wall is at y0 when the door is at y1
    taken: list[Rect] = []
    # wall items in 1 m slots along the back wall
    slot = 1.0
    cursor = x0 + 0.1
    while cursor + slot <= x1 - 0.1 + 1e-9:
        roll = rng.uniform()
        kind = rng.choice(["locker", "cupboard", "counter"], p=[0.5, 0.3, 0.2])
        length = 2 * slot if kind == "counter" and cursor + 2 * slot <= x1 - 0.1 else slot
        if roll < density:
            depth = 0.6 if kind == "counter" else WALL_ITEM_DEPTH_M
            height = {"locker": rng.uniform(1.85, 2.05), "cupboard": rng.uniform(0.9, 1.3),
                      "counter": 0.9}[str(kind)]
            ya, yb = (y0, y0 + depth) if back_lo else (y1 - depth, y1)
            item = (cursor + 0.02, ya, cursor + length - 0.02, yb)
            boxes.add(item, z, z + height, OBSTACLE, storey)
            # keep a strip in front free so doors and drawers can open
            ya, yb = (ya, yb + FRONT_CLEARANCE_M) if back_lo else (ya - FRONT_CLEARANCE_M, yb)
            taken.append((item[0], ya, item[2], yb))
        cursor += length
    door_zone = (door_centre_x - 0.8, y1 - DOOR_ZONE_M, door_centre_x + 0.8, y1) if door_on_max_y else \
        (door_centre_x - 0.8, y0, door_centre_x + 0.8, y0 + DOOR_ZONE_M)
    if pillar:
        c = ((x0 + x1) / 2, (y0 + y1) / 2)
        half = PILLAR_SIDE_M / 2
        p = (c[0] - half, c[1] - half, c[0] + half, c[1] + half)
        boxes.add(p, z, ceiling_z, PILLAR, storey)
        taken.append(p)
    # tables with their chairs (footprint grown by the chair band) at random free places
    room_area = (x1 - x0) * (y1 - y0)
    wanted = int(round(density * room_area / 7.0))
    placed, tries = 0, 0
    while placed < wanted and tries < 40 * wanted:
        tries += 1
        along_x = bool(rng.uniform() < 0.5)
        gx, gy = (1.0, 0.9) if along_x else (0.9, 1.0)  # half size of table plus chairs, and a gap
        if x1 - x0 < 2 * gx + 0.6 or y1 - y0 < 2 * gy + 0.6:
            continue
        cx, cy = rng.uniform(x0 + gx + 0.3, x1 - gx - 0.3), rng.uniform(y0 + gy + 0.3, y1 - gy - 0.3)
        group = (cx - gx, cy - gy, cx + gx, cy + gy)
        if any(_overlap(group, t) for t in [*taken, door_zone]):
            continue
        add_table_group(boxes, (float(cx), float(cy)), along_x, z, storey, rng)
        taken.append(group)
        placed += 1


def _overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
