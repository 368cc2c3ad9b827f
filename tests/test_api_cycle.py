"""The whole service over HTTP: upload a synthetic LAZ, ``octonav worker`` (a subprocess) processes it,
then the building's read endpoints and routes answer from the database.

One building for the module (two storeys and a flight, rotated, far from the origin); every read test uses
it. Marked slow: generating and processing the building takes ~15 s.
"""

from __future__ import annotations

import io
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import laspy
import numpy as np
import pytest
from api_support import BUILDING_SPEC, Served, client, new_organisation, row_id, serving
from jobs_support import running_worker

from app import storage
from app.constants import LeafClass
from app.outputs.route_geojson import route_from_dir
from app.synth import generate, write_scan

pytestmark = [pytest.mark.db, pytest.mark.slow]

JOB_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(database_url, tmp_path_factory) as started:
        yield started


@pytest.fixture(scope="module")
def http(base_url: str, database_url: str) -> Iterator[httpx.Client]:
    with client(base_url, database_url, new_organisation("cycle")) as c:
        yield c


@pytest.fixture(scope="module")
def worker(database_url: str, data_dir: Path) -> Iterator[subprocess.Popen[bytes]]:
    # the worker logs every job: to a file, so a full pipe can never stall it
    with running_worker(database_url, data_dir, data_dir / "worker.log") as process:
        yield process


@pytest.fixture(scope="module")
def uploaded(
    tmp_path_factory: pytest.TempPathFactory, http: httpx.Client, worker: subprocess.Popen[bytes]
) -> dict[str, Any]:
    """Upload -> job -> worker -> building; returns the finished job and the uploaded point count."""
    scan_path = tmp_path_factory.mktemp("scan") / "scan.laz"
    write_scan(generate(BUILDING_SPEC), scan_path)
    with scan_path.open("rb") as stream:
        response = http.post("/v1/buildings", files={"file": ("scan.laz", stream)}, data={"name": "cycle"})
    assert response.status_code == 202, response.text
    status_url = response.json()["status_url"]
    stages, deadline = set(), time.monotonic() + JOB_TIMEOUT_S
    while (job := http.get(status_url).json())["state"] not in ("succeeded", "failed"):
        assert worker.poll() is None, "the worker exited (its log: worker.log in the data directory)"
        assert time.monotonic() < deadline, f"job still {job['state']} after {JOB_TIMEOUT_S} s"
        stages.add(job["stage"])
        time.sleep(0.2)
    assert job["state"] == "succeeded", job
    return {"job": job, "stages": stages, "points": laspy.read(scan_path).header.point_count}


def graph_nodes(http: httpx.Client, building_id: str) -> list[dict[str, Any]]:
    features = http.get(f"/v1/buildings/{building_id}/graph").json()["features"]
    return [f for f in features if f["properties"]["element"] == "node"]


@pytest.fixture(scope="module")
def route_ends(http: httpx.Client, uploaded: dict[str, Any]) -> tuple[list[float], list[float]]:
    """The roomiest floor node of the lowest and of the highest storey (input coordinates)."""
    nodes = [
        n for n in graph_nodes(http, uploaded["job"]["building_id"]) if n["properties"]["kind"] == "floor"
    ]
    storeys = sorted({n["properties"]["storey"] for n in nodes})

    def roomiest(storey: int) -> list[float]:
        on = [n for n in nodes if n["properties"]["storey"] == storey]
        return max(on, key=lambda n: n["properties"]["clearance_m"])["geometry"]["coordinates"]

    return roomiest(storeys[0]), roomiest(storeys[-1])


