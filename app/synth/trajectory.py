"""The walking trajectory of the hand-held scanner: every room of a storey, then up the next flight.

On a storey the walker follows least-cost paths on a 0.1 m plan grid that keeps away from walls and
furniture (skimage's minimum-cost path); on a flight it follows the tread centres. The scanner rides
``scanner_height_m`` above the walking surface.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from app.errors import InvalidConfig
from app.synth.geometry import CEILING_PANEL, PLENUM, SLAB
from app.synth.model import BuildingModel

GRID_M = 0.1
BODY_RADIUS_M = 0.25  # obstacles grow by this much on the plan grid
STEP_M = 0.1


def _blocked_grid(model: BuildingModel, storey: int) -> np.ndarray:
    """Plan cells of ``storey`` a walker cannot stand in (grown obstacles and stairwell holes)."""
    length, width = model.spec.footprint_m
    nx, ny = int(np.ceil(length / GRID_M)), int(np.ceil(width / GRID_M))
    blocked = np.zeros((nx, ny), bool)
    b = model.boxes
    z0 = model.floor_z[storey]
    hits = (b.lo[:, 2] < z0 + 1.8) & (b.hi[:, 2] > z0 + 0.1) & (b.kind != PLENUM) & (b.kind != CEILING_PANEL)
    # the slab of this storey has a hole where the flight below arrives: the hole is where no slab is
    slab_here = (b.kind == SLAB) & (b.storey == storey)
    has_slab = np.zeros((nx, ny), bool)
    for mask, target in ((hits, blocked), (slab_here, has_slab)):
        for lo, hi in zip(b.lo[mask], b.hi[mask], strict=True):
            grow = BODY_RADIUS_M if target is blocked else 0.0
            i0, j0 = np.floor((lo[:2] - grow) / GRID_M).astype(int).clip(0)
            i1, j1 = np.ceil((hi[:2] + grow) / GRID_M).astype(int)
            target[i0:i1, j0:j1] = True
    hole = ndimage.binary_dilation(~has_slab, iterations=int(np.ceil(BODY_RADIUS_M / GRID_M)))
    return blocked | hole


def _path_costs(blocked: np.ndarray) -> MCP_Geometric:
    """Minimum-cost-path solver on the plan grid; cells near obstacles cost more, blocked ones are barred."""
    clearance_m = ndimage.distance_transform_edt(~blocked) * GRID_M
    return MCP_Geometric(np.where(blocked, np.inf, 1.0 + 4.0 * np.exp(-clearance_m / 0.3)))


def _route(mcp: MCP_Geometric, shape: tuple[int, ...], start_xy: np.ndarray,
           end_xy: np.ndarray) -> np.ndarray:
    """Least-cost plan path (p, 2) from start to end, preferring distance from obstacles."""
    last = np.array(shape) - 1
    start, end = (tuple(np.clip((p / GRID_M).astype(int), 0, last)) for p in (start_xy, end_xy))
    cumulative, _ = mcp.find_costs([start], [end])
    if not np.isfinite(cumulative[end]):
        raise InvalidConfig(f"synthetic building: no walkable path from {start_xy} to {end_xy}; "
                            "lower furniture_density or widen the footprint")
    cells = np.array(mcp.traceback(end), float)
    return np.vstack([start_xy, (cells[1:-1] + 0.5) * GRID_M, end_xy])


def _resample(polyline: np.ndarray, step_m: float) -> np.ndarray:
    """Points every ``step_m`` along a 3D polyline (keeps both ends)."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    dist = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-9])
    dist, polyline = dist[keep], polyline[keep]
    at = np.append(np.arange(0.0, dist[-1], step_m), dist[-1])
    return np.column_stack([np.interp(at, dist, polyline[:, k]) for k in range(3)])


def walking_trajectory(model: BuildingModel) -> np.ndarray:
    """Scanner positions (m, 3) float64 in the local frame, one every 0.1 m along the walk.

    Raises
    ------
    InvalidConfig
        If furniture blocks every path between two waypoints.
    """
    plan, spec = model.plan, model.spec
    eye = spec.scanner_height_m
    hall_entry = np.array([plan.hall[0] + 0.6, (plan.hall[1] + plan.hall[3]) / 2])
    pieces: list[np.ndarray] = []
    entry = hall_entry
    for s in range(spec.storeys):
        blocked = _blocked_grid(model, s)
        mcp = _path_costs(blocked)
        waypoints = [entry]
        corridor_y = (plan.corridor[1] + plan.corridor[3]) / 2
        for (x, _), room in sorted(zip(plan.room_doors, plan.rooms, strict=True), key=lambda t: -t[0][0]):
            inside_y = room[3] - 0.9 if room[3] <= plan.corridor[1] else room[1] + 0.9
            waypoints += [np.array([x, corridor_y]), np.array([x, inside_y]), np.array([x, corridor_y])]
        upward = s < len(model.flights)
        waypoints.append(model.flights[s].walk_line[0, :2] if upward else hall_entry)
        for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
            xy = _route(mcp, blocked.shape, a, b)
            pieces.append(np.column_stack([xy, np.full(len(xy), model.floor_z[s] + eye)]))
        if upward:
            line = model.flights[s].walk_line
            pieces.append(line + [0.0, 0.0, eye])
            entry = line[-1, :2]
    return _resample(np.vstack(pieces), STEP_M)
