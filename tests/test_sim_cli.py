"""``octonav simulate`` and ``octonav synth --random``: files, truth against the model, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import laspy
import numpy as np
import pytest

pytest.importorskip("ifcopenshell")
pytest.importorskip("trimesh")

from typer.testing import CliRunner  # noqa: E402

from app.cli import app  # noqa: E402
from app.sim.scene import CEILING, FLOOR, OBSTACLE, STAIR, UNCLASSIFIED, WALL  # noqa: E402
from app.sim.truth_io import read_simulated_truth  # noqa: E402

FZK = Path(__file__).parent / "data" / "ifc" / "AC20-FZK-Haus.ifc"


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True,
                          timeout=300, check=False)


@pytest.fixture(scope="module")
def fzk_scan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fzk") / "fzk.laz"
    done = run_cli("simulate", str(FZK), str(out), "--points", "100000", "--seed", "1")
    assert done.returncode == 0, done.stderr
    siblings = [out.with_suffix(".traj.las"), out.with_suffix(".truth.npz")]
    assert done.stdout.split() == [str(p) for p in (out, *siblings)]
    return out


def test_simulate_writes_points_trajectory_and_truth(fzk_scan: Path) -> None:
    las = laspy.read(fzk_scan)
    assert len(las.points) == 100_000 and las.header.point_format.id == 6
    assert not np.any(las.classification)
    traj = laspy.read(fzk_scan.with_suffix(".traj.las"))
    assert len(traj.points) > 10 and np.all(np.diff(traj.gps_time) > 0)
    with np.load(fzk_scan.with_suffix(".truth.npz"), allow_pickle=False) as npz:
        assert len(npz["class"]) == 100_000
        np.testing.assert_allclose(npz["storey_floor_z"], [0.0, 2.7])
        assert str(npz["family"]) == "ifc" and list(npz["flight_type"]) == ["spiral"]


def test_simulated_truth_matches_the_model(fzk_scan: Path) -> None:
    import trimesh

    truth = read_simulated_truth(fzk_scan.with_suffix(".truth.npz"))
    las = laspy.read(fzk_scan)
    xyz = np.c_[las.x, las.y, las.z]
    assert {FLOOR, CEILING, WALL, STAIR, OBSTACLE} <= set(np.unique(truth.truth_class).tolist())
    assert np.all(truth.storey[truth.truth_class == UNCLASSIFIED] == -1)
    scene = truth.scene
    rng = np.random.default_rng(0)
    for cls in (FLOOR, CEILING, WALL, STAIR, OBSTACLE):
        mesh = trimesh.Trimesh(scene.vertices, scene.faces[scene.face_class == cls], process=False)
        mine = np.flatnonzero((truth.truth_class == cls) & ~truth.mixed_pixel)
        sample = rng.choice(mine, size=min(1500, len(mine)), replace=False)
        _, distance, _ = trimesh.proximity.closest_point(mesh, xyz[sample])
        # range noise is at most a few centimetres at the scanner's 25 m range; 1 mm LAS rounding on top
        assert np.quantile(distance, 0.999) < 0.12, cls


def test_synth_random_writes_a_scan(tmp_path: Path) -> None:
    out = tmp_path / "random.laz"
    done = run_cli("synth", str(out), "--random", "8", "--family", "corridor", "--points", "20000")
    assert done.returncode == 0, done.stderr
    truth = read_simulated_truth(out.with_suffix(".truth.npz"))
    assert len(truth.truth_class) == 20_000 and truth.scene.family == "corridor"
    assert len(laspy.read(out).points) == 20_000


@pytest.mark.parametrize("args", [
    ("simulate", "{tmp}/missing.ifc", "{tmp}/out.laz"),
    ("simulate", "{tmp}/not_ifc.ifc", "{tmp}/out.laz"),
    ("simulate", str(FZK), "{tmp}/out.laz", "--points", "0"),
    ("simulate", str(FZK), "{tmp}/out.txt"),
    ("simulate", str(FZK), "{tmp}/out.laz", "--seed", "-1"),
    ("synth", "{tmp}/out.laz", "--random", "1", "--family", "castle"),
    ("synth", "{tmp}/out.laz", "--random", "1", "--density", "-5"),
    ("synth", "{tmp}/out.laz", "--random", "1", "--storeys", "2"),
    ("synth", "{tmp}/out.laz", "--family", "corridor"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path: Path, args: tuple[str, ...]) -> None:
    (tmp_path / "not_ifc.ifc").write_text("ISO-10303-21? no, just text\n")
    before = set(tmp_path.iterdir())
    done = CliRunner().invoke(app, [a.format(tmp=tmp_path) for a in args])
    assert done.exit_code == 2, (done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("octonav: error: ")
    assert set(tmp_path.iterdir()) == before


def test_missing_sim_extra_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "embreex" else real_find_spec(name, *a))
    done = CliRunner().invoke(app, ["simulate", str(FZK), str(tmp_path / "out.laz")])
    assert done.exit_code == 2
    assert "[sim] extra" in done.stderr and "embreex" in done.stderr
    assert not any(tmp_path.iterdir())
