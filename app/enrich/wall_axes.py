"""Walls along the two axes of the aligned frame, and pillars (thesis 3.2.2 and 4.3.2); the axis-aligned half
of :mod:`app.enrich.walls`, which adds the walls at any other angle.

Per storey, peaks of the 1D x and y histograms of the non-floor, non-ceiling leaves are wall faces; close
pairs are the two faces of one wall. A wall spans the storey from floor to ceiling and furniture does not, so
a peak needs full-height columns along it (the vertical extent of its leaves per xy column, as a share of the
local clear height, reaching into a band just under the ceiling). Main walls are the outermost candidates and
those repeated in another storey; a candidate close to a main wall and seen in no other storey is furniture
against that wall. A candidate survives only where a near-axis segment of a probabilistic Hough transform on
the Canny edges of the 2D histogram of vertical leaves lies on it (Okorn et al. 2010, Oesau et al. 2014).
Leaves are wall only along those segments, in columns that are full height or reach the ceiling above a short
gap (lintels over doors, the wall above a cupboard): cupboards, stairs and tables in line with a wall are not
(thesis Fig. 3.10). In a door (a gap with floor between the wall's faces) every leaf between the faces is
wall: lintel underside and jambs. Small free-standing full-height footprints are pillars and count as wall.
Columns are chosen on the leaves with vertical or unknown normals; once chosen, every unclaimed leaf in them
is wall, whatever its normal (wall edges, corners and lintel undersides fit horizontal planes), except where a
thin object such as a handrail fixed flush on the wall crosses the wall's column. Between full-height
stretches, a short stretch that is tall but misses the ceiling (the top hidden behind a stair flight) and a
few sparse columns of a face are wall too, and so is what lies between the faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks
from skimage.feature import canny
from skimage.transform import probabilistic_hough_line

from app.config import WallConfig
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL
from app.enrich.wall_bands import ColumnImages, mark_wall, pillar_columns
from app.enrich.wall_columns import Cover, StoreyRows, WallGrid, column_cover, real_storeys, thin_attachments
from app.frame import OctreeFrame
from app.protocols import StoreyLike

CANDIDATE_DTYPE = np.dtype([("axis", np.int8), ("position_m", np.float64), ("thickness_m", np.float64),
                            ("main", np.bool_), ("verified", np.bool_)])
"""One wall: ``axis`` 0 is a plane x = const (from the x histogram), 1 a plane y = const; ``position_m`` its
centre and ``thickness_m`` its face-to-face extent, from the octree frame origin."""

# Canny on the vertical-leaf histogram normalised by storey height (1.0 = a full-height face in one column):
# a full-height face gives gradients near 1 after the sigma-1 smoothing, knee-high clutter stays below 0.1.
CANNY_SIGMA, CANNY_LOW, CANNY_HIGH = 1.0, 0.1, 0.3
HOUGH_VOTES_FRACTION = 0.5  # of the minimum wall length, in edge pixels
FACE_ROW_FRACTION = 0.1  # histogram rows beside a peak with this share of its count belong to the face


@dataclass(frozen=True)
class _AxisEvidence:
    """What pass 1 of :func:`detect_axis_walls` finds in one real storey."""

    pick: np.ndarray
    """(p,) int64 indices of the storey's available leaves that are not horizontal."""
    local: np.ndarray
    """(p, 3) int64 their cells from the grid's corner."""
    height_cells: int
    cover: Cover
    floor_columns: np.ndarray
    """(shape) bool, the column holds a floor leaf (a slab leaf within a row of the floor)."""
    walls: tuple[np.ndarray, np.ndarray]
    """Per axis the (m, 2) int64 [first, last] rows of its walls (:func:`_face_intervals`)."""


@dataclass(frozen=True)
class _Bands:
    """The wall bands of :mod:`app.enrich.wall_bands` in whole cells."""

    band_cells: int
    offset_cells: int
    opening_cells: int


