"""Shared pieces of random plans: oriented boxes, walls with doorways, slabs with holes, the outer shell.

Every piece is a closed solid (boxes, prisms, slabs with their edges), so a ray from inside a room always
meets a surface. Storeys are given as level keys (any hashable) and turned into indices when the pieces
are added to a :class:`~app.sim.scene.SceneBuilder` (``index_of``), because a plan knows its levels by
name before it knows their order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

from app.sim.scene import CEILING, FLOOR, OBSTACLE, WALL, DoorTruth, SceneBuilder, box_triangles

#: width of a door frame's jambs and head; the frame stands this much proud of each wall face
FRAME_M = 0.05
FRAME_PROUD_M = 0.02
LEAF_M = 0.04
#: how far an open leaf stands turned from its shut position: from square to the wall (90) to flat against
#: the wall beside the opening (180); a leaf turned less would stand across the clear width
LEAF_OPEN_DEG = (90.0, 180.0)
#: gap between an open leaf and the face of the door frame it swings past (no coincident faces)
LEAF_GAP_M = 0.005
#: a body stands this far in front of and behind every doorway, so that much floor must stay clear of walls
DOOR_APPROACH_M = 0.7
#: room kept free beside an open leaf for a body to walk past it
LEAF_PASSING_M = 0.6
RAIL_HEIGHT_M = 1.05
RAIL_M = 0.05


def _index(index_of: Mapping[str, int], key: str | None) -> int:
    return -1 if key is None else index_of[key]


class BoxBatch:
    """Boxes turned about their vertical centre line (yaw), collected one by one, added to a builder at once.

    A row per box rather than a builder part per box keeps a building of thousands of boxes fast.
    """

    def __init__(self) -> None:
        self._rows: list[tuple] = []

    def add(self, centre: tuple[float, float, float], half: tuple[float, float, float], yaw_deg: float = 0.0,
            *, top: int, bottom: int | None = None, sides: int | None = None, storey: str | None = None,
            partial: bool = False, transmit: float = 0.0, walkable_top: bool = False) -> None:
        """One box of half-extents ``half`` (metres) centred on ``centre``, turned by ``yaw_deg`` about z."""
        self._rows.append((*centre, *half, yaw_deg, top, top if bottom is None else bottom,
                           top if sides is None else sides, walkable_top, storey, partial, transmit))

    def add_local(self, origin_xy: tuple[float, float], angle_deg: float, u: tuple[float, float],
                  v: tuple[float, float], z: tuple[float, float], **truth: object) -> None:
        """A box spanning ``u`` × ``v`` × ``z`` in a frame at ``origin_xy``, its u axis at ``angle_deg``."""
        c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
        um, vm = (u[0] + u[1]) / 2, (v[0] + v[1]) / 2
        centre = (origin_xy[0] + c * um - s * vm, origin_xy[1] + s * um + c * vm, (z[0] + z[1]) / 2)
        half = (abs(u[1] - u[0]) / 2, abs(v[1] - v[0]) / 2, abs(z[1] - z[0]) / 2)
        self.add(centre, half, angle_deg, **truth)  # type: ignore[arg-type]

    def __len__(self) -> int:
        return len(self._rows)

    def flush(self, builder: SceneBuilder, index_of: Mapping[str, int],
              partial_levels: frozenset = frozenset()) -> None:
        """Add every collected box to ``builder``, one part per (storey, partial, transmit).

        Boxes on a level of ``partial_levels`` are flagged partial whatever they were added with.
        """
        if not self._rows:
            return
        num = np.array([r[:10] for r in self._rows], float)  # centre 3, half 3, yaw, top, bottom, sides
        walk = np.array([r[10] for r in self._rows], bool)
        keys = np.array([(_index(index_of, r[11]), r[12] or r[11] in partial_levels, r[13])
                         for r in self._rows], float)
        tris, label = box_triangles(-num[:, 3:6], num[:, 3:6])
        box = np.repeat(np.arange(len(num)), 12)
        yaw = np.radians(num[box, 6])[:, None]
        c, s = np.cos(yaw), np.sin(yaw)
        x, y = tris[..., 0].copy(), tris[..., 1].copy()
        tris[..., 0], tris[..., 1] = c * x - s * y, s * x + c * y
        tris += num[box, None, 0:3]
        cls = np.where(label == 5, num[box, 7], np.where(label == 4, num[box, 8], num[box, 9]))
        walkable = walk[box] & (label == 5)
        groups, inverse = np.unique(keys, axis=0, return_inverse=True)
        for g, (storey, partial, transmit) in enumerate(groups):
            sel = inverse[box] == g
            builder.add_triangles(tris[sel], cls[sel].astype(np.uint8), storey=int(storey),
                                  partial=bool(partial), walkable=walkable[sel], transmit=float(transmit))
        self._rows.clear()


# -- walls and doorways ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Door:
    """A doorway in a :class:`Wall`: clear ``width_m`` × ``height_m``, its centre ``offset_m`` along the wall.

    ``leaf`` is "none", "open" (turned ``open_deg`` from shut about its hinge, which stands at the jamb at
    the wall's start or end, on the wall face ``swing_left`` of the wall's direction: see
    :func:`leaf_corners`) or "shut"; ``may_shut`` False keeps a doorway that the building needs open
    (stairwells) from being shut later.
    """

    offset_m: float
    width_m: float
    height_m: float
    leaf: str = "open"
    open_deg: float = 90.0
    hinge_at_start: bool = True
    swing_left: bool = True
    threshold_m: float = 0.0
    may_shut: bool = True


@dataclass(frozen=True)
class Wall:
    """A straight wall on one level from ``start_xy`` to ``end_xy`` (centre line), ``z0_m`` to ``z1_m``.

    Each end is carried on by half the thickness so walls meeting at a corner overlap instead of leaving a
    slit; ``transmit`` > 0 makes it glass-like.
    """

    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    thickness_m: float
    z0_m: float
    z1_m: float
    storey: str
    doors: tuple[Door, ...] = ()
    transmit: float = 0.0

    @property
    def length_m(self) -> float:
        return float(np.hypot(self.end_xy[0] - self.start_xy[0], self.end_xy[1] - self.start_xy[1]))

    @property
    def angle_deg(self) -> float:
        dx, dy = self.end_xy[0] - self.start_xy[0], self.end_xy[1] - self.start_xy[1]
        return float(np.degrees(np.arctan2(dy, dx)))


def draw_door(rng: np.random.Generator, offset_m: float, room_m: float, clear_height_m: float, *,
              may_shut: bool = True, shut_p: float = 0.12) -> Door:
    """A door of 0.7–1.2 m (narrower where the wall piece ``room_m`` is short), lintel at 2.0–2.4 m."""
    width = float(rng.uniform(0.7, max(0.71, min(1.2, room_m - 2 * FRAME_M - 0.2))))
    height = float(min(rng.uniform(2.0, 2.4), clear_height_m - 0.1))
    u = rng.random()
    leaf = "shut" if (may_shut and u < shut_p) else ("none" if u > 0.85 else "open")
    return Door(offset_m, width, height, leaf, open_deg=float(rng.uniform(*LEAF_OPEN_DEG)),
                hinge_at_start=bool(rng.random() < 0.5), swing_left=bool(rng.random() < 0.5),
                threshold_m=float(rng.choice([0.0, rng.uniform(0.005, 0.02)])), may_shut=may_shut)


def add_walls(batch: BoxBatch, walls: list[Wall], index_of: Mapping[str, int]) -> list[DoorTruth]:
    """Walls as boxes with their doorways (frame, lintel, threshold, leaf); returns the doors' truth."""
    truths = []
    for w in walls:
        t, origin, angle = w.thickness_m, w.start_xy, w.angle_deg
        solid: dict[str, Any] = {"top": WALL, "storey": w.storey, "transmit": w.transmit}
        doors = sorted(w.doors, key=lambda d: d.offset_m)
        u = -t / 2
        for d in doors:
            lo, hi = d.offset_m - d.width_m / 2 - FRAME_M, d.offset_m + d.width_m / 2 + FRAME_M
            if lo > u:
                batch.add_local(origin, angle, (u, lo), (-t / 2, t / 2), (w.z0_m, w.z1_m), **solid)
            u = hi
            _add_doorway(batch, w, d, origin, angle)
            c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
            centre = np.array([origin[0] + c * d.offset_m, origin[1] + s * d.offset_m, w.z0_m])
            truths.append(DoorTruth(centre, np.array([-s, c]), d.width_m, d.height_m, d.leaf,
                                    _index(index_of, w.storey)))
        if w.length_m + t / 2 > u:
            batch.add_local(origin, angle, (u, w.length_m + t / 2), (-t / 2, t / 2), (w.z0_m, w.z1_m),
                            **solid)
    return truths


