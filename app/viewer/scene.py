"""What the viewer draws: labelled leaves aggregated to coarser octree cells, and the navigation graph.

A viewer that drew every point of a 2 M-point building would send tens of megabytes to the browser and
stall it. Points are aggregated instead to octree cells a few levels above the leaves (10, 20, 40 cm for
5 cm leaves), one grid per class: each class gets the finest level whose cell count stays within a budget,
so a thin stair keeps its treads while the walls of a large building fall back to a coarser level.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import laspy
import numpy as np

from app.constants import NO_STOREY, STOREY_DIMENSION, LeafClass
from app.errors import NotFound
from app.frame import LocalFrame, cell_centres, cells_containing, cells_covering, length_of_cells
from app.io.las import LAZ_BACKENDS
from app.viewer import MAX_CELLS_PER_CLASS

#: classes the viewer draws, in drawing order (unclassified points are denoised leftovers)
DRAWN_CLASSES = (LeafClass.FLOOR, LeafClass.WALL, LeafClass.STAIR, LeafClass.OBSTACLE, LeafClass.CEILING)
#: octree levels above the leaves tried per class, finest first (leaf 5 cm -> 10, 20, 40, 80 cm)
LEVELS_UP = (1, 2, 3, 4)


@dataclass(frozen=True)
class LabelledPoints:
    """The points of ``labelled.laz`` in the building's local (aligned) frame."""

    xyz_m: np.ndarray
    """(n, 3) float64, local frame [m]."""
    classification: np.ndarray
    """(n,) uint8, :class:`~app.constants.LeafClass` code."""
    storey: np.ndarray
    """(n,) int16, storey number, -1 for none."""


@dataclass(frozen=True)
class ClassCells:
    """The occupied cells of one class at one octree level."""

    code: int
    """:class:`~app.constants.LeafClass` code."""
    cell_m: float
    """Cell edge [m]."""
    centres_m: np.ndarray
    """(m, 3) float64, local-frame cell centres [m]."""
    storey: np.ndarray
    """(m,) int16, storey of the cell's points (a cell split by a storey boundary appears once per storey)."""
    point_count: np.ndarray
    """(m,) int64, points in the cell."""


def read_labelled(path: Path, frame: LocalFrame, chunk_points: int = 2_000_000) -> LabelledPoints:
    """Read x, y, z, classification and storey of a ``labelled.laz`` written by ``octonav process``.

    Raises
    ------
    NotFound
        The file is missing.
    """
    if not Path(path).is_file():
        raise NotFound(f"{path} is missing; run `octonav process INPUT --out {Path(path).parent}` first")
    xyz, codes, storeys = [], [], []
    with laspy.open(path, laz_backend=LAZ_BACKENDS) as reader:
        has_storey = STOREY_DIMENSION in reader.header.point_format.dimension_names
        for chunk in reader.chunk_iterator(chunk_points):
            xyz.append(np.column_stack([np.asarray(chunk.x), np.asarray(chunk.y), np.asarray(chunk.z)]))
            codes.append(np.asarray(chunk.classification, np.uint8))
            storeys.append(np.asarray(chunk[STOREY_DIMENSION], np.int16) if has_storey
                           else np.full(len(chunk), NO_STOREY, np.int16))
    return LabelledPoints(
        xyz_m=frame.to_local(np.concatenate(xyz) if xyz else np.zeros((0, 3))),
        classification=np.concatenate(codes) if codes else np.zeros(0, np.uint8),
        storey=np.concatenate(storeys) if storeys else np.zeros(0, np.int16),
    )


def aggregate_cells(xyz_m: np.ndarray, storey: np.ndarray, *, grid_origin_m: np.ndarray,
                    cell_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Occupied cells of a regular grid, one per (storey, cell).

    Parameters
    ----------
    xyz_m : (n, 3) float
        Points [m].
    storey : (n,) int16
        Storey per point (-1 for none).
    grid_origin_m : (3,) float
        Minimum corner of cell (0, 0, 0) [m]; every point must lie at or above it.
    cell_m : float
        Cell edge [m].

    Returns
    -------
    centres_m : (m, 3) float64
    cell_storey : (m,) int16
    point_count : (m,) int64

    Examples
    --------
    >>> xyz = np.array([[0.01, 0.0, 0.0], [0.09, 0.05, 0.02], [0.15, 0.0, 0.0], [0.05, 0.05, 0.05]])
    >>> c, s, n = aggregate_cells(xyz, np.array([0, 0, 0, 1], np.int16), grid_origin_m=np.zeros(3),
    ...                           cell_m=0.1)
    >>> c.round(2).tolist(), s.tolist(), n.tolist()
    ([[0.05, 0.05, 0.05], [0.15, 0.05, 0.05], [0.05, 0.05, 0.05]], [0, 0, 1], [2, 1, 1])
    """
    ijk = cells_containing(xyz_m, grid_origin_m, cell_m)
    if ijk.size and ijk.min() < 0:
        raise ValueError("aggregate_cells: a point lies below grid_origin_m")
    shape = (int(storey.max(initial=0)) - NO_STOREY + 1, *(int(d) + 1 for d in ijk.max(axis=0, initial=0)))
    key = np.ravel_multi_index((storey.astype(np.int64) - NO_STOREY, *ijk.T), shape)
    unique_key, point_count = np.unique(key, return_counts=True)
    s_index, i, j, k = np.unravel_index(unique_key, shape)
    centres = cell_centres(np.column_stack([i, j, k]), grid_origin_m, cell_m)
    return centres, (s_index + NO_STOREY).astype(np.int16), point_count.astype(np.int64)


def class_cells(points: LabelledPoints, code: int, *, grid_origin_m: np.ndarray, leaf_size_m: float,
                max_cells: int = MAX_CELLS_PER_CLASS, levels_up: tuple[int, ...] = LEVELS_UP) -> ClassCells:
    """The cells of class ``code`` at the finest level of ``levels_up`` with at most ``max_cells`` cells.

    The coarsest level is used when none fits. ``grid_origin_m`` (the octree root's minimum corner) keeps
    every level aligned with the octree, so a cell is an octree node.
    """
    pick = points.classification == code
    xyz, storey = points.xyz_m[pick], points.storey[pick]
    for up in levels_up:
        cell_m = length_of_cells(2**up, leaf_size_m)
        centres, cell_storey, counts = aggregate_cells(xyz, storey, grid_origin_m=grid_origin_m,
                                                       cell_m=cell_m)
        if len(centres) <= max_cells:
            break
    return ClassCells(int(code), cell_m, centres, cell_storey, counts)


def scene_cells(points: LabelledPoints, *, grid_origin_m: np.ndarray, leaf_size_m: float,
                max_cells_per_class: int = MAX_CELLS_PER_CLASS) -> tuple[ClassCells, ...]:
    """:func:`class_cells` of every drawn class, in :data:`DRAWN_CLASSES` order."""
    # the frame in summary.json is rounded, which can put the lowest points a hair below the root corner:
    # move the grid down by whole coarsest cells so every level stays aligned with the octree
    coarsest_m = length_of_cells(2 ** max(LEVELS_UP), leaf_size_m)
    below_m = np.maximum(grid_origin_m - points.xyz_m.min(axis=0, initial=np.inf), 0.0)
    origin = grid_origin_m - length_of_cells(cells_covering(below_m, coarsest_m), coarsest_m)
    return tuple(class_cells(points, int(code), grid_origin_m=origin, leaf_size_m=leaf_size_m,
                             max_cells=max_cells_per_class) for code in DRAWN_CLASSES)
