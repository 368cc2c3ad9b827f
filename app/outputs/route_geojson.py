"""A route as one GeoJSON Feature in input coordinates; the file-based query behind ``octonav route``."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import InvalidConfig, NoRoute, NotFound
from app.pipeline import LocalFrame
from app.profiles import ActorProfile, load_profile
from app.routing import PolygonClosure, Route, load_router


def route_feature(route: Route, frame: LocalFrame, profile: ActorProfile) -> dict[str, Any]:
    """GeoJSON Feature of a found route: LineString with Z (walking surface) in input coordinates."""
    coordinates = np.round(frame.to_input(route.xyz), 4).tolist()
    return {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coordinates},
        "properties": {
            "reachable": True,
            "profile": profile.name,
            "length_m": round(route.length_m, 3),
            "storeys": list(route.storeys),
            "uses_stairs": route.uses_stairs,
            "min_clearance_m": round(route.min_clearance_m, 3),
            "walking_time_s": round(route.walking_time_s, 1),
            "steps": list(route.steps),
            "target_index": route.target_index,
        },
    }


def no_route_feature(profile: ActorProfile, reason: str) -> dict[str, Any]:
    """GeoJSON Feature saying there is no route, and why."""
    return {
        "type": "Feature",
        "geometry": None,
        "properties": {"reachable": False, "profile": profile.name, "reason": reason},
    }


def load_frame(out_dir: Path) -> LocalFrame:
    """The input -> local frame recorded in ``DIR/summary.json``.

    Raises
    ------
    NotFound
        ``summary.json`` is missing or has no ``frame``.
    """
    path = Path(out_dir) / "summary.json"
    try:
        frame = json.loads(path.read_text())["frame"]
        return LocalFrame(
            origin=np.asarray(frame["origin"], np.float64),
            rotation_rad=math.radians(float(frame["rotation_deg"])),
        )
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise NotFound(f"{path}: no readable frame; run `octonav process ... --out {out_dir}` first") from exc


def input_box_closure(box: Sequence[float], frame: LocalFrame) -> PolygonClosure:
    """An axis-aligned box ``x0,y0,z0,x1,y1,z1`` in input coordinates as a closure in the local frame.

    The local frame is rotated against the input, so the box becomes a rotated rectangle (a polygon).

    Raises
    ------
    InvalidConfig
        Not six finite numbers.
    """
    values = np.asarray(box, np.float64)
    if values.shape != (6,) or not np.all(np.isfinite(values)):
        raise InvalidConfig(f"avoid box must be six numbers x0,y0,z0,x1,y1,z1, got {list(box)}")
    lo, hi = np.minimum(values[:3], values[3:]), np.maximum(values[:3], values[3:])
    corners = np.array(
        [[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]]]
    )
    local = frame.to_local(corners)
    z0 = float(lo[2] - frame.origin[2])
    return PolygonClosure(xy=local[:, :2], z_min_m=z0, z_max_m=z0 + float(hi[2] - lo[2]))


def _point(xyz: Sequence[float], what: str) -> np.ndarray:
    values = np.asarray(xyz, np.float64)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise InvalidConfig(f"{what} must be three numbers X,Y,Z, got {list(xyz)}")
    return values


def route_from_dir(
    out_dir: Path,
    from_xyz_input: Sequence[float],
    to_xyz_input: Sequence[float] | Sequence[Sequence[float]],
    profile_name: str = "person",
    avoid_boxes: Sequence[Sequence[float]] = (),
) -> dict[str, Any]:
    """Route between input-coordinate points on the graph of a processed building directory.

    Parameters
    ----------
    out_dir
        Directory written by ``octonav process`` (``summary.json``, ``graph.npz``).
    from_xyz_input, to_xyz_input
        Start (3,) and one target (3,) or several targets (t, 3), input coordinates; with several the route
        goes to the nearest.
    profile_name
        Built-in profile name or the path of a JSON profile.
    avoid_boxes
        Closed boxes ``x0,y0,z0,x1,y1,z1`` in input coordinates.

    Returns
    -------
    dict
        One GeoJSON Feature; ``properties.reachable`` is False (with ``reason``) when there is no route.

    Raises
    ------
    NotFound, InvalidConfig, UnknownProfile, OutsideBuilding
        Bad input: missing outputs, malformed numbers, unknown profile, a point outside the building.
    """
    out_dir = Path(out_dir)
    profile = load_profile(profile_name)
    frame = load_frame(out_dir)
    graph_path = out_dir / "graph.npz"
    if not graph_path.is_file():
        raise NotFound(f"{graph_path} is missing; re-run `octonav process` to build the navigation graph")
    start = frame.to_local(_point(from_xyz_input, "--from")[None])[0]
    targets_in = np.asarray(to_xyz_input, np.float64)
    targets_in = targets_in[None] if targets_in.ndim == 1 else targets_in
    targets = frame.to_local(np.stack([_point(t, "--to") for t in targets_in]))
    closures = tuple(input_box_closure(box, frame) for box in avoid_boxes)
    try:
        route = load_router(graph_path).route(start, targets, profile, closures)
    except NoRoute as exc:
        return no_route_feature(profile, str(exc))
    return route_feature(route, frame, profile)
