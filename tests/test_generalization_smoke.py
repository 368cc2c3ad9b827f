"""Six small cases of ``bench/generalization.py`` (random plans, an IFC scan, a real capture), end to end.

The bench itself judges octonav; this test judges the bench: every case runs, is scored against its own
truth, and the reference planner finds the routes a person must be able to walk on the true mesh.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCORED = ("floor", "ceiling", "wall", "stair", "obstacle")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("generalization")
    run = subprocess.run([sys.executable, str(ROOT / "bench" / "generalization.py"), "--smoke", "--jobs", "2",
                          "--out", str(out)], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    result = json.loads((out / "generalization-smoke.json").read_text())
    result["markdown"] = (out / "generalization-smoke.md").read_text()
    return result


@pytest.mark.slow
def test_every_smoke_case_runs_and_is_scored(smoke: dict) -> None:
    cases = smoke["cases"]
    assert len(cases) == 6
    assert not [c for c in cases if "error" in c]
    assert {c["kind"] for c in cases} == {"random", "ifc", "real"}
    for case in cases:
        if case["kind"] == "real":
            assert case["capture"]["storeys_expected"] == 1
            continue
        assert 0.0 <= case["macro_f1"] <= 1.0
        assert set(case["classes"]) >= set(SCORED)
        assert case["storeys"]["true"] >= 1 and case["points"] > 10_000
        assert case["density_per_m2"] > 0


@pytest.mark.slow
def test_reference_routes_exist_for_a_person(smoke: dict) -> None:
    routes = [r for c in smoke["cases"] if c["kind"] == "random" for r in c["routes"]]
    person = [r for r in routes if r["profile"] == "person"]
    # most pairs are drawn where a person can walk between them (a shut door may close a room off)
    assert sum(r["reference_reachable"] for r in person) >= 0.5 * len(person) > 0
    assert all(r["reference_length_m"] > 0 for r in person if r["reference_reachable"])
    # octonav's answer is recorded for every pair, routed or not, with its reason when not
    assert all(r["reachable"] or r["reason"] for r in routes)


@pytest.mark.slow
def test_tables_group_by_family_density_and_stair_type(smoke: dict) -> None:
    summary = smoke["summary"]
    families = {c["family"] for c in smoke["cases"] if c["kind"] == "random"}
    assert set(summary["by_family"]) == families
    assert sum(g["buildings"] for g in summary["by_density_band"].values()) == 4
    assert "all random plans" in smoke["markdown"] and "laser_room_pcl1" in smoke["markdown"]
    for stair_type, group in summary["by_stair_type"].items():
        assert group["flights"] >= 1, stair_type