def _add_doorway(batch: BoxBatch, w: Wall, d: Door, origin: tuple[float, float], angle: float) -> None:
    t, z0, half_w = w.thickness_m, w.z0_m, d.width_m / 2
    lo, hi = d.offset_m - half_w, d.offset_m + half_w
    head = z0 + d.height_m
    frame_v = (-t / 2 - FRAME_PROUD_M, t / 2 + FRAME_PROUD_M)
    wall: dict[str, Any] = {"top": WALL, "storey": w.storey}
    if head + FRAME_M < w.z1_m:  # lintel: the wall above the opening
        batch.add_local(origin, angle, (lo - FRAME_M, hi + FRAME_M), (-t / 2, t / 2),
                        (head + FRAME_M, w.z1_m),
                        transmit=w.transmit, **wall)
    batch.add_local(origin, angle, (lo - FRAME_M, lo), frame_v, (z0, head + FRAME_M), **wall)
    batch.add_local(origin, angle, (hi, hi + FRAME_M), frame_v, (z0, head + FRAME_M), **wall)
    batch.add_local(origin, angle, (lo, hi), frame_v, (head, head + FRAME_M), **wall)
    if d.threshold_m > 0:
        batch.add_local(origin, angle, (lo, hi), (-t / 2, t / 2), (z0, z0 + d.threshold_m), top=FLOOR,
                        storey=w.storey, walkable_top=True)
    leaf_z = (z0 + d.threshold_m + 0.005, head - 0.005)
    if d.leaf == "shut":
        batch.add_local(origin, angle, (lo, hi), (-LEAF_M / 2, LEAF_M / 2), leaf_z, top=OBSTACLE,
                        storey=w.storey)
    elif d.leaf == "open":
        uv = leaf_corners(t, d)
        centre_uv = uv.mean(axis=0)
        ca, sa = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        centre = (origin[0] + ca * centre_uv[0] - sa * centre_uv[1],
                  origin[1] + sa * centre_uv[0] + ca * centre_uv[1], (leaf_z[0] + leaf_z[1]) / 2)
        along = uv[1] - uv[0]
        yaw = angle + float(np.degrees(np.arctan2(along[1], along[0])))
        batch.add(centre, (d.width_m / 2, LEAF_M / 2, (leaf_z[1] - leaf_z[0]) / 2), yaw, top=OBSTACLE,
                  storey=w.storey)


