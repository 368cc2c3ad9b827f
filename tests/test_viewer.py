"""The viewer's cells (level of detail), the standalone page and the served page."""

from __future__ import annotations

import base64
import json
import re
import shutil
from collections import Counter
from pathlib import Path

import httpx
import numpy as np
import pytest
from api_support import public_id, running_server
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from hypothesis_profiles import examples
from viewer_support import processed_dir, route_ends_input, xyz_text

from app.constants import LeafClass
from app.graph.types import load_npz
from app.viewer.page import CLASS_COLOURS, plotly_bundle, write_view
from app.viewer.scene import LabelledPoints, aggregate_cells, class_cells


def page_payload(html: str) -> dict:
    found = re.search(r'<script id="octonav-data" type="application/json">(.*?)</script>', html, re.S)
    assert found is not None
    return json.loads(found.group(1))


@settings(max_examples=examples(60), deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 40), st.just(3)), elements=st.floats(0, 3)),
       st.sampled_from([0.1, 0.2, 0.4]), st.integers(0, 2**31 - 1))
def test_cells_match_a_brute_force_count(xyz: np.ndarray, cell_m: float, seed: int) -> None:
    storey = np.random.default_rng(seed).integers(-1, 3, len(xyz)).astype(np.int16)
    centres, cell_storey, counts = aggregate_cells(xyz, storey, grid_origin_m=np.zeros(3), cell_m=cell_m)
    expected = Counter((int(s), *(int(v) for v in np.floor(p / cell_m)))
                       for p, s in zip(xyz, storey, strict=True))
    got = {(int(s), *(int(v) for v in np.floor(c / cell_m))): int(n)
           for c, s, n in zip(centres, cell_storey, counts, strict=True)}
    assert got == dict(expected)
    # every point lies in the cell it is counted in
    assert np.all(np.abs(centres - (np.floor(centres / cell_m) + 0.5) * cell_m) < 1e-9)


def test_each_class_gets_the_finest_level_within_its_budget() -> None:
    rng = np.random.default_rng(1)
    wall = rng.uniform(0, 4, (5000, 3))
    stair = rng.uniform(0, 0.5, (50, 3))
    points = LabelledPoints(np.vstack([wall, stair]),
                            np.array([LeafClass.WALL] * 5000 + [LeafClass.STAIR] * 50, np.uint8),
                            np.zeros(5050, np.int16))
    coarse = class_cells(points, LeafClass.WALL, grid_origin_m=np.zeros(3), leaf_size_m=0.05, max_cells=600)
    fine = class_cells(points, LeafClass.STAIR, grid_origin_m=np.zeros(3), leaf_size_m=0.05, max_cells=600)
    assert fine.cell_m == pytest.approx(0.1)
    assert len(coarse.centres_m) <= 600 < len(aggregate_cells(wall, np.zeros(5000, np.int16),
                                                             grid_origin_m=np.zeros(3),
                                                             cell_m=coarse.cell_m / 2)[0])
    assert coarse.point_count.sum() == 5000


