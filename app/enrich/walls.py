"""Walls (and pillars) among the full leaves of each storey (thesis 3.2.2 and 4.3.2).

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
from typing import Protocol

import numpy as np
from scipy import ndimage
from scipy.signal import find_peaks
from skimage.feature import canny
from skimage.transform import probabilistic_hough_line

from app.config import WallConfig
from app.enrich.normals import ORIENT_HORIZONTAL, ORIENT_VERTICAL

CANDIDATE_DTYPE = np.dtype([("axis", np.int8), ("position_m", np.float64), ("thickness_m", np.float64),
                            ("main", np.bool_), ("verified", np.bool_)])
"""One wall: ``axis`` 0 is a plane x = const (from the x histogram), 1 a plane y = const; ``position_m`` its
centre and ``thickness_m`` its face-to-face extent, from the octree frame origin."""

# Canny on the vertical-leaf histogram normalised by storey height (1.0 = a full-height face in one column):
# a full-height face gives gradients near 1 after the sigma-1 smoothing, knee-high clutter stays below 0.1.
CANNY_SIGMA, CANNY_LOW, CANNY_HIGH = 1.0, 0.1, 0.3
HOUGH_VOTES_FRACTION = 0.5  # of the minimum wall length, in edge pixels
FACE_ROW_FRACTION = 0.1  # histogram rows beside a peak with this share of its count belong to the face
GAP_CELLS = 2  # a sparse scan leaves at most this many cells of a floor or ceiling empty in a row
# a door's jamb lies up to two cells beyond the gap in the full-height cells (``full`` is widened by one)
JAMB_CELLS = 2
CONTACT_FILL = 0.5  # sparse scans leave a third of 5 cm cells empty, so half the band under the ceiling


class StoreyLike(Protocol):
    """What the wall stage reads of a storey (``app.enrich.storeys.Storey`` satisfies it)."""

    @property
    def number(self) -> int: ...

    @property
    def floor_z_m(self) -> float: ...

    @property
    def ceiling_z_m(self) -> float: ...

    @property
    def landing(self) -> bool: ...



@dataclass(frozen=True)
class WallResult:
    """Wall leaves and the evidence behind them."""

    is_wall: np.ndarray
    """(n,) bool, leaf is a wall or pillar."""
    lines: tuple[np.ndarray, ...]
    """Per storey (order of ``storeys``; empty for landings) (m, 2, 2) int64 verified Hough segments, each
    two (i, j) endpoints in deepest-level cell coordinates."""
    candidates: tuple[np.ndarray, ...]
    """Per storey the walls found in the histograms, as :data:`CANDIDATE_DTYPE` records."""


def detect_walls(ijk: np.ndarray, orientation: np.ndarray, leaf_storey: np.ndarray,
                 storeys: tuple[StoreyLike, ...], available: np.ndarray, *, leaf_size_m: float,
                 cfg: WallConfig, origin_z_m: float = 0.0) -> WallResult:
    """Label the wall and pillar leaves of every storey (landings are skipped).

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
    WallResult
        Horizontal leaves never make a column wall, but are wall in a wall column.

    Raises
    ------
    ValueError
        If the array shapes disagree.
    """
    n = ijk.shape[0]
    if ijk.shape != (n, 3) or not orientation.shape == leaf_storey.shape == available.shape == (n,):
        raise ValueError(f"detect_walls needs ijk (n, 3) and (n,) orientation/leaf_storey/available; got "
                         f"{ijk.shape}, {orientation.shape}, {leaf_storey.shape}, {available.shape}")
    is_wall = np.zeros(n, dtype=bool)
    no_lines, no_candidates = np.zeros((0, 2, 2), np.int64), np.zeros(0, CANDIDATE_DTYPE)
    real = sorted((s for s in storeys if not s.landing), key=lambda s: s.floor_z_m)
    if n == 0 or not real:
        return WallResult(is_wall, tuple(no_lines for _ in storeys), tuple(no_candidates for _ in storeys))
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
        full, reaches, tall = _column_cover(local, slab, shape, k_floor, height_cells, leaf_size_m, cfg)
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
        pillars = _pillar_columns(full, leaf_size_m, cfg)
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
                    _mark_wall(by_axis[a], (full, reaches, tall, occupied, floor_columns), a,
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
            in_wall[pick_a] &= ~_thin_attachments(cells[pick_a], cells[~in_wall], a)
        is_wall[marked] = in_wall
        lines.append(segments[used] + lo[:2])
        candidates.append(np.array(records, dtype=CANDIDATE_DTYPE))
    return WallResult(is_wall, tuple(lines), tuple(candidates))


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


def _column_cover(local: np.ndarray, slab: np.ndarray, shape: tuple[int, int], k_floor: int,
                  height_cells: int, leaf_size_m: float, cfg: WallConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-height columns of one storey, and columns whose leaves reach the ceiling.

    ``local`` (p, 3) are the storey's candidate leaves and ``slab`` (q, 3) its floor and ceiling leaves, in
    cells from the grid corner; the storey's floor lies in cell row ``k_floor``. The clear height of a column
    runs from the floor to the ceiling above it (see :func:`_surface_height` for columns under a wall); a
    dropped ceiling lowers it. A column is judged together with its 8 neighbours, which absorb a noisy face
    spread over two columns and the empty cells of a sparse scan.

    Returns
    -------
    full : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height and touch the ceiling.
    reaches : (shape) bool
        The column has a leaf in the ``ceiling_contact_m`` under the ceiling and, with its neighbours, fills
        half of that band (touches the ceiling). A 2 m locker under a 2.2 m dropped ceiling does not; nor do
        stray leaves just under the ceiling.
    tall : (shape) bool
        The leaves cover ``min_height_fraction`` of the clear height, touching the ceiling or not.
    """
    if len(local) == 0:
        return np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, bool)
    reach = round(cfg.max_wall_thickness_m / leaf_size_m) // 2 + 2
    is_low = slab[:, 2] <= k_floor + height_cells // 2
    floor = _surface_height(shape, slab[is_low, :2], slab[is_low, 2], False, k_floor, reach)
    ceiling = _surface_height(shape, slab[~is_low, :2], slab[~is_low, 2], True, floor + height_cells + 1,
                              reach)
    low, high = floor[local[:, 0], local[:, 1]], ceiling[local[:, 0], local[:, 1]]
    inside = (local[:, 2] > low) & (local[:, 2] < high)  # not the slab edges of a stairwell, say
    k = local[inside, 2] - int(floor.min())
    covered = _neighbourhood_count(local[inside, 0], local[inside, 1], k, shape, int(k.max(initial=0)) + 1)
    contact_cells = max(1, round(cfg.ceiling_contact_m / leaf_size_m))
    depth = high - local[:, 2] - 1  # 0 = right under the ceiling
    near = (depth >= 0) & (depth < contact_cells)
    # a wider neighbourhood here: the band is only a few cells high, and sparse scans leave it patchy
    i, j = local[near, 0], local[near, 1]
    contact = _neighbourhood_count(i, j, depth[near], shape, contact_cells, radius=2)
    own = np.bincount(i * shape[1] + j, minlength=shape[0] * shape[1]).reshape(shape)
    # ... but the column or one of its 8 neighbours must touch the ceiling itself: the side panel of a
    # locker two cells from a wall borrows the wall's contact otherwise (under a dropped ceiling a 2 m locker
    # is also full height)
    self_contact = ndimage.binary_dilation(own > 0, np.ones((3, 3), bool))
    touches = (contact >= CONTACT_FILL * contact_cells) & self_contact
    tall = covered >= cfg.min_height_fraction * (ceiling - floor - 1)
    return touches & tall, touches & (own > 0), tall


