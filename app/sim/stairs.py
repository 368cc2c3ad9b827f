"""Staircases and ramps of every kind as labelled triangles, each joining two levels of a :class:`Scene`.

One :class:`StairSpec` describes a stair by its walking line: where it starts (the foot of the first riser),
its heading, the two floor heights it joins and its width and going. :func:`layout_stair` returns the plan
outline, the standing points at both ends and the hole the upper slab must leave, without building
anything, so a plan generator can place the stair first; :func:`build_stair` adds the triangles to a
:class:`SceneBuilder` and returns the flight's :class:`FlightTruth`.

Every stair is built in a local frame (walking line starting at the origin heading +x, turning left), then
mirrored for right turns, rotated by the heading and shifted to ``origin_xy``. Truth follows the class
rules of :mod:`app.sim.scene`: every surface of a staircase is STAIR (tread tops and landing tops walkable,
landings flagged), railings are OBSTACLE, a ramp's top is FLOOR; every face belongs to the lower storey.

>>> spec = StairSpec("straight", origin_xy=(0.0, 0.0), heading_deg=90.0, z_bottom_m=0.0, z_top_m=2.8,
...                  width_m=1.0)
>>> layout = layout_stair(spec)
>>> layout.n_risers, round(layout.riser_m, 3)
(16, 0.175)
>>> b = SceneBuilder()
>>> truth = build_stair(b, spec, flight_index=0, bottom_storey=0, top_storey=1)
>>> truth.stair_type, truth.turn_deg, bool(b.build().face_walkable.any())
('straight', 0.0, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.errors import InvalidConfig
from app.sim.scene import (
    CEILING,
    FLOOR,
    OBSTACLE,
    STAIR,
    STAIR_TYPES,
    WALL,
    FlightTruth,
    SceneBuilder,
    box_triangles,
    prism_triangles,
    rotate_z,
)

RISER_RANGE_M = (0.14, 0.21)  #: allowed riser height
GOING_RANGE_M = (0.22, 0.32)  #: allowed going along the walking line
RUN_RISERS = (3, 22)  #: risers of one straight run (flight between landings)
TARGET_RISER_M = 0.175  #: riser aimed at when the storey height leaves a choice
APPROACH_M = 0.6  #: standing points lie this far before the first and after the last riser
HEADROOM_M = 2.0  #: clear height above every tread
UPPER_SLAB_MAX_M = 0.3  #: thickest upper slab the stairwell hole is sized for

CLOSED_WAIST_M = 0.15  #: closed steps reach this far below the foot of their riser (so risers join)
OPEN_TREAD_M = 0.05  #: thickness of an open-riser tread
LANDING_CLOSED_M = 0.2  #: landing slab thickness of a closed stair
LANDING_OPEN_M = 0.06  #: landing plate thickness of an open-riser stair
STRINGER_DEPTH_M = 0.3  #: depth of an open stair's side stringer below the pitch line
STRINGER_THICKNESS_M = 0.05
DOG_LEG_WELL_M = 0.15  #: gap between the two runs of a dog-leg

RAIL_HEIGHT_M = 0.9  #: handrail top above the pitch line (nosings) or a landing
RAIL_SIZE_M = 0.04  #: square cross-section of handrails and posts
RAIL_INSET_M = 0.03  #: handrail centre line inside the stair's edge
POST_SPACING_M = 1.0  #: largest gap between posts on landings and ramps

SPIRAL_WALK_FRACTION = 2 / 3  #: walking line of a spiral at this fraction of the outer radius
SPIRAL_GOING_M = (0.22, 0.25)  #: going of a spiral on its walking line
SPIRAL_COLUMN_RADIUS_M = 0.08
SPIRAL_WAIST_M = 0.05  #: a closed spiral tread reaches this far below its riser's foot
#: the top exit (upper slab) and the bottom entry each take this sector of the circle; the stair above
#: them, and above itself one turn up, keeps the headroom for an upper slab of UPPER_SLAB_MAX_M
SPIRAL_END_SECTOR_DEG = 60.0

RAMP_SLOPE_RANGE = (1 / 20, 1 / 12)
RAMP_THICKNESS_M = 0.25  #: slab thickness at the top of a ramp (it thins to nothing at the toe)
RAMP_LEVEL_END_M = 1.2  #: level platform at each end of a ramp

_EPS = 1e-9


@dataclass(frozen=True)
class StairSpec:
    """One staircase or ramp, described along its walking line (metres, degrees)."""

    stair_type: str
    """One of :data:`~app.sim.scene.STAIR_TYPES`."""
    origin_xy: tuple[float, float]
    """Where the walking line meets the first riser, at its foot."""
    heading_deg: float
    """Direction of the walking line at the bottom, counter-clockwise from +x."""
    z_bottom_m: float
    """Floor top of the lower level."""
    z_top_m: float
    """Floor top of the upper level. [Limit: > z_bottom_m]"""
    width_m: float
    """Clear width of a flight (spiral: ``diameter_m`` sets the size). [Limit: 0.6 .. 3.0]"""
    going_m: float = 0.27
    """Tread depth along the walking line. [Limit: 0.22 .. 0.32]"""
    turn: str = "left"
    """Which way a turning stair's walking line turns: "left" or "right"."""
    open_risers: bool = False
    """Thin treads with a gap under each instead of closed steps."""
    diameter_m: float = 2.0
    """Spiral only: outer diameter. [Limit: 1.2 .. 3.5]"""
    ramp_slope: float = 1 / 15
    """Ramp only: rise over run. [Limit: 1/20 .. 1/12]"""
    railing: bool = True
    """Handrail on posts (OBSTACLE) along the open sides (spiral: the outer edge)."""
    stringers: bool = True
    """Closed stairs: steps down to a sloped soffit; open risers: side stringers (STAIR)."""
    winder_turn_deg: float = 90.0
    """Winder only: 90 (quarter turn) or 180 (half turn) of tapered treads."""
    target_riser_m: float = TARGET_RISER_M
    """Riser aimed at; the built riser divides the height evenly within 0.14 .. 0.21."""


