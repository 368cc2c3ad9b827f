"""Tiny hand-built scenes for the graph tests: axis-aligned boxes filled at leaf resolution, their octree and
leaf classes (no enrichment), plus a straight flight between two floors in any ascent direction."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.config import OctreeConfig
from app.constants import LeafClass
from app.enrich.stairs import StairFlight
from app.enrich.storeys import Storey
from app.octree.build import build_octree
from app.octree.types import Octree, OctreeFrame

LEAF_M = 0.05
Box = tuple[Sequence[float], Sequence[float], int]

RISERS = 16
RISER_M = 0.175
TREAD_M = 0.27
STOREY_M = RISERS * RISER_M  # 2.8
SIDE_M = 6.5  # along the run
WIDTH_M = 2.5  # across the run
FLIGHT_START_M = 1.0
FLIGHT_ACROSS_M = (0.5, 1.5)


def scene(
    boxes: Sequence[Box], *, origin: Sequence[float] = (-0.4, -0.4, -0.4), depth: int = 8
) -> tuple[Octree, np.ndarray]:
    """Octree and per-leaf class of boxes ``(lo, hi, class)``: every cell a box overlaps is occupied; cells
    on a box's boundary hold their point on the box's face, like a scan of its surface."""
    frame = OctreeFrame(origin=np.asarray(origin, dtype=np.float64), leaf_size_m=LEAF_M, depth=depth)
    points, classes = [], []
    for lo, hi, cls in boxes:
        lo_m, hi_m = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        first = np.floor((lo_m - frame.origin) / LEAF_M + 1e-9).astype(int)
        stop = np.maximum(np.ceil((hi_m - frame.origin) / LEAF_M - 1e-9).astype(int), first + 1)
        grid = np.stack(
            np.meshgrid(*[np.arange(a, b) for a, b in zip(first, stop, strict=True)], indexing="ij"), axis=-1
        ).reshape(-1, 3)
        xyz = frame.origin + (grid + 0.5) * LEAF_M
        at_lo, at_hi = grid == first, grid == stop - 1
        xyz = np.where(at_lo, lo_m + 1e-4, xyz)
        xyz = np.where(at_hi, hi_m - 1e-4, xyz)
        xyz = np.where(at_lo & at_hi, (lo_m + hi_m) / 2, xyz)
        points.append(xyz)
        classes.append(np.full(len(grid), cls, dtype=np.uint8))
    octree = build_octree(np.concatenate(points), OctreeConfig(leaf_size_m=LEAF_M), frame=frame)
    leaf_class = np.full(len(octree.full), LeafClass.OBSTACLE, dtype=np.uint8)
    leaf_class[octree.point_leaf] = np.concatenate(classes)  # the later box wins where boxes share a leaf
    return octree, leaf_class


def storey(number: int, floor_z_m: float) -> Storey:
    return Storey(
        number=number, floor_z_m=floor_z_m, ceiling_z_m=floor_z_m + 2.7, landing=False, area_m2=10.0
    )


def _map_xy(direction: str, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical (+x ascent) plan coordinates -> the plan of a flight ascending along ``direction``."""
    return {"+x": (x, y), "-x": (SIDE_M - x, y), "+y": (y, x), "-y": (y, SIDE_M - x)}[direction]


def _map_box(direction: str, lo: Sequence[float], hi: Sequence[float]) -> tuple[list[float], list[float]]:
    x, y = _map_xy(direction, np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]]))
    return [float(x.min()), float(y.min()), lo[2]], [float(x.max()), float(y.max()), hi[2]]


def stair_scene(
    direction: str, *, missing_steps: Sequence[int] = ()
) -> tuple[Octree, np.ndarray, list[Storey], StairFlight]:
    """Two floors 2.8 m apart joined by a solid straight flight of 16 risers ascending along ``direction``.

    The upper floor is a mezzanine beyond the top of the flight plus a strip beside the stairwell. Steps
    (1 .. 15) listed in ``missing_steps`` hold no points, like treads in a scan shadow.
    """
    run_end = FLIGHT_START_M + (RISERS - 1) * TREAD_M
    y0, y1 = FLIGHT_ACROSS_M
    boxes: list[tuple[Sequence[float], Sequence[float], int]] = [
        ((0, 0, -0.05), (SIDE_M, WIDTH_M, 0), LeafClass.FLOOR),
        ((run_end, 0, STOREY_M - 0.05), (SIDE_M, WIDTH_M, STOREY_M), LeafClass.FLOOR),
        ((0, y1 + 0.2, STOREY_M - 0.05), (run_end, WIDTH_M, STOREY_M), LeafClass.FLOOR),
    ]
    for step in range(1, RISERS):
        if step in missing_steps:
            continue
        x = FLIGHT_START_M + (step - 1) * TREAD_M
        boxes.append(((x, y0, 0), (x + TREAD_M, y1, step * RISER_M), LeafClass.STAIR))
    mapped = [(*_map_box(direction, lo, hi), cls) for lo, hi, cls in boxes]
    octree, leaf_class = scene(mapped)
    (fx0, fy0, _), (fx1, fy1, _) = _map_box(direction, (FLIGHT_START_M, y0, 0), (run_end, y1, 0))
    flight = StairFlight(
        footprint_m=(fx0, fy0, fx1, fy1),
        bottom_z_m=0.0,
        top_z_m=STOREY_M,
        bottom_storey=0,
        top_storey=1,
        direction=direction,
        riser_m=RISER_M,
        tread_m=TREAD_M,
        width_m=y1 - y0,
        pitch_deg=33.0,
        n_leaves=0,
        n_risers=RISERS,
    )
    return octree, leaf_class, [storey(0, 0.0), storey(1, STOREY_M)], flight


def plan_point(direction: str, x: float, y: float) -> tuple[float, float]:
    """A canonical plan point in the plan of ``direction``."""
    px, py = _map_xy(direction, np.array([x]), np.array([y]))
    return float(px[0]), float(py[0])
