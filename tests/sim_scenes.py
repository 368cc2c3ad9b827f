"""Tiny hand-built scenes for the reference planner and the walking scanner (metres, z up)."""

from __future__ import annotations

import dataclasses

import numpy as np

from app.sim.scene import (
    CEILING,
    FLOOR,
    OBSTACLE,
    STAIR,
    WALL,
    DoorTruth,
    FlightTruth,
    Scene,
    SceneBuilder,
    StoreyTruth,
    rotate_z,
)

CEILING_Z = 2.6


def slab(b: SceneBuilder, x0: float, y0: float, x1: float, y1: float, z: float = 0.0,
         storey: int = 0) -> None:
    """A 0.2 m floor slab whose walkable top is at ``z``."""
    b.add_box((x0, y0, z - 0.2), (x1, y1, z), top=FLOOR, bottom=CEILING, sides=WALL, storey=storey,
              walkable_top=True)


def solid(b: SceneBuilder, lo: tuple, hi: tuple, cls: int = WALL) -> None:
    b.add_box(lo, hi, top=cls, bottom=cls, sides=cls)


def roof(b: SceneBuilder, x0: float, y0: float, x1: float, y1: float, z: float = CEILING_Z) -> None:
    b.add_box((x0, y0, z), (x1, y1, z + 0.2), top=CEILING, bottom=CEILING, sides=WALL)


def door_scene(width_m: float, *, height_m: float = 2.1, leaf: str = "none", threshold_m: float = 0.0
               ) -> Scene:
    """An 8 × 4 m room split at x = 4 by a 0.2 m wall with one doorway centred at y = 2."""
    b = SceneBuilder()
    slab(b, 0, 0, 8, 4)
    roof(b, 0, 0, 8, 4)
    y0, y1 = 2 - width_m / 2, 2 + width_m / 2
    solid(b, (3.9, 0, 0), (4.1, y0, CEILING_Z))
    solid(b, (3.9, y1, 0), (4.1, 4, CEILING_Z))
    solid(b, (3.9, y0, height_m), (4.1, y1, CEILING_Z))  # lintel
    if leaf == "shut":
        solid(b, (3.97, y0, 0), (4.03, y1, height_m), OBSTACLE)
    if threshold_m:
        b.add_box((3.9, y0, 0), (4.1, y1, threshold_m), top=FLOOR, bottom=FLOOR, sides=FLOOR, storey=0,
                  walkable_top=True)
    door = DoorTruth(np.array([4.0, 2.0, 0.0]), np.array([1.0, 0.0]), width_m, height_m, leaf, 0)
    return b.build(storeys=(StoreyTruth(0, 0.0, CEILING_Z),), doors=(door,), name="door")


def corner_scene() -> Scene:
    """An 8 × 6 m room with a wall x ∈ [3.9, 4.1], y ∈ [0, 4] to walk around."""
    b = SceneBuilder()
    slab(b, 0, 0, 8, 6)
    roof(b, 0, 0, 8, 6)
    solid(b, (3.9, 0, 0), (4.1, 4, CEILING_Z))
    return b.build(storeys=(StoreyTruth(0, 0.0, CEILING_Z),), name="corner")


def add_straight_stair(b: SceneBuilder, *, x0: float, y0: float, width_m: float, rise_m: float,
                       n_risers: int, going_m: float = 0.25, flight: int = 0, z0: float = 0.0) -> FlightTruth:
    """A straight stair of solid boxes climbing along +x from ``x0``; returns its truth."""
    riser = rise_m / n_risers
    for k in range(1, n_risers):
        b.add_box((x0 + (k - 1) * going_m, y0, z0), (x0 + k * going_m, y0 + width_m, z0 + k * riser),
                  top=STAIR, bottom=STAIR, sides=STAIR, flight=flight, walkable_top=True)
    x1 = x0 + (n_risers - 1) * going_m
    mid_y = y0 + width_m / 2
    return FlightTruth(flight, "straight", 0, 1, n_risers, riser, going_m, width_m, z0, z0 + rise_m, 0.0,
                       False, np.array([[x0, y0], [x1, y0], [x1, y0 + width_m], [x0, y0 + width_m]]),
                       np.array([x0 - 0.4, mid_y, z0]), np.array([x1 + 0.4, mid_y, z0 + rise_m]))


