"""Scenes from IFC building models: the labelled mesh and its truth tables from the IFC element classes.

Geometry comes from the IfcOpenShell iterator in world coordinates (CGAL's simple kernel, OpenCASCADE where
it fails: the same meshes, many times faster on faceted furniture). In IfcOpenShell 0.9 its output is in
SI metres whatever the file's length unit (``convert-back-units`` is off by default: a model in millimetres
such as IfcOpenHouse comes out in metres); attribute lengths (storey elevations, door sizes, placements)
are in the project unit and are scaled with :func:`ifcopenshell.util.unit.calculate_unit_scale`.

Class rules (see :mod:`app.sim.scene`), by element class or the class of the element it is a part of:

* ``IfcSlab`` (also ``IfcFooting``, ``IfcRamp``, flooring coverings): faces up floor (walkable when flat
  enough), down ceiling, edges wall;
* ``IfcWall``, ``IfcColumn``, ``IfcCurtainWall`` and its parts, plates: wall (glazing panels of a curtain
  wall let rays through);
* ``IfcStair`` / ``IfcStairFlight`` and their parts: stair (faces up walkable; landing slabs flagged);
* ``IfcRoof`` and roof slabs, ``IfcBeam``, ``IfcMember``: faces down ceiling (the sloped ceilings of an
  attic, undersides of beams), others wall — structure, not obstacle;
* ``IfcCovering``: ceiling; ``IfcRailing``, furniture, proxies and any other element: obstacle;
* ``IfcDoor``, ``IfcWindow``, ``IfcOpeningElement``, ``IfcSpace``, ``IfcSite`` and their parts are left out:
  doors are openings people pass (they become :class:`~app.sim.scene.DoorTruth`), windows let rays out.

Storeys come from ``IfcBuildingStorey`` elevations, each snapped to the top of the largest floor near it;
every face belongs to the storey whose floor it stands on (by height).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import numpy as np

from app.errors import InvalidConfig, NotFound
from app.sim.scene import (
    CEILING,
    FLOOR,
    OBSTACLE,
    STAIR,
    WALL,
    DoorTruth,
    FlightTruth,
    Scene,
    StoreyTruth,
)

#: element classes (and everything aggregated into them) left out of the mesh
SKIPPED_CLASSES = ("IfcDoor", "IfcWindow", "IfcOpeningElement", "IfcSpace", "IfcSite", "IfcVirtualElement",
                   "IfcAnnotation")
#: IfcOpenShell geometry kernel: CGAL's simple kernel with OpenCASCADE as fallback
GEOMETRY_LIBRARY: Final = "hybrid-cgal-simple-opencascade"
#: probability that a ray passes a glazing panel of a curtain wall (clear float glass transmits ~0.85)
GLAZING_TRANSMIT = 0.85
#: a face whose unit normal has z at least this faces up (within 45° of vertical); at most minus it, down
FACING_NZ = float(np.cos(np.radians(45.0)))
#: roof and beam faces with normal z below this face down (sloped attic ceilings up to 75° pitch)
SLOPED_DOWN_NZ = -float(np.cos(np.radians(75.0)))
#: an up-facing floor or tread is walkable when its slope is within 20°
WALKABLE_NZ = float(np.cos(np.radians(20.0)))
#: a face stands on a storey's floor when its centroid is at most this below it [m]
STOREY_TOLERANCE_M = 0.05
#: a wall's flat top within this height of a floor is a door threshold [m]
THRESHOLD_TOLERANCE_M = 0.02
#: a storey elevation snaps to a floor top within this height [m] (Revit levels sit under the finish)
STOREY_SNAP_M = 0.5
#: a stair's end snaps to a storey floor within this height [m]
FLIGHT_END_SNAP_M = 0.1
#: a flight's standing points lie this far beyond its first and last tread centre [m] (a body's depth)
FLIGHT_END_OFFSET_M = 0.5
#: treads smaller than this are handrail tops or trims, not steps [m²]
MIN_TREAD_AREA_M2 = 0.02

#: IFC stair shape (IfcStair.ShapeType / PredefinedType, IfcStairFlight.PredefinedType) -> stair type
IFC_STAIR_TYPES = {
    "STRAIGHT_RUN_STAIR": "straight", "TWO_STRAIGHT_RUN_STAIR": "straight", "STRAIGHT": "straight",
    "QUARTER_TURN_STAIR": "l_shaped", "QUARTER_WINDING_STAIR": "winder", "HALF_WINDING_STAIR": "winder",
    "HALF_TURN_STAIR": "dog_leg", "DOUBLE_RETURN_STAIR": "dog_leg", "TWO_QUARTER_TURN_STAIR": "three_flight",
    "THREE_QUARTER_TURN_STAIR": "three_flight", "TWO_QUARTER_WINDING_STAIR": "winder",
    "THREE_QUARTER_WINDING_STAIR": "winder", "WINDER": "winder", "FREEFORM": "winder",
    "SPIRAL_STAIR": "spiral", "SPIRAL": "spiral", "CURVED_RUN_STAIR": "spiral",
    "TWO_CURVED_RUN_STAIR": "spiral", "CURVED": "spiral",
}

# roles of an element: how its faces are labelled
_SLAB, _ROOF, _STRUCTURE, _WALL, _GLASS, _STAIR, _LANDING, _COVERING, _OBSTACLE = range(9)


@dataclass(frozen=True)
class _Element:
    """How the faces of one IFC element are labelled."""

    role: int
    stair_id: int  # IFC id of the stair or flight the faces count for, 0 none
    ifc_class: str


@dataclass(frozen=True)
class _Shape:
    """Triangles (m, 3, 3) float64 world metres of one element, and how they are labelled."""

    triangles: np.ndarray
    element: _Element


def _ancestors(element: Any) -> list[Any]:
    """The element and every element it is aggregated or nested into, innermost first."""
    import ifcopenshell.util.element as ifc_element

    chain = [element]
    for _ in range(16):  # aggregation trees are shallow; the bound guards a cyclic file
        parent = ifc_element.get_aggregate(chain[-1]) or ifc_element.get_nest(chain[-1])
        if parent is None or not parent.is_a("IfcProduct"):
            break
        chain.append(parent)
    return chain


def _predefined(element: Any) -> str:
    for attribute in ("PredefinedType", "ShapeType"):
        value = getattr(element, attribute, None)
        if value and value not in ("NOTDEFINED", "USERDEFINED"):
            return str(value)
    return ""


def _role(element: Any) -> tuple[int | None, Any]:
    """The labelling role of an element (None: left out) and the stair or flight it belongs to."""
    chain = _ancestors(element)
    if any(e.is_a(name) for e in chain for name in SKIPPED_CLASSES):
        return None, None
    stair = next((e for e in chain if e.is_a("IfcStairFlight")), None)
    stair = stair or next((e for e in chain if e.is_a("IfcStair")), None)
    if stair is not None:
        if element.is_a("IfcRailing"):
            return _OBSTACLE, None
        return (_LANDING if element.is_a("IfcSlab") else _STAIR), stair
    if any(e.is_a("IfcRoof") for e in chain) or (element.is_a("IfcSlab") and _predefined(element) == "ROOF"):
        return _ROOF, None
    if any(e.is_a("IfcCurtainWall") for e in chain):
        return (_GLASS if element.is_a("IfcPlate") else _WALL), None
    if element.is_a("IfcCovering"):
        return (_SLAB if _predefined(element) == "FLOORING" else _COVERING), None
    if element.is_a("IfcSlab") or element.is_a("IfcFooting") or element.is_a("IfcRamp") \
            or element.is_a("IfcRampFlight"):
        return (_LANDING if _predefined(element) == "LANDING" else _SLAB), None
    if element.is_a("IfcBeam") or element.is_a("IfcMember"):
        return _STRUCTURE, None
    if element.is_a("IfcWall") or element.is_a("IfcColumn") or element.is_a("IfcPlate"):
        return _WALL, None
    return _OBSTACLE, None


def _shapes(model: Any, elements: list[Any], threads: int) -> dict[int, np.ndarray]:
    """World triangles (m, 3, 3) float64 metres of each element id, from the geometry iterator."""
    import ifcopenshell.geom

    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    out: dict[int, np.ndarray] = {}
    if not elements:
        return out
    # CGAL first (its faceted meshes are fifteen times faster than OpenCASCADE on furniture), OpenCASCADE for
    # what CGAL cannot build
    iterator = ifcopenshell.geom.iterator(settings, model, threads, include=elements,
                                          geometry_library=GEOMETRY_LIBRARY)
    if not iterator.initialize():
        return out
    while True:
        shape = iterator.get()
        verts = np.asarray(shape.geometry.verts, np.float64).reshape(-1, 3)
        faces = np.asarray(shape.geometry.faces, np.int64).reshape(-1, 3)
        out[shape.id] = verts[faces]
        if not iterator.next():
            break
    return out


def _unit_normals(tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area2 = np.linalg.norm(n, axis=1)
    return np.divide(n, area2[:, None], out=np.zeros_like(n), where=area2[:, None] > 0), area2 / 2


def _label(role: int, nz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-face class (uint8), walkable, landing flags and transmission of one element's faces."""
    up, down = nz >= FACING_NZ, nz <= -FACING_NZ
    walkable = np.zeros(len(nz), bool)
    landing = np.zeros(len(nz), bool)
    transmit = np.zeros(len(nz), np.float32)
    if role == _SLAB:
        cls = np.where(up, FLOOR, np.where(down, CEILING, WALL))
        walkable = nz >= WALKABLE_NZ
    elif role in (_ROOF, _STRUCTURE):
        cls = np.where(nz <= SLOPED_DOWN_NZ, CEILING, WALL)
    elif role in (_STAIR, _LANDING):
        cls = np.full(len(nz), STAIR)
        walkable = nz >= WALKABLE_NZ
        landing = walkable & (role == _LANDING)
    elif role == _COVERING:
        cls = np.full(len(nz), CEILING)
    elif role in (_WALL, _GLASS):
        cls = np.full(len(nz), WALL)
        transmit[:] = GLAZING_TRANSMIT if role == _GLASS else 0.0
    else:
        cls = np.full(len(nz), OBSTACLE)
    return cls.astype(np.uint8), walkable, landing, transmit


