"""Write a synthetic scan: ``OUT.laz`` (points only), ``OUT.truth.npz`` (all truth), ``OUT.traj.las``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

import laspy
import numpy as np

from app.errors import InvalidConfig
from app.synth.geometry import KIND_NAMES

if TYPE_CHECKING:
    from app.synth import SyntheticScan

LAS_SCALE_M = 0.001
WALKING_SPEED_M_S = 1.2


def scan_paths(out_path: Path, what: str) -> tuple[Path, Path]:
    """``OUT.truth.npz`` and ``OUT.traj.las`` beside a scan ``out_path`` that must end in ``.laz``/``.las``.

    Raises
    ------
    InvalidConfig
        If ``out_path`` does not end in ``.laz`` or ``.las`` (``what`` names the scan in the message).
    """
    if Path(out_path).suffix.lower() not in (".laz", ".las"):
        raise InvalidConfig(f"{what} output {out_path} must end in .laz or .las")
    return sibling_paths(Path(out_path))


def sibling_paths(out_path: Path) -> tuple[Path, Path]:
    """``OUT.truth.npz`` and ``OUT.traj.las`` beside ``OUT.laz`` / ``OUT.las``."""
    stem = out_path.with_suffix("")
    return stem.with_name(stem.name + ".truth.npz"), stem.with_name(stem.name + ".traj.las")


def _write_las(xyz: np.ndarray, path: Path, gps_time: np.ndarray | None = None) -> None:
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.full(3, LAS_SCALE_M)
    # offsets at the floored minimum keep every scaled coordinate far inside int32, also for RD-like values
    header.offsets = np.floor(xyz.min(axis=0)) if len(xyz) else np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if gps_time is not None:
        las.gps_time = gps_time
    las.write(path)


def truth_arrays(scan: SyntheticScan) -> dict[str, np.ndarray]:
    """Everything the evaluation and a reference path-finder need, as plain arrays (z in world metres)."""
    model, spec = scan.model, scan.spec
    z_off = spec.offset_m[2]
    flights = model.flights
    corners = np.zeros((len(flights), 4, 2))
    for i, f in enumerate(flights):
        x0, y0, x1, y1 = f.footprint
        ring = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        corners[i] = model.to_world(ring)[:, :2]
    return {
        "class": scan.truth_class, "storey": scan.truth_storey, "flight": scan.truth_flight,
        "landing": scan.truth_landing,
        "storey_floor_z": model.floor_z + z_off, "storey_ceiling_z": model.ceiling_z + z_off,
        "flight_storey": np.array([f.storey for f in flights], np.int16),
        "flight_direction": np.array([f.direction for f in flights], "U2"),
        "flight_landing": np.array([f.landing for f in flights], bool),
        "flight_open_risers": np.array([f.open_risers for f in flights], bool),
        "flight_riser_m": np.array([f.riser_m for f in flights]),
        "flight_tread_m": np.array([f.tread_m for f in flights]),
        "flight_n_risers": np.array([f.n_risers for f in flights], np.int16),
        "flight_width_m": np.array([f.width_m for f in flights]),
        "flight_z_bottom": np.array([f.z_bottom for f in flights]) + z_off,
        "flight_z_top": np.array([f.z_top for f in flights]) + z_off,
        "flight_landing_z": np.array([np.nan if f.landing_z is None else f.landing_z
                                      for f in flights]) + z_off,
        "flight_footprint_local": np.array([f.footprint for f in flights]).reshape(-1, 4),
        "flight_footprint_world": corners,
        "box_lo_local": model.boxes.lo, "box_hi_local": model.boxes.hi, "box_kind": model.boxes.kind,
        "box_kind_names": np.array(KIND_NAMES),
        "box_storey": model.boxes.storey, "box_flight": model.boxes.flight,
        "rotation_deg": np.array(spec.rotation_deg), "offset_m": np.array(spec.offset_m, float),
        "footprint_m": np.array(spec.footprint_m, float),
        "spec_json": np.array(json.dumps(dataclasses.asdict(spec))),
    }


def write_scan(scan: SyntheticScan, out_path: Path) -> list[Path]:
    """Write the scan beside ``out_path`` and return the paths written.

    ``OUT.laz`` (or uncompressed ``OUT.las``) holds LAS 1.4 point format 6 with coordinates only (scale
    1 mm; classification left 0 so no truth leaks into the input); ``OUT.truth.npz`` the truth arrays
    (see :func:`truth_arrays`), aligned with the LAS point order; ``OUT.traj.las`` the trajectory with
    gps_time at walking speed, when the spec asks for it.

    Raises
    ------
    InvalidConfig
        If ``out_path`` does not end in ``.laz`` or ``.las``.
    """
    out_path = Path(out_path)
    truth_path, traj_path = scan_paths(out_path, "synthetic")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    _write_las(scan.points, out_path)
    np.savez_compressed(truth_path, allow_pickle=False, **truth_arrays(scan))
    written = [out_path, truth_path]
    if scan.spec.write_trajectory and len(scan.trajectory):
        step = np.linalg.norm(np.diff(scan.trajectory, axis=0), axis=1)
        _write_las(scan.trajectory, traj_path, np.concatenate([[0.0], np.cumsum(step)]) / WALKING_SPEED_M_S)
        written.append(traj_path)
    return written
