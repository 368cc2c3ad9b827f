"""A route as one GeoJSON Feature in input coordinates: :func:`route_query` answers a query on any router
(``octonav route`` on a processed directory, the REST API on a stored building)."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import InvalidConfig, NoRoute, NotFound, UnknownProfile
from app.frame import LocalFrame
from app.profiles import BUILTIN_PROFILES, ActorProfile, load_profile
from app.routing.closures import CLOSURE_BUDGET, Closure, PolygonClosure
from app.routing.route_shape import Route
from app.routing.router import Router, load_router

InputPolygon = Mapping[str, Any] | Sequence[Any]
"""A closed prism in input coordinates: ``{"xy": [[x, y], ...], "z_min": z0, "z_max": z1}`` or the tuple
``(xy, z_min, z_max)``."""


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
        return LocalFrame.from_degrees(frame["origin"], frame["rotation_deg"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise NotFound(f"{path}: no readable frame; run `octonav process ... --out {out_dir}` first") from exc


@dataclass(frozen=True)
class InputBox:
    """The axis-aligned box of a building in input coordinates: ``lo``, ``hi`` (3,) float64 [m]."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of_router(cls, router: Router, frame: LocalFrame) -> InputBox:
        """The input-coordinate box round every node of the graph (the frame origin when it has none)."""
        xyz = router.graph.node_xyz
        if len(xyz) == 0:
            return cls(frame.origin.copy(), frame.origin.copy())
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        world = frame.to_input(corners)
        return cls(world.min(axis=0), world.max(axis=0))

    def grown(self, margin_m: float) -> InputBox:
        return InputBox(self.lo - margin_m, self.hi + margin_m)


def input_box_closure(
    box: Sequence[float], frame: LocalFrame, within: InputBox | None = None
) -> PolygonClosure | None:
    """An axis-aligned box ``x0,y0,z0,x1,y1,z1`` in input coordinates as a closure in the local frame.

    The local frame is rotated against the input, so the box becomes a rotated rectangle (a polygon).
    With ``within``, the box is first clipped to it, so a box of any finite size (±1e308) closes exactly
    the part of the building it covers; a box entirely outside ``within`` closes nothing (None).

    Raises
    ------
    InvalidConfig
        Not six finite numbers.
    """
    values = np.asarray(box, np.float64)
    if values.shape != (6,) or not np.all(np.isfinite(values)):
        raise InvalidConfig(f"avoid box must be six numbers x0,y0,z0,x1,y1,z1, got {list(box)}")
    lo, hi = np.minimum(values[:3], values[3:]), np.maximum(values[:3], values[3:])
    if within is not None:
        lo, hi = np.maximum(lo, within.lo), np.minimum(hi, within.hi)
        if np.any(lo > hi):
            return None
    corners = np.array(
        [[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]]]
    )
    local = frame.to_local(corners)
    z0 = float(lo[2] - frame.origin[2])
    return PolygonClosure(xy=local[:, :2], z_min_m=z0, z_max_m=z0 + float(hi[2] - lo[2]))