def _storey_floors(model: Any, unit_scale: float, tris: np.ndarray, cls: np.ndarray,
                   area: np.ndarray, normal_z: np.ndarray) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """IFC storeys in height order, their elevations [m] and floor heights [m].

    A storey's floor is the top of the largest floor area within :data:`STOREY_SNAP_M` of its elevation
    (the elevation itself when no floor is near); a storey without an elevation stands on the lowest floor.
    """
    storeys = list(model.by_type("IfcBuildingStorey"))
    floor = (cls == FLOOR) & (normal_z >= WALKABLE_NZ)
    floor_z = np.round(tris[floor][:, :, 2].mean(axis=1), 2)
    levels, where = np.unique(floor_z, return_inverse=True)
    level_area = np.bincount(where, area[floor], minlength=len(levels))
    elevations = []
    for storey in storeys:
        if storey.Elevation is not None:
            elevations.append(float(storey.Elevation) * unit_scale)
        else:
            elevations.append(float(levels[0]) if len(levels) else 0.0)
    if not storeys:
        elevations = [float(levels[np.argmax(level_area)]) if len(levels) else 0.0]
    elevation = np.array(elevations, np.float64)
    floors = elevation.copy()
    for i, z in enumerate(elevation):
        near = np.abs(levels - z) <= STOREY_SNAP_M
        if near.any():
            floors[i] = levels[near][np.argmax(level_area[near])]
    order = np.argsort(floors, kind="stable")
    return [storeys[i] for i in order] if storeys else [None], elevation[order], floors[order]


