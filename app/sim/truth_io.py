"""Files of a simulated scan: ``OUT.laz`` (points only), ``OUT.traj.las`` and ``OUT.truth.npz`` (all truth).

The truth file keeps the keys :mod:`app.evaluate` reads from a synthetic building (per point ``class``,
``storey``, ``flight``, ``landing``; per storey ``storey_floor_z``, ``storey_ceiling_z``) and adds what a
reference planner needs to rebuild the scene: the labelled mesh (:func:`~app.sim.scene.scene_arrays`) and
its storey, flight and door tables as plain arrays (no pickles). Per point also ``partial``,
``mixed_pixel`` and ``face`` (the face hit, -1 a ghost); per storey ``storey_partial``, ``storey_name``,
``storey_footprint_xy``; per flight ``flight_*`` (every :class:`~app.sim.scene.FlightTruth` field,
polygons NaN-padded to (k, m, 2)); per door ``door_*``; the scene's ``family``, ``name``,
``metadata_json``; the scan's ``density_per_m2`` and ``seen_area_m2``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from app.errors import InvalidPointCloud, NotFound
from app.sim.scene import DoorTruth, FlightTruth, Scene, StoreyTruth, scene_arrays, scene_from_arrays

# one LAS writer for every synthetic source: 1 mm scale, offsets at the floored minimum, format 6
from app.synth.writer import _write_las, scan_paths

if TYPE_CHECKING:
    from app.sim.scanner import SimulatedScan
    from app.sim.trajectory import Trajectory


@dataclass(frozen=True)
class SimulatedTruth:
    """The truth of a simulated scan as read back: per point (n,) arrays aligned with ``OUT.laz`` and the
    scene (mesh and tables) it was scanned from.

    ``truth_class`` uint8 LAS codes, ``storey`` / ``flight`` int16 (-1 none), ``landing`` / ``partial`` /
    ``mixed_pixel`` bool, ``face`` int64 the scene face each point came from (-1 a ghost).
    """

    truth_class: np.ndarray
    storey: np.ndarray
    flight: np.ndarray
    landing: np.ndarray
    partial: np.ndarray
    mixed_pixel: np.ndarray
    face: np.ndarray
    scene: Scene
    density_per_m2: float
    seen_area_m2: float


def _padded_polygons(polygons: list[np.ndarray | None]) -> np.ndarray:
    """(k, m, 2) float64 polygons padded with NaN rows (a missing polygon is all NaN)."""
    width = max([len(p) for p in polygons if p is not None] + [0])
    out = np.full((len(polygons), width, 2), np.nan)
    for i, p in enumerate(polygons):
        if p is not None:
            out[i, : len(p)] = p
    return out


def _unpadded(polygons: np.ndarray, i: int) -> np.ndarray:
    ring = polygons[i]
    return ring[~np.isnan(ring).any(axis=1)]


def truth_arrays(scan: SimulatedScan, scene: Scene) -> dict[str, np.ndarray]:
    """Every truth array of a simulated scan, keyed as in ``OUT.truth.npz`` (see the module docstring)."""
    storeys, flights, doors = scene.storeys, scene.flights, scene.doors
    return {
        "class": scan.truth_class, "storey": scan.truth_storey, "flight": scan.truth_flight,
        "landing": scan.truth_landing, "partial": scan.truth_partial, "mixed_pixel": scan.mixed_pixel,
        "face": scan.face,
        "storey_floor_z": np.array([s.floor_z_m for s in storeys], np.float64),
        "storey_ceiling_z": np.array([s.ceiling_z_m for s in storeys], np.float64),
        "storey_partial": np.array([s.partial for s in storeys], bool),
        "storey_name": np.array([s.name for s in storeys], str),
        "storey_footprint_xy": _padded_polygons([s.footprint_xy for s in storeys]),
        "flight_type": np.array([f.stair_type for f in flights], str),
        "flight_bottom_storey": np.array([f.bottom_storey for f in flights], np.int16),
        "flight_top_storey": np.array([f.top_storey for f in flights], np.int16),
        "flight_n_risers": np.array([f.n_risers for f in flights], np.int16),
        "flight_riser_m": np.array([f.riser_m for f in flights], np.float64),
        "flight_going_m": np.array([f.going_m for f in flights], np.float64),
        "flight_width_m": np.array([f.width_m for f in flights], np.float64),
        "flight_z_bottom": np.array([f.z_bottom_m for f in flights], np.float64),
        "flight_z_top": np.array([f.z_top_m for f in flights], np.float64),
        "flight_turn_deg": np.array([f.turn_deg for f in flights], np.float64),
        "flight_open_risers": np.array([f.open_risers for f in flights], bool),
        "flight_footprint_xy": _padded_polygons([f.footprint_xy for f in flights]),
        "flight_bottom_xyz": np.array([f.bottom_xyz for f in flights], np.float64).reshape(-1, 3),
        "flight_top_xyz": np.array([f.top_xyz for f in flights], np.float64).reshape(-1, 3),
        "door_centre_xyz": np.array([d.centre_xyz for d in doors], np.float64).reshape(-1, 3),
        "door_normal_xy": np.array([d.normal_xy for d in doors], np.float64).reshape(-1, 2),
        "door_width_m": np.array([d.width_m for d in doors], np.float64),
        "door_height_m": np.array([d.height_m for d in doors], np.float64),
        "door_leaf": np.array([d.leaf for d in doors], str),
        "door_storey": np.array([d.storey for d in doors], np.int16),
        **scene_arrays(scene),
        "family": np.array(scene.family), "name": np.array(scene.name),
        "metadata_json": np.array(json.dumps(scene.metadata, default=str)),
        "density_per_m2": np.array(scan.density_per_m2), "seen_area_m2": np.array(scan.seen_area_m2),
    }


def write_simulated(scan: SimulatedScan, scene: Scene, trajectory: Trajectory, out_path: Path) -> list[Path]:
    """Write ``OUT.laz`` (or ``.las``), ``OUT.traj.las`` and ``OUT.truth.npz`` and return their paths.

    The point file is LAS 1.4 point format 6 with coordinates and gps_time only (scale 1 mm, offsets at the
    floored minimum, classification left 0 so no truth leaks into the input); the trajectory file holds
    the scanner head positions with their gps_time; the truth file is aligned with the point order.

    Raises
    ------
    InvalidConfig
        If ``out_path`` does not end in ``.laz`` or ``.las``.
    """
    out_path = Path(out_path)
    truth_path, traj_path = scan_paths(out_path, "simulated")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    _write_las(scan.xyz, out_path, scan.gps_time)
    _write_las(np.asarray(trajectory.positions, np.float64), traj_path,
               np.asarray(trajectory.time_s, np.float64))
    np.savez_compressed(truth_path, allow_pickle=False, **truth_arrays(scan, scene))
    return [out_path, traj_path, truth_path]


def _tables(npz: dict[str, np.ndarray]) -> tuple[tuple[StoreyTruth, ...], tuple[FlightTruth, ...],
                                                  tuple[DoorTruth, ...]]:
    storey_rings = npz["storey_footprint_xy"]
    storeys = tuple(
        StoreyTruth(index=i, floor_z_m=float(npz["storey_floor_z"][i]),
                    ceiling_z_m=float(npz["storey_ceiling_z"][i]), partial=bool(npz["storey_partial"][i]),
                    name=str(npz["storey_name"][i]),
                    footprint_xy=(_unpadded(storey_rings, i) if storey_rings.shape[1]
                                  and not np.isnan(storey_rings[i]).all() else None))
        for i in range(len(npz["storey_floor_z"])))
    flight_rings = npz["flight_footprint_xy"]
    flights = tuple(
        FlightTruth(index=i, stair_type=str(npz["flight_type"][i]),
                    bottom_storey=int(npz["flight_bottom_storey"][i]),
                    top_storey=int(npz["flight_top_storey"][i]),
                    n_risers=int(npz["flight_n_risers"][i]), riser_m=float(npz["flight_riser_m"][i]),
                    going_m=float(npz["flight_going_m"][i]), width_m=float(npz["flight_width_m"][i]),
                    z_bottom_m=float(npz["flight_z_bottom"][i]), z_top_m=float(npz["flight_z_top"][i]),
                    turn_deg=float(npz["flight_turn_deg"][i]), open_risers=bool(npz["flight_open_risers"][i]),
                    footprint_xy=_unpadded(flight_rings, i), bottom_xyz=npz["flight_bottom_xyz"][i],
                    top_xyz=npz["flight_top_xyz"][i])
        for i in range(len(npz["flight_type"])))
    doors = tuple(
        DoorTruth(centre_xyz=npz["door_centre_xyz"][i], normal_xy=npz["door_normal_xy"][i],
                  width_m=float(npz["door_width_m"][i]), height_m=float(npz["door_height_m"][i]),
                  leaf=str(npz["door_leaf"][i]), storey=int(npz["door_storey"][i]))
        for i in range(len(npz["door_width_m"])))
    return storeys, flights, doors


def read_simulated_truth(path: Path) -> SimulatedTruth:
    """Read ``OUT.truth.npz`` written by :func:`write_simulated`, scene and tables rebuilt.

    Raises
    ------
    NotFound
        If the file does not exist.
    InvalidPointCloud
        If it is not the truth file of a simulated scan.
    """
    path = Path(path)
    if not path.is_file():
        raise NotFound(f"{path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            npz = {key: data[key] for key in data.files}
        storeys, flights, doors = _tables(npz)
        scene = scene_from_arrays(npz, storeys=storeys, flights=flights, doors=doors, name=str(npz["name"]),
                                  family=str(npz["family"]), metadata=json.loads(str(npz["metadata_json"])))
        return SimulatedTruth(
            truth_class=npz["class"], storey=npz["storey"], flight=npz["flight"], landing=npz["landing"],
            partial=npz["partial"], mixed_pixel=npz["mixed_pixel"], face=npz["face"], scene=scene,
            density_per_m2=float(npz["density_per_m2"]), seen_area_m2=float(npz["seen_area_m2"]))
    except (OSError, ValueError, KeyError) as error:
        raise InvalidPointCloud(f"{path} is not the truth file of a simulated scan: {error}") from error
