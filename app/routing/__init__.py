"""Multi-storey routing for actor profiles on a building's navigation graph.

:mod:`~app.routing.router` answers queries (snapping, search), :mod:`~app.routing.route_shape` shapes
and measures the result; :mod:`~app.routing.profile_graph`
filters the graph per profile; :mod:`~app.routing.portals` answers shortest paths from per-profile portal
tables, :mod:`~app.routing.search` with the exact A* in compiled code (closures);
:mod:`~app.routing.closures`, :mod:`~app.routing.smoothing` and :mod:`~app.routing.steps` handle closed
areas, string pulling and walking instructions; :mod:`~app.routing.building` loads stored buildings'
routers from PostGIS. :func:`route_query` (GeoJSON in input coordinates) lives in
:mod:`app.outputs.route_geojson`, which imports this package, so it is re-exported lazily.
"""

from typing import Any

from app.routing.building import (
    cached_router,
    frame_for_building,
    load_router_for_building,
    router_for_version,
)
from app.routing.closures import BoxClosure, Closure, PolygonClosure, closed_mask
from app.routing.route_shape import Route
from app.routing.router import Router, load_router
from app.routing.steps import turn_by_turn

__all__ = [
    "BoxClosure",
    "Closure",
    "PolygonClosure",
    "Route",
    "Router",
    "cached_router",
    "closed_mask",
    "frame_for_building",
    "load_router",
    "load_router_for_building",
    "route_query",
    "router_for_version",
    "turn_by_turn",
]


def __getattr__(name: str) -> Any:
    if name == "route_query":
        from app.outputs.route_geojson import route_query

        return route_query
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