def _face_storey(z: np.ndarray, floors: np.ndarray) -> np.ndarray:
    """(m,) int16 storey whose floor each height stands on (-1 below the lowest)."""
    return (np.searchsorted(floors - STOREY_TOLERANCE_M, z, side="right") - 1).astype(np.int16)


def _ceilings(tris: np.ndarray, cls: np.ndarray, area: np.ndarray, floors: np.ndarray) -> np.ndarray:
    """Each storey's ceiling height: area-weighted median of the ceilings over it (floor + 2.5 m if none)."""
    z = tris[:, :, 2].mean(axis=1)
    ceiling = cls == CEILING
    out = floors + 2.5
    for i, floor_z in enumerate(floors):
        top = floors[i + 1] if i + 1 < len(floors) else np.inf
        over = ceiling & (z > floor_z + 1.5) & (z <= top + STOREY_TOLERANCE_M)
        if over.any():
            zs, weights = z[over], area[over]
            order = np.argsort(zs)
            cumulative = np.cumsum(weights[order])
            out[i] = zs[order][np.searchsorted(cumulative, cumulative[-1] / 2)]
    return out


def _stair_type(stair: Any, step_turn_deg: np.ndarray, has_landing: bool) -> str:
    """From the IFC shape type; geometrically from the walking line's turn when the model does not say.

    ``step_turn_deg`` (k,) float64 is the turn between successive treads: a spiral turns by about the
    same angle at every step, a winder only at some, a dog-leg or L-shaped stair at its landing.
    """
    if stair.is_a("IfcRamp") or stair.is_a("IfcRampFlight"):
        return "ramp"
    named = IFC_STAIR_TYPES.get(_predefined(stair))
    if named:
        return named
    turn = abs(float(step_turn_deg.sum()))
    magnitude = np.abs(step_turn_deg)
    uniform = bool(len(magnitude) >= 3 and np.all(np.sign(step_turn_deg) == np.sign(step_turn_deg[0]))
                   and magnitude.min() >= 0.4 * magnitude.mean())
    if turn >= 150 and uniform:
        return "spiral"
    if turn >= 135:
        return "dog_leg" if has_landing else "winder"
    if turn >= 45:
        return "l_shaped" if has_landing else "winder"
    return "straight"


