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

from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import find_peaks
from skimage.feature import canny
from skimage.transform import probabilistic_hough_line

from app.config import WallConfig
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL
from app.enrich.wall_bands import mark_wall, pillar_columns
from app.enrich.wall_columns import column_cover, thin_attachments

if TYPE_CHECKING:
    from app.enrich.walls import StoreyLike

CANDIDATE_DTYPE = np.dtype([("axis", np.int8), ("position_m", np.float64), ("thickness_m", np.float64),
                            ("main", np.bool_), ("verified", np.bool_)])
"""One wall: ``axis`` 0 is a plane x = const (from the x histogram), 1 a plane y = const; ``position_m`` its
centre and ``thickness_m`` its face-to-face extent, from the octree frame origin."""

# Canny on the vertical-leaf histogram normalised by storey height (1.0 = a full-height face in one column):
# a full-height face gives gradients near 1 after the sigma-1 smoothing, knee-high clutter stays below 0.1.
CANNY_SIGMA, CANNY_LOW, CANNY_HIGH = 1.0, 0.1, 0.3
HOUGH_VOTES_FRACTION = 0.5  # of the minimum wall length, in edge pixels
FACE_ROW_FRACTION = 0.1  # histogram rows beside a peak with this share of its count belong to the face


def detect_axis_walls(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                        storeys: tuple[StoreyLike, ...], available: np.ndarray, *, leaf_size_m: float,
                        cfg: WallConfig, origin_z_m: float = 0.0
                        ) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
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
    leaf_size_m : float
        Edge of a leaf [m].
    cfg : WallConfig
    origin_z_m : float
        Local-frame z of the bottom of cell row k = 0 (``OctreeFrame.origin[2]``) [m].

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
    real = sorted((s for s in storeys if not s.landing), key=lambda s: s.floor_z_m)
    if n == 0 or not real:
        return is_wall, tuple(no_lines for _ in storeys), tuple(no_candidates for _ in storeys)
    # per axis: numpy's axis-0 reduction of an (n, 3) int32 array is an order of magnitude slower
    lo = np.array([ijk[:, 0].min(), ijk[:, 1].min(), 0], dtype=np.int64)
    shape = (int(ijk[:, 0].max() - lo[0]) + 1, int(ijk[:, 1].max() - lo[1]) + 1)
    k_top = int(ijk[:, 2].max())
    band_cells = max(1, round(cfg.line_distance_m / leaf_size_m))
    offset_cells = round(cfg.obstacle_offset_m / leaf_size_m)
    opening_cells = round(cfg.max_opening_m / leaf_size_m)
    slab_leaves = np.flatnonzero(~available)
    slab_k = ijk[slab_leaves, 2]
    # Pass 1: evidence and wall intervals of every real storey, so pass 2 can tell main walls by repetition.
    found = {}
    for s, above in zip(real, [*real[1:], None], strict=True):
        pick = np.flatnonzero((leaf_storey == s.number) & available & (orientation != ORIENT_HORIZONTAL))
        local = ijk.take(pick, axis=0).astype(np.int64) - lo
        height_cells = max(1, round((s.ceiling_z_m - s.floor_z_m) / leaf_size_m))
        # the floor's cells, dropped ceilings and the slab underside, up to the next storey's floor
        k_floor = int(np.floor((s.floor_z_m - origin_z_m) / leaf_size_m))
        k_next = int(np.floor((above.floor_z_m - origin_z_m) / leaf_size_m)) if above else k_top + 1
        in_storey = slab_leaves[(slab_k >= k_floor - 1) & (slab_k < k_next)]
        slab = ijk.take(in_storey, axis=0).astype(np.int64) - lo
        cover = column_cover(local, slab, shape, k_floor, height_cells, leaf_size_m, cfg)
        full, reaches, tall = cover.full, cover.reaches, cover.tall
        walls = [_face_intervals(local[:, a], full if a == 0 else full.T, height_cells, leaf_size_m, cfg)
                 for a in (0, 1)]
        floor_columns = np.zeros(shape, dtype=bool)
        on_floor = slab[:, 2] <= k_floor + 1
        floor_columns[slab[on_floor, 0], slab[on_floor, 1]] = True
        found[s.number] = (pick, local, height_cells, full, reaches, tall, floor_columns, walls)
    lines, candidates = [], []
    for s in storeys:
        if s.landing:
            lines.append(no_lines)
            candidates.append(no_candidates)
            continue
        pick, local, height_cells, full, reaches, tall, floor_columns, walls = found[s.number]
        vertical = orientation[pick] == ORIENT_VERTICAL
        segments = _hough_segments(local[vertical, :2], shape, height_cells, leaf_size_m, cfg)
        pillars = pillar_columns(full, leaf_size_m, cfg)
        by_axis = np.zeros((2, *shape), dtype=bool)  # columns of walls along x = const, y = const
        marked = np.flatnonzero((leaf_storey == s.number) & available)
        occupied = np.zeros(shape, dtype=bool)
        occupied[ijk[marked, 0] - lo[0], ijk[marked, 1] - lo[1]] = True
        used = np.zeros(len(segments), dtype=bool)
        records = []
        for a in (0, 1):
            others = [found[t.number][7][a] for t in real if t.number != s.number]
            main, furniture = _main_walls(walls[a], others, band_cells, offset_cells)
            for (c_lo, c_hi), is_main, is_furniture in zip(walls[a], main, furniture, strict=True):
                along, matched = _segment_cover(segments, a, c_lo - band_cells, c_hi + band_cells,
                                                shape[1 - a], band_cells)
                verified = bool(along.any()) and not is_furniture
                if verified:
                    used |= matched
                    mark_wall(by_axis[a], (full, reaches, tall, occupied, floor_columns), a,
                               (int(c_lo), int(c_hi) + 1), band_cells, along, opening_cells)
                centre_m = (lo[a] + (c_lo + c_hi + 1) / 2) * leaf_size_m
                records.append((a, centre_m, (c_hi - c_lo + 1) * leaf_size_m, is_main, verified))
        # every unclaimed leaf of a wall column is wall, whatever its normal: the leaves on the vertical edges
        # of door jambs and wall corners fit horizontal planes, and so do lintel undersides and the leaves
        # where a wall meets the floor or the ceiling
        cells = ijk.take(marked, axis=0).astype(np.int64) - lo
        along_wall = by_axis[:, cells[:, 0], cells[:, 1]]
        in_wall = pillars[cells[:, 0], cells[:, 1]] | along_wall.any(axis=0)
        for a in (0, 1):
            pick_a = np.flatnonzero(along_wall[a])
            in_wall[pick_a] &= ~thin_attachments(cells[pick_a], cells[~in_wall], a)
        is_wall[marked] = in_wall
        lines.append(segments[used] + lo[:2])
        candidates.append(np.array(records, dtype=CANDIDATE_DTYPE))
    return is_wall, tuple(lines), tuple(candidates)


