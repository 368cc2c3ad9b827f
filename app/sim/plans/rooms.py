"""Room grids with a doorway in every wall piece, and a raised floor area reached by a ramp."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, box
from shapely.geometry.base import BaseGeometry

from app.sim.plans.core import Layout, Slab, layout_stair, room_kinds
from app.sim.plans.furniture import Room, rect_polygon
from app.sim.plans.parts import Wall


def grid_rooms(lay: Layout, key: str, region: Polygon | MultiPolygon, origin_xy: tuple[float, float],
               angle_deg: float, u_cuts: np.ndarray, v_cuts: np.ndarray, *, avoid: BaseGeometry | None = None,
               furnish: bool = True) -> None:
    """Walls on the lines ``u = u_cuts[1:-1]`` and ``v = v_cuts[1:-1]`` of a turned frame, clipped to
    ``region`` minus ``avoid`` and cut at their crossings, one or two doorways in every piece (so every room
    opens to its neighbours); the whole cells become furnished rooms."""
    lv, t = lay.levels[key], lay.plan.interior_wall_m
    areas = [g for g in shapely.get_parts(region) if g.geom_type in ("Polygon", "MultiPolygon")]
    region = shapely.union_all(areas or [Polygon()])
    if region.is_empty:  # a wing cut away by the block it joins leaves nothing to divide
        return
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))

    def world(u: float, v: float) -> tuple[float, float]:
        return origin_xy[0] + c * u - s * v, origin_xy[1] + s * u + c * v

    # a grid line close to an outline vertex would run along (or leave a sliver beside) an outer wall
    xy = shapely.get_coordinates(region)
    rel = xy - np.asarray(origin_xy)
    vert_u, vert_v = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    u_lines = [u for u in u_cuts[1:-1] if np.abs(vert_u - u).min() > 0.8]
    v_lines = [v for v in v_cuts[1:-1] if np.abs(vert_v - v).min() > 0.8]
    # each line is cut where the lines across it meet it, so every wall piece between two crossings is a
    # wall of its own with its own doorways: a room then opens through each of its sides
    u_stops, v_stops = np.r_[u_cuts[0], u_lines, u_cuts[-1]], np.r_[v_cuts[0], v_lines, v_cuts[-1]]
    lines = [LineString([world(u, v0), world(u, v1)]) for u in u_lines
             for v0, v1 in zip(v_stops[:-1], v_stops[1:], strict=True)]
    lines += [LineString([world(u0, v), world(u1, v)]) for v in v_lines
              for u0, u1 in zip(u_stops[:-1], u_stops[1:], strict=True)]
    keep = region if avoid is None else region.difference(avoid)
    # a grid line running along the outline (or a sliver away from it) would double the exterior wall
    near_outline = region.boundary.buffer(0.8)
    for line in lines:
        piece = line.intersection(keep)
        for seg in getattr(piece, "geoms", [piece]):
            if not isinstance(seg, LineString) or seg.length < 0.3 or near_outline.contains(seg):
                continue
            (x0, y0), (x1, y1) = seg.coords[0], seg.coords[-1]
            n_doors = 0 if seg.length < 1.6 else (2 if seg.length > 9 else 1)
            doors = tuple(lay.door(seg.length * (k + 1) / (n_doors + 1) + float(lay.rng.uniform(-0.2, 0.2)),
                                   seg.length / max(n_doors, 1), key) for k in range(n_doors))
            lay.walls.append(Wall((x0, y0), (x1, y1), t, lv.floor_z_m, lv.ceiling_z_m, key, doors,
                                  lay.transmit()))
    if not furnish:
        return
    for u0, u1 in zip(u_cuts[:-1], u_cuts[1:], strict=True):
        for v0, v1 in zip(v_cuts[:-1], v_cuts[1:], strict=True):
            centre, size = world((u0 + u1) / 2, (v0 + v1) / 2), (u1 - u0 - t, v1 - v0 - t)
            cell = rect_polygon(centre, size, angle_deg)
            if keep.intersection(cell).area > 0.97 * cell.area:
                lay.add_room(Room(centre, size, angle_deg, key, lv.floor_z_m, room_kinds(lay.rng),
                                  n_items=int(lay.rng.integers(2, 8))))


def add_dais(lay: Layout, base: str, rect: tuple[float, float, float, float], rise_m: float) -> None:
    """A raised floor area (partial level "dais") on ``rect``, reached by a ramp rising in +x to its west."""
    x0, y0, x1, y1 = rect
    lv = lay.levels[base]
    foot = box(x0, y0, x1, y1)
    lay.add_level("dais", lv.floor_z_m + rise_m, lv.ceiling_z_m, partial=True, name="dais", footprint=foot)
    # the raised floor is solid down into the slab below, so no face lies in the plane of the floor under it
    lay.slabs.append(Slab(foot, lv.floor_z_m + rise_m, rise_m + 0.01, "dais", base))
    spec = lay.stair_spec(base, "dais", stair_type="ramp", heading_deg=0.0)
    foot_xy = np.asarray(layout_stair(spec).footprint_xy)[:, :2]
    foot_y = (foot_xy[:, 1].min() + foot_xy[:, 1].max()) / 2
    shift = np.array([x0 - foot_xy[:, 0].max(), (y0 + y1) / 2 - foot_y])
    spec = replace(spec, origin_xy=(float(spec.origin_xy[0] + shift[0]), float(spec.origin_xy[1] + shift[1])))
    lay.add_stair(spec, base, "dais", enclosed=False)
    lay.keepout[base].append(foot.buffer(0.4))
    lay.add_room(Room(((x0 + x1) / 2, (y0 + y1) / 2), (x1 - x0, y1 - y0), 0.0, "dais", lv.floor_z_m + rise_m,
                      ("table", "chair", "cabinet"), n_items=int(lay.rng.integers(1, 4))),
                 dropped_ceiling=False)
    lay.params["dais"] = {"rect": list(rect), "rise_m": rise_m}


def ramp_run_m(rise_m: float, slope: float) -> float:
    """Plan length of a ramp of ``rise_m`` at ``slope`` (rise over run)."""
    return rise_m / slope


def union_of(polys: list[Polygon]) -> BaseGeometry | None:
    return shapely.union_all(polys) if polys else None