def leaf_corners(thickness_m: float, door: Door, grow_m: float = 0.0) -> np.ndarray:
    """(4, 2) float64 plan corners of an open leaf in its wall's frame (u along the wall, v to its left).

    The hinge stands just outside the clear opening, on the face of the frame the leaf swings towards, so
    a leaf turned 90–180 degrees from shut stays beside the opening: never across its clear width, never
    inside the wall. Corners run hinge, free edge, then back across the leaf's thickness; ``grow_m``
    widens the rectangle by that much on every side.
    """
    side = 1.0 if door.swing_left else -1.0
    along = 1.0 if door.hinge_at_start else -1.0
    jamb = door.offset_m - along * door.width_m / 2
    pivot = np.array([jamb - along * LEAF_M, side * (thickness_m / 2 + FRAME_PROUD_M + LEAF_GAP_M)])
    phi = np.radians(door.open_deg)
    # shut, the leaf would run from the hinge across the opening (+along); it turns towards the swing side
    direction = np.array([along * np.cos(phi), side * np.sin(phi)])
    # the leaf's thickness lies towards the opening when square to the wall, away from it when flat on it
    across = np.array([along * np.sin(phi), -side * np.cos(phi)])
    s = np.array([-grow_m, door.width_m + grow_m, door.width_m + grow_m, -grow_m])
    r = np.array([-grow_m, -grow_m, LEAF_M + grow_m, LEAF_M + grow_m])
    return pivot + s[:, None] * direction + r[:, None] * across