@dataclass(frozen=True)
class StairLayout:
    """Where a stair goes, in world coordinates, before it is built.

    ``footprint_xy`` (k, 2) float64 plan outline incl. landings and wells; ``bottom_xyz`` / ``top_xyz`` (3,)
    standing points on the walking line 0.6 m before the first riser (on the lower floor) and 0.6 m after
    the last one (on the upper floor); ``top_opening_xy`` (k, 2) the hole the upper slab (at most
    UPPER_SLAB_MAX_M thick) must leave so every tread keeps 2 m headroom. ``going_m`` / ``turn_deg`` /
    ``width_m`` are as in :class:`~app.sim.scene.FlightTruth`.

    The hole is the footprint, except for a spiral, where the upper slab covers the exit sector (the
    first 60 degrees after the last riser, where ``top_xyz`` lies), and a ramp, whose bottom level end
    is the lower floor itself (not built; ``bottom_xyz`` stands on it). A spiral's ``bottom_xyz`` may lie
    inside its circle, under the last turn, which then clears it by 2 m.
    """

    footprint_xy: np.ndarray
    bottom_xyz: np.ndarray
    top_xyz: np.ndarray
    top_opening_xy: np.ndarray
    n_risers: int
    riser_m: float
    going_m: float = 0.0
    turn_deg: float = 0.0
    width_m: float = 0.0


# -- triangle collection in the local frame -----------------------------------------------------------------

@dataclass
class _Local:
    """Triangles with their class, walkable and landing flags, in the stair's local frame."""

    triangles: list[np.ndarray] = field(default_factory=list)
    face_class: list[np.ndarray] = field(default_factory=list)
    walkable: list[np.ndarray] = field(default_factory=list)
    landing: list[np.ndarray] = field(default_factory=list)

    def add(self, triangles: np.ndarray, face_class: int | np.ndarray, walkable: bool | np.ndarray = False,
            landing: bool | np.ndarray = False) -> None:
        tris = np.asarray(triangles, float).reshape(-1, 3, 3)
        m = len(tris)
        self.triangles.append(tris)
        self.face_class.append(np.broadcast_to(np.asarray(face_class, np.uint8), (m,)))
        self.walkable.append(np.broadcast_to(np.asarray(walkable, bool), (m,)))
        self.landing.append(np.broadcast_to(np.asarray(landing, bool), (m,)))


_UNIT_TRIANGLES, _HEX_LABEL = box_triangles(np.zeros(3), np.ones(3))
#: corner index (a + 2 b + 4 c) of every vertex of the 12 box triangles
_HEX_CORNER = (_UNIT_TRIANGLES @ np.array([1.0, 2.0, 4.0])).round().astype(np.int64)
#: along (a), across (b) and up (c) bit of each of the 8 hexahedron corners
_A, _B, _C = (np.arange(8) & 1), (np.arange(8) >> 1) & 1, (np.arange(8) >> 2) & 1


def _hexahedra(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of hexahedra given by 8 corners each.

    Parameters
    ----------
    corners : (k, 8, 3) float64
        Corner ``a + 2 b + 4 c`` with a along, b across (to the left), c up; a right-handed (along, left,
        up) order gives outward-facing triangles.

    Returns
    -------
    triangles : (12 k, 3, 3) float64
    label : (12 k,) int64
        0 start (a = 0), 1 end, 2 right, 3 left, 4 bottom, 5 top, as :func:`box_triangles`.
    """
    corners = np.asarray(corners, float).reshape(-1, 8, 3)
    return corners[:, _HEX_CORNER].reshape(-1, 3, 3), np.tile(_HEX_LABEL, len(corners))


def _drop_resting(triangles: np.ndarray, label: np.ndarray, floor_z_m: float) -> np.ndarray:
    """Mask keeping all but degenerate triangles and bottoms lying on the floor (they would z-fight it)."""
    area2 = np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]),
                           axis=1)
    on_floor = (label == 4) & (triangles[:, :, 2].max(axis=1) <= floor_z_m + 1e-6)
    return (area2 > 1e-10) & ~on_floor


def _frames(start_xy: np.ndarray | tuple[float, float], direction_xy: np.ndarray | tuple[float, float],
            u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 2) plan points ``start + u d + v left(d)`` of a run heading ``direction_xy``."""
    d = np.asarray(direction_xy, float)
    left = np.array([-d[1], d[0]])
    return np.asarray(start_xy, float) + np.multiply.outer(u, d) + np.multiply.outer(v, left)


# -- railings ---------------------------------------------------------------------------------------------

def _handrail(local: _Local, path_xyz: np.ndarray) -> None:
    """Square handrail along a 3D polyline (p, 3) whose points give the rail's top centre."""
    p, q = path_xyz[:-1], path_xyz[1:]
    d = q[:, :2] - p[:, :2]
    length = np.linalg.norm(d, axis=1, keepdims=True)
    keep = length[:, 0] > 1e-6
    p, q, d, length = p[keep], q[keep], d[keep], length[keep]
    half = RAIL_SIZE_M / 2
    left = np.c_[-d[:, 1:2], d[:, 0:1], np.zeros((len(d), 1))] / length * half
    a, b, c = (bit[None, :, None] for bit in (_A, _B, _C))
    ends = p[:, None] + a * (q - p)[:, None]
    corners = ends + (2 * b - 1) * left[:, None] - (1 - c) * np.array([0.0, 0.0, RAIL_SIZE_M])
    tris, _ = _hexahedra(corners)
    local.add(tris, OBSTACLE)


def _posts(local: _Local, base_xyz: np.ndarray, top_z: np.ndarray) -> None:
    """Vertical square posts (q,) standing on ``base_xyz`` (q, 3) up to the handrail's underside."""
    half = RAIL_SIZE_M / 2
    lo = np.c_[base_xyz[:, :2] - half, base_xyz[:, 2]]
    hi = np.c_[base_xyz[:, :2] + half, np.asarray(top_z) - RAIL_SIZE_M]
    tris, _ = box_triangles(lo, hi)
    local.add(tris, OBSTACLE)


def _flat_railing(local: _Local, corners_xy: np.ndarray, floor_z_m: float) -> None:
    """Handrail and posts (at most POST_SPACING_M apart) along a level polyline (p, 2) on a landing."""
    seg = np.linalg.norm(np.diff(corners_xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    stations = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / POST_SPACING_M)) + 1))
    posts_xy = np.c_[np.interp(stations, s, corners_xy[:, 0]), np.interp(stations, s, corners_xy[:, 1])]
    rail_z = floor_z_m + RAIL_HEIGHT_M
    _handrail(local, np.c_[corners_xy, np.full(len(corners_xy), rail_z)])
    _posts(local, np.c_[posts_xy, np.full(len(posts_xy), floor_z_m)], np.full(len(posts_xy), rail_z))


