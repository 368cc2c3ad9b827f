"""Assemble the whole building model (slabs, walls, stairs, furniture, ceilings) from a spec."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.errors import InvalidConfig
from app.synth.furniture import furnish_room
from app.synth.geometry import (
    CEILING_PANEL,
    EXTERIOR_WALL_M,
    PLENUM,
    STAIR_CLEARANCE_M,
    Boxes,
    BoxList,
    Plan,
    Rect,
    add_slab,
    add_storey_walls,
    make_plan,
    rotation_matrix,
)
from app.synth.spec import BuildingSpec
from app.synth.stairs import Flight, add_hole_railing, build_flight, flight_extent

PANEL_THICKNESS_M = 0.02


@dataclass(frozen=True)
class BuildingModel:
    """The true geometry of a synthetic building, in a local frame; ``to_world`` maps it to the scan.

    ``floor_z[s]`` / ``ceiling_z[s]`` are storey ``s``'s floor top and slab underside (local z, equal to
    world z minus ``offset_m[2]``). ``dropped_ceiling_rooms`` holds (storey, rect, panel underside z).
    """

    spec: BuildingSpec
    boxes: Boxes
    plan: Plan
    floor_z: np.ndarray
    ceiling_z: np.ndarray
    flights: tuple[Flight, ...]
    dropped_ceiling_rooms: tuple[tuple[int, Rect, float], ...]

    def to_world(self, local_xyz: np.ndarray) -> np.ndarray:
        """(n, 3) local -> (n, 3) world: rotate about z by ``rotation_deg``, then add ``offset_m``."""
        return _rotate_shift(np.asarray(local_xyz, float), self.spec.rotation_deg, np.zeros(3),
                             np.asarray(self.spec.offset_m, float))

    def to_local(self, world_xyz: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_world`."""
        return _rotate_shift(np.asarray(world_xyz, float), -self.spec.rotation_deg,
                             np.asarray(self.spec.offset_m, float), np.zeros(3))