def _neighbourhood_count(i: np.ndarray, j: np.ndarray, k: np.ndarray, shape: tuple[int, int], k_size: int,
                         radius: int = 1) -> np.ndarray:
    """(shape) int64: distinct heights ``k`` (0 .. k_size-1) among the leaves of the columns within ``radius``
    (Chebyshev) of each column.

    Heights are bits of one packed byte column per (i, j), so the union over neighbours is a bitwise or.
    """
    n_bytes = k_size // 8 + 1
    # cells are unique, so no two leaves set the same bit and a sum of bit values is their bitwise or
    packed = np.bincount((i * shape[1] + j) * n_bytes + (k >> 3), weights=np.left_shift(1, k & 7),
                         minlength=shape[0] * shape[1] * n_bytes).astype(np.uint8).reshape(shape + (n_bytes,))
    padded = np.pad(packed, ((radius, radius), (radius, radius), (0, 0)))
    union = np.zeros_like(packed)
    for di in range(2 * radius + 1):
        for dj in range(2 * radius + 1):
            union |= padded[di:di + shape[0], dj:dj + shape[1]]
    return np.bitwise_count(union).sum(axis=2, dtype=np.int64)


def _surface_height(shape: tuple[int, int], ij: np.ndarray, k: np.ndarray, lowest: bool,
                    default: np.ndarray | int, reach_cells: int) -> np.ndarray:
    """(shape) int64: lowest (or highest) ``k`` per column; a column without leaves takes the lowest (highest)
    value within ``reach_cells``, then ``default``.

    Wall columns have no floor or ceiling leaves of their own; their room's surface lies within a few cells.
    Of two rooms at different heights the lower ceiling (higher floor) is the cautious one for both faces.
    The gaps of a sparse scan inside a room are filled from within ``GAP_CELLS`` first, so that a column
    next to a wall keeps its own room's ceiling rather than the dropped ceiling of the room behind the wall
    (under which a locker against the wall would reach the ceiling).
    """
    sentinel = 2**30 if lowest else -(2**30)  # scipy's extreme filters mangle the int64 extremes
    image = np.full(shape, sentinel, dtype=np.int64)
    (np.minimum if lowest else np.maximum).at(image, (ij[:, 0], ij[:, 1]), k)
    extreme = ndimage.minimum_filter if lowest else ndimage.maximum_filter
    for cells in (min(GAP_CELLS, reach_cells), reach_cells):
        image = np.where(image == sentinel, extreme(image, size=2 * cells + 1), image)
    return np.where(image == sentinel, default, image)