def door_zones(wall: Wall, door: Door, offsets_m: np.ndarray | None = None, *,
               leaf_grow_m: float = LEAF_PASSING_M) -> tuple[np.ndarray, np.ndarray]:
    """Floor a doorway needs clear of other walls, with its centre at each of ``offsets_m`` along the wall.

    The passage spans the opening with its frame and :data:`DOOR_APPROACH_M` in front of and behind the
    wall; the leaf zone (None unless the leaf is open) is the leaf's footprint grown by ``leaf_grow_m``
    (room to walk past it), on the side it swings to.

    Returns
    -------
    passage, leaf : (n,) object arrays of world xy polygons
        n = ``len(offsets_m)`` (1 for the door's own offset when None); ``leaf`` holds None for a leaf
        that is not open.
    """
    offsets = np.atleast_1d(door.offset_m if offsets_m is None else np.asarray(offsets_m, float))
    half = door.width_m / 2 + FRAME_M + 0.05
    reach = wall.thickness_m / 2 + DOOR_APPROACH_M
    c, s = np.cos(np.radians(wall.angle_deg)), np.sin(np.radians(wall.angle_deg))

    def world(uv: np.ndarray) -> np.ndarray:
        return shapely.polygons(np.asarray(wall.start_xy) + uv[..., :1] * [c, s] + uv[..., 1:] * [-s, c])

    rect = np.array([[-half, -reach], [half, -reach], [half, reach], [-half, reach]])
    shift = np.c_[offsets, np.zeros(len(offsets))][:, None, :]
    passage = world(rect[None] + shift)
    if door.leaf != "open":
        return passage, np.full(len(offsets), None, dtype=object)
    # the zone has the same shape wherever the door stands: cut it to the swing side once, then move it
    leaf_uv = Polygon(leaf_corners(wall.thickness_m, door, leaf_grow_m) - [door.offset_m, 0.0])
    far = door.width_m + leaf_grow_m + 1.0
    swing_side = box(-far, 0.0, far, far) if door.swing_left else box(-far, -far, far, 0.0)
    ring = np.asarray(leaf_uv.intersection(swing_side).exterior.coords)[:-1]
    return passage, world(ring[None] + shift)


def wall_footprint(wall: Wall) -> Polygon:
    """The plan of a wall, its ends carried on by half the thickness as they are built."""
    return LineString([wall.start_xy, wall.end_xy]).buffer(wall.thickness_m / 2, cap_style="square")


def door_keepout(wall: Wall) -> list[Polygon]:
    """Discs a door leaf sweeps (both sides), the passage through every doorway and the open leaves."""
    c, s = np.cos(np.radians(wall.angle_deg)), np.sin(np.radians(wall.angle_deg))
    x, y = wall.start_xy
    out = [Point(x + c * d.offset_m, y + s * d.offset_m).buffer(d.width_m + 0.4) for d in wall.doors]
    for d in wall.doors:
        passage, leaf = door_zones(wall, d)
        out += [g for g in (passage[0], leaf[0]) if g is not None]
    return out


# -- slabs, shells, railings -------------------------------------------------------------------------------

def polygon_triangles(geom: Polygon | MultiPolygon, z: float, *, up: bool) -> np.ndarray:
    """(m, 3, 3) triangles of a planar polygon with holes at height ``z``, facing up or down."""
    import mapbox_earcut

    out = []
    for poly in getattr(geom, "geoms", [geom]):
        if poly.is_empty or poly.area <= 1e-9:
            continue
        rings = [np.asarray(poly.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in poly.interiors]
        xy = np.concatenate(rings)
        ends = np.cumsum([len(r) for r in rings]).astype(np.uint32)
        idx = mapbox_earcut.triangulate_float64(xy, ends).reshape(-1, 3)
        tri = xy[idx]
        cross = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                 - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0]))
        flip = (cross < 0) if up else (cross > 0)
        tri[flip] = tri[flip][:, ::-1]
        out.append(np.concatenate([tri, np.full((len(tri), 3, 1), z)], axis=2))
    return np.concatenate(out) if out else np.zeros((0, 3, 3))


def ring_side_triangles(geom: Polygon | MultiPolygon, z0: float, z1: float) -> np.ndarray:
    """(m, 3, 3) vertical quads along every ring (outer and holes) of a polygon from ``z0`` to ``z1``."""
    out = []
    for poly in getattr(geom, "geoms", [geom]):
        for ring in [poly.exterior, *poly.interiors]:
            a = np.asarray(ring.coords)[:-1]
            b = np.roll(a, -1, axis=0)
            lo_a, lo_b = np.c_[a, np.full(len(a), z0)], np.c_[b, np.full(len(a), z0)]
            hi_a, hi_b = np.c_[a, np.full(len(a), z1)], np.c_[b, np.full(len(a), z1)]
            out += [np.stack([lo_a, lo_b, hi_b], 1), np.stack([lo_a, hi_b, hi_a], 1)]
    return np.concatenate(out) if out else np.zeros((0, 3, 3))


def add_slab(builder: SceneBuilder, geom: Polygon | MultiPolygon, z_top_m: float, thickness_m: float, *,
             top_storey: int, below_storey: int, partial: bool = False, walkable: bool = True,
             top_class: int = FLOOR) -> None:
    """A slab: top FLOOR (walkable, the level it carries), underside CEILING (the level below), edges WALL."""
    geom = geom if geom.is_valid else shapely.make_valid(geom)
    geom = shapely.MultiPolygon([g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon)])
    z0 = z_top_m - thickness_m
    builder.add_triangles(polygon_triangles(geom, z_top_m, up=True), top_class, storey=top_storey,
                          partial=partial, walkable=walkable)
    builder.add_triangles(polygon_triangles(geom, z0, up=False), CEILING, storey=below_storey)
    builder.add_triangles(ring_side_triangles(geom, z0, z_top_m), WALL, storey=top_storey, partial=partial)