def stair_scene() -> Scene:
    """Ground floor 10 × 4 m; a 1.2 m stair from x = 1 to 5 up to a 3 m high platform x ∈ [5, 10]."""
    b = SceneBuilder()
    slab(b, 0, 0, 10, 4)
    slab(b, 5, 0, 10, 4, z=3.0, storey=1)
    flight = add_straight_stair(b, x0=1.0, y0=0.0, width_m=1.2, rise_m=3.0, n_risers=17)
    return b.build(storeys=(StoreyTruth(0, 0.0, 2.8), StoreyTruth(1, 3.0, 6.0)), flights=(flight,),
                   name="stair")


def ramp_scene(gradient: float) -> Scene:
    """Ground 14 × 3 m; a 1.5 m wide ramp rising 0.6 m along +x to a platform x ∈ [11, 14]."""
    b = SceneBuilder()
    slab(b, 0, 0, 14, 3)
    rise = 0.6
    x1 = 11.0
    x0 = x1 - rise / gradient
    solid_top = np.array([[x0, 0, 0], [x1, 0, rise], [x1, 1.5, rise], [x0, 1.5, 0]])
    b.add_triangles(np.array([solid_top[[0, 1, 2]], solid_top[[0, 2, 3]]]), FLOOR, storey=0, walkable=True)
    bottom = solid_top * [1, 1, 0]
    b.add_triangles(np.array([bottom[[0, 2, 1]], bottom[[0, 3, 2]]]), CEILING)
    b.add_box((x1, 0, 0), (14, 3, rise), top=FLOOR, bottom=FLOOR, sides=WALL, storey=1, walkable_top=True)
    return b.build(storeys=(StoreyTruth(0, 0.0, 3.0), StoreyTruth(1, rise, 3.0, partial=True)), name="ramp")


def three_rooms_and_stair() -> Scene:
    """Three rooms in a row along x (1 m doors at x = 4 and 8), a stair in the last one to an upper room.

    The stair climbs along -x from x = 12.5 to 8.5, where the upper floor (over the first two rooms, z = 3)
    begins; the last room reaches x = 13.5.
    """
    b = SceneBuilder()
    slab(b, 0, 0, 13.5, 4)
    doors = []
    for x in (4.0, 8.0):
        solid(b, (x - 0.1, 0, 0), (x + 0.1, 1.5, 2.8))
        solid(b, (x - 0.1, 2.5, 0), (x + 0.1, 4, 2.8))
        solid(b, (x - 0.1, 1.5, 2.1), (x + 0.1, 2.5, 2.8))
        doors.append(DoorTruth(np.array([x, 2.0, 0.0]), np.array([1.0, 0.0]), 1.0, 2.1, "none", 0))
    slab(b, 0, 0, 8.5, 4, z=3.0, storey=1)
    stair = SceneBuilder()
    flight = add_straight_stair(stair, x0=0.0, y0=0.0, width_m=1.2, rise_m=3.0, n_risers=17)
    sub = stair.build()
    # mirror x' = 12.5 - x so the stair climbs towards the upper floor; the mirror flips the winding back
    tris = sub.triangles.copy()
    tris[..., 0] = 12.5 - tris[..., 0]
    b.add_triangles(tris[:, ::-1], sub.face_class, flight=0, walkable=sub.face_walkable)
    footprint = np.array([[8.5, 0], [12.5, 0], [12.5, 1.2], [8.5, 1.2]])
    flight = dataclasses.replace(flight, footprint_xy=footprint,
                                 bottom_xyz=np.array([12.9, 0.6, 0.0]), top_xyz=np.array([8.1, 0.6, 3.0]))
    return b.build(storeys=(StoreyTruth(0, 0.0, 2.8), StoreyTruth(1, 3.0, 6.0)), flights=(flight,),
                   doors=tuple(doors), name="three_rooms")


def moved(scene: Scene, angle_deg: float = 30.0, offset_m: float = 1e5) -> tuple[Scene, object]:
    """The scene rotated about z and shifted far away, with the function that moves points the same way."""

    def move(xyz: np.ndarray) -> np.ndarray:
        return rotate_z(np.asarray(xyz, float), angle_deg) + np.array([offset_m, offset_m, 0.0])

    return dataclasses.replace(scene, vertices=move(scene.vertices)), move