def _mark_wall(wall_columns: np.ndarray, columns: tuple[np.ndarray, ...],
               axis: int, core: tuple[int, int], band_cells: int, along: np.ndarray,
               opening_cells: int) -> None:
    """Mark the columns of one verified wall in ``wall_columns`` (in place).

    ``columns`` are the storey's (shape) bool images ``full``, ``reaches``, ``tall`` (see
    :func:`_column_cover`),
    ``occupied`` (the column holds a leaf still to classify) and ``floor_columns`` (it holds a floor leaf).
    ``core`` [first, stop) are the rows of the wall's faces and the space between them, ``band_cells`` more
    on either side take noisy faces. A cell along the wall is wall where the band is full height, or where
    it lies in a gap of at most ``opening_cells`` between full-height cells and reaches the ceiling (a lintel
    over a door, the wall above a cupboard). There, core columns that are full height or reach the ceiling
    are wall, margin columns only when they reach the ceiling themselves: the side of a cupboard standing
    against the wall does not. A door is a gap with floor between the faces (a cupboard stands on the floor
    and hides it): there and at its jambs every occupied core column is wall, since the lintel underside and
    the jamb faces are all that lies between the faces of a wall. In such a gap, core columns that are tall
    but stop short of the ceiling are wall too: the wall behind the top of a stair flight is hidden by the
    flight over its last metre, and a stretch of wall between full-height wall is the same wall.
    """
    full, reaches, tall, occupied, floor_columns = columns
    first, stop = max(core[0] - band_cells, 0), core[1] + band_cells
    band_full = (full[first:stop] if axis == 0 else full[:, first:stop].T).any(axis=0)
    band_reaches = (reaches[first:stop] if axis == 0 else reaches[:, first:stop].T).any(axis=0)
    index = np.arange(along.shape[0])
    before = np.maximum.accumulate(np.where(band_full, index, -len(index)))
    after = np.minimum.accumulate(np.where(band_full, index, 2 * len(index))[::-1])[::-1]
    lintel = ~band_full & band_reaches & (after - before - 1 <= opening_cells)
    wall = (band_full | lintel) & along
    section = (slice(first, stop), wall) if axis == 0 else (wall, slice(first, stop))
    wall_columns[section] |= reaches[section]
    section = (slice(*core), wall) if axis == 0 else (wall, slice(*core))
    wall_columns[section] |= full[section]
    # the wall's top hidden behind the top of a stair flight: tall core columns in a short gap between
    # full-height stretches (not along them, where a tall locker's side may pair with the wall's face)
    hidden = ~band_full & (after - before - 1 <= opening_cells) & along
    section = (slice(*core), hidden) if axis == 0 else (hidden, slice(*core))
    wall_columns[section] |= tall[section]
    # a few columns of a face that a sparse scan or an occluding baluster left short, between wall columns
    core_view = wall_columns[slice(*core)] if axis == 0 else wall_columns[:, slice(*core)].T
    core_occupied = occupied[slice(*core)] if axis == 0 else occupied[:, slice(*core)].T
    core_view |= ndimage.binary_closing(core_view, structure=np.ones((1, 5), bool)) & core_occupied & along
    # and what lies between the two faces along full-height stretches (noise off a jamb's face, say), not in
    # a door, where a doorstop stands between the jambs
    below = np.logical_or.accumulate(core_view, axis=0)
    between = below & np.logical_or.accumulate(core_view[::-1], axis=0)[::-1]
    core_view |= between & core_occupied & band_full
    # not along full-height stretches, where the "two faces" may be a wall and a cupboard front against it
    core_floor = floor_columns[slice(*core)] if axis == 0 else floor_columns[:, slice(*core)].T
    floor_between = core_floor.any(axis=0)
    opening = ndimage.binary_dilation(lintel & along & floor_between, iterations=JAMB_CELLS)
    section = (slice(*core), opening) if axis == 0 else (opening, slice(*core))
    wall_columns[section] |= occupied[section]


