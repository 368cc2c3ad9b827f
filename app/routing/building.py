"""Routers and frames of buildings stored in PostGIS, cached per process.

A building's graph is loaded once per process and kept while its ``buildings.updated_at`` stays the same:
processing the building again (or any other update of its row) makes the next query load the new graph.
"""

from __future__ import annotations

import functools
from datetime import datetime

from app.db.graph_repository import building_frame, load_graph
from app.pipeline import LocalFrame
from app.profiles import BUILTIN_PROFILES
from app.routing.router import Router

#: buildings whose routers stay in memory at once (a 3-storey 2 M-point building's router is ~100 MB plus
#: ~40 MB of portal tables per built-in profile that may use stairs)
CACHED_BUILDINGS = 4


@functools.lru_cache(maxsize=CACHED_BUILDINGS)
def router_for_version(url: str, building_id: int, updated_at: datetime) -> Router:
    """The router of a stored building whose row has ``updated_at`` (read by the caller, e.g. in the query
    that checks the request's key), cached per version, with the portal tables of the built-in profiles.

    Raises
    ------
    NotFound
        The building does not exist or has no navigation graph.
    DatabaseUnavailable
        The database cannot be reached.
    """
    router = Router(load_graph(url, building_id))
    router.prepare(tuple(BUILTIN_PROFILES.values()))
    return router


def load_router_for_building(url: str, building_id: int) -> Router:
    """The router of a stored building's navigation graph, cached until the building is saved again.

    Each call reads the building's ``updated_at`` (one indexed row); the graph itself is loaded only on
    the first call and after the building changed.

    Raises
    ------
    NotFound
        The building does not exist or has no navigation graph.
    DatabaseUnavailable
        The database cannot be reached.
    """
    _, _, updated_at = building_frame(url, building_id)
    return router_for_version(url, int(building_id), updated_at)


def frame_for_building(url: str, building_id: int) -> LocalFrame:
    """The input -> local frame of a stored building (its ``origin_x/y/z`` and ``rotation_deg``).

    Raises
    ------
    NotFound
        The building does not exist.
    DatabaseUnavailable
        The database cannot be reached.
    """
    origin, rotation_deg, _ = building_frame(url, building_id)
    return LocalFrame.from_degrees(origin, rotation_deg)