def add_shell(builder: SceneBuilder, footprint: Polygon, thickness_m: float,
              bands: list[tuple[float, float, int, bool]], *, clip: Polygon | None = None) -> None:
    """Exterior walls: the footprint outline thickened both ways (mitred), one closed ring per band
    (z0, z1, storey, partial).

    ``clip`` keeps only the part of the ring inside it (a building whose parts have levels of their own).
    """
    ring = shell_ring(footprint, thickness_m, clip=clip)
    for z0, z1, storey, partial in bands:
        builder.add_triangles(polygon_triangles(ring, z1, up=True), WALL, storey=storey, partial=partial)
        builder.add_triangles(polygon_triangles(ring, z0, up=False), WALL, storey=storey, partial=partial)
        builder.add_triangles(ring_side_triangles(ring, z0, z1), WALL, storey=storey, partial=partial)


def shell_ring(footprint: Polygon, thickness_m: float, *,
               clip: Polygon | None = None) -> Polygon | MultiPolygon:
    """The plan of the exterior walls: the outline thickened both ways (mitred), cut to ``clip``."""
    ring = footprint.buffer(thickness_m / 2, join_style="mitre").difference(
        footprint.buffer(-thickness_m / 2, join_style="mitre"))
    return ring if clip is None else ring.intersection(clip)


def add_railing(batch: BoxBatch, line: LineString, floor_z_m: float, storey: str, *,
                partial: bool = False, solid: bool = True) -> None:
    """A balustrade along a line: a solid or glass-panel infill under a handrail, OBSTACLE."""
    for part in getattr(line, "geoms", [line]):
        xy = np.asarray(part.coords)
        for a, b in zip(xy[:-1], xy[1:], strict=True):
            length = float(np.hypot(*(b - a)))
            if length < 0.05:
                continue
            angle = float(np.degrees(np.arctan2(b[1] - a[1], b[0] - a[0])))
            batch.add_local(tuple(a), angle, (0, length), (-RAIL_M / 2, RAIL_M / 2),
                            (floor_z_m + RAIL_HEIGHT_M - RAIL_M, floor_z_m + RAIL_HEIGHT_M), top=OBSTACLE,
                            storey=storey, partial=partial)
            batch.add_local(tuple(a), angle, (0, length), (-0.01, 0.01), (floor_z_m + 0.1,
                            floor_z_m + RAIL_HEIGHT_M - RAIL_M), top=OBSTACLE, storey=storey, partial=partial,
                            transmit=0.0 if solid else 0.8)


def add_dropped_ceiling(batch: BoxBatch, polygon: Polygon, z_m: float, storey: str) -> None:
    """Ceiling panels (2 cm) over a rectangular room, CEILING on every face."""
    x0, y0, x1, y1 = polygon.bounds
    batch.add(((x0 + x1) / 2, (y0 + y1) / 2, z_m + 0.01), ((x1 - x0) / 2, (y1 - y0) / 2, 0.01), top=CEILING,
              storey=storey)


def add_sloped_ceiling(builder: SceneBuilder, rect: tuple[float, float, float, float], eaves_z_m: float,
                       ridge_z_m: float, storey: int) -> None:
    """A pitched-roof underside over a rectangle (ridge along x): two sloped plates, CEILING both faces."""
    x0, y0, x1, y1 = rect
    ym = (y0 + y1) / 2
    corners = []
    for ya, za in ((y0, eaves_z_m), (y1, eaves_z_m)):
        for dz in (0.0, 0.15):  # underside and its top face make a plate
            a, b = (x0, ya, za + dz), (x1, ya, za + dz)
            c, d = (x1, ym, ridge_z_m + dz), (x0, ym, ridge_z_m + dz)
            corners += [[a, b, c], [a, c, d]]
    tris = np.array(corners, float)
    # the underside faces down and the top face up (a body below sees a ceiling, not the top of a solid)
    normal_z = ((tris[:, 1, 0] - tris[:, 0, 0]) * (tris[:, 2, 1] - tris[:, 0, 1])
                - (tris[:, 1, 1] - tris[:, 0, 1]) * (tris[:, 2, 0] - tris[:, 0, 0]))
    underside = np.tile(np.repeat([True, False], 2), 2)
    flip = (normal_z > 0) == underside
    tris[flip] = tris[flip][:, ::-1]
    builder.add_triangles(tris, CEILING, storey=storey)