def _pillar_columns(full: np.ndarray, leaf_size_m: float, cfg: WallConfig) -> np.ndarray:
    """(shape) bool: connected full-height columns whose footprint fits in ``max_pillar_side_m`` squared."""
    labels, _ = ndimage.label(full, structure=np.ones((3, 3), bool))
    boxes = ndimage.find_objects(labels)
    # the neighbour union in _column_cover widens a footprint by one column on each side
    limit = cfg.max_pillar_side_m / leaf_size_m + 2
    small = [b is not None and max(b[0].stop - b[0].start, b[1].stop - b[1].start) <= limit for b in boxes]
    return np.array([False, *small], dtype=bool)[labels]


def _thin_attachments(wall: np.ndarray, other: np.ndarray, axis: int) -> np.ndarray:
    """(p,) bool: leaves of wall columns that belong to a thin object fixed to the wall's face.

    ``wall`` (p, 3) are the leaves of the columns of walls across ``axis`` (0: walls x = const), ``other``
    (q, 3) the storey's leaves outside wall columns, both in non-negative cells. A handrail or a balustrade
    mounted flush on a wall is about one leaf deep: its room side lies in the next column, where nothing lies
    behind it (one more leaf into the room), and it runs on along the wall or up to the next post (it has
    another leaf of its own). Where it crosses the wall's
    column it hides the wall, so the wall-column leaf beside such a room-side leaf is the object's, not the
    wall's. A cupboard or a table top touching a wall goes deeper into the room and is not thin; a stray
    noisy leaf beside a face has no neighbour of its own.

    Examples
    --------
    >>> wall = np.array([[0, 0, k] for k in range(6)])
    >>> rail = np.array([[0, 1, 3], [1, 1, 3], [1, 0, 3]])
    >>> _thin_attachments(wall, rail, 1).tolist()
    [False, False, False, True, False, False]
    """
    attached = np.zeros(len(wall), dtype=bool)
    if len(wall) == 0 or len(other) == 0:
        return attached
    # padded by one cell on every side so that neighbour keys never wrap
    size = np.maximum(wall.max(axis=0), other.max(axis=0)) + 3
    # only columns next to a wall column across ``axis`` can hold an attachment: keep the leaves within two
    # columns of those, so the key sets stay small
    wall_image, other_image = np.zeros((2, size[0], size[1]), dtype=bool)
    wall_image[wall[:, 0] + 1, wall[:, 1] + 1] = True
    other_image[other[:, 0] + 1, other[:, 1] + 1] = True
    beside_wall = other_image & (np.roll(wall_image, 1, axis=axis) | np.roll(wall_image, -1, axis=axis))
    zone = ndimage.binary_dilation(beside_wall, np.ones((5, 5), bool))
    wall_in, other_in = zone[wall[:, 0] + 1, wall[:, 1] + 1], zone[other[:, 0] + 1, other[:, 1] + 1]
    near_wall, near_other = wall[wall_in], other[other_in]
    if len(near_wall) == 0 or len(near_other) == 0:
        return attached

    def key(c: np.ndarray) -> np.ndarray:
        return ((c[:, 0] + 1) * size[1] + c[:, 1] + 1) * size[2] + c[:, 2] + 1

    def present(c: np.ndarray, keys: np.ndarray) -> np.ndarray:
        k = key(c)
        return keys[np.minimum(np.searchsorted(keys, k), len(keys) - 1)] == k

    # sorted by key, the shifted queries come sorted too, which searchsorted answers much faster
    other_keys = key(near_other)
    order_other, order_wall = np.argsort(other_keys), np.argsort(key(near_wall))
    near_other, other_keys = near_other[order_other], other_keys[order_other]
    near_wall = near_wall[order_wall]
    all_keys = np.sort(np.concatenate([other_keys, key(near_wall)]))
    steps = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    own_neighbours = sum(present(near_other + d, other_keys).astype(np.int8) for d in steps)
    linked_keys = np.sort(key(near_other[own_neighbours >= 1]))
    if len(linked_keys) == 0:
        return attached
    found = np.zeros(len(near_wall), dtype=bool)
    for d in steps[2 * axis:2 * axis + 2]:
        beside = near_wall + d
        found |= present(beside, linked_keys) & ~present(beside + d, all_keys)
    attached[np.flatnonzero(wall_in)[order_wall]] = found
    return attached