def _flight(index: int, stair: Any, tris: np.ndarray, floors: np.ndarray) -> FlightTruth:
    """Truth of one stair or flight from its triangles (m, 3, 3): treads are its flat up-facing faces."""
    from shapely.geometry import MultiPoint

    normal, area = _unit_normals(tris)
    centroid = tris.mean(axis=1)
    z_bottom = float(tris[:, :, 2].min())
    snap = np.abs(floors - z_bottom) <= FLIGHT_END_SNAP_M
    bottom_storey = int(np.flatnonzero(snap)[0]) if snap.any() else -1
    z_bottom = float(floors[bottom_storey]) if bottom_storey >= 0 else z_bottom

    tread = (normal[:, 2] >= WALKABLE_NZ) & (centroid[:, 2] > z_bottom + 0.02)
    level_z = np.round(centroid[tread, 2], 2)
    levels, where = np.unique(level_z, return_inverse=True)
    level_area = np.bincount(where, area[tread], minlength=len(levels))
    # railings and trims on top of the stair are small; a tread above the next floor is a handrail top
    next_floor = floors[floors > z_bottom + 0.5]
    ceiling_z = float(next_floor[0]) + FLIGHT_END_SNAP_M if len(next_floor) else np.inf
    step = (level_area >= MIN_TREAD_AREA_M2) & (levels <= ceiling_z)
    levels, level_area = levels[step], level_area[step]
    kept = np.flatnonzero(step)
    tread_xy = np.array([np.average(centroid[tread][where == k, :2], axis=0, weights=area[tread][where == k])
                         for k in kept]).reshape(-1, 2)
    top = float(levels[-1]) if len(levels) else float(tris[:, :, 2].max())
    rises = np.diff(np.concatenate([[z_bottom], levels]))
    riser_guess = float(np.median(rises)) if len(rises) else top - z_bottom
    arrive = (floors >= top - FLIGHT_END_SNAP_M) & (floors <= top + 1.5 * riser_guess)
    top_storey = int(np.flatnonzero(arrive)[0]) if arrive.any() else int(_face_storey(np.array([top]),
                                                                                           floors)[0])
    z_top = float(floors[top_storey]) if arrive.any() else top
    # the last tread is the arrival floor itself when it lies within half a rise of it
    n_treads = len(levels)
    n_risers = max(1, n_treads if z_top - top < riser_guess / 2 else n_treads + 1)
    riser = (z_top - z_bottom) / n_risers

    moves = np.diff(tread_xy, axis=0)
    going = float(np.median(np.linalg.norm(moves, axis=1))) if len(moves) else 0.0
    heading = np.arctan2(moves[:, 1], moves[:, 0])
    step_turn = np.degrees(np.angle(np.exp(1j * np.diff(heading))))
    typical = float(np.median(level_area)) if len(level_area) else 0.0
    has_landing = bool(len(level_area) and level_area.max() > 2.5 * typical)
    width = typical / going if going > 0 else float(np.sqrt(typical))
    # closed risers: vertical faces facing along the walk covering at least half the rise times width
    vertical = np.abs(normal[:, 2]) < 0.1
    open_risers = bool(area[vertical].sum() < 0.5 * n_risers * riser * width)

    hull = MultiPoint(tris[:, :, :2].reshape(-1, 2)).convex_hull
    footprint = np.asarray(hull.exterior.coords)[:-1] if hull.geom_type == "Polygon" else tris[0, :, :2]
    first_dir = moves[0] / max(np.linalg.norm(moves[0]), 1e-9) if len(moves) else np.zeros(2)
    last_dir = moves[-1] / max(np.linalg.norm(moves[-1]), 1e-9) if len(moves) else np.zeros(2)
    off_m = max(going, FLIGHT_END_OFFSET_M)
    start_xy = tread_xy[0] - off_m * first_dir if len(tread_xy) else footprint.mean(axis=0)
    end_xy = tread_xy[-1] + off_m * last_dir if len(tread_xy) else footprint.mean(axis=0)
    stair_type = _stair_type(stair, step_turn, has_landing)
    # the tread centroids miss the first and last step of the walking line; a spiral turns at every one
    turn_deg = float(step_turn.mean() * n_risers) if stair_type == "spiral" and len(step_turn) else float(
        step_turn.sum())
    return FlightTruth(
        index=index, stair_type=stair_type, bottom_storey=bottom_storey,
        top_storey=top_storey, n_risers=n_risers, riser_m=riser, going_m=going, width_m=width,
        z_bottom_m=z_bottom, z_top_m=z_top, turn_deg=turn_deg, open_risers=open_risers,
        footprint_xy=footprint, bottom_xyz=np.array([*start_xy, z_bottom]),
        top_xyz=np.array([*end_xy, z_top]))