# -- parts of a stair ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Risers:
    """The chosen step: ``n`` risers of ``riser_m`` from ``z0`` (the lower floor top)."""

    n: int
    riser_m: float
    z0: float

    def level(self, k: int | np.ndarray) -> np.ndarray:
        return self.z0 + np.asarray(k, float) * self.riser_m


def _run(local: _Local, spec: StairSpec, risers: _Risers, *, start_xy: tuple[float, float],
         direction_xy: tuple[float, float], first_level: int, n_treads: int) -> np.ndarray:
    """One straight run: ``n_treads`` rectangular treads from the riser at ``start_xy`` (walking line).

    Tread k (0-based) stands at level ``first_level + k``; a riser up to level ``first_level + n_treads``
    (a landing or the upper floor) ends the run. Returns the run's (4, 2) plan rectangle.
    """
    w, g, r = spec.width_m, spec.going_m, risers.riser_m
    length = n_treads * g
    rect = _frames(start_xy, direction_xy, np.array([0, length, length, 0.0]),
                   np.array([-w / 2, -w / 2, w / 2, w / 2]))
    if n_treads == 0:
        return rect
    z_before = float(risers.level(first_level - 1))
    k = np.arange(n_treads, dtype=float)
    top = z_before + (k + 1) * r
    u0, u1 = k * g, (k + 1) * g
    # treads of an open stair with stringers sit between them; otherwise they span the full width
    half = w / 2 - (STRINGER_THICKNESS_M / 2 if spec.open_risers and spec.stringers else 0.0)
    if spec.open_risers:
        bottom0 = bottom1 = top - OPEN_TREAD_M
    elif spec.stringers:  # steps down to a soffit parallel to the pitch line
        bottom0, bottom1 = z_before + u0 / g * r - CLOSED_WAIST_M, z_before + u1 / g * r - CLOSED_WAIST_M
    else:
        bottom0 = bottom1 = top - r - CLOSED_WAIST_M
    bottom0, bottom1 = np.maximum(bottom0, risers.z0), np.maximum(bottom1, risers.z0)
    a, b, c = _A, _B, _C
    u = np.where(a, u1[:, None], u0[:, None])  # (k, 8)
    v = np.where(b, half, -half)[None, :].repeat(n_treads, 0)
    z = np.where(c, top[:, None], np.where(a, bottom1[:, None], bottom0[:, None]))
    corners = np.concatenate([_frames(start_xy, direction_xy, u, v), z[..., None]], axis=-1)
    tris, label = _hexahedra(corners)
    keep = _drop_resting(tris, label, risers.z0)
    local.add(tris[keep], STAIR, walkable=label[keep] == 5)

    pitch = np.array([z_before + r, z_before + r + n_treads * r])  # nosing line at both ends of the run
    if spec.open_risers and spec.stringers:
        t = STRINGER_THICKNESS_M
        su = np.where(a, length, 0.0)
        sz_top = np.where(a, pitch[1], pitch[0])
        sz_bottom = np.maximum(sz_top - STRINGER_DEPTH_M, risers.z0)
        for v0 in (-w / 2, w / 2 - t):
            sv = np.where(b, v0 + t, v0)
            sc = np.concatenate([_frames(start_xy, direction_xy, su, sv),
                                 np.where(c, sz_top, sz_bottom)[:, None]], axis=-1)
            s_tris, s_label = _hexahedra(sc[None])
            s_keep = _drop_resting(s_tris, s_label, risers.z0)
            local.add(s_tris[s_keep], STAIR)
    if spec.railing:
        for side in (-1.0, 1.0):
            v_rail = side * (w / 2 - RAIL_INSET_M)
            ends = _frames(start_xy, direction_xy, np.array([0.0, length]), np.full(2, v_rail))
            _handrail(local, np.c_[ends, pitch + RAIL_HEIGHT_M])
            post_k = np.unique(np.r_[np.arange(0, n_treads, 2), n_treads - 1])
            post_u = (post_k + 0.5) * g
            post_xy = _frames(start_xy, direction_xy, post_u, np.full(len(post_k), v_rail))
            _posts(local, np.c_[post_xy, top[post_k]], z_before + r + post_u / g * r + RAIL_HEIGHT_M)
    return rect