def test_the_job_reports_progress_and_its_building(uploaded: dict[str, Any], http: httpx.Client) -> None:
    job = uploaded["job"]
    assert job["progress_pct"] == 100 and job["finished_at"] and job["building_id"]
    assert uploaded["stages"] - {None}  # the worker's stages were visible while it ran
    body = http.get(f"/v1/buildings/{job['building_id']}").json()
    assert body["status"] == "ready" and body["latest_job"] == {"id": job["id"], "state": "succeeded"}
    assert body["counts"]["points"] == uploaded["points"]
    assert [s["number"] for s in body["storeys"] if not s["landing"]] == [0, 1]
    assert len(body["stairs"]) >= 1 and body["counts"]["graph_nodes"] > 100
    assert body["timings_s"]["octree"] > 0
    assert body["frame"]["rotation_deg"] == pytest.approx(BUILDING_SPEC.rotation_deg, abs=0.5)


def test_route_crosses_storeys_and_matches_the_file_based_query(
    uploaded: dict[str, Any], http: httpx.Client, route_ends: Path, database_url: str
) -> None:
    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    params = {"from": ",".join(map(str, start)), "to": ",".join(map(str, goal)), "profile": "person"}
    response = http.get(f"/v1/buildings/{building_id}/route", params=params)
    assert response.status_code == 200, response.text
    feature = response.json()
    assert feature["geometry"]["type"] == "LineString" and feature["properties"]["uses_stairs"]
    assert feature["properties"]["storeys"] == [0, 1]
    # the same query on the worker's output files (graph.npz, summary.json) gives the same route
    outputs = storage.building_dir(row_id(database_url, building_id))
    reference = route_from_dir(outputs, start, goal, "person")
    # (the database keeps graph attributes as float32, graph.npz as float64)
    assert feature["properties"]["length_m"] == pytest.approx(reference["properties"]["length_m"], abs=0.01)
    np.testing.assert_allclose(
        feature["geometry"]["coordinates"], reference["geometry"]["coordinates"], atol=0.01
    )


def test_a_warm_route_is_answered_on_the_event_loop_like_a_cold_one_in_the_thread_pool(
    uploaded: dict[str, Any], http: httpx.Client, route_ends: Path, database_url: str
) -> None:
    from app.api.routes import route as route_endpoint
    from app.db.key_repository import key_sha256

    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    params = {"from": ",".join(map(str, start)), "to": ",".join(map(str, goal)), "profile": "firefighter"}
    query = route_endpoint._Query(start, goal, "firefighter", [], [], None)
    key = key_sha256(http.headers["X-API-Key"])  # the route's caches know keys by their hash
    route_endpoint._access.clear()  # the server runs in this process: make the next request ask the database
    assert route_endpoint._warm(database_url, key, building_id, query) is None
    cold = http.get(f"/v1/buildings/{building_id}/route", params=params)
    assert cold.status_code == 200, cold.text
    assert route_endpoint._warm(database_url, key, building_id, query) is not None
    warm = http.get(f"/v1/buildings/{building_id}/route", params=params)
    assert warm.json() == cold.json()
    # closures, custom profiles and another CRS are never look-ups: they go to the thread pool
    assert not route_endpoint._Query(start, goal, "firefighter", [[0, 0, 0, 1, 1, 1]], [], None).is_lookup
    assert not route_endpoint._Query(start, goal, "firefighter", [], [], "EPSG:4326").is_lookup
    outside = http.get(f"/v1/buildings/{building_id}/route", params={**params, "from": "-999,-999,0"})
    assert outside.status_code == 422 and outside.json()["error"]["code"] == "outside_building"


