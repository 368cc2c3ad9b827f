"""``summary.json``: storeys, stairs, counts, stage timings and the config used, in input coordinates."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import app
from app.config import PipelineConfig
from app.constants import CLASS_NAMES, DIRECTIONS

if TYPE_CHECKING:
    from app.frame import LocalFrame
    from app.io.las import PointCloud
    from app.octree.types import Octree
    from app.pipeline import Enrichment


def _round(values: Any, digits: int = 3) -> Any:
    return np.round(np.asarray(values, dtype=np.float64), digits).tolist()


def stair_records(enrichment: Enrichment, frame: LocalFrame) -> list[dict[str, Any]]:
    """Stair flights with footprint polygon, heights and ascent azimuth in input coordinates."""
    z0 = float(frame.origin[2])
    records = []
    for index, flight in enumerate(enrichment.stairs.flights):
        x0, y0, x1, y1 = flight.footprint_m
        corners = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0], [x0, y0, 0.0]])
        ring = frame.to_input(corners)[:, :2]
        dx, dy = DIRECTIONS[flight.direction].unit_xy
        azimuth = math.degrees(math.atan2(dy, dx) + frame.rotation_rad) % 360.0
        records.append(
            {
                "id": index,
                "footprint": _round(ring),
                "bottom_z": round(flight.bottom_z_m + z0, 3),
                "top_z": round(flight.top_z_m + z0, 3),
                "bottom_storey": int(flight.bottom_storey),
                "top_storey": int(flight.top_storey),
                "direction": flight.direction,
                "ascent_azimuth_deg": round(azimuth, 2),
                "riser_m": round(flight.riser_m, 3),
                "tread_m": round(flight.tread_m, 3),
                "width_m": round(flight.width_m, 3),
                "pitch_deg": round(flight.pitch_deg, 2),
                "leaves": int(flight.n_leaves),
            }
        )
    return records


#: the warning a scan without any walkable level gets (summary.json ``warnings``, one stderr line)
NO_FLOOR_WARNING = (
    "no walkable floor was found: no horizontal surface in the scan holds a storey floor (a capture aimed "
    "at the ceiling, or a scan of walls only), so there is no walkable space and no route can be computed"
)


#: the warning a scan with storeys but no walkable space in its graph gets
NO_WALKABLE_SPACE_WARNING = (
    "no walkable space was found: storey floors were found but no part of them is wide and high enough for "
    "any actor (a sparse scan, or floors hidden by clutter), so no route can be computed"
)


def scan_warnings(enrichment: Enrichment, graph_nodes: int) -> list[str]:
    """Plain statements about what the scan does not contain, for the user to act on."""
    if not any(not s.landing for s in enrichment.storeys.storeys):
        return [NO_FLOOR_WARNING]
    return [] if graph_nodes else [NO_WALKABLE_SPACE_WARNING]


def build_summary(
    *,
    input_path: Path,
    cloud: PointCloud,
    trajectory_path: Path | None,
    frame: LocalFrame,
    octree: Octree,
    enrichment: Enrichment,
    config: PipelineConfig,
    timings_s: dict[str, float],
    graph_nodes: int,
    surface_density_per_m2: float | None = None,
) -> dict[str, Any]:
    """Assemble the JSON-able summary of one run (docs/architecture.md, "Outputs")."""
    z0 = float(frame.origin[2])
    header = cloud.header
    leaf_counts = np.bincount(enrichment.leaf_class, weights=octree.full.counts, minlength=256)
    return {
        "octonav_version": app.__version__,
        "input": {
            "path": str(input_path),
            "sha256": cloud.sha256,
            "point_count": int(cloud.header.point_count),
            "las_version": f"{header.version[0]}.{header.version[1]}",
            "point_format": int(header.point_format),
            "crs": header.crs,
        },
        "trajectory": str(trajectory_path) if trajectory_path else None,
        "frame": {
            "origin": _round(frame.origin),
            # unrounded: `octonav route DIR` maps points through this frame, which must be the one the
            # leaves and the graph were built in (the buildings row keeps it the same way)
            "rotation_deg": math.degrees(frame.rotation_rad),
            "leaf_size_m": octree.frame.leaf_size_m,
            "depth": octree.frame.depth,
            "octree_origin_local": _round(octree.frame.origin, 4),
        },
        "octree": {
            "full_leaves": len(octree.full),
            "empty_leaves": len(octree.empty),
            # the measured sampling the leaf size was chosen from (app.octree.spacing)
            "surface_density_per_m2": (
                None if surface_density_per_m2 is None else round(float(surface_density_per_m2), 1)
            ),
        },
        "storeys": [
            {
                "number": int(s.number),
                "floor_z": round(s.floor_z_m + z0, 3),
                "ceiling_z": round(s.ceiling_z_m + z0, 3),
                "landing": bool(s.landing),
                "area_m2": round(float(s.area_m2), 1),
            }
            for s in enrichment.storeys.storeys
        ],
        "stairs": stair_records(enrichment, frame),
        "warnings": scan_warnings(enrichment, graph_nodes),
        "class_point_counts": {name: int(leaf_counts[code]) for code, name in CLASS_NAMES.items()},
        "timings_s": dict(timings_s),
        "config": config.to_dict(),
    }
