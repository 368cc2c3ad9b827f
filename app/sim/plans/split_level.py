"""Split-level family: two parts whose floors are offset by half a storey, joined across an open stair zone
by short straight stairs (3–9 risers) that climb alternately from one part to the other."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from app.sim.plans.core import Layout, Slab, layout_stair, partition
from app.sim.plans.rooms import grid_rooms
from app.sim.plans.spec import uniform

#: two stair lanes side by side across the zone, this far apart
LANE_GAP_M = 0.6
#: risers near the 0.21 m limit keep a half storey within 9 of them
SPLIT_RISER_M = 0.2


def draw(rng: np.random.Generator, common: dict) -> dict:
    n_a = int(rng.integers(1, 4))
    n_b = int(rng.integers(max(1, n_a - 1), n_a + 1))
    height = uniform(rng, 2.6, 3.6)
    return {"storey_heights_m": (height,) * n_a, "parts_storeys": (n_a, n_b), "stair_type": "straight",
            "part_m": (uniform(rng, 8, 20), uniform(rng, 8, 20)),
            "depth_m": uniform(rng, 10, 22), "stair_enclosed": False,
            "room_m": (uniform(rng, 2.8, 3.6), uniform(rng, 4.2, 6.5))}


def layout(lay: Layout) -> None:
    p, prm = lay.plan, lay.plan.params
    h, (n_a, n_b) = p.storey_heights_m[0], prm["parts_storeys"]
    levels = sorted([(k * h, f"A{k}") for k in range(n_a)] + [((k + 0.5) * h, f"B{k}") for k in range(n_b)])
    for z, key in levels:
        lay.add_level(key, z, 0.0, name=key)
    zone = _zone(lay, levels)
    lay.params.update(length_m=zone.length, depth_m=zone.depth, zone_x_m=[zone.x0, zone.x1],
                      half_storey_m=h / 2)
    _slabs_and_shells(lay, levels, zone, roof_top=levels[-1][0] + h)
    ends = _stairs(lay, levels, zone)
    _rooms(lay, levels, zone, ends)


@dataclass(frozen=True)
class _Zone:
    """The plan along x: part A from 0 to ``x0``, the open stair zone to ``x1``, part B to ``length`` [m]."""

    x0: float
    x1: float
    length: float
    depth: float

    @property
    def outline(self) -> Polygon:
        return box(0, 0, self.length, self.depth)

    def region(self, part: str) -> Polygon:
        """The footprint of part ``part`` ("A" or "B")."""
        return box(0, 0, self.x0, self.depth) if part == "A" else box(self.x1, 0, self.length, self.depth)


def _zone(lay: Layout, levels: list[tuple[float, str]]) -> _Zone:
    """The parts and the stair zone along x. The zone is as long as the flights' run, so each last tread
    meets the upper part's slab edge; the flights below are drawn with the same riser target, hence the
    same riser count."""
    p, prm = lay.plan, lay.plan.params
    part_a, part_b = prm["part_m"]
    depth = max(prm["depth_m"], 2 * p.stair_width_m + LANE_GAP_M + 4.0)
    spec0 = (lay.stair_spec(levels[0][1], levels[1][1], target_riser_m=SPLIT_RISER_M)
             if len(levels) > 1 else None)
    run = 0.0 if spec0 is None else float(np.ptp(np.asarray(layout_stair(spec0).footprint_xy)[:, 0]))
    return _Zone(x0=part_a, x1=part_a + run, length=part_a + run + part_b, depth=depth)


def _slabs_and_shells(lay: Layout, levels: list[tuple[float, str]], zone: _Zone, *, roof_top: float) -> None:
    """Ceilings, slabs, footprints and wall shells of both parts under one roof at ``roof_top``."""
    slab, depth = lay.plan.slab_m, zone.depth
    # each part's ceiling is the floor above it in the same part, or the one roof over both
    for part in "AB":
        keys = [k for _, k in levels if k[0] == part]
        for i, key in enumerate(keys):
            above = lay.levels[keys[i + 1]].floor_z_m if i + 1 < len(keys) else roof_top
            lay.levels[key].ceiling_z_m = above - slab
    lay.slabs.append(Slab(box(0, 0, zone.x1, depth), 0.0, slab, "A0", None))
    for _, key in levels:  # each level covers its own part only
        lay.levels[key].partial = True
        lay.levels[key].footprint = box(0, 0, zone.x1, depth) if key == "A0" else zone.region(key[0])
    for z, key in levels:
        if key == "A0":
            continue
        below = None if key == "B0" else f"{key[0]}{int(key[1:]) - 1}"
        # the lowest level of part B stands on a solid plinth, so the ground under it is closed
        lay.slabs.append(Slab(zone.region(key[0]), z, z + slab if key == "B0" else slab, key, below))
    lay.slabs.append(Slab(zone.outline, roof_top, slab, None, None))
    middle = (zone.x0 + zone.x1) / 2
    for part in "AB":
        keys = [k for _, k in levels if k[0] == part]
        bands = [(lay.levels[k].floor_z_m - slab if i else -slab, lay.levels[k].ceiling_z_m, k)
                 for i, k in enumerate(keys)]
        bands[-1] = (bands[-1][0], roof_top, bands[-1][2])
        clip = box(-5, -5, middle, depth + 5) if part == "A" else box(middle, -5, zone.length + 5, depth + 5)
        lay.shells.append((zone.outline, bands, clip))


def _stairs(lay: Layout, levels: list[tuple[float, str]], zone: _Zone) -> dict[str, list[Point]]:
    """The short stairs between consecutive levels, in two lanes across the zone; the points where they
    meet each level."""
    lane_off = LANE_GAP_M / 2 + lay.plan.stair_width_m / 2
    lanes = (zone.depth / 2 - lane_off, zone.depth / 2 + lane_off)
    ends: dict[str, list[Point]] = {k: [] for _, k in levels}
    for (_, a), (_, b) in zip(levels[:-1], levels[1:], strict=True):
        up_to_b = b[0] == "B"
        spec = lay.stair_spec(a, b, heading_deg=0.0 if up_to_b else 180.0, target_riser_m=SPLIT_RISER_M)
        foot = np.asarray(layout_stair(spec).footprint_xy)[:, :2]
        shift = np.array([zone.x0 - foot[:, 0].min(), lanes[0 if up_to_b else 1] - foot[:, 1].mean()])
        spec = replace(spec, origin_xy=(float(spec.origin_xy[0] + shift[0]),
                                        float(spec.origin_xy[1] + shift[1])))
        lay.add_stair(spec, a, b, enclosed=False)
        lay_out = layout_stair(spec)
        ends[a].append(Point(np.asarray(lay_out.bottom_xyz)[:2]))
        ends[b].append(Point(np.asarray(lay_out.top_xyz)[:2]))
    return ends


def _rooms(lay: Layout, levels: list[tuple[float, str]], zone: _Zone, ends: dict[str, list[Point]]) -> None:
    """Per level a railing along the zone (open where the stairs arrive), a landing strip beside it and
    the part's rooms."""
    p, rng, depth = lay.plan, lay.rng, zone.depth
    lo, hi = p.params["room_m"]
    for z, key in levels:
        edge_x = zone.x0 - 0.05 if key[0] == "A" else zone.x1 + 0.05
        if key != "A0":  # every other level looks down into the zone
            gaps = shapely.union_all([pt.buffer(0.7 * p.stair_width_m + 0.3) for pt in ends[key]]
                                     or [Point()])
            lay.railing(LineString([(edge_x, 0), (edge_x, depth)]).difference(gaps), z, key)
        # a landing strip along the zone, then the part's rooms
        if key[0] == "A":
            x0, x1 = 0.0, zone.x0
            u_cuts = np.r_[partition(rng, zone.x0 - 1.6, lo, hi), zone.x0]
        else:
            x0, x1 = zone.x1, zone.length
            u_cuts = np.r_[zone.x1, zone.x1 + 1.6 + partition(rng, zone.length - zone.x1 - 1.6, lo, hi)]
        strip = box(zone.x0 - 1.6, 0, zone.x1 + 1.6, depth)
        grid_rooms(lay, key, box(x0, 0, x1, depth), (0.0, 0.0), 0.0, u_cuts, partition(rng, depth, lo, hi),
                   avoid=strip)
        lay.keepout[key].append(strip)