def _face_intervals(coord: np.ndarray, full: np.ndarray, height_cells: int, leaf_size_m: float,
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
    min_count = cfg.min_wall_length_m / leaf_size_m * height_cells * cfg.min_height_fraction
    peaks, _ = find_peaks(smooth, height=min_count, distance=2)
    peaks = peaks - 2  # back to unpadded rows; the padding lets a face in the first or last row be a peak
    thickness_cells = cfg.max_wall_thickness_m / leaf_size_m
    min_full_cells = 0.5 * cfg.min_wall_length_m / leaf_size_m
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


def _hough_segments(ij: np.ndarray, shape: tuple[int, int], height_cells: int, leaf_size_m: float,
                    cfg: WallConfig) -> np.ndarray:
    """(m, 2, 2) int64 near-axis Hough segments, (i, j) endpoints, of the 2D histogram of vertical leaves."""
    image = np.bincount(ij[:, 0] * shape[1] + ij[:, 1], minlength=shape[0] * shape[1])
    edges = canny(image.reshape(shape) / height_cells, sigma=CANNY_SIGMA, low_threshold=CANNY_LOW,
                  high_threshold=CANNY_HIGH)
    tol = np.deg2rad(cfg.hough_angle_tolerance_deg)
    theta = np.concatenate([np.linspace(-tol, tol, 5), np.pi / 2 + np.linspace(-tol, tol, 5)])
    length_cells = max(2, round(cfg.min_wall_length_m / leaf_size_m))
    found = probabilistic_hough_line(edges, threshold=max(2, round(HOUGH_VOTES_FRACTION * length_cells)),
                                     line_length=length_cells,
                                     line_gap=round(cfg.max_opening_m / leaf_size_m), theta=theta,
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
