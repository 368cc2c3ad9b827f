"""A hand-held rotating lidar walking through a :class:`~app.sim.scene.Scene`: the one scan simulator.

The head spins a fan of beams about an axis close to the walking direction (a spinning-mirror scanner
carried by a walker), so the sides, the ceiling and the floor get the densest coverage and the operator's
body hides a cone down and behind. Every point is a first hit of a ray, so occlusion and the fall of
density with range (1/r²) come from the geometry. On top of that the sensor model adds what a real file
shows: range noise growing with range and with the incidence angle, dropped returns at grazing angles,
mixed pixels where a beam straddles an edge, rays passing through glass, and a few ghost points of people
walking along the same route.

Every point keeps the truth of the face it came from (class, storey, flight, partial, landing); ghosts are
unclassified with no storey. The point order is shuffled, as a real file is not sorted by truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.errors import InvalidConfig
from app.sim.raycast import RayCaster
from app.sim.scene import UNCLASSIFIED, Scene

if TYPE_CHECKING:
    from app.sim.trajectory import Trajectory


@dataclass(frozen=True)
class ScannerConfig:
    """Sensor model of the simulated hand-held scanner (all lengths in metres, angles in degrees)."""

    min_range_m: float = 0.5
    """Closest return kept [m, >0]: the scanner is blind inside its housing and the operator's hands."""
    max_range_m: float = 25.0
    """Farthest return kept [m, > min_range_m]: hand-held SLAM scanners are rated for 15-30 m indoors."""
    beams_per_turn: int = 1000
    """Beams in one full turn of the mirror [>= 16]; sets the angle between neighbouring beams (0.36°)."""
    beams_per_line: int = 8
    """Consecutive beams cast from one head pose [>= 2]: a short arc of the fan, its beams are neighbours
    (mixed pixels are decided between them)."""
    axis_spread_deg: float = 45.0
    """Spin axis azimuth drawn within ± this of the walking direction [0-90]: a hand sways and turns, the
    fan still mostly sweeps the sides, the ceiling and the floor."""
    axis_free_fraction: float = 0.5
    """Fraction [0-1] of arcs whose spin axis points anywhere around: the operator sweeps the head about,
    so what lies ahead and behind is scanned too."""
    axis_tilt_deg: float = 60.0
    """Spin axis elevation drawn within ± this [0-90]; spreads the fan's poles off zenith and nadir.

    With the defaults the sides get about 1.4 times the beams of a uniform sphere, zenith 1.1, what lies
    straight ahead 0.5 (it is scanned from the side later in the walk)."""
    body_cone_deg: float = 35.0
    """Half-angle of the cone, down and behind the head, that the operator's body blocks [0-90]."""
    noise_base_m: float = 0.003
    """Range noise sigma at zero range [m, >= 0] (a + b·r, along the beam)."""
    noise_per_m: float = 0.001
    """Range noise sigma growth per metre of range [m/m, >= 0]."""
    incidence_noise_cap: float = 5.0
    """Upper bound of the 1/cos(incidence) growth of the range noise [>= 1]; a footprint stretched at a
    grazing angle spreads the range, but the grazing returns beyond that are dropped anyway."""
    grazing_drop_start_deg: float = 70.0
    """Incidence angle [deg, 0-90] from which returns start to drop; the drop probability grows linearly
    to 1 at 90° (too little light comes back from a grazing beam)."""
    mixed_pixel_jump_m: float = 0.3
    """Range jump between neighbouring beams [m, > 0] that marks a beam straddling an edge."""
    mixed_pixel_probability: float = 0.3
    """Chance [0-1] that a beam straddling an edge returns a mixed range between the two surfaces."""
    ghost_people: int = 3
    """People walking the scanner's route ahead of or behind it [>= 0]; their points are unclassified."""
    ghost_lag_s: tuple[float, float] = (4.0, 12.0)
    """Time lag [s] range of a ghost person behind (or, with a random sign, ahead of) the scanner."""
    ghost_radius_m: float = 0.25
    """Radius [m] of the vertical cylinder standing for a person."""
    ghost_height_m: float = 1.75
    """Height [m] of a person, from the floor under the scanner's head."""
    head_height_m: float = 1.6
    """Height [m] of the scanner head above the floor walked on (where a ghost person stands)."""
    default_density_per_m2: float = 500.0
    """Target mean density [points/m²] over the seen surfaces when neither points nor density is given."""
    area_samples: int = 12000
    """Surface samples of the seen-area estimate [>= 100]; the standard error of the seen fraction is
    below 0.5 % at 12 000."""
    pilot_pose_spacing_m: float = 1.0
    """Spacing [m] of the trajectory poses the seen-area estimate looks from."""
    pilot_max_poses: int = 200
    """Most poses [>= 1] the seen-area estimate looks from (bounds its cost on long walks)."""
    batch_rays: int = 1_000_000
    """Rays per Embree call [>= 1000]: bounds the memory of one batch."""
    max_transmissions: int = 4
    """Glass faces a ray may pass through before it stops [>= 0]."""

    def __post_init__(self) -> None:
        checks = {
            "min_range_m > 0": self.min_range_m > 0,
            "max_range_m > min_range_m": self.max_range_m > self.min_range_m,
            "beams_per_turn >= 16": self.beams_per_turn >= 16,
            "beams_per_line >= 2": self.beams_per_line >= 2,
            "noise_base_m, noise_per_m >= 0": self.noise_base_m >= 0 and self.noise_per_m >= 0,
            "incidence_noise_cap >= 1": self.incidence_noise_cap >= 1,
            "0 <= grazing_drop_start_deg < 90": 0 <= self.grazing_drop_start_deg < 90,
            "0 <= mixed_pixel_probability <= 1": 0 <= self.mixed_pixel_probability <= 1,
            "0 <= axis_free_fraction <= 1": 0 <= self.axis_free_fraction <= 1,
            "mixed_pixel_jump_m > 0": self.mixed_pixel_jump_m > 0,
            "ghost_people >= 0": self.ghost_people >= 0,
            "default_density_per_m2 > 0": self.default_density_per_m2 > 0,
            "area_samples >= 100": self.area_samples >= 100,
            "pilot_max_poses >= 1": self.pilot_max_poses >= 1,
            "batch_rays >= 1000": self.batch_rays >= 1000,
        }
        broken = [rule for rule, ok in checks.items() if not ok]
        if broken:
            raise InvalidConfig(f"scanner config breaks {', '.join(broken)}")