def _flights(model: Any, stair_of_face: np.ndarray, tris: np.ndarray,
             floors: np.ndarray) -> tuple[np.ndarray, tuple[FlightTruth, ...]]:
    """One flight per IfcStairFlight, or per IfcStair without flights; (F,) int16 flight of every face.

    The other parts of a stair made of flights (landings, stringers) go to the flight nearest in height.
    """
    groups = [i for i in dict.fromkeys(stair_of_face.tolist()) if i]
    runs = [i for i in groups if model.by_id(i).is_a("IfcStairFlight")]
    flight_ids = runs + [i for i in groups if not model.by_id(i).is_a("IfcStairFlight")
                         and not any(_in_stair(model.by_id(r), i) for r in runs)]
    face_flight = np.full(len(tris), -1, np.int16)
    flights = []
    for index, stair_id in enumerate(flight_ids):
        mine = stair_of_face == stair_id
        face_flight[mine] = index
        flights.append(_flight(index, model.by_id(stair_id), tris[mine], floors))
    z = tris[:, :, 2].mean(axis=1)
    for stair_id in set(groups) - set(flight_ids):
        mine = np.flatnonzero(stair_of_face == stair_id)
        bottom = np.array([f.z_bottom_m for f in flights])
        top = np.array([f.z_top_m for f in flights])
        gap = np.maximum(bottom[None, :] - z[mine, None], 0) + np.maximum(z[mine, None] - top[None, :], 0)
        face_flight[mine] = np.argmin(gap, axis=1)
    return face_flight, tuple(flights)


def _in_stair(flight: Any, stair_id: int) -> bool:
    return any(e.id() == stair_id for e in _ancestors(flight)[1:])


def _door(door: Any, tris: np.ndarray | None, wall: np.ndarray | None, unit_scale: float,
          floors: np.ndarray) -> DoorTruth:
    """Door truth from its placement axes, its geometry's extent and its overall size (project units).

    The centre across the wall is the middle of the host wall's thickness beside the door when the wall is
    known (a leaf and its frame rarely sit in the middle of the wall).
    """
    import ifcopenshell.util.placement as ifc_placement

    matrix = np.asarray(ifc_placement.get_local_placement(door.ObjectPlacement), np.float64)
    along, across = matrix[:3, 0], matrix[:3, 1]
    normal = across[:2] / max(float(np.linalg.norm(across[:2])), 1e-12)
    width = float(door.OverallWidth) * unit_scale if door.OverallWidth else 0.0
    height = float(door.OverallHeight) * unit_scale if door.OverallHeight else 0.0
    origin = matrix[:3, 3] * unit_scale
    if tris is not None and len(tris):
        pts = tris.reshape(-1, 3)
        s, t = pts @ along, pts @ across
        if wall is not None and len(wall):
            wall_pts = wall.reshape(-1, 3)
            wall_s = wall_pts @ along
            beside = (wall_s >= s.min() - 0.3) & (wall_s <= s.max() + 0.3)
            t = wall_pts[beside] @ across if beside.any() else t
        centre = (origin + along * ((s.min() + s.max()) / 2 - origin @ along)
                  + across * ((t.min() + t.max()) / 2 - origin @ across))
        centre[2] = pts[:, 2].min()
        width = width or float(s.max() - s.min())
        height = height or float(pts[:, 2].max() - pts[:, 2].min())
    else:
        centre = origin + along * width / 2
    return DoorTruth(centre_xyz=centre, normal_xy=normal, width_m=width, height_m=height, leaf="none",
                     storey=int(_face_storey(centre[2:3], floors)[0]))