def detect_axis_walls(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                      storeys: tuple[StoreyLike, ...], available: np.ndarray, *, frame: OctreeFrame,
                      cfg: WallConfig) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Label the axis-aligned wall and pillar leaves of every storey (landings are skipped).

    Parameters
    ----------
    ijk : (n, 3) int32
        Deepest-level cell coordinates of the full leaves (Manhattan-aligned frame).
    orientation : (n,) int8
        ``ORIENT_*`` code of each leaf from :func:`app.enrich.normals.classify_orientation`.
    leaf_storey : (n,) int16
        Storey number of each leaf (``Storey.number``), -1 for none.
    storeys : tuple of Storey
        With local-frame ``floor_z_m`` and ``ceiling_z_m``.
    available : (n,) bool
        Leaves still to classify: not floor or ceiling. The others give each column its floor and ceiling.
    frame : OctreeFrame
        The octree's frame (leaf size, origin of cell row k = 0).
    cfg : WallConfig

    Returns
    -------
    is_wall : (n,) bool
        Leaf is an axis-aligned wall or a pillar. Horizontal leaves never make a column wall, but are wall
        in a wall column.
    lines : tuple of (m, 2, 2) int64
        Per storey (order of ``storeys``; empty for landings) the verified Hough segments, each two (i, j)
        endpoints in deepest-level cell coordinates.
    candidates : tuple of ndarray
        Per storey the walls found in the histograms, as :data:`CANDIDATE_DTYPE` records.

    Raises
    ------
    ValueError
        If the array shapes disagree.
    """
    n = ijk.shape[0]
    if ijk.shape != (n, 3) or not orientation.shape == leaf_storey.shape == available.shape == (n,):
        raise ValueError(f"detect_axis_walls needs ijk (n, 3) and (n,) orientation/leaf_storey/available; "
                         f"got {ijk.shape}, {orientation.shape}, {leaf_storey.shape}, {available.shape}")
    is_wall = np.zeros(n, dtype=bool)
    no_lines, no_candidates = np.zeros((0, 2, 2), np.int64), np.zeros(0, CANDIDATE_DTYPE)
    real = real_storeys(storeys)
    if n == 0 or not real:
        return is_wall, tuple(no_lines for _ in storeys), tuple(no_candidates for _ in storeys)
    grid = WallGrid.of(ijk, available)
    bands = _Bands(frame.cells(cfg.line_distance_m, minimum=1), frame.cells(cfg.obstacle_offset_m),
                   frame.cells(cfg.max_opening_m))
    # Pass 1: evidence and wall intervals of every real storey, so pass 2 can tell main walls by repetition.
    found = {}
    for s, above in real:
        pick = np.flatnonzero((leaf_storey == s.number) & available & (orientation != ORIENT_HORIZONTAL))
        rows = StoreyRows.of(s, above, frame, grid.k_top)
        found[s.number] = _axis_evidence(grid.cells(ijk, pick), pick, rows, grid, ijk, frame=frame, cfg=cfg)
    lines, candidates = [], []
    for s in storeys:
        if s.landing:
            lines.append(no_lines)
            candidates.append(no_candidates)
            continue
        others = [found[t.number].walls for t, _ in real if t.number != s.number]
        marked = np.flatnonzero((leaf_storey == s.number) & available)
        is_wall[marked], storey_lines, records = _storey_axis_walls(
            found[s.number], others, grid.cells(ijk, marked), orientation, grid, bands, frame=frame, cfg=cfg)
        lines.append(storey_lines)
        candidates.append(records)
    return is_wall, tuple(lines), tuple(candidates)


def _axis_evidence(local: np.ndarray, pick: np.ndarray, rows: StoreyRows, grid: WallGrid, ijk: np.ndarray, *,
                   frame: OctreeFrame, cfg: WallConfig) -> _AxisEvidence:
    """Pass 1 on one storey: the column cover of its upright leaves ``local`` and its wall faces per axis."""
    slab = rows.slab(grid, ijk)
    cover = column_cover(local, slab, grid.shape, rows, frame=frame, cfg=cfg)
    walls = tuple(_face_intervals(local[:, a], cover.full if a == 0 else cover.full.T, rows.height_cells,
                                  frame=frame, cfg=cfg) for a in (0, 1))
    floor_columns = np.zeros(grid.shape, dtype=bool)
    on_floor = slab[:, 2] <= rows.k_floor + 1
    floor_columns[slab[on_floor, 0], slab[on_floor, 1]] = True
    return _AxisEvidence(pick, local, rows.height_cells, cover, floor_columns, (walls[0], walls[1]))


def _storey_axis_walls(evidence: _AxisEvidence, others: list[tuple[np.ndarray, np.ndarray]],
                       cells: np.ndarray, orientation: np.ndarray, grid: WallGrid, bands: _Bands, *,
                       frame: OctreeFrame, cfg: WallConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pass 2 on one storey: which of its available leaves (grid ``cells``, (m, 3)) are axis-aligned wall or
    pillar, its verified Hough segments (octree cells) and its :data:`CANDIDATE_DTYPE` records.

    ``others`` are the wall intervals of the other real storeys (a wall repeated there is a main wall).
    """
    shape, cover = grid.shape, evidence.cover
    vertical = orientation[evidence.pick] == ORIENT_VERTICAL
    segments = _hough_segments(evidence.local[vertical, :2], shape, evidence.height_cells, frame=frame,
                               cfg=cfg)
    pillars = pillar_columns(cover.full, frame=frame, cfg=cfg)
    by_axis = np.zeros((2, *shape), dtype=bool)  # columns of walls along x = const, y = const
    occupied = np.zeros(shape, dtype=bool)
    occupied[cells[:, 0], cells[:, 1]] = True
    images = ColumnImages(cover.full, cover.reaches, cover.tall, occupied, evidence.floor_columns)
    used = np.zeros(len(segments), dtype=bool)
    records = []
    for a in (0, 1):
        main, furniture = _main_walls(evidence.walls[a], [other[a] for other in others], bands.band_cells,
                                      bands.offset_cells)
        for (c_lo, c_hi), is_main, is_furniture in zip(evidence.walls[a], main, furniture, strict=True):
            along, matched = _segment_cover(segments, a, c_lo - bands.band_cells, c_hi + bands.band_cells,
                                            shape[1 - a], bands.band_cells)
            verified = bool(along.any()) and not is_furniture
            if verified:
                used |= matched
                mark_wall(by_axis[a], images, a, (int(c_lo), int(c_hi) + 1), bands.band_cells, along,
                          bands.opening_cells)
            centre_m = frame.length_m(grid.lo[a] + (c_lo + c_hi + 1) / 2)
            records.append((a, centre_m, frame.length_m(c_hi - c_lo + 1), is_main, verified))
    # every unclaimed leaf of a wall column is wall, whatever its normal: the leaves on the vertical edges
    # of door jambs and wall corners fit horizontal planes, and so do lintel undersides and the leaves
    # where a wall meets the floor or the ceiling
    along_wall = by_axis[:, cells[:, 0], cells[:, 1]]
    in_wall = pillars[cells[:, 0], cells[:, 1]] | along_wall.any(axis=0)
    for a in (0, 1):
        pick_a = np.flatnonzero(along_wall[a])
        in_wall[pick_a] &= ~thin_attachments(cells[pick_a], cells[~in_wall], a)
    return in_wall, segments[used] + grid.lo[:2], np.array(records, dtype=CANDIDATE_DTYPE)