#: the sensor model used when none is given
DEFAULT_SCANNER = ScannerConfig()


@dataclass(frozen=True)
class SimulatedScan:
    """Points of a simulated scan with the truth of each (n points, shuffled).

    ``xyz`` (n, 3) float64 world metres; ``gps_time`` (n,) float64 seconds on the trajectory's clock;
    ``face`` (n,) int64 index of the scene face hit (-1 a ghost); truth ``truth_class`` (n,) uint8 LAS code,
    ``truth_storey`` / ``truth_flight`` (n,) int16 (-1 none), ``truth_partial`` / ``truth_landing`` (n,)
    bool; ``mixed_pixel`` (n,) bool marks points whose range was mixed between two surfaces at an edge
    (their truth is the nearer one's). ``seen_area_m2`` is the estimated area of the surfaces seen from
    the walk, ``density_per_m2`` the points per m² of it.
    """

    xyz: np.ndarray
    gps_time: np.ndarray
    face: np.ndarray
    truth_class: np.ndarray
    truth_storey: np.ndarray
    truth_flight: np.ndarray
    truth_partial: np.ndarray
    truth_landing: np.ndarray
    mixed_pixel: np.ndarray
    seen_area_m2: float
    density_per_m2: float

    def __len__(self) -> int:
        return len(self.xyz)


@dataclass(frozen=True)
class _Poses:
    """Head positions (n, 3), horizontal unit walking directions (n, 3) and times (n,) of ray batches."""

    position: np.ndarray
    heading: np.ndarray
    time_s: np.ndarray