def input_polygon_closure(
    polygon: InputPolygon, frame: LocalFrame, within: InputBox | None = None
) -> PolygonClosure | None:
    """A polygon prism in input coordinates (see :data:`InputPolygon`) as a closure in the local frame.

    With ``within``, every vertex must lie inside it (a polygon is not clipped: its far vertices would be
    guessed) and the z range is clipped to it; a prism entirely above or below closes nothing (None).

    Raises
    ------
    InvalidConfig
        Fewer than three finite (x, y) vertices, more than the budget allows, a vertex outside ``within``,
        or z bounds that are not two finite ordered numbers.
    """
    try:
        if isinstance(polygon, Mapping):
            ring, z_min, z_max = polygon["xy"], polygon["z_min"], polygon["z_max"]
        else:
            ring, z_min, z_max = polygon
        xy = np.asarray(ring, np.float64)
        z = np.array([z_min, z_max], np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidConfig(
            f"avoid polygon must be {{'xy': [[x, y], ...], 'z_min': z0, 'z_max': z1}}, got {polygon!r}"
        ) from exc
    if xy.ndim != 2 or xy.shape[0] < 3 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
        raise InvalidConfig(f"avoid polygon needs at least three finite (x, y) vertices, got {ring!r}")
    if len(xy) > CLOSURE_BUDGET.max_polygon_vertices:
        raise InvalidConfig(
            f"avoid polygon has {len(xy)} vertices; the limit is {CLOSURE_BUDGET.max_polygon_vertices}"
        )
    if not np.all(np.isfinite(z)) or z[0] > z[1]:
        raise InvalidConfig(f"avoid polygon z range must be finite with z_min <= z_max, got {z.tolist()}")
    if within is not None:
        if z[0] > within.hi[2] or z[1] < within.lo[2]:
            return None
        outside = np.any((xy < within.lo[:2]) | (xy > within.hi[:2]), axis=1)
        if outside.any():
            far = xy[int(np.argmax(outside))]
            raise InvalidConfig(
                f"avoid polygon vertex ({far[0]:.6g}, {far[1]:.6g}) is more than "
                f"{CLOSURE_BUDGET.reach_m:g} m from the building; clip it to the building or use a box"
            )
        z = np.clip(z, within.lo[2], within.hi[2])
    local = frame.to_local(np.column_stack([xy, np.full(len(xy), z[0])]))
    return PolygonClosure(
        xy=local[:, :2], z_min_m=float(z[0] - frame.origin[2]), z_max_m=float(z[1] - frame.origin[2])
    )


def query_closures(
    router: Router,
    frame: LocalFrame,
    avoid_boxes: Sequence[Sequence[float]],
    avoid_polygons: Sequence[InputPolygon],
) -> tuple[Closure, ...]:
    """The closures of a query in the local frame, within :data:`CLOSURE_BUDGET` and near the building.

    Raises
    ------
    InvalidConfig
        More closures or vertices than the budget allows, or a malformed or far-away closure.
    """
    budget = CLOSURE_BUDGET
    if not avoid_boxes and not avoid_polygons:
        return ()
    if len(avoid_boxes) + len(avoid_polygons) > budget.max_closures:
        raise InvalidConfig(f"at most {budget.max_closures} closures per query")
    within = InputBox.of_router(router, frame).grown(budget.reach_m)
    closures = [input_box_closure(box, frame, within) for box in avoid_boxes]
    closures += [input_polygon_closure(polygon, frame, within) for polygon in avoid_polygons]
    kept = tuple(c for c in closures if c is not None)
    vertices = sum(len(c.xy) for c in kept if isinstance(c, PolygonClosure))
    if vertices > budget.max_total_vertices:
        raise InvalidConfig(
            f"the closures have {vertices} vertices in all; the limit is {budget.max_total_vertices}"
        )
    return kept


def _point(xyz: Sequence[float], what: str) -> np.ndarray:
    values = np.asarray(xyz, np.float64)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise InvalidConfig(f"{what} must be three numbers X,Y,Z, got {list(xyz)}")
    return values


def route_query(
    router: Router,
    frame: LocalFrame,
    from_xyz_input: Sequence[float],
    to_xyz_input: Sequence[float] | Sequence[Sequence[float]],
    profile: ActorProfile | str,
    avoid_boxes: Sequence[Sequence[float]] = (),
    avoid_polygons: Sequence[InputPolygon] = (),
    *,
    time_budget_s: float | None = None,
) -> dict[str, Any]:
    """Route between input-coordinate points on ``router`` whose graph is in ``frame``'s local coordinates.

    Parameters
    ----------
    router, frame
        A building's router (:func:`app.routing.load_router`, :func:`app.routing.load_router_for_building`)
        and its input -> local frame.
    from_xyz_input, to_xyz_input
        Start (3,) and one target (3,) or several targets (t, 3), input coordinates; with several the route
        goes to the nearest.
    profile
        An actor profile or a built-in profile name (never a file: names may come from a request).
    avoid_boxes
        Closed boxes ``x0,y0,z0,x1,y1,z1`` in input coordinates.
    avoid_polygons
        Closed prisms in input coordinates (:data:`InputPolygon`), e.g. a fire zone. Closures are held to
        :data:`~app.routing.closures.CLOSURE_BUDGET`: boxes are clipped to the building's box grown by its
        ``reach_m``, polygon vertices must lie within it.
    time_budget_s
        Seconds the query may take (checked between its stages); None: no limit.

    Returns
    -------
    dict
        One GeoJSON Feature (:func:`route_feature`); when there is no route, ``geometry`` is None and
        ``properties`` has ``reachable: false`` and the ``reason``.

    Raises
    ------
    InvalidConfig, UnknownProfile, OutsideBuilding
        Malformed numbers or closures, an unknown profile name, a point outside the building or in a wall.
    RouteTooCostly
        The query ran past ``time_budget_s``.
    """
    actor = profile if isinstance(profile, ActorProfile) else _builtin_profile(profile)
    start = frame.to_local(_point(from_xyz_input, "from")[None])[0]
    try:
        targets_in = np.asarray(to_xyz_input, np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidConfig(f"to must be X,Y,Z or a list of them, got {to_xyz_input!r}") from exc
    targets_in = targets_in[None] if targets_in.ndim == 1 else targets_in
    if targets_in.ndim != 2 or len(targets_in) == 0:
        raise InvalidConfig(f"to must be X,Y,Z or a non-empty list of them, got {to_xyz_input!r}")
    targets = frame.to_local(np.stack([_point(t, "to") for t in targets_in]))
    closures = query_closures(router, frame, avoid_boxes, avoid_polygons)
    deadline = None if time_budget_s is None else time.monotonic() + time_budget_s
    try:
        route = router.route(start, targets, actor, closures, deadline=deadline)
    except NoRoute as exc:
        return no_route_feature(actor, str(exc))
    return route_feature(route, frame, actor)


def _builtin_profile(name: str) -> ActorProfile:
    if name not in BUILTIN_PROFILES:
        raise UnknownProfile(f"unknown profile {name!r}: use one of {sorted(BUILTIN_PROFILES)}")
    return BUILTIN_PROFILES[name]


def route_from_dir(
    out_dir: Path,
    from_xyz_input: Sequence[float],
    to_xyz_input: Sequence[float] | Sequence[Sequence[float]],
    profile_name: str = "person",
    avoid_boxes: Sequence[Sequence[float]] = (),
    avoid_polygons: Sequence[InputPolygon] = (),
) -> dict[str, Any]:
    """Route between input-coordinate points on the graph of a processed building directory.

    Parameters
    ----------
    out_dir
        Directory written by ``octonav process`` (``summary.json``, ``graph.npz``).
    from_xyz_input, to_xyz_input, avoid_boxes, avoid_polygons
        As for :func:`route_query`.
    profile_name
        Built-in profile name or the path of a JSON profile.

    Returns
    -------
    dict
        One GeoJSON Feature; ``properties.reachable`` is False (with ``reason``, and the ``warnings`` of
        ``summary.json``) when there is no route.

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
    feature = route_query(
        load_router(graph_path), frame, from_xyz_input, to_xyz_input, profile, avoid_boxes, avoid_polygons
    )
    if feature["geometry"] is None:
        # what the scan lacked (no walkable floor, ...) is often the reason behind a missing route
        summary = json.loads((out_dir / "summary.json").read_text())
        feature["properties"]["warnings"] = summary.get("warnings", [])
    return feature