def _rotate_shift(xyz: np.ndarray, rotation_deg: float, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``R(rotation_deg) (xyz - before) + after`` written out per column: a (n,3)@(3,3) matmul is slow."""
    m = rotation_matrix(rotation_deg)
    x, y = xyz[:, 0] - before[0], xyz[:, 1] - before[1]
    out = np.empty_like(xyz)
    out[:, 0] = m[0, 0] * x + m[0, 1] * y + after[0]
    out[:, 1] = m[1, 0] * x + m[1, 1] * y + after[1]
    out[:, 2] = xyz[:, 2] - before[2] + after[2]
    return out


def _n_risers(spec: BuildingSpec) -> int:
    return max(2, round(spec.storey_height_m / spec.riser_target_m))


def _place_flights(spec: BuildingSpec,
                   hall_y: tuple[float, float]) -> tuple[float, list[tuple[float, float]]]:
    """Depth of the stair hall and each flight's footprint minimum corner (x relative to the hall's x0).

    Flights alternate between the hall's low and high side so a flight never stands under the stairwell
    hole of the flight below.
    """
    n = _n_risers(spec)
    run_m, across_m = flight_extent(n, spec.tread_m, spec.stair_width_m, spec.landing)
    inner_y = hall_y[1] - hall_y[0]
    needs = [4.0]
    for d in spec.stair_directions:
        if d.endswith("x"):
            needs.append(run_m + 2 * STAIR_CLEARANCE_M)
            if 2 * across_m + 1.0 > inner_y:
                raise InvalidConfig(f"BuildingSpec: footprint_m y = {spec.footprint_m[1]} is too narrow for "
                                    f"two {across_m:.1f} m wide flights along x in the stair hall")
        else:
            needs.append(STAIR_CLEARANCE_M + 2 * across_m + 0.6)
            if run_m + 2 * STAIR_CLEARANCE_M > inner_y:
                raise InvalidConfig(f"BuildingSpec: footprint_m y = {spec.footprint_m[1]} is too narrow for "
                                    f"a {run_m:.1f} m long flight along y; use '+x'/'-x' or widen it")
    depth = max(needs)
    corners = []
    for s, d in enumerate(spec.stair_directions):
        high = s % 2 == 1
        if d.endswith("x"):
            x = (depth - run_m) / 2
            y = hall_y[1] - across_m if high else hall_y[0]
        else:
            x = depth - across_m if high else STAIR_CLEARANCE_M
            y = (hall_y[0] + hall_y[1]) / 2 - run_m / 2
        corners.append((x, y))
    return depth, corners


def build_model(spec: BuildingSpec) -> BuildingModel:
    """Build every box of the building described by ``spec`` (deterministic in ``spec.seed``).

    Raises
    ------
    InvalidConfig
        If the footprint is too small for the stair hall or the rooms.
    """
    rng = np.random.default_rng(spec.seed)
    h, slab = spec.storey_height_m, spec.slab_thickness_m
    hall_y = (EXTERIOR_WALL_M, spec.footprint_m[1] - EXTERIOR_WALL_M)
    depth, corners = _place_flights(spec, hall_y)
    plan = make_plan(spec, depth, rng)
    floor_z = np.arange(spec.storeys, dtype=float) * h
    ceiling_z = floor_z + h - slab
    boxes = BoxList()
    flights: list[Flight] = []
    for s, direction in enumerate(spec.stair_directions):
        corner = (plan.hall[0] + corners[s][0], corners[s][1])
        flights.append(build_flight(boxes, s, s, direction, float(floor_z[s]), h, _n_risers(spec),
                                    spec.tread_m, spec.stair_width_m, spec.landing, spec.open_risers, corner))
        if s > 0 and _overlap(flights[s].footprint, flights[s - 1].footprint, margin=0.3):
            raise InvalidConfig("BuildingSpec: stair flights of consecutive storeys collide; "
                                "choose other stair_directions")
    for flight in flights:
        add_hole_railing(boxes, flight, plan.hall)
    for k in range(spec.storeys + 1):
        hole = flights[k - 1].footprint if 1 <= k <= len(flights) else None
        add_slab(boxes, plan, k * h, slab, k, hole)
    largest = int(np.argmax([(r[2] - r[0]) * (r[3] - r[1]) for r in plan.rooms]))
    dropped: list[tuple[int, Rect, float]] = []
    for s in range(spec.storeys):
        z0, z1 = float(floor_z[s]), float(ceiling_z[s])
        add_storey_walls(boxes, plan, z0, z1, s, spec.entrance_width_m if s == 0 else None)
        for i, (room, (door_x, _)) in enumerate(zip(plan.rooms, plan.room_doors, strict=True)):
            door_on_max_y = room[3] <= plan.corridor[1]
            furnish_room(boxes, room, door_x, door_on_max_y, z0, z1, s, spec.furniture_density,
                         spec.pillars and i == largest, rng)
            if spec.dropped_ceiling and i % 2 == 1:
                panel_z = z1 - spec.dropped_ceiling_depth_m
                boxes.add(room, panel_z - PANEL_THICKNESS_M, panel_z, CEILING_PANEL, s)
                # the void above the panel hides the slab underside and the walls' upper strip
                grown = (room[0] - 0.01, room[1] - 0.01, room[2] + 0.01, room[3] + 0.01)
                boxes.add(grown, panel_z + 0.005, z1 + 0.05, PLENUM, s, face_mask=(False,) * 6)
                dropped.append((s, room, panel_z - PANEL_THICKNESS_M))
    return BuildingModel(spec, Boxes.from_list(boxes), plan, floor_z, ceiling_z, tuple(flights),
                         tuple(dropped))


def _overlap(a: Rect, b: Rect, margin: float) -> bool:
    return a[0] - margin < b[2] and b[0] - margin < a[2] and a[1] - margin < b[3] and b[1] - margin < a[3]