@dataclass(frozen=True)
class _Returns:
    """Kept returns, one batch of them or the subsample of all (same fields as :class:`SimulatedScan` per
    point)."""

    xyz: np.ndarray
    gps_time: np.ndarray
    face: np.ndarray
    mixed_pixel: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _poses_at(trajectory: Trajectory, time_s: np.ndarray) -> _Poses:
    """Interpolated head positions and walking directions at ``time_s`` (n,) float64.

    Where the walker stands still the last walking direction holds (+x before the first step).
    """
    positions = np.asarray(trajectory.positions, np.float64)
    times = np.asarray(trajectory.time_s, np.float64)
    position = np.stack([np.interp(time_s, times, positions[:, k]) for k in range(3)], axis=1)
    if len(positions) < 2:
        heading = np.tile([1.0, 0.0, 0.0], (len(time_s), 1))
        return _Poses(position, heading, time_s)
    step = np.diff(positions, axis=0)
    step[:, 2] = 0.0
    moving = np.linalg.norm(step, axis=1) > 1e-9
    # carry the last real step direction over pauses so a standing walker keeps facing the same way
    last = np.maximum.accumulate(np.where(moving, np.arange(len(step)), -1))
    segment_heading = np.where((last >= 0)[:, None], _unit(step[np.maximum(last, 0)]), [1.0, 0.0, 0.0])
    segment = np.clip(np.searchsorted(times, time_s, side="right") - 1, 0, len(step) - 1)
    return _Poses(position, segment_heading[segment], time_s)


