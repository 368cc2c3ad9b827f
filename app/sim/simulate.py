"""Simulate a scan of a scene and write it: a walk through the building, the scanner, the three files."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from app.errors import InvalidConfig
from app.sim.scanner import DEFAULT_SCANNER, ScannerConfig, scan_scene
from app.sim.scene import Scene
from app.sim.truth_io import write_simulated
from app.synth.writer import scan_paths

if TYPE_CHECKING:
    from app.sim.walkgrid import WalkGrid


@dataclass(frozen=True)
class SimulationResult:
    """Files written (``OUT.laz``, ``OUT.traj.las``, ``OUT.truth.npz``), points, mean density, wall time."""

    paths: tuple[Path, ...]
    n_points: int
    density_per_m2: float
    seconds: float


def check_request(out_path: Path, points: int | None, density_per_m2: float | None, seed: int) -> None:
    """Raise :class:`InvalidConfig` unless the request can be simulated (checked before any work).

    ``out_path`` must name a ``.laz`` or ``.las`` file, the budget be at most one positive number and the
    seed not negative.
    """
    scan_paths(out_path, "simulated")
    if points is not None and density_per_m2 is not None:
        raise InvalidConfig("give either a point count or a density, not both")
    if points is not None and points <= 0:
        raise InvalidConfig(f"the point count must be positive, got {points}")
    if density_per_m2 is not None and not (np.isfinite(density_per_m2) and density_per_m2 > 0):
        raise InvalidConfig(f"the density must be a positive number of points per m², got {density_per_m2}")
    if seed < 0:
        raise InvalidConfig(f"the seed must not be negative, got {seed}")


def simulate_scene(scene: Scene, out_path: Path, *, points: int | None = None,
                   density_per_m2: float | None = None, seed: int = 0,
                   max_points: int | None = None, config: ScannerConfig = DEFAULT_SCANNER,
                   grid: WalkGrid | None = None) -> SimulationResult:
    """Walk through ``scene``, scan it and write the scan with its truth beside ``out_path``.

    One seed drives the walk and the scanner, so the same scene and seed give the same files. The point
    budget is ``points`` exactly or ``density_per_m2`` over the surfaces seen (see
    :func:`~app.sim.scanner.scan_scene`), a density's count capped at ``max_points``. ``grid`` is the
    scene's walk grid when the caller has built it already (the benchmark plans its reference routes on
    the same one).

    Raises
    ------
    InvalidConfig
        A bad budget, an output path not ending in ``.laz``/``.las``, or a scene the walker cannot walk.
    """
    from app.sim.trajectory import walking_trajectory

    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    check_request(out_path, points, density_per_m2, seed)
    out_path = Path(out_path)
    trajectory = walking_trajectory(scene, rng=rng, grid=grid, head_height_m=config.head_height_m)
    scan = scan_scene(scene, trajectory, rng=rng, points=points, density_per_m2=density_per_m2,
                      max_points=max_points, config=config)
    paths = write_simulated(scan, scene, trajectory, out_path)
    return SimulationResult(tuple(paths), len(scan), scan.density_per_m2, time.perf_counter() - start)
