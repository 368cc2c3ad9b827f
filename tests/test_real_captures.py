"""Real captures octonav did not make (``tests/data/real``, see its NOTICE.md) against hand annotations.

The laser room must give one storey at the annotated heights and its walls as wall; the iPad captures,
aimed at the ceiling with almost no floor, their ceilings as ceiling and a plain statement that no walkable
floor was found; at least 80 % of the annotated points must carry their class.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import laspy
import numpy as np
import pytest

from app.outputs.summary import NO_FLOOR_WARNING
from app.sim.annotations import CaptureScore, score_capture

DATA = Path(__file__).parent / "data" / "real"
ANNOTATIONS = json.loads((DATA / "annotations.json").read_text())
IPADS = ("ipad_room_430", "ipad_room_560", "ipad_room_808")
#: share of an annotated wall's (or ceiling's) points that must carry its class
MIN_CLASS_FRACTION = 0.80


def _process(name: str, out_dir: Path) -> tuple[subprocess.CompletedProcess[str], CaptureScore]:
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", "process", str(DATA / f"{name}.laz"), "--out", str(out_dir)],
        capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    labelled = laspy.read(out_dir / "labelled.laz")
    xyz = np.c_[labelled.x, labelled.y, labelled.z]
    summary = json.loads((out_dir / "summary.json").read_text())
    return run, score_capture(xyz, np.asarray(labelled.classification), summary, ANNOTATIONS[name])


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[subprocess.CompletedProcess[str],
                                                                               CaptureScore]]:
    root = tmp_path_factory.mktemp("real")
    return {name: _process(name, root / name) for name in ("laser_room_pcl1", *IPADS)}


def test_laser_room_is_one_storey_at_the_annotated_heights(processed) -> None:
    _, score = processed["laser_room_pcl1"]
    assert score.storeys_found == 1
    assert score.heights_right
    assert score.warnings == ()


def test_laser_room_walls_are_wall(processed) -> None:
    _, score = processed["laser_room_pcl1"]
    assert min(score.wall_fraction.values()) >= MIN_CLASS_FRACTION, score.wall_fraction


@pytest.mark.parametrize("name", IPADS)
def test_ceiling_only_capture_says_no_walkable_floor(processed, name: str) -> None:
    run, score = processed[name]
    assert score.storeys_found == 0
    assert score.warnings == (NO_FLOOR_WARNING,)
    warning_lines = [line for line in run.stderr.splitlines() if line.startswith("warning:")]
    assert len(warning_lines) == 1 and "no walkable floor was found" in warning_lines[0]


@pytest.mark.parametrize("name", IPADS)
def test_ceiling_only_capture_labels_its_ceiling(processed, name: str) -> None:
    _, score = processed[name]
    assert score.ceiling_fraction is not None and score.ceiling_fraction >= MIN_CLASS_FRACTION


def test_route_on_a_ceiling_only_capture_says_why_also_with_a_closure(processed, tmp_path: Path) -> None:
    out = tmp_path / "ipad"
    _process("ipad_room_430", out)
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", "route", str(out), "--from", "1,1,2", "--to", "3,3,2",
         "--avoid", "5,5,2,6,6,3"],
        capture_output=True, text=True, timeout=120,
    )
    assert run.returncode == 3, run.stderr
    feature = json.loads(run.stdout)
    assert feature["properties"]["reachable"] is False
    assert "no walkable space" in feature["properties"]["reason"]
    assert feature["properties"]["warnings"] == [NO_FLOOR_WARNING]