def _face_intervals(coord: np.ndarray, full: np.ndarray, height_cells: int, *, frame: OctreeFrame,
                    cfg: WallConfig) -> np.ndarray:
    """(m, 2) int64 [first, last] rows of the walls along one axis, from the 1D histogram of ``coord``.

    ``full`` (rows, along) are the full-height columns. A peak is a face when runs of full-height columns
    along its rows, each longer than ``max_wall_thickness_m`` (so not just crossing walls), add up to half
    ``min_wall_length_m``: a cupboard front is a peak but not full height. Neighbouring faces closer than
    ``max_wall_thickness_m`` pair into one wall, so of three close faces the third stays single.
    """
    size = full.shape[0]
    hist = np.bincount(coord, minlength=size).astype(np.float64)
    # A noisy face spreads over two or three rows; their sum is the face's full weight.
    smooth = np.convolve(np.pad(hist, 2), np.ones(3), mode="same")
    min_count = frame.in_cells(cfg.min_wall_length_m) * height_cells * cfg.min_height_fraction
    peaks, _ = find_peaks(smooth, height=min_count, distance=2)
    peaks = peaks - 2  # back to unpadded rows; the padding lets a face in the first or last row be a peak
    thickness_cells = frame.in_cells(cfg.max_wall_thickness_m)
    min_full_cells = frame.in_cells(0.5 * cfg.min_wall_length_m)
    faces = []
    for p in peaks:
        rows = np.arange(max(p - 2, 0), min(p + 3, size))
        rows = rows[hist[rows] >= FACE_ROW_FRACTION * hist[max(p - 1, 0):p + 2].max()]
        if _long_runs(full[rows].any(axis=0), thickness_cells + 2) >= min_full_cells:
            faces.append((rows.min(), rows.max()))
    walls, i = [], 0
    while i < len(faces):
        paired = i + 1 < len(faces) and faces[i + 1][0] - faces[i][1] <= thickness_cells
        walls.append((faces[i][0], faces[i + 1 if paired else i][1]))
        i += 2 if paired else 1
    return np.array(walls, dtype=np.int64).reshape(-1, 2)