def _landing(local: _Local, spec: StairSpec, polygon_xy: np.ndarray, z_top_m: float,
             railing_xy: list[np.ndarray]) -> None:
    """A landing slab over ``polygon_xy`` (k, 2), top walkable and flagged, rails along ``railing_xy``."""
    thickness = LANDING_OPEN_M if spec.open_risers else LANDING_CLOSED_M
    tris, part = prism_triangles(polygon_xy, z_top_m - thickness, z_top_m)
    local.add(tris, STAIR, walkable=part == 2, landing=part == 2)
    if spec.railing:
        for line in railing_xy:
            _flat_railing(local, np.asarray(line, float), z_top_m)


def _tapered_treads(local: _Local, spec: StairSpec, risers: _Risers, polygons: list[np.ndarray],
                    first_level: int, *, waist_m: float) -> np.ndarray:
    """Polygon-prism treads (winders, spiral wedges) at levels ``first_level ...``; returns their tops.

    Closed treads reach ``waist_m`` below the foot of their riser, open ones are OPEN_TREAD_M thick.
    """
    top = risers.level(first_level + np.arange(len(polygons)))
    thickness = OPEN_TREAD_M if spec.open_risers else risers.riser_m + waist_m
    for poly, z_top in zip(polygons, top, strict=True):
        tris, part = prism_triangles(poly, max(float(z_top) - thickness, risers.z0), float(z_top))
        keep = _drop_resting(tris, np.where(part == 1, 4, part), risers.z0)
        local.add(tris[keep], STAIR, walkable=part[keep] == 2)
    return top


# -- riser count ------------------------------------------------------------------------------------------

def _riser_counts(spec: StairSpec, n_min: int, n_max: int) -> list[int]:
    """Riser counts that keep the riser within RISER_RANGE_M, best (closest to the target) first."""
    height = spec.z_top_m - spec.z_bottom_m
    lo = max(n_min, math.ceil(height / RISER_RANGE_M[1] - 1e-9))
    hi = min(n_max, math.floor(height / RISER_RANGE_M[0] + 1e-9))
    if lo > hi:
        raise InvalidConfig(
            f"StairSpec: a {spec.stair_type} stair cannot climb {height:.2f} m with risers of "
            f"{RISER_RANGE_M[0]}-{RISER_RANGE_M[1]} m in {n_min}-{n_max} risers; change the storey height "
            "or the stair type")
    return sorted(range(lo, hi + 1), key=lambda n: (abs(height / n - spec.target_riser_m), n))


def _risers(spec: StairSpec, n_min: int, n_max: int) -> _Risers:
    n = _riser_counts(spec, n_min, n_max)[0]
    return _Risers(n, (spec.z_top_m - spec.z_bottom_m) / n, spec.z_bottom_m)


# -- the stair types in the local frame ---------------------------------------------------------------------

@dataclass(frozen=True)
class _Plan:
    """A stair in its local frame: outlines, standing points, step and turn."""

    outline_parts: tuple[np.ndarray, ...]  # polygons whose union is the footprint
    opening_xy: np.ndarray | None  # None: the footprint
    bottom_xyz: np.ndarray
    top_xyz: np.ndarray
    n_risers: int
    riser_m: float
    going_m: float
    turn_deg: float
    width_m: float


def _straight(local: _Local, spec: StairSpec) -> _Plan:
    rs = _risers(spec, *RUN_RISERS)
    rect = _run(local, spec, rs, start_xy=(0.0, 0.0), direction_xy=(1.0, 0.0), first_level=1,
                n_treads=rs.n - 1)
    end = (rs.n - 1) * spec.going_m
    top = np.array([end + APPROACH_M, 0, spec.z_top_m])
    return _Plan((rect,), None, np.array([-APPROACH_M, 0, rs.z0]), top, rs.n, rs.riser_m, spec.going_m, 0.0,
                 spec.width_m)


