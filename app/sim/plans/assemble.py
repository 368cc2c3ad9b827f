"""Assembly of a filled :class:`~app.sim.plans.core.Layout` into a :class:`~app.sim.scene.Scene`.

:func:`assemble` cuts the stair openings out of the slabs they rise through, encloses stairwells, moves
every doorway clear of the walls, railings and stairs round it, adds every piece to a
:class:`~app.sim.scene.SceneBuilder`, furnishes the rooms clear of walls, door swings and stairs, and moves
the result into the plan's world frame (rotation about z, then offset).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from app.sim.plans.core import (
    WELL_MARGIN_M,
    Layout,
    Level,
    StairPlace,
    layout_stair,
    stair_box,
    stair_box_polygon,
)
from app.sim.plans.furniture import furnish
from app.sim.plans.parts import (
    FRAME_M,
    Door,
    Wall,
    add_dropped_ceiling,
    add_shell,
    add_slab,
    add_sloped_ceiling,
    add_walls,
    door_keepout,
    door_zones,
    shell_ring,
    wall_footprint,
)
from app.sim.plans.spec import PlanSpec
from app.sim.scene import CEILING, FLOOR, Scene, SceneBuilder, StoreyTruth, rotate_z
from app.sim.stairs import build_stair


def _well_walls(layout: Layout, st: StairPlace, level: str, access_xy: np.ndarray) -> list[Wall]:
    """Four walls round the stairwell on one level, a doorway on the ``door_dir`` side near the access."""
    lv, t = layout.levels[level], layout.plan.interior_wall_m
    lo, hi = stair_box(st.spec)
    x0, y0 = lo - WELL_MARGIN_M
    x1, y1 = hi + WELL_MARGIN_M
    sides = {(0.0, -1.0): ((x0, y0), (x1, y0)), (1.0, 0.0): ((x1, y0), (x1, y1)),
             (0.0, 1.0): ((x1, y1), (x0, y1)), (-1.0, 0.0): ((x0, y1), (x0, y0))}
    walls = []
    for normal, (a, b) in sides.items():
        doors: tuple[Door, ...] = ()
        if normal == tuple(st.door_dir or ()):
            length = math.dist(a, b)
            along = np.subtract(b, a) / length
            width = min(1.0, length - 0.6)
            offset = float(np.clip(np.dot(access_xy - np.asarray(a), along), width / 2 + 0.2,
                                   length - width / 2 - 0.2))
            door = layout.door(offset, length, level, may_shut=False)
            doors = (replace(door, width_m=min(door.width_m, width)),)
        walls.append(Wall(a, b, t, lv.floor_z_m, lv.ceiling_z_m, level, doors))
    return walls


def _transform_world(scene: Scene, plan: PlanSpec) -> Scene:
    """Turn the building by ``rotation_deg`` about the local origin, then add ``offset_m``."""
    rot, off = plan.rotation_deg, np.asarray(plan.offset_m, float)

    def xyz(p: np.ndarray) -> np.ndarray:
        return rotate_z(np.asarray(p, float), rot) + off

    def xy(p: np.ndarray) -> np.ndarray:
        q = np.c_[np.asarray(p, float)[:, :2], np.zeros(len(p))]
        return (rotate_z(q, rot) + off)[:, :2]

    storeys = tuple(replace(s, floor_z_m=s.floor_z_m + off[2], ceiling_z_m=s.ceiling_z_m + off[2],
                            footprint_xy=None if s.footprint_xy is None else xy(s.footprint_xy))
                    for s in scene.storeys)
    flights = tuple(replace(f, z_bottom_m=f.z_bottom_m + off[2], z_top_m=f.z_top_m + off[2],
                            footprint_xy=xy(f.footprint_xy), bottom_xyz=xyz(f.bottom_xyz),
                            top_xyz=xyz(f.top_xyz)) for f in scene.flights)
    doors = tuple(replace(d, centre_xyz=xyz(d.centre_xyz),
                          normal_xy=rotate_z(np.r_[d.normal_xy, 0.0], rot)[:2]) for d in scene.doors)
    return replace(scene, vertices=xyz(scene.vertices), storeys=storeys, flights=flights, doors=doors)


#: spacing of the places along a wall tried for a doorway that must move
DOOR_STEP_M = 0.05


def _leaf_variants(door: Door) -> list[Door]:
    """The drawn leaf first, then hinged at the other jamb and/or swinging to the other side."""
    if door.leaf != "open":
        return [door]
    return [replace(door, hinge_at_start=hinge, swing_left=left)
            for left in (door.swing_left, not door.swing_left)
            for hinge in (door.hinge_at_start, not door.hinge_at_start)]


@dataclass
class _Placed:
    """What a doorway on one level must keep clear of: walls, shell and stairs (``tree``, each with the
    index of its wall in ``owner``, -1 for the rest), and the doorways placed so far."""

    tree: shapely.STRtree
    owner: np.ndarray
    passages: list[tuple[int, Polygon]] = field(default_factory=list)
    leaves: list[Polygon] = field(default_factory=list)  # open leaves' footprints
    leaf_zones: list[Polygon] = field(default_factory=list)  # and the room to walk past them

    def blocked(self, geoms: np.ndarray, wall_index: int) -> np.ndarray:
        """(n,) bool: a geometry touches a wall other than its own, the shell or a stair."""
        out = np.zeros(len(geoms), bool)
        hit_geom, hit_tree = self.tree.query(geoms, predicate="intersects")
        out[hit_geom[self.owner[hit_tree] != wall_index]] = True
        return out


def _clear_doors(layout: Layout) -> None:
    """Move every doorway along its wall to the nearest place where its passage and its open leaf are clear.

    A wall meeting a doorway (a room grid's crossing, a partition's end, the exterior wall, a stair, a
    railing) would close it, and a leaf swung against a wall near by would stand in the way; doors placed
    earlier (those into stairwells first) count as obstacles too. Where the drawn leaf does not fit, it is
    hinged at the other jamb or swings to the other side; where no leaf fits anywhere, the doorway keeps
    its nearest clear place without a leaf; where the passage is blocked all along the wall, the doorway
    is left out.
    """
    shells = [shell_ring(footprint, layout.plan.exterior_wall_m, clip=clip)
              for footprint, _, clip in layout.shells]
    fixed: dict[str, list] = defaultdict(list)  # obstacles that never move, per level
    for st in layout.stairs:
        foot = Polygon(np.asarray(layout_stair(st.spec).footprint_xy)[:, :2]).buffer(0)
        fixed[st.bottom].append(foot)
        fixed[st.top].append(foot)
    by_level: dict[str, list[int]] = defaultdict(list)
    for i, w in enumerate(layout.walls):
        by_level[w.storey].append(i)
    for key, members in by_level.items():
        others = shells + fixed[key] + layout.barriers[key]
        geoms = [wall_footprint(layout.walls[i]) for i in members] + others
        placed = _Placed(shapely.STRtree(np.array(geoms, dtype=object)),
                         np.r_[members, np.full(len(others), -1)].astype(np.int64))
        # the doorways the building needs (into stairwells) are placed first, so the others give way
        for i in sorted(members, key=lambda i: all(d.may_shut for d in layout.walls[i].doors)):
            w = layout.walls[i]
            if not w.doors:
                continue
            doors = []
            for door in sorted(w.doors, key=lambda d: d.offset_m):
                found = _place_door(w, i, door, placed)
                if found is None:
                    continue
                doors.append(found)
                passage, leaf = door_zones(w, found)
                placed.passages.append((i, passage[0]))
                if leaf[0] is not None:
                    placed.leaf_zones.append(leaf[0])
                    placed.leaves.append(door_zones(w, found, leaf_grow_m=0.0)[1][0])
            layout.walls[i] = replace(w, doors=tuple(doors))


def _place_door(wall: Wall, index: int, door: Door, placed: _Placed) -> Door | None:
    """The door at the nearest clear place on its wall (see :func:`_clear_doors`); None if there is none."""
    half = door.width_m / 2 + FRAME_M
    lo, hi = half + DOOR_STEP_M, wall.length_m - half - DOOR_STEP_M
    if hi < lo:
        return None
    drawn = float(np.clip(door.offset_m, lo, hi))
    # most doorways are clear where they were drawn: try that place before every other along the wall
    found = _door_at(wall, index, door, placed, np.array([drawn]))
    if found is None or found.leaf != door.leaf:
        offsets = np.r_[drawn, np.arange(lo, hi + 1e-9, DOOR_STEP_M)]
        offsets = offsets[np.argsort(np.abs(offsets - drawn), kind="stable")]
        found = _door_at(wall, index, door, placed, offsets)
    return found


def _door_at(wall: Wall, index: int, door: Door, placed: _Placed, offsets: np.ndarray) -> Door | None:
    """The door at the first of ``offsets`` where it is clear, its leaf turned or left out if need be."""
    passage, _ = door_zones(wall, door, offsets)
    free = ~placed.blocked(passage, index)
    for other in placed.leaf_zones:
        free &= ~shapely.intersects(passage, other)
    for other_wall, other in placed.passages:
        if other_wall == index:  # two openings of one wall side by side
            free &= ~shapely.intersects(passage, other)
    if not free.any():
        return None
    if door.leaf != "open":
        return replace(door, offset_m=float(offsets[np.flatnonzero(free)[0]]))
    variants = _leaf_variants(door)
    cand = offsets[free]
    fits = np.zeros((len(variants), len(cand)), bool)
    for j, variant in enumerate(variants):
        _, leaf = door_zones(wall, variant, cand)
        ok = ~placed.blocked(leaf, index)
        # two leaves facing each other must leave room to walk between them
        for other in [p for _, p in placed.passages] + placed.leaves:
            ok &= ~shapely.intersects(leaf, other)
        fits[j] = ok
    if not fits.any():
        return replace(door, offset_m=float(cand[0]), leaf="none")
    k = int(np.flatnonzero(fits.any(axis=0))[0])
    return replace(variants[int(np.flatnonzero(fits[:, k])[0])], offset_m=float(cand[k]))


def _enforce_shut(layout: Layout) -> None:
    """At least one door in ten shut (drawn leaves may fall short), never one the building needs open."""
    refs = [(i, j) for i, w in enumerate(layout.walls) for j in range(len(w.doors))]
    shut = sum(layout.walls[i].doors[j].leaf == "shut" for i, j in refs)
    free = [(i, j) for i, j in refs
            if layout.walls[i].doors[j].may_shut and layout.walls[i].doors[j].leaf != "shut"]
    need = min(len(free), math.ceil(len(refs) / 10) - shut)
    if need <= 0:
        return
    for k in layout.rng.choice(len(free), need, replace=False):
        i, j = free[int(k)]
        doors = list(layout.walls[i].doors)
        doors[j] = replace(doors[j], leaf="shut")
        layout.walls[i] = replace(layout.walls[i], doors=tuple(doors))


def assemble(layout: Layout) -> Scene:
    """Build the :class:`Scene` of a filled layout (see the module docstring)."""
    plan, levels = layout.plan, layout.levels
    order = sorted(levels.values(), key=lambda lv: lv.floor_z_m)
    index_of: dict[str, int] = {lv.key: i for i, lv in enumerate(order)}
    builder = SceneBuilder()

    holes: dict[str, list[Polygon]] = defaultdict(list)
    flights = []
    for i, st in enumerate(layout.stairs):
        lay = layout_stair(st.spec)
        opening = Polygon(np.asarray(lay.top_opening_xy)[:, :2]).buffer(0)
        holes[st.top].append(opening)
        top_xy, bottom_xy = np.asarray(lay.top_xyz)[:2], np.asarray(lay.bottom_xyz)[:2]
        # a balustrade where the opening cuts a floor, open where the stair arrives
        carried = shapely.union_all([sl.polygon for sl in layout.slabs if sl.top == st.top] or [Polygon()])
        rail = opening.exterior.intersection(carried.buffer(-0.05)).difference(
            Point(top_xy).buffer(0.7 * st.spec.width_m + 0.3))
        layout.railing(rail, levels[st.top].floor_z_m, st.top, partial=levels[st.top].partial)
        if st.door_dir is not None:
            layout.walls += _well_walls(layout, st, st.bottom, bottom_xy)
            layout.walls += _well_walls(layout, st, st.top, top_xy)
        flights.append(build_stair(builder, st.spec, flight_index=i, bottom_storey=index_of[st.bottom],
                                   top_storey=index_of[st.top], partial_top=levels[st.top].partial))

    for slab in layout.slabs:
        geom = slab.polygon
        if slab.top is not None and holes[slab.top]:
            geom = geom.difference(shapely.union_all(holes[slab.top]))
        partial = slab.top is not None and levels[slab.top].partial
        add_slab(builder, geom, slab.z_top_m, slab.thickness_m,
                 top_storey=-1 if slab.top is None else index_of[slab.top],
                 below_storey=-1 if slab.below is None else index_of[slab.below], partial=partial,
                 walkable=slab.top is not None, top_class=CEILING if slab.top is None else FLOOR)
    for footprint, bands, clip in layout.shells:
        add_shell(builder, footprint, plan.exterior_wall_m,
                  [(z0, z1, index_of[k], levels[k].partial) for z0, z1, k in bands], clip=clip)
    for rect, eaves, ridge, key in layout.sloped:
        add_sloped_ceiling(builder, rect, eaves, ridge, index_of[key])

    _clear_doors(layout)
    _enforce_shut(layout)
    doors = add_walls(layout.batch, layout.walls, index_of)
    for w in layout.walls:  # furniture keeps off every wall and out of every door's swing
        layout.keepout[w.storey].extend(door_keepout(w))
        layout.keepout[w.storey].append(LineString([w.start_xy, w.end_xy]).buffer(w.thickness_m / 2 + 0.03))
    keepouts = {k: shapely.union_all(v) for k, v in layout.keepout.items()}
    for geom in keepouts.values():
        shapely.prepare(geom)
    stair_zones = {k: shapely.union_all([stair_box_polygon(s.spec) for s in layout.stairs
                                         if k in (s.bottom, s.top)]) for k in levels}
    for rp in layout.rooms:
        room, lv = rp.room, levels[rp.room.storey]
        furnish(layout.batch, layout.rng, room, keepouts.get(room.storey), lv.ceiling_z_m - lv.floor_z_m)
        stair_free = not room.polygon().intersects(stair_zones.get(room.storey, Polygon()))
        if rp.dropped_ceiling and stair_free and layout.rng.random() < plan.dropped_ceiling_fraction:
            z = lv.floor_z_m + layout.rng.uniform(2.45, 2.8)
            if z < lv.ceiling_z_m - 0.1:
                add_dropped_ceiling(layout.batch, room.polygon(0.0), z, room.storey)
    layout.batch.flush(builder, index_of, frozenset(k for k, lv in levels.items() if lv.partial))

    def outline(lv: Level) -> np.ndarray | None:
        return None if lv.footprint is None else np.asarray(lv.footprint.exterior.coords)[:-1]

    storeys = tuple(StoreyTruth(index_of[lv.key], lv.floor_z_m, lv.ceiling_z_m, lv.partial, lv.name or lv.key,
                                outline(lv)) for lv in order)
    scene = builder.build(storeys=storeys, flights=tuple(flights), doors=tuple(doors),
                          name=f"random-{plan.seed}", family=plan.family,
                          metadata={"seed": plan.seed, "plan": asdict(plan), "layout": layout.params})
    return _transform_world(scene, plan)
