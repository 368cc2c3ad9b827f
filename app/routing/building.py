"""Routers and frames of buildings stored in PostGIS, cached per process.

A building's graph is loaded once per process and kept while its ``buildings.updated_at`` stays the same:
processing the building again (or any other update of its row) makes the next query load the new graph.
"""

from __future__ import annotations

import threading
from datetime import datetime

from cachetools import LRUCache

from app.db.graph_repository import building_frame, load_graph
from app.frame import LocalFrame
from app.profiles import BUILTIN_PROFILES
from app.routing.router import Router

#: buildings whose routers stay in memory at once (a 3-storey 2 M-point building's router is ~100 MB plus
#: ~40 MB of portal tables per built-in profile that may use stairs)
CACHED_BUILDINGS = 4

_routers: LRUCache[tuple[str, int, datetime], Router] = LRUCache(maxsize=CACHED_BUILDINGS)
_routers_lock = threading.Lock()
_loading: dict[tuple[str, int, datetime], threading.Lock] = {}  # one load per version at a time


def cached_router(url: str, building_id: int, updated_at: datetime) -> Router | None:
    """The router of that building version if this process holds it already, else None (no I/O)."""
    with _routers_lock:
        return _routers.get((url, building_id, updated_at))  # a hit counts as a use


def router_for_version(url: str, building_id: int, updated_at: datetime) -> Router:
    """The router of a stored building whose row has ``updated_at`` (read by the caller, e.g. in the query
    that checks the request's key), cached per version (the ``CACHED_BUILDINGS`` used last), with the
    portal tables of the built-in profiles.

    Raises
    ------
    NotFound
        The building does not exist or has no navigation graph.
    DatabaseUnavailable
        The database cannot be reached.
    """
    version = (url, building_id, updated_at)
    router = cached_router(*version)
    if router is not None:
        return router
    with _routers_lock:
        loading = _loading.setdefault(version, threading.Lock())
    with loading:  # requests arriving while the graph loads wait for that load instead of starting theirs
        router = cached_router(*version)
        if router is None:
            router = Router(load_graph(url, building_id))
            router.prepare(tuple(BUILTIN_PROFILES.values()))
            with _routers_lock:
                _routers[version] = router  # evicts the least recently used beyond CACHED_BUILDINGS
    with _routers_lock:
        _loading.pop(version, None)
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