def test_unreachable_and_closed_routes_are_404_with_the_reason(
    uploaded: dict[str, Any], http: httpx.Client, route_ends
) -> None:
    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    path = f"/v1/buildings/{building_id}/route"
    wheelchair = http.get(
        path,
        params={"from": ",".join(map(str, start)), "to": ",".join(map(str, goal)), "profile": "wheelchair"},
    )
    assert wheelchair.status_code == 404 and wheelchair.json()["error"]["code"] == "no_route"
    assert "stairs" in wheelchair.json()["error"]["message"]
    stairs = http.get(f"/v1/buildings/{building_id}").json()["stairs"]
    boxes = []
    for stair in stairs:
        ring = np.array(stair["footprint"])
        lo, hi = ring.min(axis=0) - 0.3, ring.max(axis=0) + 0.3
        boxes.append({"box": [lo[0], lo[1], stair["bottom_z"], hi[0], hi[1], stair["top_z"]]})
    closed = http.post(path, json={"from": start, "to": goal, "closures": boxes})
    assert closed.status_code == 404 and closed.json()["error"]["code"] == "no_route"
    polygons = [
        {"polygon": stair["footprint"][:-1], "z_min": stair["bottom_z"], "z_max": stair["top_z"]}
        for stair in stairs
    ]
    assert http.post(path, json={"from": start, "to": goal, "closures": polygons}).status_code == 404
    outside = http.post(path, json={"from": [0, 0, 0], "to": goal})
    assert outside.status_code == 422 and outside.json()["error"]["code"] == "outside_building"


def test_post_route_takes_a_custom_profile_and_the_nearest_of_several_targets(
    uploaded: dict[str, Any], http: httpx.Client, route_ends
) -> None:
    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    near = [start[0] + 1.0, start[1], start[2]]
    body = {
        "from": start,
        "to": [goal, near],
        "profile": {"base": "person", "name": "trolley", "width_m": 0.7},
    }
    response = http.post(f"/v1/buildings/{building_id}/route", json=body)
    assert response.status_code == 200, response.text
    props = response.json()["properties"]
    assert props["target_index"] == 1 and props["profile"] == "trolley" and not props["uses_stairs"]
    bad = http.post(f"/v1/buildings/{building_id}/route", json={**body, "profile": {"width_m": 9}})
    assert bad.status_code == 422 and bad.json()["error"]["code"] == "invalid_config"


def test_graph_leaves_and_labelled_cloud_are_in_input_coordinates(
    uploaded: dict[str, Any], http: httpx.Client
) -> None:
    building_id = uploaded["job"]["building_id"]
    detail = http.get(f"/v1/buildings/{building_id}").json()
    features = http.get(f"/v1/buildings/{building_id}/graph").json()["features"]
    kinds = [f["properties"]["element"] for f in features]
    assert kinds.count("node") == detail["counts"]["graph_nodes"]
    assert kinds.count("edge") == detail["counts"]["graph_edges"]
    node_xyz = np.array(
        [f["geometry"]["coordinates"] for f in features if f["properties"]["element"] == "node"]
    )
    offset = np.array(BUILDING_SPEC.offset_m)
    assert np.all(np.abs(node_xyz[:, :2] - offset[:2]) < max(BUILDING_SPEC.footprint_m) * 1.5)
    stairs = http.get(f"/v1/buildings/{building_id}/leaves", params={"class": "stair", "limit": 200}).json()
    assert stairs["features"] and {f["properties"]["class"] for f in stairs["features"]} == {LeafClass.STAIR}
    ring = np.array(detail["stairs"][0]["footprint"])
    x0, y0 = ring.min(axis=0)
    x1, y1 = ring.max(axis=0)
    boxed = http.get(
        f"/v1/buildings/{building_id}/leaves", params={"bbox": f"{x0},{y0},{x1},{y1}", "limit": 10000}
    ).json()["features"]
    corners = np.array([f["geometry"]["coordinates"][0] for f in boxed])
    assert len(boxed) > 10
    assert np.all(corners[:, :, 0].max(axis=1) >= x0) and np.all(corners[:, :, 0].min(axis=1) <= x1)
    labelled = http.get(f"/v1/buildings/{building_id}/labelled.laz")
    assert labelled.status_code == 200 and labelled.headers["content-type"] == "application/vnd.laszip"
    cloud = laspy.read(io.BytesIO(labelled.content))
    assert cloud.header.point_count == uploaded["points"]
    assert LeafClass.FLOOR in set(np.unique(np.asarray(cloud.classification)).tolist())


