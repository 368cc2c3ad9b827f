"""Routing from PostGIS: the stored graph routes like graph.npz, is cached per process and reloaded when the
building is saved again; missing buildings and graphs are NotFound."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from app import pipeline
from app.db.repository import save_building
from app.errors import NotFound
from app.graph.types import EDGE_FLOOR, NODE_FLOOR, NavGraph
from app.octree.types import Octree
from app.outputs.route_geojson import load_frame, route_from_dir
from app.profiles import BUILTIN_PROFILES
from app.routing import frame_for_building, load_router, load_router_for_building, route_query
from app.synth import SUITE, generate, write_scan

pytestmark = pytest.mark.db

#: two storeys, one flight, rotated and offset so the input -> local frame matters
SPEC = SUITE["minus_y_landing"].replace(rotation_deg=12.0, offset_m=(85000.0, 445000.0, 3.0))


@dataclasses.dataclass
class Stored:
    out_dir: Path
    result: pipeline.ProcessResult
    url: str
    ends: tuple[list[float], list[float]]  # a start on storey 0 and a goal on storey 1, input coordinates


@pytest.fixture(scope="module")
def stored(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Stored:
    work = tmp_path_factory.mktemp("routing_db")
    scan_path = write_scan(generate(SPEC), work / "b.laz")[0]
    result = pipeline.process(scan_path, work / "out", database_url=database_url, name="routing db")
    assert result.building_id is not None
    from app.demo import route_ends

    start, goal = route_ends(result)
    return Stored(work / "out", result, database_url, (start.tolist(), goal.tolist()))


def _resave(s: Stored, octree: Octree, graph: NavGraph | None, sha: str | None = None) -> int:
    """Save the processed building again as the pipeline does (same organisation and source); a tiny
    octree stands in for its leaves, which routing never reads, so the save is quick."""
    r = s.result
    return save_building(
        s.url,
        name="routing db",
        organisation="default",
        source_sha256=sha or r.summary["input"]["sha256"],
        point_count=1,
        origin_xyz=r.frame.origin.tolist(),
        rotation_deg=float(np.degrees(r.frame.rotation_rad)),
        octree=octree,
        graph=graph,
    )


def test_database_router_routes_like_graph_npz(stored: Stored) -> None:
    building = stored.result.building_id
    router = load_router_for_building(stored.url, building)
    frame = frame_for_building(stored.url, building)
    file_frame = load_frame(stored.out_dir)
    np.testing.assert_allclose(frame.origin, file_frame.origin, atol=1e-9)
    assert frame.rotation_rad == pytest.approx(file_frame.rotation_rad, abs=1e-4)
    assert router.graph.n_nodes == stored.result.graph.n_nodes
    assert router.graph.n_edges == stored.result.graph.n_edges
    start, goal = stored.ends
    # the database router answers from portal tables; so does this one (a search may pick another path of
    # the same length, which smooths differently)
    file_router = load_router(stored.out_dir / "graph.npz")
    file_router.prepare(tuple(BUILTIN_PROFILES.values()))
    for profile in ("person", "wheelchair"):
        from_db = route_query(router, frame, start, goal, profile)
        from_file = route_query(file_router, file_frame, start, goal, profile)
        db_props, file_props = from_db["properties"], from_file["properties"]
        for key in ("length_m", "walking_time_s", "min_clearance_m"):
            if key in file_props:
                assert db_props.pop(key) == pytest.approx(file_props.pop(key), abs=0.2)
        assert db_props == file_props
        if from_db["geometry"] is None:
            assert profile == "wheelchair" and "stairs" in from_db["properties"]["reason"]
            continue
        assert from_db["properties"]["uses_stairs"]
        np.testing.assert_allclose(
            from_db["geometry"]["coordinates"], from_file["geometry"]["coordinates"], atol=0.01
        )
    assert load_router_for_building(stored.url, building) is router  # cached per process


def test_avoid_polygon_over_the_stairs_blocks_the_upper_storey(stored: Stored) -> None:
    building = stored.result.building_id
    router = load_router_for_building(stored.url, building)
    frame = frame_for_building(stored.url, building)
    graph = router.graph
    stair = graph.node_kind != NODE_FLOOR
    lo, hi = graph.node_xyz[stair].min(axis=0) - 0.5, graph.node_xyz[stair].max(axis=0) + 0.5
    corners = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
    ring = frame.to_input(corners)[:, :2].tolist()
    z = (float(frame.origin[2] + lo[2]), float(frame.origin[2] + hi[2] + 2.0))
    start, goal = stored.ends
    for polygon in ({"xy": ring, "z_min": z[0], "z_max": z[1]}, (ring, *z)):
        closed = route_query(router, frame, start, goal, "person", avoid_polygons=[polygon])
        assert closed["properties"]["reachable"] is False
    # the same prism elsewhere (shifted 100 m) closes nothing
    far = (np.array(ring) + 100.0).tolist()
    open_ = route_query(router, frame, start, goal, "person", avoid_polygons=[(far, *z)])
    assert open_["properties"]["reachable"] is True


@pytest.mark.slow
def test_saving_the_building_again_reloads_its_router(stored: Stored, tiny_octree: Octree) -> None:
    building = stored.result.building_id
    before = load_router_for_building(stored.url, building)
    graph = stored.result.graph
    keep = graph.edge_kind == EDGE_FLOOR  # without its stairs: no edge along or onto a flight
    no_stairs = dataclasses.replace(
        graph,
        **{
            name: getattr(graph, name)[keep]
            for name in (f.name for f in dataclasses.fields(graph))
            if name.startswith("edge_")
        },
    )
    try:
        assert _resave(stored, tiny_octree, no_stairs) == building
        after = load_router_for_building(stored.url, building)
        assert after is not before and after.graph.n_edges == no_stairs.n_edges < graph.n_edges
        start, goal = stored.ends
        feature = route_query(after, frame_for_building(stored.url, building), start, goal, "person")
        assert feature["properties"]["reachable"] is False
    finally:
        _resave(stored, tiny_octree, graph)
    restored = load_router_for_building(stored.url, building)
    assert restored is not after and restored.graph.n_edges == graph.n_edges


def test_missing_building_or_graph_is_not_found(stored: Stored, tiny_octree: Octree) -> None:
    with pytest.raises(NotFound, match="no building"):
        load_router_for_building(stored.url, 987654)
    with pytest.raises(NotFound, match="no building"):
        frame_for_building(stored.url, 987654)
    bare = _resave(stored, tiny_octree, None, sha="0" * 64)
    assert bare != stored.result.building_id
    with pytest.raises(NotFound, match="no navigation graph"):
        load_router_for_building(stored.url, bare)
    assert frame_for_building(stored.url, bare).origin == pytest.approx(stored.result.frame.origin)


def test_route_query_rejects_profile_files(stored: Stored, tmp_path: Path) -> None:
    """A name from a request is never opened as a file; the CLI (route_from_dir) still reads JSON files."""
    from app.errors import UnknownProfile

    custom = tmp_path / "slim.json"
    custom.write_text(json.dumps({"base": "person", "width_m": 0.4}))
    router = load_router(stored.out_dir / "graph.npz")
    start, goal = stored.ends
    with pytest.raises(UnknownProfile):
        route_query(router, load_frame(stored.out_dir), start, goal, str(custom))
    assert route_from_dir(stored.out_dir, start, goal, str(custom))["properties"]["reachable"]


def test_concurrent_first_queries_load_the_graph_once(
    stored: Stored, monkeypatch: pytest.MonkeyPatch
) -> None:
    import time
    from concurrent.futures import ThreadPoolExecutor

    from app.db.graph_repository import building_frame
    from app.routing import building

    real, loads = building.load_graph, []

    def slow_load(url: str, building_id: int) -> NavGraph:
        loads.append(building_id)
        time.sleep(0.3)  # every query arrives while the first load runs
        return real(url, building_id)

    monkeypatch.setattr(building, "load_graph", slow_load)
    building_id = stored.result.building_id
    assert building_id is not None
    _, _, updated_at = building_frame(stored.url, building_id)
    with building._routers_lock:
        building._routers.clear()
    with ThreadPoolExecutor(4) as pool:
        versions = [(stored.url, building_id, updated_at)] * 4
        routers = list(pool.map(lambda v: building.router_for_version(*v), versions))
    assert loads == [building_id]
    assert all(r is routers[0] for r in routers)
    assert building.cached_router(stored.url, building_id, updated_at) is routers[0]
