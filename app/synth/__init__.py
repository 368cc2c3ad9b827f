"""Synthetic multi-storey buildings with per-point ground truth, for tuning and evaluating octonav.

>>> from app.synth import SUITE, generate
>>> scan = generate(SUITE["simple"].replace(density_per_m2=20.0))
>>> scan.points.shape[1], scan.points.shape[0] == scan.truth_class.shape[0]
(3, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.constants import DIRECTIONS, LeafClass
from app.errors import InvalidConfig
from app.synth.geometry import EXTERIOR_WALL_M
from app.synth.model import BuildingModel, build_model
from app.synth.sampling import box_faces, floor_hole_mask, sample_faces
from app.synth.spec import SUITE, BuildingSpec
from app.synth.stairs import Flight, Run
from app.synth.trajectory import walking_trajectory
from app.synth.writer import write_scan

__all__ = ["DIRECTIONS", "SUITE", "BuildingModel", "BuildingSpec", "Flight", "Run", "SyntheticScan",
           "generate", "large_spec", "visible_area_m2", "write_scan"]


@dataclass(frozen=True)
class SyntheticScan:
    """A generated scan: world-frame points in random order, per-point truth and the true model.

    ``truth_class`` (n,) uint8 LeafClass code; ``truth_storey`` (n,) int16 storey of the walkable level
    the surface belongs to (stairs: the lower storey; -1 none); ``truth_flight`` (n,) int16 flight id or
    -1; ``truth_landing`` (n,) bool, True on landing surfaces. ``trajectory`` (m, 3) float64 world
    (empty when ``spec.write_trajectory`` is False).
    """

    spec: BuildingSpec
    points: np.ndarray
    truth_class: np.ndarray
    truth_storey: np.ndarray
    truth_flight: np.ndarray
    truth_landing: np.ndarray
    trajectory: np.ndarray
    model: BuildingModel


def generate(spec: BuildingSpec) -> SyntheticScan:
    """Build, scan and label the building described by ``spec`` (deterministic in ``spec.seed``).

    Raises
    ------
    InvalidConfig
        If the spec describes a building that cannot be laid out (footprint too small for its stairs).
    """
    model = build_model(spec)
    rng = np.random.default_rng([spec.seed, 1])  # a separate stream: layout changes do not reseed sampling
    faces = box_faces(model.boxes, model.floor_z, spec.scanner_height_m)
    local, face_index = sample_faces(faces, model.boxes, spec.density_per_m2, rng)
    cls = faces.cls[face_index]
    drop = floor_hole_mask(local, cls == LeafClass.FLOOR, spec.footprint_m, spec.floor_hole_fraction, rng)
    kept = np.flatnonzero(~drop)
    if spec.noise_m > 0:
        # single precision halves the cost of the largest random draw; sigma is far above its resolution
        local += spec.noise_m * rng.standard_normal(local.shape, dtype=np.float32)
    # stray points (dust, people, reflections) anywhere inside the shell belong to no surface; they get
    # the face index one past the last face, whose labels are "unclassified, no storey, no flight"
    n_stray = int(round(spec.outlier_fraction * len(kept)))
    inner_lo = np.array([EXTERIOR_WALL_M, EXTERIOR_WALL_M, model.floor_z[0]])
    inner_hi = np.array([spec.footprint_m[0] - EXTERIOR_WALL_M, spec.footprint_m[1] - EXTERIOR_WALL_M,
                         model.ceiling_z[-1]])
    local = np.concatenate([local, rng.uniform(inner_lo, inner_hi, (n_stray, 3))])
    face_index = np.concatenate([face_index, np.full(n_stray, len(faces.cls), np.int32)])
    kept = np.concatenate([kept, np.arange(len(local) - n_stray, len(local))])
    order = kept[rng.permutation(len(kept))]  # the pipeline must not rely on input order
    local, face_index = local[order], face_index[order]
    labels = [np.append(faces.cls, np.uint8(LeafClass.UNCLASSIFIED)), np.append(faces.storey, np.int16(-1)),
              np.append(faces.flight, np.int16(-1)), np.append(faces.landing, False)]
    trajectory = model.to_world(walking_trajectory(model)) if spec.write_trajectory else np.empty((0, 3))
    cls, storey, flight, landing = (values[face_index] for values in labels)
    return SyntheticScan(spec, model.to_world(local), cls, storey, flight, landing, trajectory, model)


def visible_area_m2(spec: BuildingSpec) -> float:
    """Surface area a scan of ``spec`` samples (after visibility and floor holes), estimated at 4 pts/m2."""
    probe = spec.replace(density_per_m2=4.0, write_trajectory=False, noise_m=0.0)
    return len(generate(probe).points) / probe.density_per_m2


def large_spec(target_points: int = 5_000_000, *, storeys: int = 3, seed: int = 0) -> BuildingSpec:
    """A benchmark building whose sampling density gives about ``target_points`` points (within ~2 %).

    Raises
    ------
    InvalidConfig
        If ``target_points`` is below 1000.
    """
    if target_points < 1000:
        raise InvalidConfig("large_spec: target_points must be at least 1000")
    directions = ("+x", "-y", "-x")[: storeys - 1]
    spec = BuildingSpec(storeys=storeys, stair_directions=directions, furniture_density=0.8, noise_m=0.01,
                        seed=seed)
    return spec.replace(density_per_m2=target_points / visible_area_m2(spec))