def _split(n: int, parts: int) -> list[int]:
    """Risers per run: the middle run of three gets a third, the first run the larger half of the rest."""
    if parts == 2:
        return [n - n // 2, n // 2]
    middle = n // 3
    return [n - middle - (n - middle) // 2, middle, (n - middle) // 2]


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _l_shaped(local: _Local, spec: StairSpec) -> _Plan:
    rs = _risers(spec, 2 * RUN_RISERS[0], 2 * RUN_RISERS[1])
    n1, n2 = _split(rs.n, 2)
    w, g, i = spec.width_m, spec.going_m, RAIL_INSET_M
    x1 = (n1 - 1) * g
    run1 = _run(local, spec, rs, start_xy=(0.0, 0.0), direction_xy=(1.0, 0.0), first_level=1, n_treads=n1 - 1)
    landing = _rect(x1, -w / 2, x1 + w, w / 2)
    _landing(local, spec, landing, float(rs.level(n1)),
             [np.array([[x1, -w / 2 + i], [x1 + w - i, -w / 2 + i], [x1 + w - i, w / 2]])])
    run2 = _run(local, spec, rs, start_xy=(x1 + w / 2, w / 2), direction_xy=(0.0, 1.0), first_level=n1 + 1,
                n_treads=n2 - 1)
    top = np.array([x1 + w / 2, w / 2 + (n2 - 1) * g + APPROACH_M, spec.z_top_m])
    return _Plan((run1, landing, run2), None, np.array([-APPROACH_M, 0, rs.z0]), top, rs.n, rs.riser_m, g,
                 90.0, w)


def _dog_leg(local: _Local, spec: StairSpec) -> _Plan:
    rs = _risers(spec, 2 * RUN_RISERS[0], 2 * RUN_RISERS[1])
    n1, n2 = _split(rs.n, 2)
    w, g, i, gap = spec.width_m, spec.going_m, RAIL_INSET_M, DOG_LEG_WELL_M
    x1 = (n1 - 1) * g
    x_end = x1 - (n2 - 1) * g
    y2 = w + gap  # walking line of the second run
    run1 = _run(local, spec, rs, start_xy=(0.0, 0.0), direction_xy=(1.0, 0.0), first_level=1, n_treads=n1 - 1)
    landing = _rect(x1, -w / 2, x1 + w, y2 + w / 2)
    _landing(local, spec, landing, float(rs.level(n1)),
             [np.array([[x1, -w / 2 + i], [x1 + w - i, -w / 2 + i], [x1 + w - i, y2 + w / 2 - i],
                        [x1, y2 + w / 2 - i]])])
    run2 = _run(local, spec, rs, start_xy=(x1, y2), direction_xy=(-1.0, 0.0), first_level=n1 + 1,
                n_treads=n2 - 1)
    well = _rect(max(x_end, 0.0), w / 2, x1, w / 2 + gap)
    top = np.array([x_end - APPROACH_M, y2, spec.z_top_m])
    return _Plan((run1, landing, run2, well), None, np.array([-APPROACH_M, 0, rs.z0]), top, rs.n, rs.riser_m,
                 g, 180.0, w)


def _three_flight(local: _Local, spec: StairSpec) -> _Plan:
    rs = _risers(spec, 3 * RUN_RISERS[0], 3 * RUN_RISERS[1])
    n1, n2, n3 = _split(rs.n, 3)
    w, g, i = spec.width_m, spec.going_m, RAIL_INSET_M
    x1, l2 = (n1 - 1) * g, (n2 - 1) * g
    x_end = x1 - (n3 - 1) * g
    y3 = w + l2  # walking line of the third run
    run1 = _run(local, spec, rs, start_xy=(0.0, 0.0), direction_xy=(1.0, 0.0), first_level=1, n_treads=n1 - 1)
    landing1 = _rect(x1, -w / 2, x1 + w, w / 2)
    _landing(local, spec, landing1, float(rs.level(n1)),
             [np.array([[x1, -w / 2 + i], [x1 + w - i, -w / 2 + i], [x1 + w - i, w / 2]])])
    run2 = _run(local, spec, rs, start_xy=(x1 + w / 2, w / 2), direction_xy=(0.0, 1.0), first_level=n1 + 1,
                n_treads=n2 - 1)
    landing2 = _rect(x1, w / 2 + l2, x1 + w, y3 + w / 2)
    _landing(local, spec, landing2, float(rs.level(n1 + n2)),
             [np.array([[x1 + w - i, w / 2 + l2], [x1 + w - i, y3 + w / 2 - i], [x1, y3 + w / 2 - i]])])
    run3 = _run(local, spec, rs, start_xy=(x1, y3), direction_xy=(-1.0, 0.0), first_level=n1 + n2 + 1,
                n_treads=n3 - 1)
    well = _rect(max(x_end, 0.0), w / 2, x1, w / 2 + l2)
    top = np.array([x_end - APPROACH_M, y3, spec.z_top_m])
    return _Plan((run1, landing1, run2, landing2, run3, well), None, np.array([-APPROACH_M, 0, rs.z0]), top,
                 rs.n, rs.riser_m, g, 180.0, w)


def _winder(local: _Local, spec: StairSpec) -> _Plan:
    """Straight run, tapered treads round the inner corner (a quarter or half turn), straight run.

    The winders radiate from the inner corner and split the walking line's arc (radius w/2) into equal
    goings. Where that arc cannot be split into goings of 0.22 .. 0.32 m (a quarter turn 0.82 .. 0.84 m
    wide), the first winder starts a little before the corner, a straight ``lead_m`` longer on the walking
    line, so every winder keeps a legal going.
    """
    if spec.winder_turn_deg not in (90.0, 180.0):
        raise InvalidConfig(f"StairSpec.winder_turn_deg must be 90 or 180, got {spec.winder_turn_deg}")
    w, g, half = spec.width_m, spec.going_m, spec.width_m / 2
    quarters = int(spec.winder_turn_deg // 90)
    arc_m = quarters * math.pi * w / 4
    m_lo = math.ceil(arc_m / GOING_RANGE_M[1] - 1e-9)
    m_hi = max(m_lo, math.floor(arc_m / GOING_RANGE_M[0] + 1e-9))
    m = min(max(round(arc_m / g), m_lo), m_hi)
    winder_going = max(arc_m / m, GOING_RANGE_M[0])
    lead_m = m * winder_going - arc_m
    rs = _risers(spec, m + 3, m + 1 + 2 * (RUN_RISERS[1] - 1))
    n_before = (rs.n - 1 - m) // 2
    n_after = rs.n - 1 - m - n_before
    x1 = n_before * g
    run1 = _run(local, spec, rs, start_xy=(0.0, 0.0), direction_xy=(1.0, 0.0), first_level=1,
                n_treads=n_before)
    pivot = np.array([x1 + lead_m, half])
    end_angle = -math.pi / 2 + quarters * math.pi / 2
    # winder boundaries: rays from the pivot where the walking line has covered i winder goings
    angles = -math.pi / 2 + (np.arange(1, m + 1) * winder_going - lead_m) / half
    angles[-1] = end_angle
    corners = np.radians([-45.0, 45.0][:quarters])

    def boundary(angle: np.ndarray, inset_m: float = 0.0) -> np.ndarray:
        """Where rays from the pivot leave the turning square(s) (Chebyshev distance w), moved inwards."""
        d = np.c_[np.cos(angle), np.sin(angle)]
        reach = w / np.max(np.abs(d), axis=1, keepdims=True)
        return pivot + d * (reach - inset_m * np.sqrt(2.0))

    lead = np.array([[x1, half], [x1, -half]]) if lead_m > 1e-6 else np.zeros((0, 2))
    polygons = []
    for i, a1 in enumerate(angles):
        a0 = -math.pi / 2 if i == 0 else angles[i - 1]
        inner = corners[(corners > a0 + _EPS) & (corners < a1 - _EPS)]
        polygons.append(np.vstack([lead if i == 0 else np.zeros((0, 2)), boundary(np.r_[a0, inner, a1]),
                                   pivot]))
    tops = _tapered_treads(local, spec, rs, polygons, n_before + 1, waist_m=CLOSED_WAIST_M)
    if spec.railing:
        # the outer rail follows the pitch line: one riser per winder going along the walking line
        path_angle = np.sort(np.r_[-math.pi / 2, angles, corners])
        pitch0 = float(rs.level(n_before + 1))
        path = boundary(path_angle, RAIL_INSET_M)
        walked = lead_m + (path_angle + math.pi / 2) * half
        if lead_m > 1e-6:
            path = np.vstack([[x1, -half + RAIL_INSET_M], path])
            walked = np.r_[0.0, walked]
        _handrail(local, np.c_[path, pitch0 + walked / winder_going * rs.riser_m + RAIL_HEIGHT_M])
        mid = (np.r_[-math.pi / 2, angles[:-1]] + angles) / 2
        mid_walked = lead_m + (mid + math.pi / 2) * half
        _posts(local, np.c_[boundary(mid, RAIL_INSET_M), tops],
               pitch0 + mid_walked / winder_going * rs.riser_m + RAIL_HEIGHT_M)
    x_turn = x1 + lead_m
    turning = _rect(x1, -half, x_turn + w, half + (w if quarters == 2 else 0.0))
    if quarters == 1:
        run2 = _run(local, spec, rs, start_xy=(x_turn + half, half), direction_xy=(0.0, 1.0),
                    first_level=n_before + m + 1, n_treads=n_after)
        top = np.array([x_turn + half, half + n_after * g + APPROACH_M, spec.z_top_m])
    else:
        run2 = _run(local, spec, rs, start_xy=(x_turn, w), direction_xy=(-1.0, 0.0),
                    first_level=n_before + m + 1, n_treads=n_after)
        top = np.array([x_turn - n_after * g - APPROACH_M, w, spec.z_top_m])
    return _Plan((run1, turning, run2), None, np.array([-APPROACH_M, 0, rs.z0]), top, rs.n, rs.riser_m, g,
                 90.0 * quarters, w)


def _circle(centre_xy: np.ndarray, radius_m: float, angles: np.ndarray) -> np.ndarray:
    return centre_xy + radius_m * np.c_[np.cos(angles), np.sin(angles)]


def _spiral(local: _Local, spec: StairSpec) -> _Plan:
    """Wedge treads round a central column; the walking line at 2/3 of the radius."""
    outer = spec.diameter_m / 2
    walk = SPIRAL_WALK_FRACTION * outer
    centre = np.array([0.0, walk])
    going_wanted = min(max(spec.going_m, SPIRAL_GOING_M[0]), SPIRAL_GOING_M[1])
    clear = math.radians(360.0 - SPIRAL_END_SECTOR_DEG)
    for n in _riser_counts(spec, RUN_RISERS[0], 10 * RUN_RISERS[1]):
        riser = (spec.z_top_m - spec.z_bottom_m) / n
        theta = going_wanted / walk
        if (n - 1) * theta > clear:  # the stair passes over itself: keep the headroom one turn up
            theta = min(theta, riser * clear / (HEADROOM_M + UPPER_SLAB_MAX_M + 0.02))
        if theta * walk >= SPIRAL_GOING_M[0] - 1e-9:
            break
    else:
        raise InvalidConfig(f"StairSpec: a spiral of diameter {spec.diameter_m:.2f} m cannot keep "
                            f"{HEADROOM_M} m headroom with legal risers; make it wider")
    rs = _Risers(n, riser, spec.z_bottom_m)
    start = -math.pi / 2
    alpha = start + theta * np.arange(n)  # riser lines
    polygons = []
    for a0, a1 in zip(alpha[:-1], alpha[1:], strict=True):
        arc = np.linspace(a0, a1, 5)
        polygons.append(np.vstack([_circle(centre, SPIRAL_COLUMN_RADIUS_M / 2, np.array([a0, a1])),
                                   _circle(centre, outer, arc[::-1])]))
    # spiral treads are cantilevered plates: a thin waist keeps the headroom one turn below
    tops = _tapered_treads(local, spec, rs, polygons, 1, waist_m=SPIRAL_WAIST_M)
    column = _circle(centre, SPIRAL_COLUMN_RADIUS_M, np.linspace(0, 2 * math.pi, 16, endpoint=False))
    tris, part = prism_triangles(column, rs.z0, spec.z_top_m + RAIL_HEIGHT_M)
    local.add(tris[part != 1], STAIR)
    if spec.railing:
        n_path = max(2, int(np.ceil((alpha[-1] - alpha[0]) / np.radians(5))) + 1)
        path = np.linspace(alpha[0], alpha[-1], n_path)
        pitch = rs.z0 + riser + (path - start) / theta * riser
        _handrail(local, np.c_[_circle(centre, outer - RAIL_INSET_M, path), pitch + RAIL_HEIGHT_M])
        mid = (alpha[:-1] + alpha[1:]) / 2
        _posts(local, np.c_[_circle(centre, outer - RAIL_INSET_M, mid), tops],
               rs.z0 + riser + (mid - start) / theta * riser + RAIL_HEIGHT_M)
    # polygons circumscribing the circle, so every tread corner lies inside them
    k = 72
    big = outer / math.cos(math.pi / k)
    footprint = _circle(centre, big, np.linspace(0, 2 * math.pi, k, endpoint=False))
    end = alpha[-1]
    sector = math.radians(SPIRAL_END_SECTOR_DEG)
    rim = np.linspace(end + sector, end + 2 * math.pi, k)
    hub = np.linspace(end, end + sector, 8)
    opening = np.vstack([_circle(centre, big, rim), _circle(centre, SPIRAL_COLUMN_RADIUS_M + 0.05, hub)])
    exit_xy = _circle(centre, walk, np.array([end]))[0]
    tangent = np.array([-math.sin(end), math.cos(end)])
    top = np.r_[exit_xy + APPROACH_M * tangent, spec.z_top_m]
    return _Plan((footprint,), opening, np.array([-APPROACH_M, 0, rs.z0]), top, n, riser, theta * walk,
                 math.degrees((n - 1) * theta), outer - SPIRAL_COLUMN_RADIUS_M)


def _ramp(local: _Local, spec: StairSpec) -> _Plan:
    """A sloped slab (top FLOOR) thinning to nothing at its toe, with a level platform at the top."""
    slope_lo, slope_hi = RAMP_SLOPE_RANGE
    if not slope_lo - _EPS <= spec.ramp_slope <= slope_hi + _EPS:
        raise InvalidConfig(f"StairSpec.ramp_slope must be within 1:20 .. 1:12, got {spec.ramp_slope:.4f}")
    w, z0, z1 = spec.width_m, spec.z_bottom_m, spec.z_top_m
    length = (z1 - z0) / spec.ramp_slope
    end = length + RAMP_LEVEL_END_M
    thickness = min(RAMP_THICKNESS_M, z1 - z0)
    a, b, c = _A, _B, _C
    slope_corners = np.c_[a * length, np.where(b, w / 2, -w / 2),
                          np.where(c, np.where(a, z1, z0), np.where(a, z1 - thickness, z0))]
    level_corners = np.c_[length + a * RAMP_LEVEL_END_M, np.where(b, w / 2, -w / 2),
                          np.where(c, z1, z1 - thickness)]
    tris, label = _hexahedra(np.stack([slope_corners, level_corners]))
    # the toe is an edge, not a face; the two pieces meet at x = length inside the solid
    piece = np.repeat([0, 1], 12)
    keep = _drop_resting(tris, label, z0) & ~((piece == 0) & (label == 1)) & ~((piece == 1) & (label == 0))
    cls = np.where(label == 5, FLOOR, np.where(label == 4, CEILING, WALL))
    top = label[keep] == 5
    local.add(tris[keep], cls[keep], walkable=top, landing=top & (piece[keep] == 1))
    if spec.railing:
        stations = np.linspace(0.0, end, max(2, int(np.ceil(end / POST_SPACING_M)) + 1))
        surface = np.minimum(z0 + stations * spec.ramp_slope, z1)
        for side in (-1.0, 1.0):
            y = side * (w / 2 - RAIL_INSET_M)
            _handrail(local, np.array([[0.0, y, z0 + RAIL_HEIGHT_M], [length, y, z1 + RAIL_HEIGHT_M],
                                       [end, y, z1 + RAIL_HEIGHT_M]]))
            _posts(local, np.c_[stations, np.full(len(stations), y), surface], surface + RAIL_HEIGHT_M)
    footprint = _rect(-RAMP_LEVEL_END_M, -w / 2, end, w / 2)
    return _Plan((footprint,), _rect(0.0, -w / 2, end, w / 2), np.array([-APPROACH_M, 0, z0]),
                 np.array([length + APPROACH_M, 0, z1]), 0, 0.0, 0.0, 0.0, w)


_BUILDERS = {"straight": _straight, "dog_leg": _dog_leg, "l_shaped": _l_shaped, "three_flight": _three_flight,
             "winder": _winder, "spiral": _spiral, "ramp": _ramp}


# -- world frame ------------------------------------------------------------------------------------------

def _check(spec: StairSpec) -> None:
    problems = [
        (spec.stair_type in STAIR_TYPES, f"stair_type must be one of {STAIR_TYPES}, got {spec.stair_type!r}"),
        (spec.turn in ("left", "right"), f"turn must be 'left' or 'right', got {spec.turn!r}"),
        (spec.z_top_m > spec.z_bottom_m, "z_top_m must lie above z_bottom_m"),
        (0.6 <= spec.width_m <= 3.0, f"width_m must be within 0.6 .. 3.0, got {spec.width_m}"),
        (GOING_RANGE_M[0] - _EPS <= spec.going_m <= GOING_RANGE_M[1] + _EPS,
         f"going_m must be within {GOING_RANGE_M[0]} .. {GOING_RANGE_M[1]}, got {spec.going_m}"),
        (1.2 <= spec.diameter_m <= 3.5, f"diameter_m must be within 1.2 .. 3.5, got {spec.diameter_m}"),
    ]
    for ok, message in problems:
        if not ok:
            raise InvalidConfig(f"StairSpec: {message}")


def _to_world(xyz: np.ndarray, spec: StairSpec) -> np.ndarray:
    """Local (..., 3) points to world: mirror for right turns, rotate by the heading, shift to the origin."""
    out = np.array(xyz, float)
    if spec.turn == "right":
        out[..., 1] *= -1.0
    out = rotate_z(out, spec.heading_deg)
    out[..., :2] += np.asarray(spec.origin_xy, float)
    return out


def _xy_to_world(xy: np.ndarray, spec: StairSpec) -> np.ndarray:
    return _to_world(np.c_[xy, np.zeros(len(xy))], spec)[:, :2]


def _outline(parts: tuple[np.ndarray, ...]) -> np.ndarray:
    """(k, 2) outer boundary of the union of plan polygons (touching parts merge)."""
    import shapely

    union = shapely.union_all([shapely.Polygon(p) for p in parts]).buffer(1e-6, join_style="mitre")
    if union.geom_type != "Polygon":
        union = max(union.geoms, key=lambda g: g.area)
    return np.asarray(union.simplify(1e-5).exterior.coords)[:-1]


def _plan(spec: StairSpec) -> tuple[_Local, _Plan]:
    _check(spec)
    local = _Local()
    return local, _BUILDERS[spec.stair_type](local, spec)


def _layout(spec: StairSpec, plan: _Plan) -> StairLayout:
    footprint = _outline(plan.outline_parts)
    opening = footprint if plan.opening_xy is None else plan.opening_xy
    return StairLayout(footprint_xy=_xy_to_world(footprint, spec),
                       bottom_xyz=_to_world(plan.bottom_xyz, spec), top_xyz=_to_world(plan.top_xyz, spec),
                       top_opening_xy=_xy_to_world(opening, spec),
                       n_risers=plan.n_risers, riser_m=plan.riser_m, going_m=plan.going_m,
                       turn_deg=plan.turn_deg, width_m=plan.width_m)


def layout_stair(spec: StairSpec) -> StairLayout:
    """Where the stair of ``spec`` goes and how it steps, without building it.

    Returns
    -------
    StairLayout
        World-frame footprint (incl. landings and wells), standing points 0.6 m off both ends, the upper
        slab's stairwell hole, riser count and height, going and turn.

    Raises
    ------
    InvalidConfig
        If the spec is out of range or the height cannot be climbed with legal risers (0.14 .. 0.21 m,
        3 .. 22 risers per straight run, 2 m headroom in a spiral).
    """
    return _layout(spec, _plan(spec)[1])


def build_stair(builder: SceneBuilder, spec: StairSpec, *, flight_index: int, bottom_storey: int,
                top_storey: int, partial_top: bool = False) -> FlightTruth:
    """Add the stair (or ramp) of ``spec`` to ``builder`` and return its truth.

    Every face gets ``storey=bottom_storey`` (a stair belongs to its lower storey) and
    ``flight=flight_index``; faces keep ``partial=False`` whatever ``partial_top`` says, since the flight
    is not part of the upper level (``partial_top`` is accepted so callers pass both levels alike).

    Returns
    -------
    FlightTruth
        ``riser_m`` the built riser, ``going_m`` the going on the walking line, ``turn_deg`` the turn of
        the walking line, footprint and standing points in world coordinates.

    Raises
    ------
    InvalidConfig
        As :func:`layout_stair`.
    """
    local, plan = _plan(spec)
    layout = _layout(spec, plan)
    tris = _to_world(np.concatenate(local.triangles), spec)
    if spec.turn == "right":  # mirroring turns triangles inside out
        tris = tris[:, [0, 2, 1]]
    builder.add_triangles(tris, np.concatenate(local.face_class), storey=bottom_storey, flight=flight_index,
                          partial=False, landing=np.concatenate(local.landing),
                          walkable=np.concatenate(local.walkable))
    return FlightTruth(index=flight_index, stair_type=spec.stair_type, bottom_storey=bottom_storey,
                       top_storey=top_storey, n_risers=plan.n_risers, riser_m=plan.riser_m,
                       going_m=plan.going_m, width_m=plan.width_m, z_bottom_m=spec.z_bottom_m,
                       z_top_m=spec.z_top_m,
                       turn_deg=plan.turn_deg, open_risers=spec.open_risers and spec.stair_type != "ramp",
                       footprint_xy=layout.footprint_xy, bottom_xyz=layout.bottom_xyz, top_xyz=layout.top_xyz)
