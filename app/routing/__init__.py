"""Multi-storey routing for actor profiles on a building's navigation graph.

:mod:`~app.routing.router` answers queries (snapping, search, result); :mod:`~app.routing.profile_graph`
filters the graph per profile; :mod:`~app.routing.search` is the exact A* in compiled code;
:mod:`~app.routing.closures`, :mod:`~app.routing.smoothing` and :mod:`~app.routing.steps` handle closed
areas, string pulling and walking instructions.
"""

from app.routing.closures import BoxClosure, Closure, PolygonClosure, closed_mask
from app.routing.router import Route, Router, load_router
from app.routing.steps import turn_by_turn

__all__ = [
    "BoxClosure",
    "Closure",
    "PolygonClosure",
    "Route",
    "Router",
    "closed_mask",
    "load_router",
    "turn_by_turn",
]
