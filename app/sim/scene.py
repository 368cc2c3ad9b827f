"""A labelled triangle mesh with its truth tables: the one input of the scanner and the reference planner.

Coordinates are world metres, z up. Every triangle carries the truth a scanned point on it inherits:
class (LAS code of :class:`app.constants.LeafClass`), storey (walkable level, bottom-up from 0, partial
storeys included; -1 none), flight (index into :attr:`Scene.flights`, -1 none), whether the level is a
partial storey, whether the surface is a landing, whether a body may stand on it, and the probability that
a laser ray passes through it (glass-like walls).

Class rules shared by every source (random plans and IFC models):

* floor: walkable top of a slab, mezzanine, gallery, ramp or threshold;
* ceiling: underside of a slab or roof, dropped and sloped ceilings, beams' undersides;
* wall: static vertical structure (walls, columns, slab edges, door frames, full-height partitions);
* stair: every surface of a staircase (treads, risers, landings between flights, stringers, soffit);
* obstacle: furniture, railings, balustrades, low partitions, open door leaves, clutter;
* unclassified (1): points that belong to nothing static (ghosts of people walking).

>>> b = SceneBuilder()
>>> b.add_box((0, 0, -0.2), (4, 3, 0), top=FLOOR, bottom=CEILING, sides=WALL, storey=0, walkable_top=True)
>>> scene = b.build(storeys=(StoreyTruth(0, 0.0, 2.6),), name="slab")
>>> scene.faces.shape, int((scene.face_class == FLOOR).sum()), bool(scene.face_walkable.sum() == 2)
((12, 3), 2, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from app.constants import LeafClass

FLOOR, CEILING, WALL, STAIR, OBSTACLE = (int(LeafClass.FLOOR), int(LeafClass.CEILING), int(LeafClass.WALL),
                                         int(LeafClass.STAIR), int(LeafClass.OBSTACLE))
UNCLASSIFIED = int(LeafClass.UNCLASSIFIED)

#: stair types a flight's truth may carry (``FlightTruth.stair_type``)
STAIR_TYPES = ("straight", "dog_leg", "l_shaped", "three_flight", "winder", "spiral", "ramp")

#: building families of the random plan generator (``Scene.family``); IFC scenes use "ifc", real ones "real"
FAMILIES = ("corridor", "open_plan", "mezzanine_hall", "atrium", "shaped_envelope", "angled_wing",
            "split_level", "basement_hall")


@dataclass(frozen=True)
class StoreyTruth:
    """One walkable level: ``floor_z_m`` its floor top, ``ceiling_z_m`` the underside above it (metres).

    ``partial`` marks a mezzanine, gallery or split level covering only part of the footprint;
    ``footprint_xy`` is its walkable outline as an (k, 2) polygon (None: the whole building).
    """

    index: int
    floor_z_m: float
    ceiling_z_m: float
    partial: bool = False
    name: str = ""
    footprint_xy: np.ndarray | None = None


@dataclass(frozen=True)
class FlightTruth:
    """One stair (or ramp) joining two levels; ``stair_type`` is one of :data:`STAIR_TYPES`.

    ``riser_m`` / ``going_m`` are the nominal step rise and tread depth along the walking line (0 for a
    ramp); ``turn_deg`` the total turn of the walking line (0 straight, 180 a U or dog-leg, 360+ spiral);
    ``footprint_xy`` (k, 2) the plan outline; ``bottom_xyz`` / ``top_xyz`` a standing point on the walkable
    level just off each end.
    """

    index: int
    stair_type: str
    bottom_storey: int
    top_storey: int
    n_risers: int
    riser_m: float
    going_m: float
    width_m: float
    z_bottom_m: float
    z_top_m: float
    turn_deg: float
    open_risers: bool
    footprint_xy: np.ndarray
    bottom_xyz: np.ndarray
    top_xyz: np.ndarray


@dataclass(frozen=True)
class DoorTruth:
    """A doorway: ``centre_xyz`` on the floor in the middle of the opening, clear ``width_m`` × ``height_m``.

    ``leaf`` is "none", "open" or "shut"; ``normal_xy`` the unit vector through the opening; ``storey``
    the level it is on.
    """

    centre_xyz: np.ndarray
    normal_xy: np.ndarray
    width_m: float
    height_m: float
    leaf: str
    storey: int


@dataclass(frozen=True)
class Scene:
    """Triangles ``vertices[faces]`` with per-face truth (see the module docstring) and truth tables."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    face_class: np.ndarray  # (F,) uint8
    face_storey: np.ndarray  # (F,) int16
    face_flight: np.ndarray  # (F,) int16
    face_partial: np.ndarray  # (F,) bool
    face_landing: np.ndarray  # (F,) bool
    face_walkable: np.ndarray  # (F,) bool
    face_transmit: np.ndarray  # (F,) float32 in [0, 1)
    storeys: tuple[StoreyTruth, ...] = ()
    flights: tuple[FlightTruth, ...] = ()
    doors: tuple[DoorTruth, ...] = ()
    name: str = ""
    family: str = ""
    metadata: dict = field(default_factory=dict)

    @property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) float64 corner coordinates."""
        return self.vertices[self.faces]

    def face_normals(self) -> np.ndarray:
        """(F, 3) float64 unit normals (right-hand rule on the corner order; zero for degenerate faces)."""
        t = self.triangles
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)

    def face_areas(self) -> np.ndarray:
        """(F,) float64 triangle areas in m²."""
        t = self.triangles
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    def bounds(self) -> np.ndarray:
        """(2, 3) float64 lower and upper corner of the mesh."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def _prefixed(prefix: str, name: str) -> str:
    return f"{prefix}{name}"