def _long_runs(profile: np.ndarray, longer_than: float) -> int:
    """Total length of the runs of True in the 1D bool ``profile`` that are longer than ``longer_than``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], profile, [False]]).astype(np.int8)))
    lengths = edges[1::2] - edges[::2]
    return int(lengths[lengths > longer_than].sum())


def _main_walls(own: np.ndarray, others: list[np.ndarray], tolerance_cells: int,
                offset_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Main walls (outermost, or repeated in another storey) and furniture (near a main wall, not repeated).

    Returns two (m,) bool arrays for the (m, 2) intervals ``own``.
    """
    m = len(own)
    if m == 0:
        return np.zeros(0, bool), np.zeros(0, bool)
    repeated = np.zeros(m, dtype=bool)
    for other in others:
        if len(other):
            repeated |= np.any((own[:, :1] <= other[None, :, 1] + tolerance_cells)
                               & (own[:, 1:] >= other[None, :, 0] - tolerance_cells), axis=1)
    main = repeated.copy()
    main[[0, -1]] = True
    gap = np.maximum(own[:, None, 0] - own[None, main, 1], own[None, main, 0] - own[:, None, 1])
    furniture = ~main & np.any(gap <= offset_cells, axis=1)
    return main, furniture


def _hough_segments(ij: np.ndarray, shape: tuple[int, int], height_cells: int, *, frame: OctreeFrame,
                    cfg: WallConfig) -> np.ndarray:
    """(m, 2, 2) int64 near-axis Hough segments, (i, j) endpoints, of the 2D histogram of vertical leaves."""
    image = np.bincount(ij[:, 0] * shape[1] + ij[:, 1], minlength=shape[0] * shape[1])
    edges = canny(image.reshape(shape) / height_cells, sigma=CANNY_SIGMA, low_threshold=CANNY_LOW,
                  high_threshold=CANNY_HIGH)
    tol = np.deg2rad(cfg.hough_angle_tolerance_deg)
    theta = np.concatenate([np.linspace(-tol, tol, 5), np.pi / 2 + np.linspace(-tol, tol, 5)])
    length_cells = frame.cells(cfg.min_wall_length_m, minimum=2)
    found = probabilistic_hough_line(edges, threshold=max(2, round(HOUGH_VOTES_FRACTION * length_cells)),
                                     line_length=length_cells,
                                     line_gap=frame.cells(cfg.max_opening_m), theta=theta,
                                     rng=cfg.hough_seed)
    # skimage gives (column, row) points; rows are i, columns j
    return np.array(found, dtype=np.int64).reshape(-1, 2, 2)[:, :, ::-1].copy()


def _segment_cover(segments: np.ndarray, axis: int, first: int, last: int, length: int,
                   margin_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells along a wall band [first, last] (rows of ``axis``) covered by Hough segments lying in the band.

    Returns an (length,) bool mask of covered cells along the band and an (m,) bool mask of the segments used.
    """
    perp = segments[:, :, axis].mean(axis=1)
    along = segments[:, :, 1 - axis]
    parallel = np.abs(np.diff(segments[:, :, axis], axis=1))[:, 0] <= np.abs(np.diff(along, axis=1))[:, 0]
    matched = parallel & (perp >= first) & (perp <= last)
    start = np.clip(along[matched].min(axis=1) - margin_cells, 0, length)
    stop = np.clip(along[matched].max(axis=1) + margin_cells + 1, 0, length)
    steps = np.bincount(start, minlength=length + 1) - np.bincount(stop, minlength=length + 1)
    return np.cumsum(steps[:length]) > 0, matched