# the tests on ``building`` run the whole pipeline on a simulated scan first: marked slow (``make test``)
@pytest.fixture(scope="module")
def building(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return processed_dir(tmp_path_factory)


@pytest.mark.slow
def test_standalone_page_needs_no_network_and_carries_cells_and_graph(building: Path, tmp_path: Path) -> None:
    (building / "plots").mkdir(exist_ok=True)
    (building / "plots" / "z_histogram.png").write_bytes(b"\x89PNG")
    html = write_view(building, tmp_path / "pages" / "view.html").read_text()
    assert f"<script>{plotly_bundle()}</script>" in html  # the plotly.js bundle is inlined
    own = html.replace(plotly_bundle(), "")
    assert "<script src" not in own and not re.search(r"https?://", own), "the page must not need a network"
    payload = page_payload(html)
    by_name = {c["name"]: c for c in payload["classes"]}
    assert {"floor", "wall", "stair", "obstacle", "ceiling"} <= set(by_name)
    assert by_name["ceiling"]["visible"] is False and by_name["floor"]["visible"] is True
    assert by_name["floor"]["color"] == CLASS_COLOURS[LeafClass.FLOOR]
    for cls in payload["classes"]:
        xyz = np.frombuffer(base64.b64decode(cls["xyz"]), "<f4")
        assert len(xyz) == 3 * cls["cell_count"]
        ranges = cls["storey_ranges"]
        assert ranges[0][1] == 0 and ranges[-1][2] == cls["cell_count"]
        assert all(a[2] == b[1] for a, b in zip(ranges, ranges[1:], strict=False))
    graph = load_npz(building / "graph.npz")
    node_xyz = np.frombuffer(base64.b64decode(payload["graph"]["xyz"]), "<f4").reshape(3, -1).T
    np.testing.assert_allclose(node_xyz, graph.node_xyz, atol=1e-3)
    assert [s["number"] for s in payload["storeys"]] == [0, 1]
    # linked relative to the page, so the folder can be copied together with it
    href = payload["plots"][0]["href"]
    assert payload["plots"] == [{"name": "z_histogram", "href": href}] and not href.startswith("/")
    assert ((tmp_path / "pages" / href).resolve() == (building / "plots" / "z_histogram.png").resolve())


@pytest.mark.slow
def test_a_title_with_markup_is_escaped(building: Path, tmp_path: Path) -> None:
    from app.viewer.page import render_html, view_payload

    payload = view_payload(building)
    payload["title"] = "</script><b>x"
    html = render_html(payload)
    assert "</script><b>x" not in html
    assert page_payload(html)["title"] == "</script><b>x"


@pytest.mark.db
@pytest.mark.slow
def test_served_page_is_per_organisation_and_routes_through_the_api(
    database_url: str, tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    from app import pipeline, storage
    from app.db.key_repository import create_api_key

    data_dir = tmp_path_factory.mktemp("viewer-data")
    monkeypatch.setenv("OCTONAV_DATA_DIR", str(data_dir))
    source = processed_dir(tmp_path_factory).parent / "building.laz"
    result = pipeline.process(source, None, database_url=database_url, organisation="viewer-org")
    assert result.building_id is not None
    shutil.copytree(processed_dir(tmp_path_factory), storage.building_dir(result.building_id))
    key = create_api_key(database_url, "viewer-org")
    other = create_api_key(database_url, "viewer-other")
    building = public_id(database_url, result.building_id)
    view = f"/v1/buildings/{building}/view"
    with running_server(database_url) as base_url, httpx.Client(base_url=base_url, timeout=60) as http:
        assert http.get(view).status_code == 401
        assert http.get(view, params={"api_key": other}).status_code == 404
        page = http.get(view, params={"api_key": key})
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        payload = page_payload(page.text)
        assert payload["route_url"] == f"/v1/buildings/{building}/route"
        assert key not in page.text and payload["token"]  # the page carries a short-lived token, not the key
        assert '<script src="/v1/viewer/plotly.min.js">' in page.text
        start, goal = route_ends_input(processed_dir(tmp_path_factory))
        routed = http.get(payload["route_url"], params={"from": xyz_text(start), "to": xyz_text(goal),
                                                        "profile": "person", "token": payload["token"]})
        assert routed.status_code == 200 and routed.json()["properties"]["storeys"] == [0, 1]
        elsewhere = f"/v1/buildings/bld_{'0' * 32}/route"
        assert http.get(elsewhere, params={"from": xyz_text(start), "to": xyz_text(goal),
                                           "token": payload["token"]}).status_code == 401
        assert http.get(payload["route_url"], params={"from": xyz_text(start), "to": xyz_text(goal),
                                                      "token": payload["token"][:-2]}).status_code == 401
        issued = http.post(f"/v1/buildings/{building}/view-token", headers={"X-API-Key": key})
        assert issued.status_code == 200 and http.get(issued.json()["view_url"]).status_code == 200
        bundle = http.get("/v1/viewer/plotly.min.js")
        assert bundle.status_code == 200 and b"Plotly" in bundle.content[:5000]
        assert http.get(f"/v1/buildings/{building}/plots/..%2Fsummary.json",
                        params={"api_key": key}).status_code in (404, 422)


NODE_HARNESS = r"""
const fs = require("fs");
const {usableAdjacency, aStar} = require(process.argv[2]);
const job = JSON.parse(fs.readFileSync(process.argv[3], "utf8"));
const decode = (b64, Type) => { const b = Buffer.from(b64, "base64");
  return new Type(b.buffer, b.byteOffset, b.byteLength / Type.BYTES_PER_ELEMENT); };
const xyz = decode(job.graph.xyz, Float32Array), n = xyz.length / 3;
const nodes = {x: xyz.subarray(0, n), y: xyz.subarray(n, 2 * n), z: xyz.subarray(2 * n)};
const out = {};
for (const [name, pairs] of Object.entries(job.pairs)) {
  const u = job.graph.usable[name];
  const adjacency = usableAdjacency(n, {allowed: decode(u.allowed, Uint8Array),
    src: decode(u.edge_src, Int32Array), dst: decode(u.edge_dst, Int32Array),
    length: decode(u.edge_length_m, Float32Array)});
  out[name] = pairs.map(([a, b]) => {
    const r = aStar(a, b, adjacency, nodes);
    return r ? r.length_m : null;
  });
}
console.log(JSON.stringify(out));
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("node") is None, reason="needs node to run the page's routing")
def test_the_standalone_page_finds_the_servers_routes(building: Path, tmp_path: Path) -> None:
    """route.js on the page's data gives the router's graph distances, corner edges included, per profile."""
    import subprocess

    from scipy.sparse.csgraph import dijkstra

    from app.profiles import BUILTIN_PROFILES
    from app.routing.router import Router
    from app.viewer.page import graph_payload

    graph = load_npz(building / "graph.npz")
    router = Router(graph)
    rng = np.random.default_rng(11)
    pairs, expected = {}, {}
    for name, profile in BUILTIN_PROFILES.items():
        usable = np.flatnonzero(router.profile_graph(profile).node_allowed)
        chosen = rng.choice(usable, size=(12, 2)).tolist() if usable.size else []
        pairs[name] = chosen
        csr = router.profile_graph(profile).csr
        expected[name] = [float(dijkstra(csr, indices=a)[b]) for a, b in chosen]
    job = tmp_path / "job.json"
    job.write_text(json.dumps({"graph": graph_payload(graph), "pairs": pairs}))
    harness = tmp_path / "harness.js"
    harness.write_text(NODE_HARNESS)
    route_js = Path(__file__).resolve().parents[1] / "app" / "viewer" / "route.js"
    ran = subprocess.run(["node", str(harness), str(route_js), str(job)], capture_output=True, text=True,
                         check=True, timeout=120)
    found = json.loads(ran.stdout)
    reachable = 0
    for name in BUILTIN_PROFILES:
        for want, got in zip(expected[name], found[name], strict=True):
            if np.isfinite(want):
                reachable += 1
                assert got == pytest.approx(want, rel=1e-5), name
            else:
                assert got is None, name
    assert reachable >= 12  # the building's storeys are walkable: most pairs connect
    # and a route the server gives between two node centres has the same length
    person = BUILTIN_PROFILES["person"]
    a, b = next(
        (a, b) for (a, b), d in zip(pairs["person"], expected["person"], strict=True) if np.isfinite(d)
    )
    server = router.route(graph.node_xyz[a], graph.node_xyz[b], person, smooth=False)
    assert server.length_m == pytest.approx(found["person"][pairs["person"].index([a, b])], rel=1e-3)