_PER_FACE = ("face_class", "face_storey", "face_flight", "face_partial", "face_landing", "face_walkable",
             "face_transmit")


def scene_arrays(scene: Scene, prefix: str = "scene_") -> dict[str, np.ndarray]:
    """The mesh and per-face truth as plain arrays (for a ``.truth.npz``); tables are written separately."""
    out = {_prefixed(prefix, "vertices"): scene.vertices, _prefixed(prefix, "faces"): scene.faces}
    for name in _PER_FACE:
        out[_prefixed(prefix, name)] = getattr(scene, name)
    return out


def scene_from_arrays(arrays: dict[str, np.ndarray], prefix: str = "scene_", **tables: Any) -> Scene:
    """Inverse of :func:`scene_arrays`; ``tables`` fill the remaining :class:`Scene` fields."""
    values: dict[str, Any] = {name: np.asarray(arrays[_prefixed(prefix, name)]) for name in _PER_FACE}
    values["vertices"] = np.asarray(arrays[_prefixed(prefix, "vertices")], np.float64)
    values["faces"] = np.asarray(arrays[_prefixed(prefix, "faces")], np.int64)
    return Scene(**values, **tables)


# -- building meshes -------------------------------------------------------------------------------------

#: the 12 triangles of a unit box, outward facing, as corner indices into the 8 corners
#: (corner i = (i & 1, i >> 1 & 1, i >> 2 & 1)); face label per triangle: 0 -x, 1 +x, 2 -y, 3 +y, 4 -z, 5 +z
_BOX_TRIANGLES = np.array([
    [0, 4, 6], [0, 6, 2],  # -x
    [1, 3, 7], [1, 7, 5],  # +x
    [0, 1, 5], [0, 5, 4],  # -y
    [2, 6, 7], [2, 7, 3],  # +y
    [0, 2, 3], [0, 3, 1],  # -z
    [4, 5, 7], [4, 7, 6],  # +z
])
_BOX_FACE_LABEL = np.repeat(np.arange(6), 2)
_UNIT_CORNERS = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)