def test_a_closure_of_any_finite_size_closes_and_a_closed_end_is_no_route_with_the_reason(
    uploaded: dict[str, Any], http: httpx.Client, route_ends
) -> None:
    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    path = f"/v1/buildings/{building_id}/route"
    for huge in (1e308, 1e200, 1e6):
        everything = {"box": [-huge, -huge, -huge, huge, huge, huge]}
        closed = http.post(path, json={"from": start, "to": goal, "closures": [everything]})
        assert closed.status_code == 404, (huge, closed.text)
        assert closed.json()["error"] == {
            "code": "no_route",
            "message": "the start lies inside a closed area: no route leaves it",
        }
        query = {
            "from": ",".join(map(str, start)),
            "to": ",".join(map(str, goal)),
            "avoid": ",".join(map(str, everything["box"])),
        }
        assert http.get(path, params=query).status_code == 404
    for huge in (1e308, 1e7):  # a polygon is not clipped: one reaching far from the building is refused
        square = [[-huge, -huge], [huge, -huge], [huge, huge], [-huge, huge]]
        closure = {"polygon": square, "z_min": -1e3, "z_max": 1e3}
        far = http.post(path, json={"from": start, "to": goal, "closures": [closure]})
        assert far.status_code == 422, far.text
    assert "from the building" in far.json()["error"]["message"]
    around_goal = {
        "box": [goal[0] - 0.5, goal[1] - 0.5, goal[2] - 1, goal[0] + 0.5, goal[1] + 0.5, goal[2] + 1]
    }
    closed_goal = http.post(path, json={"from": start, "to": goal, "closures": [around_goal]})
    assert closed_goal.status_code == 404
    assert closed_goal.json()["error"]["message"] == "the target lies inside a closed area"
    # of several targets, a closed one is never chosen
    near = [start[0] + 1.0, start[1], start[2]]
    around_near = {
        "box": [near[0] - 0.4, near[1] - 0.4, near[2] - 1, near[0] + 0.4, near[1] + 0.4, near[2] + 1]
    }
    nearest_open = http.post(path, json={"from": start, "to": [near, goal], "closures": [around_near]})
    assert nearest_open.status_code == 200 and nearest_open.json()["properties"]["target_index"] == 1


def test_closure_cost_is_bounded(uploaded: dict[str, Any], http: httpx.Client, route_ends) -> None:
    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    path = f"/v1/buildings/{building_id}/route"

    def ring(centre: list[float], radius_m: float, vertices: int) -> list[list[float]]:
        angles = np.linspace(0, 2 * np.pi, vertices, endpoint=False)
        xy = np.column_stack([centre[0] + radius_m * np.cos(angles), centre[1] + radius_m * np.sin(angles)])
        return np.round(xy, 2).tolist()

    # what took a minute of CPU: 100 polygons of hundreds of vertices, under the 1 MiB body cap
    heavy = [{"polygon": ring(goal, 3.0 + i * 0.01, 400), "z_min": -50, "z_max": -40} for i in range(100)]
    began = time.monotonic()
    refused = http.post(path, json={"from": start, "to": goal, "closures": heavy})
    assert refused.status_code == 422 and time.monotonic() - began < 5
    over_total = [{"polygon": ring(goal, 3.0, 256), "z_min": -50, "z_max": -40} for _ in range(9)]
    refused = http.post(path, json={"from": start, "to": goal, "closures": over_total})
    assert refused.status_code == 422 and "2048" in refused.json()["error"]["message"]
    # the most vertices allowed, over the whole building: 422 where the polygons reach the graph's nodes,
    # answered at once where the pre-filters skip them (above the building)
    budget = [{"polygon": ring(start, 200.0 + i, 256), "z_min": 0, "z_max": 1001} for i in range(8)]
    refused = http.post(path, json={"from": start, "to": goal, "closures": budget})
    assert refused.status_code == 422 and "edge tests" in refused.json()["error"]["message"]
    budget = [{**polygon, "z_min": 1000} for polygon in budget]
    began = time.monotonic()
    allowed = http.post(path, json={"from": start, "to": goal, "closures": budget})
    assert allowed.status_code == 200, allowed.text
    assert time.monotonic() - began < 5