def _fan_rays(poses: _Poses, rng: np.random.Generator, cfg: ScannerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Unit beam directions of one arc of the spinning fan per pose.

    Returns
    -------
    directions : (n_poses, beams_per_line, 3) float64
        Consecutive beams of each arc, ``360 / beams_per_turn`` degrees apart.
    blocked : (n_poses, beams_per_line) bool
        Beams that the operator's body stops (the cone down and behind the head).
    """
    n, m = len(poses.time_s), cfg.beams_per_line
    azimuth = np.arctan2(poses.heading[:, 1], poses.heading[:, 0])
    spread = np.where(rng.random(n) < cfg.axis_free_fraction, 180.0, cfg.axis_spread_deg)
    azimuth = azimuth + np.radians(rng.uniform(-1.0, 1.0, n) * spread)
    elevation = np.radians(rng.uniform(-cfg.axis_tilt_deg, cfg.axis_tilt_deg, n))
    axis = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     np.sin(elevation)], axis=1)
    # u horizontal across the axis, v completes the fan plane (mostly vertical)
    u = _unit(np.cross(axis, [0.0, 0.0, 1.0]))
    v = np.cross(axis, u)
    angle = rng.uniform(0, 2 * np.pi, n)[:, None] + np.arange(m)[None, :] * (2 * np.pi / cfg.beams_per_turn)
    directions = np.cos(angle)[..., None] * u[:, None, :] + np.sin(angle)[..., None] * v[:, None, :]
    behind_down = _unit(-0.6 * poses.heading + np.array([0.0, 0.0, -1.0]))
    blocked = np.einsum("nmk,nk->nm", directions, behind_down) > np.cos(np.radians(cfg.body_cone_deg))
    return directions, blocked


def _cast_through_glass(caster: RayCaster, origins: np.ndarray, directions: np.ndarray,
                        rng: np.random.Generator, cfg: ScannerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Range and face of each ray's return, passing transmitting faces with their probability.

    A ray that passes is cast again from just beyond the glass; its range keeps counting from the head.
    """
    hits = caster.first_hits(origins, directions, cfg.max_range_m)
    distance, face = hits.distance_m.copy(), hits.face.copy()
    transmit = caster.scene.face_transmit
    if not np.any(transmit > 0):
        return distance, face
    nudge_m = 1e-4
    active = np.flatnonzero(face >= 0)  # rays whose latest hit may still let them through
    for _ in range(cfg.max_transmissions):
        passes = active[rng.random(len(active)) < transmit[face[active]]]
        if len(passes) == 0:
            break
        start = distance[passes] + nudge_m
        again = caster.first_hits(origins[passes] + directions[passes] * start[:, None], directions[passes],
                                  cfg.max_range_m - start)
        distance[passes] = np.where(again.face >= 0, start + again.distance_m, np.inf)
        face[passes] = again.face
        active = passes[again.face >= 0]
    return distance, face


def _ghost_ranges(poses: _Poses, directions: np.ndarray, trajectory: Trajectory, lags_s: np.ndarray,
                  cfg: ScannerConfig) -> np.ndarray:
    """Range to the nearest ghost person along each beam (inf when none), shape (n_poses, beams).

    Person k stands where the scanner is ``lags_s[k]`` seconds later (or earlier), as a vertical cylinder
    from the floor under the head; a person off either end of the walk is not there.
    """
    best = np.full(directions.shape[:2], np.inf)
    times = np.asarray(trajectory.time_s, np.float64)
    for lag in lags_s:  # a handful of people: the loop is over people, the rays stay vectorised
        t = poses.time_s + lag
        present = (t >= times[0]) & (t <= times[-1])
        if not present.any():
            continue
        centre = _poses_at(trajectory, np.clip(t, times[0], times[-1])).position
        rel = poses.position[:, :2] - centre[:, :2]  # (n, 2)
        dxy = directions[..., :2]  # (n, m, 2)
        a = np.einsum("nmk,nmk->nm", dxy, dxy)
        b = 2 * np.einsum("nmk,nk->nm", dxy, rel)
        c = np.einsum("nk,nk->n", rel, rel)[:, None] - cfg.ghost_radius_m**2
        disc = b * b - 4 * a * c
        ok = (disc >= 0) & (a > 1e-12) & present[:, None]
        root = np.sqrt(np.where(ok, disc, 0.0))
        near = np.where(ok, (-b - root) / np.where(a > 1e-12, 2 * a, 1.0), np.inf)
        near = np.where(near > 0, near, np.inf)  # the head is never inside a person
        z = poses.position[:, 2][:, None] + near * directions[..., 2]
        floor_z = centre[:, 2][:, None] - cfg.head_height_m
        inside = (z >= floor_z) & (z <= floor_z + cfg.ghost_height_m)
        best = np.minimum(best, np.where(inside, near, np.inf))
    return best


def _scan_batch(caster: RayCaster, trajectory: Trajectory, n_lines: int, lags_s: np.ndarray,
                rng: np.random.Generator, cfg: ScannerConfig) -> _Returns:
    """Cast ``n_lines`` fan arcs at random times of the walk and turn them into kept, noisy returns."""
    times = np.asarray(trajectory.time_s, np.float64)
    poses = _poses_at(trajectory, np.sort(rng.uniform(times[0], times[-1], n_lines)))
    directions, blocked = _fan_rays(poses, rng, cfg)
    m = cfg.beams_per_line
    origins = np.repeat(poses.position, m, axis=0)
    flat_dirs = directions.reshape(-1, 3)
    distance, face = _cast_through_glass(caster, origins, flat_dirs, rng, cfg)
    distance, face = distance.reshape(n_lines, m), face.reshape(n_lines, m)

    ghost = _ghost_ranges(poses, directions, trajectory, lags_s, cfg)
    is_ghost = ghost < distance
    distance = np.where(is_ghost, ghost, distance)
    face = np.where(is_ghost, -1, face)
    valid = np.isfinite(distance) & ~blocked

    # mixed pixels: a beam whose next neighbour in the arc jumps in range straddles an edge
    jump = np.zeros((n_lines, m), bool)
    jump[:, :-1] = (valid[:, :-1] & valid[:, 1:]
                    & (np.abs(np.diff(np.where(valid, distance, 0.0), axis=1)) > cfg.mixed_pixel_jump_m))
    mixed = jump & (rng.random((n_lines, m)) < cfg.mixed_pixel_probability)
    line_idx, beam_idx = np.nonzero(mixed)
    here, there = distance[line_idx, beam_idx], distance[line_idx, beam_idx + 1]
    there_face = face[line_idx, beam_idx + 1]
    face[line_idx, beam_idx] = np.where(there < here, there_face, face[line_idx, beam_idx])
    distance[line_idx, beam_idx] = here + rng.random(len(here)) * (there - here)

    keep = valid & (distance >= cfg.min_range_m) & (distance <= cfg.max_range_m)
    keep_flat = np.flatnonzero(keep.ravel())
    d, f, u = distance.ravel()[keep_flat], face.ravel()[keep_flat], flat_dirs[keep_flat]
    normals = caster.scene.face_normals()
    # ghosts are round and face the beam
    cos_incidence = np.where(f >= 0, np.abs(np.einsum("ij,ij->i", normals[np.maximum(f, 0)], u)), 1.0)

    start = np.radians(cfg.grazing_drop_start_deg)
    incidence = np.arccos(np.clip(cos_incidence, 0.0, 1.0))
    drop = np.clip((incidence - start) / (np.pi / 2 - start), 0.0, 1.0)
    survive = rng.random(len(d)) >= drop
    d, f, u, cos_incidence = d[survive], f[survive], u[survive], cos_incidence[survive]
    keep_flat = keep_flat[survive]

    incidence_factor = np.minimum(1.0 / np.maximum(cos_incidence, 1e-6), cfg.incidence_noise_cap)
    sigma = (cfg.noise_base_m + cfg.noise_per_m * d) * incidence_factor
    d = d + rng.normal(0.0, 1.0, len(d)) * sigma
    line = keep_flat // m
    beam = keep_flat % m
    # beams of one arc follow each other at the mirror's rate (one turn in 10 ms)
    gps_time = poses.time_s[line] + beam * (0.01 / cfg.beams_per_turn)
    return _Returns(origins[keep_flat] + u * d[:, None], gps_time, f, mixed.ravel()[keep_flat])


def _path_poses(trajectory: Trajectory, cfg: ScannerConfig) -> np.ndarray:
    """Trajectory positions ``pilot_pose_spacing_m`` apart along the walk, at most ``pilot_max_poses``."""
    positions = np.asarray(trajectory.positions, np.float64)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    n = int(np.clip(np.ceil(along[-1] / cfg.pilot_pose_spacing_m) + 1, 1, cfg.pilot_max_poses))
    wanted = np.linspace(0.0, along[-1], n)
    return positions[np.unique(np.clip(np.searchsorted(along, wanted), 0, len(positions) - 1))]


def estimate_seen_area(caster: RayCaster, trajectory: Trajectory, rng: np.random.Generator,
                       cfg: ScannerConfig = DEFAULT_SCANNER) -> float:
    """Area in m² of the surfaces the scanner sees from its walk (within its range).

    Draws ``area_samples`` points uniformly over the mesh area and counts a sample as seen when a ray
    from some trajectory pose (spaced along the walk) reaches it unblocked within the scanner's range.
    Samples already seen are not tested again, so most rays go to the hidden ones.

    Returns
    -------
    float
        Total mesh area times the fraction of samples seen.
    """
    scene = caster.scene
    areas = scene.face_areas()
    total = float(areas.sum())
    if total <= 0:
        return 0.0
    n = cfg.area_samples
    face = rng.choice(len(areas), size=n, p=areas / total)
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    tri = scene.triangles[face]
    samples = ((1 - r1)[:, None] * tri[:, 0] + (r1 * (1 - r2))[:, None] * tri[:, 1]
               + (r1 * r2)[:, None] * tri[:, 2])
    poses = _path_poses(trajectory, cfg)
    seen = np.zeros(n, bool)
    poses_per_call = max(1, cfg.batch_rays // n)
    for first in range(0, len(poses), poses_per_call):
        todo = np.flatnonzero(~seen)
        if len(todo) == 0:
            break
        chunk = poses[first:first + poses_per_call]
        sample_idx = np.tile(todo, len(chunk))
        origin = np.repeat(chunk, len(todo), axis=0)
        offset = samples[sample_idx] - origin
        dist = np.linalg.norm(offset, axis=1)
        in_range = (dist >= cfg.min_range_m) & (dist <= cfg.max_range_m)
        sample_idx, origin, offset, dist = (sample_idx[in_range], origin[in_range], offset[in_range],
                                            dist[in_range])
        hits = caster.first_hits(origin, offset / dist[:, None], cfg.max_range_m)
        # reached: nothing nearer than the sample (the sample's own face, or a coplanar neighbour)
        reached = hits.distance_m >= dist - (1e-3 + 1e-4 * dist)
        seen[sample_idx[reached]] = True
    return total * float(seen.mean())


def _budget(seen_area_m2: float, points: int | None, density_per_m2: float | None,
            cfg: ScannerConfig) -> int:
    if points is not None and density_per_m2 is not None:
        raise InvalidConfig("give either points or density_per_m2, not both")
    if points is not None:
        if points <= 0:
            raise InvalidConfig(f"points must be positive, got {points}")
        return int(points)
    density = cfg.default_density_per_m2 if density_per_m2 is None else float(density_per_m2)
    if not np.isfinite(density) or density <= 0:
        raise InvalidConfig(f"density_per_m2 must be positive, got {density_per_m2}")
    if seen_area_m2 <= 0:
        raise InvalidConfig("no surface is in the scanner's range from this trajectory: no density to aim at")
    return max(1, round(density * seen_area_m2))


def scan_scene(scene: Scene, trajectory: Trajectory, *, rng: np.random.Generator, points: int | None = None,
               density_per_m2: float | None = None, max_points: int | None = None,
               config: ScannerConfig = DEFAULT_SCANNER) -> SimulatedScan:
    """Scan ``scene`` from a walk: ``points`` exactly, or ``density_per_m2`` over the surfaces seen.

    Parameters
    ----------
    scene : Scene
        The labelled mesh (world metres, z up).
    trajectory : Trajectory
        Scanner head positions (m, 3) float64 and their times (m,) float64 (seconds, increasing).
    rng : numpy.random.Generator
        The only source of randomness (same seed, same scan).
    points, density_per_m2
        The point budget: an exact count, or a mean density in points/m² over the seen area (estimated
        first, see :func:`estimate_seen_area`). Neither: ``config.default_density_per_m2``.
    max_points
        A cap on a density's point count (a dense scan of a large building stays affordable; the density
        reported is then the one reached).
    config : ScannerConfig
        The sensor model.

    Returns
    -------
    SimulatedScan
        Shuffled points with their truth.

    Raises
    ------
    InvalidConfig
        Both budgets given, a non-positive budget, or a walk from which nothing is in range.
    """
    positions = np.asarray(trajectory.positions, np.float64)
    if len(positions) == 0:
        raise InvalidConfig("the trajectory has no positions")
    caster = RayCaster(scene)
    seen_area = estimate_seen_area(caster, trajectory, rng, config)
    wanted = _budget(seen_area, points, density_per_m2, config)
    if max_points is not None:
        wanted = min(wanted, int(max_points))
    lags = (rng.uniform(*config.ghost_lag_s, config.ghost_people)
            * rng.choice([-1.0, 1.0], config.ghost_people))
    batches = _cast_returns(caster, trajectory, wanted, lags, rng, config)
    return _with_truth(scene, _subsample(batches, wanted, rng), seen_area)


def _cast_returns(caster: RayCaster, trajectory: Trajectory, wanted: int, lags: np.ndarray,
                  rng: np.random.Generator, config: ScannerConfig) -> list[_Returns]:
    """Batches of scan lines cast along the walk until they hold at least ``wanted`` returns.

    Raises
    ------
    InvalidConfig
        Three batches brought no return.
    """
    batches: list[_Returns] = []
    have = lines_cast = 0
    lines_per_batch = max(1, config.batch_rays // config.beams_per_line)
    # the first batch measures how many returns an arc yields here; later ones aim at what is missing
    n_lines = min(lines_per_batch, max(256, wanted // config.beams_per_line))
    for _ in range(10_000):
        batch = _scan_batch(caster, trajectory, n_lines, lags, rng, config)
        batches.append(batch)
        have += len(batch.xyz)
        lines_cast += n_lines
        if have >= wanted:
            break
        if have == 0 and len(batches) >= 3:
            raise InvalidConfig("the scanner sees nothing within range from this trajectory")
        per_line = max(have / lines_cast, 1e-3)
        n_lines = int(np.clip(np.ceil(1.1 * (wanted - have) / per_line), 64, lines_per_batch))
    return batches


def _subsample(batches: list[_Returns], wanted: int, rng: np.random.Generator) -> _Returns:
    """``wanted`` returns of ``batches`` drawn uniformly, which keeps the spatial pattern; their order is
    the shuffle a real file has."""
    xyz = np.concatenate([b.xyz for b in batches])
    pick = rng.permutation(len(xyz))[:wanted]
    return _Returns(
        xyz=xyz[pick],
        gps_time=np.concatenate([b.gps_time for b in batches])[pick],
        face=np.concatenate([b.face for b in batches])[pick],
        mixed_pixel=np.concatenate([b.mixed_pixel for b in batches])[pick],
    )


def _with_truth(scene: Scene, returns: _Returns, seen_area: float) -> SimulatedScan:
    """The scan of ``returns`` with the truth of the faces they hit (none for ghosts, face -1)."""
    ghost = returns.face < 0
    safe = np.maximum(returns.face, 0)

    def truth(per_face: np.ndarray, none: int) -> np.ndarray:
        return np.where(ghost, none, per_face[safe]).astype(per_face.dtype)

    n = len(returns.xyz)
    return SimulatedScan(
        xyz=returns.xyz, gps_time=returns.gps_time, face=returns.face.astype(np.int64),
        truth_class=truth(scene.face_class, UNCLASSIFIED), truth_storey=truth(scene.face_storey, -1),
        truth_flight=truth(scene.face_flight, -1), truth_partial=truth(scene.face_partial, False),
        truth_landing=truth(scene.face_landing, False), mixed_pixel=returns.mixed_pixel,
        seen_area_m2=seen_area, density_per_m2=n / seen_area if seen_area > 0 else 0.0,
    )
