"""Sample the visible faces of a building model like a hand-held scanner would see them.

Every box contributes up to six axis-aligned faces. A face is dropped as a whole when it faces outside the
building, when the walker's eye cannot see it (upward faces above eye height, downward faces below it) or
when the box says so (riser, tread underside); single points are dropped where they lie inside another
box (faces against walls, slabs or furniture) or in a random floor hole. Noise comes last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.constants import LeafClass
from app.synth.geometry import (
    CEILING_PANEL,
    LANDING,
    OBSTACLE,
    PLENUM,
    SLAB,
    STEP,
    Boxes,
)

CONTACT_EPS_M = 0.005  # a point this close to another box's inside counts as hidden by it
HOLE_RASTER_M = 0.05
# the two in-plane axes of a face, by its normal axis
_PLANE_AXES = ((1, 2), (0, 2), (0, 1))


@dataclass(frozen=True)
class Faces:
    """Axis-aligned rectangles with labels; (f,) arrays, ``lo2``/``hi2`` (f, 2) in the plane axes."""

    axis: np.ndarray  # normal axis 0/1/2
    sign: np.ndarray  # +1 outward along the axis, -1 against it
    plane: np.ndarray  # coordinate of the face along its normal axis
    lo2: np.ndarray
    hi2: np.ndarray
    cls: np.ndarray  # uint8 LeafClass code
    storey: np.ndarray  # int16
    flight: np.ndarray  # int16
    landing: np.ndarray  # bool
    box: np.ndarray  # index of the box the face belongs to


def box_faces(boxes: Boxes, floor_z: np.ndarray, eye_height_m: float) -> Faces:
    """The faces of ``boxes`` a walker can see as a whole, labelled with class, storey and flight.

    Parameters
    ----------
    boxes : Boxes
        k labelled boxes (local frame).
    floor_z : (s,) float64
        Floor top of each storey; the eye of a walker on storey ``s`` is ``floor_z[s] + eye_height_m``.
    eye_height_m : float
        Scanner height above the walking surface.

    Returns
    -------
    Faces
        At most ``6 k`` faces; face ``j`` of box ``b`` comes from its column ``j`` of ``face_mask``
        (-x, +x, -y, +y, -z, +z).
    """
    k = len(boxes.kind)
    face_axis = np.tile(np.repeat(np.arange(3), 2), k)
    face_sign = np.tile([-1, 1, -1, 1, -1, 1], k)
    box = np.repeat(np.arange(k), 6)
    kind = boxes.kind[box]
    plane = np.where(face_sign > 0, boxes.hi[box, face_axis], boxes.lo[box, face_axis])
    storey = boxes.storey[box].astype(np.int16)
    horizontal = face_axis == 2
    slab_bottom = (kind == SLAB) & horizontal & (face_sign < 0)
    storey = np.where(slab_bottom, storey - 1, storey).astype(np.int16)

    cls = np.full(6 * k, LeafClass.WALL, np.uint8)  # walls, pillars and slab edges
    cls[kind == OBSTACLE] = LeafClass.OBSTACLE
    cls[(kind == STEP) | (kind == LANDING)] = LeafClass.STAIR
    cls[kind == CEILING_PANEL] = LeafClass.CEILING
    cls[(kind == SLAB) & horizontal & (face_sign > 0)] = LeafClass.FLOOR
    cls[slab_bottom] = LeafClass.CEILING

    keep = boxes.face_mask.reshape(-1) & (kind != PLENUM)
    # a hand-held scanner stays inside: nothing on the outer shell is seen
    lo_all, hi_all = boxes.lo.min(axis=0), boxes.hi.max(axis=0)
    outer = np.where(face_sign > 0, plane >= hi_all[face_axis] - 1e-9, plane <= lo_all[face_axis] + 1e-9)
    keep &= ~outer
    # the eye sees upward faces below it and downward faces above it; on a flight it moves with the treads
    on_flight = boxes.flight[box] >= 0
    # the roof's storey number is one past the top storey; its faces are on the outer shell anyway
    eye_z = floor_z[np.clip(storey, 0, len(floor_z) - 1)] + eye_height_m
    up, down = horizontal & (face_sign > 0), horizontal & (face_sign < 0)
    keep &= ~(up & ~on_flight & (plane >= eye_z))
    keep &= ~(down & (on_flight | (plane <= eye_z)))
    a2 = np.array(_PLANE_AXES)[face_axis]
    lo2 = np.take_along_axis(boxes.lo[box], a2, axis=1)
    hi2 = np.take_along_axis(boxes.hi[box], a2, axis=1)
    return Faces(face_axis[keep], face_sign[keep], plane[keep], lo2[keep], hi2[keep], cls[keep], storey[keep],
                 boxes.flight[box][keep], (boxes.kind[box] == LANDING)[keep], box[keep])


def sample_faces(faces: Faces, boxes: Boxes, density_per_m2: float,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Uniform random points on every face, minus those inside another box.

    Returns
    -------
    points : (n, 3) float64
        Local coordinates, exactly on the faces (no noise yet).
    face_index : (n,) int32
        Index into ``faces`` of each point.
    """
    size = faces.hi2 - faces.lo2
    counts = rng.poisson(size[:, 0] * size[:, 1] * density_per_m2)
    lo_grown, hi_grown = boxes.lo - CONTACT_EPS_M, boxes.hi + CONTACT_EPS_M
    chunks: list[np.ndarray] = []
    owners: list[np.ndarray] = []
    for f in np.flatnonzero(counts):
        axis, (a, b) = faces.axis[f], _PLANE_AXES[faces.axis[f]]
        u = np.sort(rng.uniform(faces.lo2[f, 0], faces.hi2[f, 0], counts[f]))
        v = rng.uniform(faces.lo2[f, 1], faces.hi2[f, 1], counts[f])
        # occluders: boxes whose grown volume contains part of this face
        cand = np.flatnonzero((lo_grown[:, axis] <= faces.plane[f]) & (hi_grown[:, axis] >= faces.plane[f])
                              & (lo_grown[:, a] < faces.hi2[f, 0]) & (hi_grown[:, a] > faces.lo2[f, 0])
                              & (lo_grown[:, b] < faces.hi2[f, 1]) & (hi_grown[:, b] > faces.lo2[f, 1]))
        hidden = np.zeros(counts[f], bool)
        for c in cand[cand != faces.box[f]]:
            # u is sorted, so the points within the occluder's u-range are one slice
            i0, i1 = np.searchsorted(u, [lo_grown[c, a], hi_grown[c, a]])
            hidden[i0:i1] |= (v[i0:i1] >= lo_grown[c, b]) & (v[i0:i1] <= hi_grown[c, b])
        n_visible = int(counts[f] - hidden.sum())
        if n_visible == 0:
            continue
        xyz = np.empty((n_visible, 3))
        xyz[:, axis] = faces.plane[f]
        xyz[:, a], xyz[:, b] = u[~hidden], v[~hidden]
        chunks.append(xyz)
        owners.append(np.full(n_visible, f, np.int32))
    if not chunks:
        return np.empty((0, 3)), np.empty(0, np.int32)
    return np.concatenate(chunks), np.concatenate(owners)