def box_triangles(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of axis-aligned boxes.

    Parameters
    ----------
    lo, hi : (k, 3) or (3,) float64
        Lower and upper corners.

    Returns
    -------
    triangles : (12 k, 3, 3) float64
        Outward-facing triangles, box by box.
    face_label : (12 k,) int64
        Which box face each triangle lies on: 0 -x, 1 +x, 2 -y, 3 +y, 4 -z (bottom), 5 +z (top).
    """
    lo, hi = np.atleast_2d(np.asarray(lo, float)), np.atleast_2d(np.asarray(hi, float))
    corners = lo[:, None, :] + _UNIT_CORNERS[None] * (hi - lo)[:, None, :]  # (k, 8, 3)
    tris = corners[:, _BOX_TRIANGLES]  # (k, 12, 3, 3)
    return tris.reshape(-1, 3, 3), np.tile(_BOX_FACE_LABEL, len(lo))


def prism_triangles(polygon_xy: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a vertical prism over a simple polygon (any winding, no holes).

    Returns
    -------
    triangles : (m, 3, 3) float64
        Outward-facing side quads (two triangles per edge), then bottom and top caps.
    part : (m,) int64
        0 side, 1 bottom, 2 top.
    """
    import mapbox_earcut

    poly = np.asarray(polygon_xy, float)
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if area2 < 0:
        poly = poly[::-1]  # counter-clockwise from above
    n = len(poly)
    a, b = poly, np.roll(poly, -1, axis=0)
    lo_a, lo_b = np.c_[a, np.full(n, z0)], np.c_[b, np.full(n, z0)]
    hi_a, hi_b = np.c_[a, np.full(n, z1)], np.c_[b, np.full(n, z1)]
    sides = np.concatenate([np.stack([lo_a, lo_b, hi_b], 1), np.stack([lo_a, hi_b, hi_a], 1)])
    cap = mapbox_earcut.triangulate_float64(poly, np.array([n], np.uint32)).reshape(-1, 3)
    top = np.c_[poly, np.full(n, z1)][cap]
    bottom = np.c_[poly, np.full(n, z0)][cap[:, ::-1]]
    tris = np.concatenate([sides, bottom, top])
    part = np.concatenate([np.zeros(len(sides), np.int64), np.ones(len(bottom), np.int64),
                           np.full(len(top), 2, np.int64)])
    return tris, part


def rotate_z(xyz: np.ndarray, angle_deg: float, about_xy: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Rotate points (..., 3) counter-clockwise about a vertical axis through ``about_xy``."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    out = np.array(xyz, float, copy=True)
    x, y = out[..., 0] - about_xy[0], out[..., 1] - about_xy[1]
    out[..., 0], out[..., 1] = c * x - s * y + about_xy[0], s * x + c * y + about_xy[1]
    return out


@dataclass
class _Part:
    triangles: np.ndarray
    face_class: np.ndarray
    storey: int
    flight: int
    partial: bool
    landing: np.ndarray
    walkable: np.ndarray
    transmit: float


class SceneBuilder:
    """Collects labelled triangles; :meth:`build` welds nothing and returns a :class:`Scene`."""

    def __init__(self) -> None:
        self._parts: list[_Part] = []

    def add_triangles(self, triangles: np.ndarray, face_class: int | np.ndarray, *, storey: int = -1,
                      flight: int = -1, partial: bool = False, landing: bool | np.ndarray = False,
                      walkable: bool | np.ndarray = False, transmit: float = 0.0) -> None:
        """Add (m, 3, 3) triangles with their truth (scalars apply to all of them)."""
        tris = np.asarray(triangles, float).reshape(-1, 3, 3)
        m = len(tris)

        def per_triangle(value: object, dtype: type) -> np.ndarray:
            return np.broadcast_to(np.asarray(value, dtype), (m,)).copy()

        self._parts.append(_Part(tris, per_triangle(face_class, np.uint8), storey, flight, partial,
                                 per_triangle(landing, bool), per_triangle(walkable, bool), transmit))

    def add_box(self, lo: tuple[float, float, float], hi: tuple[float, float, float], *, top: int,
                bottom: int, sides: int, rotation_deg: float = 0.0,
                about_xy: tuple[float, float] = (0.0, 0.0), walkable_top: bool = False,
                **truth: object) -> None:
        """An axis-aligned box (optionally turned about a vertical axis), a class for top, bottom, sides."""
        tris, label = box_triangles(np.asarray(lo), np.asarray(hi))
        if rotation_deg:
            tris = rotate_z(tris, rotation_deg, about_xy)
        cls = np.where(label == 5, top, np.where(label == 4, bottom, sides)).astype(np.uint8)
        self.add_triangles(tris, cls, walkable=walkable_top & (label == 5), **truth)  # type: ignore[arg-type]

    def add_prism(self, polygon_xy: np.ndarray, z0: float, z1: float, *, top: int, bottom: int, sides: int,
                  walkable_top: bool = False, **truth: object) -> None:
        """A vertical prism over a polygon with a class for top, bottom and sides."""
        tris, part = prism_triangles(polygon_xy, z0, z1)
        cls = np.where(part == 2, top, np.where(part == 1, bottom, sides)).astype(np.uint8)
        self.add_triangles(tris, cls, walkable=walkable_top & (part == 2), **truth)  # type: ignore[arg-type]

    def build(self, *, storeys: tuple[StoreyTruth, ...] = (), flights: tuple[FlightTruth, ...] = (),
              doors: tuple[DoorTruth, ...] = (), name: str = "", family: str = "",
              metadata: dict | None = None) -> Scene:
        """Concatenate every part into one :class:`Scene` (three vertices per triangle)."""
        if not self._parts:
            tris = np.zeros((0, 3, 3))
        else:
            tris = np.concatenate([p.triangles for p in self._parts])
        sizes = [len(p.triangles) for p in self._parts]

        def per_face(values: list, dtype: type) -> np.ndarray:
            return np.repeat(np.asarray(values, dtype), sizes) if sizes else np.zeros(0, dtype)

        def cat(arrays: list[np.ndarray], dtype: type) -> np.ndarray:
            return np.concatenate(arrays).astype(dtype) if arrays else np.zeros(0, dtype)

        return Scene(
            vertices=tris.reshape(-1, 3), faces=np.arange(3 * len(tris), dtype=np.int64).reshape(-1, 3),
            face_class=cat([p.face_class for p in self._parts], np.uint8),
            face_storey=per_face([p.storey for p in self._parts], np.int16),
            face_flight=per_face([p.flight for p in self._parts], np.int16),
            face_partial=per_face([p.partial for p in self._parts], bool),
            face_landing=cat([p.landing for p in self._parts], bool),
            face_walkable=cat([p.walkable for p in self._parts], bool),
            face_transmit=per_face([p.transmit for p in self._parts], np.float32),
            storeys=storeys, flights=flights, doors=doors, name=name, family=family,
            metadata=dict(metadata or {}),
        )


def merge_scenes(scenes: list[Scene], **overrides: object) -> Scene:
    """Concatenate meshes (truth tables from the first scene unless given in ``overrides``)."""
    first = scenes[0]
    offsets = np.cumsum([0] + [len(s.vertices) for s in scenes[:-1]])
    values: dict[str, object] = {
        "vertices": np.concatenate([s.vertices for s in scenes]),
        "faces": np.concatenate([s.faces + o for s, o in zip(scenes, offsets, strict=True)]),
    }
    for name in _PER_FACE:
        values[name] = np.concatenate([getattr(s, name) for s in scenes])
    for f in fields(Scene):
        if f.name not in values:
            values[f.name] = overrides.get(f.name, getattr(first, f.name))
    return Scene(**values)  # type: ignore[arg-type]