def scene_from_ifc(path: str | Path, *, threads: int = 1) -> Scene:
    """A labelled :class:`Scene` (world metres, z up) with storeys, flights and doors from an IFC model.

    Parameters
    ----------
    path : str or Path
        An IFC-SPF file (IFC2x3 or IFC4).
    threads : int
        Geometry iterator threads (1 or 2; more rarely helps on small models).

    Returns
    -------
    Scene
        ``family`` "ifc"; ``metadata`` holds the source file, schema, unit scale, the storeys' IFC names
        and elevations and the number of elements per IFC class.

    Raises
    ------
    NotFound
        If the file does not exist.
    InvalidConfig
        If it is not a readable IFC model or has no geometry to scan.
    """
    import ifcopenshell.util.unit as ifc_unit

    path = Path(path)
    model = _open_model(path)
    unit_scale = float(ifc_unit.calculate_unit_scale(model))
    elements = _element_roles(model)
    doors: list[Any] = list(model.by_type("IfcDoor"))
    shapes = _shapes(model, [model.by_id(i) for i in elements] + doors, threads)
    parts = [_Shape(shapes[i], element) for i, element in elements.items() if i in shapes and len(shapes[i])]
    if not parts:
        raise InvalidConfig(f"{path} has no element geometry to scan")
    faces = _labelled_faces(parts)

    ifc_storeys, elevations, floors = _storey_floors(model, unit_scale, faces.triangles, faces.face_class,
                                                     faces.area, faces.normal[:, 2])
    ceilings = _ceilings(faces.triangles, faces.face_class, faces.area, floors)
    storeys = tuple(StoreyTruth(index=i, floor_z_m=float(floors[i]), ceiling_z_m=float(ceilings[i]),
                                name=str((s.Name if s is not None else None) or f"storey {i}"))
                    for i, s in enumerate(ifc_storeys))
    face_storey = _face_storey(faces.centroid_z, floors)
    faces = faces.with_thresholds(floors, face_storey)
    face_flight, flights = _flights(model, faces.stair_id, faces.triangles, floors)
    host_wall = _host_walls(doors)
    door_truth = tuple(_door(d, shapes.get(d.id()), shapes.get(host_wall.get(d.id(), -1)), unit_scale, floors)
                       for d in doors)
    project: Any = next(iter(model.by_type("IfcProject")), None)
    return Scene(
        vertices=faces.triangles.reshape(-1, 3),
        faces=np.arange(3 * len(faces.triangles), dtype=np.int64).reshape(-1, 3),
        face_class=faces.face_class, face_storey=face_storey, face_flight=face_flight,
        face_partial=np.zeros(len(faces.triangles), bool), face_landing=faces.landing,
        face_walkable=faces.walkable, face_transmit=faces.transmit.astype(np.float32), storeys=storeys,
        flights=flights, doors=door_truth,
        name=str((project.Name if project is not None else None) or path.stem), family="ifc",
        metadata=_metadata(path, model, unit_scale, storeys, elevations, parts),
    )


def _open_model(path: Path) -> Any:
    """The IFC model in ``path``.

    Raises
    ------
    NotFound
        If the file does not exist.
    InvalidConfig
        If it is not a readable IFC model.
    """
    import ifcopenshell

    if not path.is_file():
        raise NotFound(f"{path} does not exist")
    try:
        return ifcopenshell.open(str(path))
    except Exception as error:  # ifcopenshell raises bare errors of several kinds on a non-IFC file
        raise InvalidConfig(f"{path} is not a readable IFC model: {error}") from error