def floor_hole_mask(points: np.ndarray, is_floor: np.ndarray, extent_xy: tuple[float, float],
                    fraction: float, rng: np.random.Generator) -> np.ndarray:
    """True for floor points that fall into random round holes covering about ``fraction`` of the floor.

    The same hole pattern applies to every storey (holes are drawn in plan), which keeps it one raster.
    """
    drop = np.zeros(len(points), bool)
    if fraction <= 0 or not is_floor.any():
        return drop
    nx, ny = (int(np.ceil(e / HOLE_RASTER_M)) + 1 for e in extent_xy)
    cx, cy = np.meshgrid((np.arange(nx) + 0.5) * HOLE_RASTER_M, (np.arange(ny) + 0.5) * HOLE_RASTER_M,
                         indexing="ij")
    raster = np.zeros((nx, ny), bool)
    target = fraction * nx * ny
    while raster.sum() < target:
        x, y, r = rng.uniform(0, extent_xy[0]), rng.uniform(0, extent_xy[1]), rng.uniform(0.3, 1.0)
        raster |= (cx - x) ** 2 + (cy - y) ** 2 <= r * r
    ij = np.clip((points[is_floor, :2] / HOLE_RASTER_M).astype(np.int64), 0, [nx - 1, ny - 1])
    drop[is_floor] = raster[ij[:, 0], ij[:, 1]]
    return drop
