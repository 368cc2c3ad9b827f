"""The whole chain on a small synthetic building: files, database rows, CLI and evaluation."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import laspy
import numpy as np
import psycopg
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from hypothesis_profiles import examples

import app.graph
from app import pipeline
from app.config import OctreeConfig
from app.constants import STOREY_DIMENSION, LeafClass
from app.evaluate import evaluate_dir
from app.graph.types import NODE_STAIR, load_npz
from app.io import las as las_io
from app.octree.build import build_octree, build_octree_and_neighbours
from app.octree.neighbours import full_face_neighbours
from app.synth import SUITE, generate, write_scan

#: two storeys, one flight along -y with a U-turn landing, rotated and georeferenced
SPEC = SUITE["minus_y_landing"].replace(rotation_deg=12.0, offset_m=(85000.0, 445000.0, 3.0))


# the tests on ``processed`` run the whole pipeline on a simulated scan first: marked slow (``make test``)
@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, pipeline.ProcessResult]:
    work = tmp_path_factory.mktemp("pipeline")
    scan_path = work / "building.laz"
    write_scan(generate(SPEC), scan_path)
    result = pipeline.process(scan_path, work / "out")
    return scan_path, work / "out", result


def run_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )


@pytest.mark.slow
def test_labelled_laz_keeps_every_point_in_input_order_with_labels(processed) -> None:
    scan_path, out_dir, _ = processed
    source, labelled = laspy.read(scan_path), laspy.read(out_dir / "labelled.laz")
    assert len(labelled.points) == len(source.points)
    for axis in "XYZ":  # same raw integers, same scale and offset: the input coordinates exactly
        np.testing.assert_array_equal(np.asarray(labelled[axis]), np.asarray(source[axis]))
    np.testing.assert_array_equal(labelled.header.scales, source.header.scales)
    codes = set(np.unique(np.asarray(labelled.classification)).tolist())
    assert {LeafClass.FLOOR, LeafClass.CEILING, LeafClass.WALL, LeafClass.STAIR, LeafClass.OBSTACLE} <= codes
    assert codes <= {int(c) for c in LeafClass}
    storey = np.asarray(labelled[STOREY_DIMENSION])
    assert storey.dtype == np.int16 and set(np.unique(storey).tolist()) <= {-1, 0, 1}


@pytest.mark.slow
def test_summary_reports_storeys_stairs_and_timings_in_input_coordinates(processed) -> None:
    _, out_dir, _ = processed
    summary = json.loads((out_dir / "summary.json").read_text())
    storeys = [s for s in summary["storeys"] if not s["landing"]]
    offset_z, slab = SPEC.offset_m[2], SPEC.storey_height_m
    assert [round(s["floor_z"] - offset_z, 1) for s in storeys] == pytest.approx([0.0, slab], abs=0.06)
    assert any(s["landing"] for s in summary["storeys"])  # the U-turn platform
    assert summary["frame"]["rotation_deg"] == pytest.approx(SPEC.rotation_deg, abs=0.5)
    stairs = summary["stairs"]
    assert min(s["bottom_storey"] for s in stairs) == 0 and max(s["top_storey"] for s in stairs) == 1
    for stair in stairs:
        ring = np.array(stair["footprint"])
        assert ring.shape == (5, 2)
        assert np.all(np.abs(ring - np.array(SPEC.offset_m[:2])) < max(SPEC.footprint_m) * 1.5)
        assert 0.15 <= stair["riser_m"] <= 0.21 and stair["tread_m"] >= 0.185
    assert set(summary["timings_s"]) == set(pipeline.STAGES)
    # the leaf follows the measured surface density (app.octree.spacing) and the summary says which was used
    leaf = summary["frame"]["leaf_size_m"]
    assert summary["config"]["octree"]["leaf_size_m"] == leaf and 0.05 <= leaf <= 0.16
    density = summary["octree"]["surface_density_per_m2"]
    assert leaf == pytest.approx(max(0.05, (2.0 / density) ** 0.5), abs=0.011)


@pytest.mark.slow
def test_summary_reports_the_peak_memory_of_every_stage(processed) -> None:
    scan_path, out_dir, _ = processed
    memory = json.loads((out_dir / "summary.json").read_text())["memory"]
    peaks = memory["peak_rss_mb"]
    assert set(peaks) == set(pipeline.STAGES)
    assert all(0 < value <= memory["process_peak_rss_mb"] for value in peaks.values())
    assert memory["process_peak_rss_mb"] == max(peaks.values())
    assert memory["decoder_peak_rss_mb"] > 0  # the input is LAZ: its decoder child holds the records
    points = len(laspy.read(scan_path).points)
    total_mb = memory["process_peak_rss_mb"] + memory["decoder_peak_rss_mb"]
    assert memory["bytes_per_point"] == pytest.approx(total_mb * 2**20 / points, rel=1e-3)


@pytest.mark.slow
def test_graph_connects_the_storeys_through_the_stairs(processed) -> None:
    _, out_dir, result = processed
    graph = load_npz(out_dir / pipeline.GRAPH_FILE)
    assert len(graph.node_xyz) == len(result.graph.node_xyz) > 100
    assert set(np.unique(graph.node_storey).tolist()) >= {0, 1}
    assert np.any(graph.node_kind == NODE_STAIR)


@pytest.mark.slow
def test_evaluate_scores_the_run_against_the_truth(processed) -> None:
    scan_path, out_dir, _ = processed
    report = evaluate_dir(out_dir, scan_path.with_suffix(".truth.npz"))
    assert report.storeys_found == report.storeys_true == 2 and report.storeys_false == 0
    assert report.flights_detected == report.flights_true == 1
    for name in ("floor", "ceiling", "wall"):
        assert report.f1(name) >= 0.9, name
    completed = run_cli("evaluate", str(out_dir), "--truth", str(scan_path.with_suffix(".truth.npz")))
    assert completed.returncode == 0 and "stair flights: 1/1 detected" in completed.stdout


@pytest.mark.db
def test_process_into_the_database_stores_labels_storeys_stairs_and_graph(processed, clean_db) -> None:
    scan_path, _, _ = processed
    result = pipeline.process(scan_path, None, database_url=clean_db, name="synthetic two storeys")
    with psycopg.connect(clean_db) as connection:
        counts = dict(
            connection.execute(
                "SELECT class, count(*) FROM octonav.leaves WHERE building_id = %s AND occupied "
                "GROUP BY class",
                (result.building_id,),
            ).fetchall()
        )
        empty = connection.execute(
            "SELECT count(*) FROM octonav.leaves WHERE building_id = %s AND NOT occupied",
            (result.building_id,),
        ).fetchone()[0]
        storeys = connection.execute(
            "SELECT number, landing FROM octonav.storeys WHERE building_id = %s ORDER BY position",
            (result.building_id,),
        ).fetchall()
        stairs = connection.execute(
            "SELECT bottom_storey, top_storey FROM octonav.stairs WHERE building_id = %s",
            (result.building_id,),
        ).fetchall()
        nodes = connection.execute(
            "SELECT count(*) FROM octonav.graph_nodes WHERE building_id = %s", (result.building_id,)
        ).fetchone()[0]
        # the leaves inside a 1 m box on the storey-0 floor, found with the 3D box operator
        x0, y0 = result.octree.frame.origin[:2] + 2.0
        z0 = result.enrichment.storeys.storeys[0].floor_z_m
        boxed = connection.execute(
            "SELECT class FROM octonav.leaves WHERE building_id = %s AND occupied AND "
            "geom &&& ST_3DMakeBox(ST_MakePoint(%s, %s, %s), ST_MakePoint(%s, %s, %s))",
            (result.building_id, x0, y0, z0 - 0.05, x0 + 1, y0 + 1, z0 + 0.05),
        ).fetchall()
    expected = np.bincount(result.enrichment.leaf_class, minlength=256)
    assert counts == {code: int(expected[code]) for code in np.flatnonzero(expected)}
    assert empty == len(result.octree.empty)
    assert [tuple(s) for s in storeys if not s[1]] == [(0, False), (1, False)]
    # a U-turn is two flights: storey 0 -> landing (numbered 0, the storey below) and landing -> storey 1
    assert min(b for b, _ in stairs) == 0 and max(t for _, t in stairs) == 1
    assert len(stairs) == len(result.enrichment.stairs.flights)
    assert nodes == len(result.graph.node_xyz)
    assert boxed and sum(c == LeafClass.FLOOR for (c,) in boxed) / len(boxed) > 0.8


def test_cli_process_refuses_bad_input_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "notes.las"
    bad.write_text("this is not a point cloud\n")
    completed = run_cli("process", str(bad), "--out", str(tmp_path / "out"))
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and completed.stderr.startswith("octonav: error:")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_cli_process_refuses_a_bad_config_value(tmp_path: Path, processed) -> None:
    scan_path, _, _ = processed
    completed = run_cli("process", str(scan_path), "--out", str(tmp_path / "out"), "--leaf-size", "-1")
    assert completed.returncode == 2 and "leaf_size_m" in completed.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_cli_route_crosses_storeys_and_reports_unreachable_actors(processed) -> None:
    from app.demo import route_ends

    _, out_dir, result = processed
    start, goal = (",".join(f"{v:.3f}" for v in p) for p in route_ends(result))
    person = run_cli("route", str(out_dir), "--from", start, "--to", goal, "--profile", "person")
    assert person.returncode == 0, person.stderr
    feature = json.loads(person.stdout)
    coordinates = np.array(feature["geometry"]["coordinates"])
    assert feature["geometry"]["type"] == "LineString" and coordinates.shape[1] == 3
    assert feature["properties"]["uses_stairs"] and feature["properties"]["storeys"] == [0, 1]
    assert any("stairs up to storey 1" in step for step in feature["properties"]["steps"])
    # input coordinates: the route starts and ends at the requested points' storeys, near the offset
    assert coordinates[0, 2] == pytest.approx(SPEC.offset_m[2], abs=0.1)
    assert coordinates[-1, 2] == pytest.approx(SPEC.offset_m[2] + SPEC.storey_height_m, abs=0.1)
    wheelchair = run_cli("route", str(out_dir), "--from", start, "--to", goal, "--profile", "wheelchair")
    assert wheelchair.returncode == 3
    assert json.loads(wheelchair.stdout)["properties"]["reachable"] is False
    bad = run_cli("route", str(out_dir), "--from", "1,2", "--to", goal)
    assert bad.returncode == 2 and "--from" in bad.stderr
    unknown = run_cli("route", str(out_dir), "--from", start, "--to", goal, "--profile", "astronaut")
    assert unknown.returncode == 2 and "astronaut" in unknown.stderr


@pytest.mark.slow
def test_a_failing_stage_after_the_labels_leaves_no_output_and_no_decoder(
    processed, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scan_path, _, _ = processed
    children: list[int] = []
    open_cloud = las_io.open_point_cloud

    def recording_open(*args, **kwargs):
        context = open_cloud(*args, **kwargs)
        source = context.__enter__()
        children.append(source.decoder_pid)

        class Recorded:
            def __enter__(self):
                return source

            def __exit__(self, *exc_info):
                return context.__exit__(*exc_info)

        return Recorded()

    def failing_graph(*args, **kwargs):
        raise RuntimeError("graph stage failed")

    monkeypatch.setattr(las_io, "open_point_cloud", recording_open)
    monkeypatch.setattr(app.graph, "build_graph", failing_graph)
    out_dir = tmp_path / "out"
    with pytest.raises(RuntimeError, match="graph stage failed"):
        pipeline.process(scan_path, out_dir)
    # labelled.laz was being encoded in the background when the graph failed: no file, not even a temporary
    assert list(out_dir.iterdir()) == []
    with pytest.raises(ChildProcessError):
        os.waitpid(children[0], os.WNOHANG)


@settings(max_examples=examples(40), deadline=None)
@given(
    xyz=arrays(np.float64, st.tuples(st.integers(1, 40_000), st.just(3)),
               elements=st.floats(-1e5, 1e5, allow_nan=False)),
    rotation_rad=st.floats(-math.pi / 4, math.pi / 4),
)
def test_fast_local_transform_equals_the_plain_one_bit_for_bit(xyz: np.ndarray, rotation_rad: float) -> None:
    frame = pipeline.LocalFrame(origin=xyz.min(axis=0), rotation_rad=rotation_rad)
    np.testing.assert_array_equal(frame.to_local_columns(xyz), frame.to_local(xyz))


@pytest.mark.parametrize("min_points_per_leaf", [1, 3])
def test_octree_with_neighbours_equals_the_octree_and_its_neighbours(min_points_per_leaf: int) -> None:
    rng = np.random.default_rng(7)
    # clustered points so that leaves hold different counts and some are dropped at 3
    centres = rng.uniform(0.0, 4.0, (300, 3))
    xyz = centres[rng.integers(0, 300, 20_000)] + rng.normal(0.0, 0.04, (20_000, 3))
    cfg = OctreeConfig(leaf_size_m=0.05, min_points_per_leaf=min_points_per_leaf)
    octree, face = build_octree_and_neighbours(np.asfortranarray(xyz), cfg)
    reference = build_octree(xyz, cfg)
    for name in ("codes", "ijk", "counts", "sum_xyz", "sum_outer"):
        np.testing.assert_array_equal(getattr(octree.full, name), getattr(reference.full, name), name)
    np.testing.assert_array_equal(octree.point_leaf, reference.point_leaf)
    np.testing.assert_array_equal(octree.empty.codes, reference.empty.codes)
    np.testing.assert_array_equal(face, full_face_neighbours(reference.full.codes))
    assert bool((reference.point_leaf == -1).any()) is (min_points_per_leaf > 1)