def _element_roles(model: Any) -> dict[int, _Element]:
    """The labelling role of every element the mesh holds (:func:`_role`), by IFC id in the model's order."""
    elements: dict[int, _Element] = {}
    for element in model.by_type("IfcElement"):
        role, stair = _role(element)
        if role is not None:
            elements[element.id()] = _Element(role, stair.id() if stair is not None else 0, element.is_a())
    return elements


def _host_walls(doors: list[Any]) -> dict[int, int]:
    """The IFC id of the wall each door fills an opening of, by the door's id (a door in no opening has
    none)."""
    return {d.id(): d.FillsVoids[0].RelatingOpeningElement.VoidsElements[0].RelatingBuildingElement.id()
            for d in doors if d.FillsVoids and d.FillsVoids[0].RelatingOpeningElement.VoidsElements}


@dataclass(frozen=True)
class _Faces:
    """The model's triangles and their labels, a row a face (the class rules of the module docstring)."""

    triangles: np.ndarray
    """(F, 3, 3) float64, world metres."""
    normal: np.ndarray
    """(F, 3) float64, unit normals."""
    area: np.ndarray
    """(F,) float64 [m²]."""
    face_class: np.ndarray
    """(F,) uint8, :mod:`app.sim.scene` class."""
    walkable: np.ndarray
    """(F,) bool."""
    landing: np.ndarray
    """(F,) bool."""
    transmit: np.ndarray
    """(F,) float32, probability that a ray passes the face."""
    stair_id: np.ndarray
    """(F,) int64, IFC id of the stair or flight the face counts for, 0 none."""

    @property
    def centroid_z(self) -> np.ndarray:
        """(F,) float64, height of each face's centroid [m]."""
        return self.triangles[:, :, 2].mean(axis=1)

    def with_thresholds(self, floors: np.ndarray, face_storey: np.ndarray) -> _Faces:
        """The flat top of a wall at the height of its storey's floor (``floors``, each face's storey
        ``face_storey``) is a threshold: floor, walkable (class rules of :mod:`app.sim.scene`)."""
        at_floor = np.abs(self.centroid_z - floors[np.maximum(face_storey, 0)]) <= THRESHOLD_TOLERANCE_M
        threshold = (self.face_class == WALL) & (self.normal[:, 2] >= WALKABLE_NZ) & at_floor
        return replace(self, face_class=np.where(threshold, FLOOR, self.face_class).astype(np.uint8),
                       walkable=self.walkable | threshold)


def _labelled_faces(parts: list[_Shape]) -> _Faces:
    """The faces of ``parts`` labelled by their role (:func:`_label`), without degenerate slivers."""
    tris = np.concatenate([p.triangles for p in parts])
    normal, area = _unit_normals(tris)
    labels = [_label(p.element.role, n[:, 2]) for p, n in zip(parts, np.split(normal, np.cumsum(
        [len(p.triangles) for p in parts])[:-1]), strict=True)]
    stair_id = np.repeat([p.element.stair_id for p in parts], [len(p.triangles) for p in parts])
    keep = area > 1e-10  # degenerate slivers of the tessellation have no normal and no area to scan
    return _Faces(
        triangles=tris[keep], normal=normal[keep], area=area[keep],
        face_class=np.concatenate([lab[0] for lab in labels])[keep],
        walkable=np.concatenate([lab[1] for lab in labels])[keep],
        landing=np.concatenate([lab[2] for lab in labels])[keep],
        transmit=np.concatenate([lab[3] for lab in labels])[keep],
        stair_id=stair_id[keep],
    )


def _metadata(path: Path, model: Any, unit_scale: float, storeys: tuple[StoreyTruth, ...],
              elevations: np.ndarray, parts: list[_Shape]) -> dict[str, Any]:
    """:attr:`Scene.metadata` of a scene from ``model``: the source file, schema, unit scale, the storeys'
    names and IFC elevations [m] and the number of elements per IFC class."""
    counts = Counter(p.element.ifc_class for p in parts)
    return {
        "source": path.name, "schema": model.schema, "unit_scale": unit_scale,
        "storey_names": [s.name for s in storeys], "storey_elevations_m": [float(e) for e in elevations],
        "elements_per_class": dict(sorted(counts.items())),
    }