def test_the_graph_is_streamed_in_batches(uploaded: dict[str, Any], http: httpx.Client) -> None:
    building_id = uploaded["job"]["building_id"]
    with http.stream("GET", f"/v1/buildings/{building_id}/graph") as response:
        assert response.status_code == 200 and "content-length" not in response.headers
        chunks = [len(chunk) for chunk in response.iter_raw()]
    assert len(chunks) > 3 and max(chunks) < 4e6, chunks[:5]  # whole document: tens of megabytes
    document = http.get(f"/v1/buildings/{building_id}/graph", params={"storey": 0}).json()
    assert document["type"] == "FeatureCollection" and document["features"]
    assert {
        f["properties"]["storey"] for f in document["features"] if f["properties"]["element"] == "node"
    } == {0}


def test_a_revoked_key_stops_routing_within_a_second(
    uploaded: dict[str, Any], base_url: str, database_url: str, http: httpx.Client, route_ends
) -> None:
    from app.db.key_repository import create_api_key, revoke_api_key

    building_id = uploaded["job"]["building_id"]
    start, goal = route_ends
    organisation = uploaded_organisation(database_url, building_id)
    key = create_api_key(database_url, organisation, label="revoked soon")
    params = {"from": ",".join(map(str, start)), "to": ",".join(map(str, goal))}
    with httpx.Client(base_url=base_url, headers={"X-API-Key": key}, timeout=60) as revoked:
        for _ in range(3):  # warm: answered from the caches
            assert revoked.get(f"/v1/buildings/{building_id}/route", params=params).status_code == 200
        revoke_api_key(database_url, key[:12])
        revoked_at = time.monotonic()
        while revoked.get(f"/v1/buildings/{building_id}/route", params=params).status_code != 401:
            assert time.monotonic() - revoked_at < 1.0
            time.sleep(0.02)


def uploaded_organisation(database_url: str, building_id: str) -> str:
    import psycopg

    with psycopg.connect(database_url) as connection:
        row = connection.execute(
            "SELECT organisation FROM octonav.buildings WHERE public_id = %s", (building_id,)
        ).fetchone()
    assert row is not None
    return str(row[0])


def test_delete_removes_the_building_and_its_upload_but_keeps_its_job_and_stops_routing_within_a_second(
    uploaded: dict[str, Any], http: httpx.Client, base_url: str, database_url: str, route_ends
) -> None:
    job, building_id = uploaded["job"], uploaded["job"]["building_id"]
    with client(base_url, database_url, new_organisation("intruder")) as intruder:
        assert intruder.delete(f"/v1/buildings/{building_id}").status_code == 404
    start, goal = route_ends
    route = f"/v1/buildings/{building_id}/route"
    params = {"from": ",".join(map(str, start)), "to": ",".join(map(str, goal))}
    assert http.get(route, params=params).status_code == 200  # warm
    source = Path(uploaded_source(database_url, building_id))
    internal_id = row_id(database_url, building_id)
    assert http.delete(f"/v1/buildings/{building_id}").status_code == 204
    deleted_at = time.monotonic()
    while http.get(route, params=params).status_code != 404:
        assert time.monotonic() - deleted_at < 1.0
        time.sleep(0.02)
    assert not source.exists()  # nothing else refers to the upload
    assert http.get(f"/v1/buildings/{building_id}").status_code == 404
    assert not storage.building_dir(internal_id).exists()
    assert http.get(f"/v1/jobs/{job['id']}").json()["building_id"] is None


def uploaded_source(database_url: str, building_id: str) -> str:
    import psycopg

    with psycopg.connect(database_url) as connection:
        row = connection.execute(
            "SELECT source_path FROM octonav.buildings WHERE public_id = %s", (building_id,)
        ).fetchone()
    assert row is not None
    return str(row[0])
