"""Layers of stair flights and landings (thesis 3.3.2): measured staircases of any shape, straight flights.

A staircase the stair stage measured cell by cell (``surface_z_m``: treads and landings of any heading or
turn) gets a layer that follows that surface: each cell expects the height of the nearest measured tread,
and its nodes reach ``stair_end_tolerance_m`` beyond the measured cells so that its ends meet the floors.

A flight without that measurement is straight along one of the four axis directions. The thesis floats a
leaf-resolution graph "close above the average step height"; here each such flight's surface is found per
xy cell among the stair and floor leaves near its pitch line (the straight line from
the bottom floor at the first riser to the top floor at the last riser), so risers, open treads and landings
all give the height a foot stands at. A flight's cells reach ``stair_end_tolerance_m`` beyond its detected
ends so that a footprint a leaf short still meets the floors; its clearance window reaches ``stair_margin_m``
further onto those floors, but not past its sides.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy import ndimage

from app.config import GraphConfig
from app.constants import DIRECTIONS
from app.errors import InvalidConfig
from app.graph.holes import nearest_along
from app.graph.types import NODE_STAIR
from app.graph.walkable import ColumnRule, Layer, LeafColumns, measure_layer


class FlightLike(Protocol):
    """What the graph reads of a stair flight (``app.enrich.stairs.StairFlight`` satisfies it)."""

    @property
    def footprint_m(self) -> tuple[float, float, float, float]: ...

    @property
    def bottom_z_m(self) -> float: ...

    @property
    def top_z_m(self) -> float: ...

    @property
    def bottom_storey(self) -> int: ...

    @property
    def direction(self) -> str: ...

    @property
    def riser_m(self) -> float: ...


class LandingLike(Protocol):
    """What the graph reads of a landing (``app.enrich.stairs.StairLanding`` satisfies it)."""

    @property
    def footprint_m(self) -> tuple[float, float, float, float]: ...

    @property
    def z_m(self) -> float: ...

    @property
    def storey(self) -> int: ...


def footprint_cells(footprint_m: tuple[float, float, float, float], columns: LeafColumns) -> np.ndarray:
    """Deepest-level cell box ``[[i0, i1), [j0, j1)]`` ((2, 2) int64) of cells whose centre is inside."""
    first, stop = columns.frame.cells_centred_in(
        np.array(footprint_m[:2], dtype=np.float64), np.array(footprint_m[2:], dtype=np.float64), slice(0, 2)
    )
    return np.stack([first, np.maximum(stop, first)], axis=1)


def _measure_flight(flight: FlightLike, columns: LeafColumns, cfg: GraphConfig, window: np.ndarray, *,
                    own: np.ndarray, ref_z_m: np.ndarray, known_surface: np.ndarray) -> Layer:
    """:func:`measure_layer` of a flight over its raster ``window`` ((2, 2) cells): a stair surface within a
    riser and the surface band of ``ref_z_m``, support known on ``known_surface``."""
    return measure_layer(
        columns,
        kind=NODE_STAIR,
        storey=int(flight.bottom_storey),
        origin_cell=(int(window[0, 0]), int(window[1, 0])),
        own=own,
        ref_z_m=ref_z_m,
        band_m=abs(flight.riser_m) + cfg.surface_band_m,
        flat=False,
        rule=ColumnRule.from_config(cfg, columns.frame),
        known_surface=known_surface,
    )


def flight_layer(flight: FlightLike, columns: LeafColumns, cfg: GraphConfig,
                 level_z_m: Sequence[float] = ()) -> tuple[Layer, np.ndarray]:
    """The layer of one flight and where other layers may count as open space in its clearance.

    ``level_z_m`` are the floor heights of the storeys [m]: a measured staircase whose surface stops short
    of them is carried on along its pitch (:func:`_toward_levels`).

    Returns
    -------
    layer : Layer
    joinable : (nx, ny) bool
        Cells beyond the run ends (the floors the flight starts and ends on).

    Raises
    ------
    InvalidConfig
        If the flight's direction is not one of ``+x``, ``-x``, ``+y``, ``-y``.
    """
    surface = getattr(flight, "surface_z_m", None)
    if surface is not None and np.isfinite(surface).any():
        return _surface_layer(flight, np.asarray(surface, dtype=np.float32), columns, cfg,
                              np.asarray(level_z_m, dtype=np.float64))
    if flight.direction not in DIRECTIONS:
        raise InvalidConfig(f"stair direction must be one of {sorted(DIRECTIONS)}, got {flight.direction!r}")
    axis, sign = DIRECTIONS[flight.direction].axis, DIRECTIONS[flight.direction].sign
    frame = columns.frame
    box = footprint_cells(flight.footprint_m, columns)
    margin = frame.cells_covering(cfg.stair_margin_m)
    tolerance = frame.cells_covering(cfg.stair_end_tolerance_m, whole_exact=True)
    window = box.copy()
    window[axis] += (-margin, margin)
    shape = tuple(int(v) for v in window[:, 1] - window[:, 0])
    # run coordinate of each cell in cells from the bottom end, along the ascent
    run_index = np.arange(shape[axis]) + window[axis, 0]
    start, stop = (box[axis, 0], box[axis, 1]) if sign > 0 else (box[axis, 1], box[axis, 0])
    run_cells = max(abs(stop - start), 1)
    s_cells = (run_index + 0.5 - start) * sign
    in_run = (s_cells >= -tolerance) & (s_cells <= run_cells + tolerance)
    beyond = (s_cells < 0) | (s_cells > run_cells)
    ramp = flight.bottom_z_m + (flight.top_z_m - flight.bottom_z_m) * np.clip(s_cells / run_cells, 0.0, 1.0)

    def along_run(values: np.ndarray) -> np.ndarray:
        return np.broadcast_to(values[:, None] if axis == 0 else values[None, :], shape)

    own = along_run(in_run).copy()
    layer = _measure_flight(flight, columns, cfg, window, own=own,
                            ref_z_m=along_run(ramp.astype(np.float32)).copy(),
                            known_surface=along_run(~beyond).copy())
    # beyond the first and last riser the foot stands on the floor: a cell there that holds the edge of a
    # riser must not lift the node onto the step it has not reached
    past_ends = along_run(beyond)
    surface = np.where(past_ends, layer.ref_z_m, layer.surface_z_m).astype(np.float32)
    return dataclasses.replace(layer, surface_z_m=surface), past_ends.copy()


def _surface_layer(flight: FlightLike, surface_z_m: np.ndarray, columns: LeafColumns,
                   cfg: GraphConfig, level_z_m: np.ndarray) -> tuple[Layer, np.ndarray]:
    """The layer of a staircase of any shape (straight at any heading, turning, winding, spiral) that the
    stair stage measured cell by cell: its nodes lie on the measured treads and landings, the small unseen
    gaps they bridge (:func:`_bridge_gaps`), the unseen strip between them and the wall or railing that
    bounds them (:func:`_unseen_to_the_edge`), the unseen patches enclosed by them and those walls
    (:func:`_enclosed_unseen`), its pitch carried on to the levels it stops short of
    (:func:`_toward_levels`) and the cells within ``stair_end_tolerance_m`` beyond; each cell expects the
    height of the nearest measured one, an unseen cell taken as tread the height interpolated between the
    measured ones around it (:func:`_across_gaps`). A node stands at the median surface height of the
    cells around it (:func:`_walking_surface`). Measured neighbouring cells a join height apart (the two
    sides of a railing, the well of a U-stair) bound each other's clearance (:func:`_height_jumps`). Its
    clearance window reaches ``stair_margin_m`` beyond, and the floors it joins count as open space only
    within a join height of its bottom and top."""
    frame = columns.frame
    box = footprint_cells(flight.footprint_m, columns)
    riser = abs(flight.riser_m)
    ends = _end_pitches(surface_z_m, level_z_m, riser_m=riser, min_gap_m=riser + cfg.surface_band_m,
                        leaf_size_m=frame.leaf_size_m)
    margin = max([frame.cells_covering(cfg.stair_margin_m)] + [e.run_cells + 1 for e in ends])
    tolerance = max(1, frame.cells_covering(cfg.stair_end_tolerance_m, whole_exact=True))
    window = box + np.array([-margin, margin])
    shape = (int(window[0, 1] - window[0, 0]), int(window[1, 1] - window[1, 0]))
    measured = np.full(shape, np.nan, dtype=np.float32)
    sx = min(surface_z_m.shape[0], shape[0] - 2 * margin)
    sy = min(surface_z_m.shape[1], shape[1] - 2 * margin)
    measured[margin:margin + sx, margin:margin + sy] = surface_z_m[:sx, :sy]
    # a cell whose measured surface lies a riser and a band below the tread around it is the floor under
    # the flight seen through an open riser or a gap between treads: a gap in the flight, not a pit in it
    measured[_seen_through(measured, depth_m=riser + cfg.surface_band_m)] = np.nan
    carried = np.zeros(shape, dtype=bool)
    for end in ends:
        extension = _toward_levels(end, measured, columns, window, margin=margin, riser_m=riser,
                                   surface_band_m=cfg.surface_band_m, body_bottom_m=cfg.body_bottom_m,
                                   body_top_m=cfg.body_top_m)
        carried |= np.isnan(measured) & np.isfinite(extension)
        measured = np.where(np.isnan(measured), extension, measured).astype(np.float32)
    seen = np.isfinite(measured)
    known = _bridge_gaps(seen, gap_cells=frame.in_cells(cfg.stair_gap_m))
    nearest = ndimage.distance_transform_edt(~seen, return_distances=False, return_indices=True)
    ref = measured[nearest[0], nearest[1]]
    evidence = _column_evidence(columns, window, ref, band_m=riser + cfg.surface_band_m,
                                body_bottom_m=cfg.body_bottom_m, body_top_m=cfg.body_top_m)
    span = frame.cells(cfg.hole_span_m)
    known |= _unseen_to_the_edge(evidence, known, span_cells=span)
    # cells holding nothing, taken as tread: they stand at the height interpolated across them
    unseen_tread = (_enclosed_unseen(evidence, known, span_cells=span)
                    | (((known & ~seen) | carried) & ~evidence.occupied))
    known |= unseen_tread
    ref = _across_gaps(measured, ref, known & ~seen)
    own = ndimage.binary_dilation(known, iterations=tolerance)
    layer = _measure_flight(flight, columns, cfg, window, own=own, ref_z_m=ref, known_surface=known)
    # Two neighbouring cells more than a join height apart are the two sides of a railing or of the well of
    # a U-stair: neither is room for the body of someone on the other, so both bound the clearance.
    # Only measured cells count: a gap filled from the nearest tread on either side would make a cliff.
    edge = _height_jumps(ref, layer.own & layer.supported & seen, cfg.join_height_m)
    headroom = np.where(edge, 0.0, layer.headroom_m).astype(np.float32)
    supported = layer.supported
    surface = np.where(unseen_tread, ref, layer.surface_z_m).astype(np.float32)
    layer = dataclasses.replace(layer, headroom_m=headroom, supported=supported,
                                surface_z_m=_walking_surface(surface, supported & own))
    # other layers count as open space only where the staircase meets them, about its bottom and top: within
    # a join height, as the clearance's own height test (the stair stage's end heights may lie a riser or two
    # off the floor it reaches, where the last tread found is the first of the next flight)
    reach = cfg.join_height_m
    end_z = [flight.bottom_z_m, flight.top_z_m] + [e.level_z_m for e in ends]
    at_end = np.any([np.abs(ref - z) <= reach for z in end_z], axis=0)
    return layer, ~known & at_end


@dataclasses.dataclass(frozen=True)
class _EndPitch:
    """The pitch of a measured staircase at an end that stops short of a level (:func:`_end_pitches`)."""

    coef: np.ndarray
    """(3,) plane ``z = c0 + c1 * i + c2 * j`` through the end's surface, in cells of the surface grid [m]."""
    end_z_m: float
    """Height of the measured end (the lowest or highest surface) [m]."""
    level_z_m: float
    """Height of the level the staircase leads to [m]."""
    run_cells: int
    """Plan length from the end to that level along the pitch [cells]."""
    end_cells: np.ndarray
    """(sx, sy) bool, the surface cells the plane was fitted to."""


def _end_pitches(surface_z_m: np.ndarray, level_z_m: np.ndarray, *, riser_m: float, min_gap_m: float,
                 leaf_size_m: float) -> list[_EndPitch]:
    """The ends of a measured staircase that stop between ``min_gap_m`` and its measured rise short of the
    nearest level beyond them, each with the plane through its last four risers.

    A sparse scan sees the treads next to a floor at a grazing angle and the carrier's body hides the
    treads just behind: a flight's measured surface often stops a few risers above the floor it starts on
    or below the one it reaches, and then joins neither. A flight keeps its pitch to its end (a landing is
    a level of its own), so the plane through the last four risers found leads on to the level. Only so
    far: no further than the staircase's measured rise (less than half of it seen says too little about
    its pitch), only with a slope of 0.3 to 1.8 rise per metre of plan (a stair's pitch fitted to sparse
    treads, short of a ramp's and no steeper than a ladder's), and only onto a level the plane reaches
    going away from the staircase.

    Parameters
    ----------
    surface_z_m : (sx, sy) float32
        The staircase's measured surface, NaN where none [m].
    level_z_m : (l,) float
        Floor heights of the storeys [m].
    riser_m, min_gap_m, leaf_size_m : float
        The staircase's riser, the least gap worth carrying on over, the cell edge [m].

    Returns
    -------
    list of _EndPitch

    Examples
    --------
    >>> z = np.repeat((0.17 * (np.arange(12) // 2 + 4))[:, None], 5, axis=1).astype(np.float32)
    >>> [(e.level_z_m, e.run_cells) for e in _end_pitches(z, np.array([0.0, 2.2]), riser_m=0.17,
    ...                                                    min_gap_m=0.27, leaf_size_m=0.15)]
    [(0.0, 9), (2.2, 9)]
    """
    seen = np.isfinite(surface_z_m)
    if not seen.any() or level_z_m.size == 0:
        return []
    z = surface_z_m[seen].astype(np.float64)
    lo, hi = float(z.min()), float(z.max())
    out = []
    for end_z, beyond in ((lo, level_z_m[level_z_m < lo]), (hi, level_z_m[level_z_m > hi])):
        if beyond.size == 0:
            continue
        level = float(beyond[np.argmin(np.abs(beyond - end_z))])
        gap = abs(end_z - level)
        if gap < min_gap_m or gap > hi - lo:
            continue
        cells = seen & (np.abs(surface_z_m - end_z) <= 4 * riser_m)
        i, j = np.nonzero(cells)
        if i.size < 6:
            continue
        design = np.column_stack([np.ones(i.size), i, j])
        coef = np.linalg.lstsq(design, surface_z_m[cells].astype(np.float64), rcond=None)[0]
        slope = float(np.hypot(coef[1], coef[2])) / leaf_size_m  # rise per metre of plan
        # a stair's pitch (20-45 degrees, 0.36-1.0), fitted to sparse treads and the nosings between them a
        # little flatter; a ramp rises 1:12 (0.08), a ladder 60 degrees (1.7)
        if not 0.3 <= slope <= 1.8:
            continue
        out.append(_EndPitch(coef=coef, end_z_m=end_z, level_z_m=level,
                             run_cells=int(np.ceil(gap / slope / leaf_size_m)), end_cells=cells))
    return out


def _toward_levels(end: _EndPitch, measured: np.ndarray, columns: LeafColumns, window: np.ndarray, *,
                   margin: int, riser_m: float, surface_band_m: float, body_bottom_m: float,
                   body_top_m: float) -> np.ndarray:
    """The staircase carried on from a measured end to the level beyond it along the end's pitch.

    Unmeasured cells within the end's width (the across-pitch extent of its fitted cells), going away from
    the staircase until the pitch meets the level, are tread where nothing lies within the body's height
    above the pitch (half a riser above it is still the tread) and the level itself is not seen within
    ``surface_band_m`` (the floor in front of the flight); they count where they join the measured end
    without a gap.

    Parameters
    ----------
    end : _EndPitch
    measured : (nx, ny) float32
        The staircase's measured surface in its window, NaN where none [m].
    columns : LeafColumns
    window : (2, 2) int
        Deepest-level cell box of the layer.
    margin : int
        Window cells before the surface grid's cell (0, 0).
    riser_m, surface_band_m, body_bottom_m, body_top_m : float
        [m].

    Returns
    -------
    (nx, ny) float32
        Expected tread height of the cells carried on, NaN elsewhere [m].
    """
    nx, ny = measured.shape
    i, j = np.meshgrid(np.arange(nx) - margin, np.arange(ny) - margin, indexing="ij")
    plane = end.coef[0] + end.coef[1] * i + end.coef[2] * j
    up = np.array([end.coef[1], end.coef[2]]) / np.hypot(end.coef[1], end.coef[2])
    across = np.array([-up[1], up[0]])
    ei, ej = np.nonzero(end.end_cells)
    lateral = ei * across[0] + ej * across[1]
    side = i * across[0] + j * across[1]
    # from the level up to the far side of the fitted treads: unseen cells amid them count too
    fitted = plane[margin:margin + end.end_cells.shape[0], margin:margin + end.end_cells.shape[1]]
    fitted = fitted[end.end_cells]
    low = min(end.level_z_m, float(fitted.min()))
    high = max(end.level_z_m, float(fitted.max()))
    # within half a riser of the level the foot is on the level's own layer
    toward = (plane > low + riser_m / 2) & (plane < high - riser_m / 2)
    # the end's width: the middle of its treads across the pitch (stray cells of other surfaces aside)
    first, last = np.quantile(lateral, [0.05, 0.95])
    candidate = np.isnan(measured) & toward & (side >= first - 0.5) & (side <= last + 0.5)
    expected = np.clip(plane, low, high)
    evidence = _column_evidence(columns, window, expected.astype(np.float32), band_m=riser_m,
                                body_bottom_m=riser_m / 2 + body_bottom_m, body_top_m=body_top_m)
    # the level itself, where the scan shows it, is floor in front of the flight (a sparse scan's fitted
    # pitch is a little flat, so the plane reaches the level a few cells later than the flight does)
    level = _column_evidence(columns, window, np.full((nx, ny), end.level_z_m, dtype=np.float32),
                             band_m=surface_band_m, body_bottom_m=-surface_band_m, body_top_m=surface_band_m)
    candidate &= ~evidence.bound & ~level.bound
    start = np.zeros((nx, ny), dtype=bool)
    sx, sy = end.end_cells.shape
    start[margin:margin + sx, margin:margin + sy] = end.end_cells
    grown = ndimage.binary_propagation(ndimage.binary_dilation(start) & candidate, mask=candidate)
    return np.where(grown, expected, np.nan).astype(np.float32)


def _across_gaps(measured: np.ndarray, ref_z_m: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """The expected height of the unseen cells ``gap`` of a staircase, interpolated between the measured cells
    around them.

    The nearest measured cell's height (``ref_z_m``) puts a whole gap two treads deep at the heights of its
    two edges, with a cliff of two risers in its middle that no one climbs; the treads it hides lie in
    between. Each gap cell takes the inverse-distance mean of the nearest measured cells along +x, -x, +y
    and -y that it reaches through known cells (``gap`` or measured) only: along a run, a straight line
    between its two ends.

    Parameters
    ----------
    measured : (nx, ny) float32
        Measured surface, NaN where unseen [m].
    ref_z_m : (nx, ny) float32
        Height of the nearest measured cell [m].
    gap : (nx, ny) bool
        Unseen cells taken as tread.

    Returns
    -------
    (nx, ny) float32
        ``ref_z_m`` with the gap cells interpolated [m].

    Examples
    --------
    >>> z = np.array([[0.0, np.nan, np.nan, np.nan, 0.7]], np.float32)
    >>> gap = np.isnan(z)
    >>> nearest = np.array([[0.0, 0.0, 0.0, 0.7, 0.7]], np.float32)
    >>> _across_gaps(z, nearest, gap).astype(float).round(3).tolist()
    [[0.0, 0.175, 0.35, 0.525, 0.7]]
    """
    seen = np.isfinite(measured)
    if not gap.any():
        return ref_z_m
    blocked = ~(seen | gap)
    total = np.zeros(measured.shape)
    weight = np.zeros(measured.shape)
    for axis in (0, 1):
        n = measured.shape[axis]
        index = np.indices(measured.shape)[axis]
        last, following = nearest_along(seen, axis)
        # cells not taken as tread before each cell along the axis: a run is clear when none lies between
        wall = np.cumsum(blocked, axis=axis)
        for end in (last, following):
            ok = gap & (end >= 0) & (end < n)
            at = np.clip(end, 0, n - 1)
            z = np.take_along_axis(np.where(seen, measured, 0.0), at, axis=axis)
            clear = np.take_along_axis(wall, at, axis=axis) == wall
            ok &= clear
            w = np.where(ok, 1.0 / np.maximum(np.abs(index - at), 1), 0.0)
            total += w * z
            weight += w
    out = ref_z_m.astype(np.float64)
    use = gap & (weight > 0)
    out[use] = total[use] / weight[use]
    return out.astype(np.float32)


@dataclasses.dataclass(frozen=True)
class _ColumnEvidence:
    """What the scan shows in each column of a staircase's window about its expected surface."""

    occupied: np.ndarray
    """(nx, ny) bool, some leaf from ``band_m`` below the expected surface up to the body's top."""
    bound: np.ndarray
    """(nx, ny) bool, some leaf within the body's height above the expected surface (a wall, a railing,
    a string, a higher tread)."""


def _column_evidence(columns: LeafColumns, window: np.ndarray, ref_z_m: np.ndarray, *, band_m: float,
                     body_bottom_m: float, body_top_m: float) -> _ColumnEvidence:
    """Which columns of a staircase's window hold anything about its expected surface.

    Parameters
    ----------
    columns : LeafColumns
    window : (2, 2) int
        Deepest-level cell box ``[[i0, i1), [j0, j1)]`` of the layer.
    ref_z_m : (nx, ny) float32
        Expected surface height of every window cell (that of the nearest measured cell) [m].
    band_m, body_bottom_m, body_top_m : float
        Depth below the surface that counts, and the body's extent above it [m].

    Returns
    -------
    _ColumnEvidence
    """
    nx, ny = ref_z_m.shape
    origin = (int(window[0, 0]), int(window[1, 0]))
    idx = columns.select(origin, (nx, ny), float(np.nanmin(ref_z_m)) - band_m,
                         float(np.nanmax(ref_z_m)) + body_top_m)
    ij = columns.full.ijk[idx, :2]
    cell = (ij[:, 0] - origin[0]).astype(np.int64) * ny + (ij[:, 1] - origin[1])
    dz = columns.centre_z_m(idx) - ref_z_m.ravel()[cell]
    occupied = np.zeros(nx * ny, dtype=bool)
    occupied[cell[(dz >= -band_m) & (dz <= body_top_m)]] = True
    bound = np.zeros(nx * ny, dtype=bool)
    bound[cell[(dz >= body_bottom_m) & (dz <= body_top_m)]] = True
    return _ColumnEvidence(occupied=occupied.reshape(nx, ny), bound=bound.reshape(nx, ny))


def _unseen_to_the_edge(evidence: _ColumnEvidence, known: np.ndarray, *, span_cells: int) -> np.ndarray:
    """Unseen cells between a staircase's measured surface and the structure that bounds it: tread.

    A hand-held scanner carried up a flight leaves a strip along one side without a single point (the
    carrier's body, the sweep pattern), at a coarse leaf two or three cells of a 1.3 m flight. Treads run
    to the wall, railing or string that encloses them, so a run of cells along x or y is tread where it
    holds nothing (:class:`_ColumnEvidence`: no riser, no tread at another height, no floor: nothing at
    all) and lies, at most ``span_cells`` long, between a known surface cell on one side and a column
    occupied within the body's height on the other. Beyond that bound nothing is added, and a run between
    two bounds (the well between two railings) or between two surfaces is left as it is.

    Parameters
    ----------
    evidence : _ColumnEvidence
    known : (nx, ny) bool
        Cells of the measured surface (gaps bridged).
    span_cells : int
        Longest unseen run filled [cells].

    Returns
    -------
    (nx, ny) bool
        The cells to add.

    Examples
    --------
    >>> occupied = np.zeros((1, 8), bool); occupied[0, 6] = True               # a wall at cell 6
    >>> known = np.zeros((1, 8), bool); known[0, :3] = True                    # tread up to cell 2
    >>> _unseen_to_the_edge(_ColumnEvidence(occupied, occupied), known, span_cells=3).astype(int).tolist()
    [[0, 0, 0, 1, 1, 1, 0, 0]]
    """
    bound = evidence.bound & ~known
    empty = ~evidence.occupied & ~known
    fill = np.zeros(known.shape, dtype=bool)
    if span_cells <= 0:
        return fill
    for axis in (0, 1):
        run = _EmptyRun.along(empty, axis)
        ok = run.closed & (run.span <= span_cells + 1)
        fill |= ok & ((run.before(known) & run.after(bound)) | (run.before(bound) & run.after(known)))
    return fill


@dataclasses.dataclass(frozen=True)
class _EmptyRun:
    """For every cell, the run of empty cells along one axis that it lies in and the cells closing it."""

    axis: int
    closed: np.ndarray
    """(nx, ny) bool, empty cells whose run has a non-empty cell at both ends within the window."""
    span: np.ndarray
    """(nx, ny) int, distance between the two closing cells [cells]."""
    first: np.ndarray
    """(nx, ny) int, index along the axis of the closing cell before (clipped to the window)."""
    last: np.ndarray
    """(nx, ny) int, the same after."""

    @classmethod
    def along(cls, empty: np.ndarray, axis: int) -> _EmptyRun:
        n = empty.shape[axis]
        before, after = nearest_along(~empty, axis)
        return cls(axis=axis, closed=empty & (before >= 0) & (after < n), span=after - before,
                   first=np.clip(before, 0, n - 1), last=np.clip(after, 0, n - 1))

    def before(self, mask: np.ndarray) -> np.ndarray:
        """``mask`` at the cell closing each cell's run before it."""
        return np.take_along_axis(mask, self.first, axis=self.axis)

    def after(self, mask: np.ndarray) -> np.ndarray:
        """``mask`` at the cell closing each cell's run after it."""
        return np.take_along_axis(mask, self.last, axis=self.axis)


def _enclosed_unseen(evidence: _ColumnEvidence, known: np.ndarray, *, span_cells: int) -> np.ndarray:
    """Unseen patches of a staircase enclosed by its measured surface and the structure round it: tread.

    A tread the scanner never saw (hidden behind the carrier, or between two sweeps at a grazing angle)
    leaves a patch without a single point, often across most of a flight's width, which reaches the wall
    or railing at its side and so is no hole of the measured surface alone. A patch of cells that hold
    nothing (:class:`_ColumnEvidence`), enclosed on every side by measured surface or occupied columns
    (walls, railings, strings, other treads: never across a wall), with measured surface on both sides of
    it along x or y (a gap in the staircase, not a hole in a floor beside it) and no wider than
    ``span_cells`` (no cell of it farther than half that from its rim) is tread. A patch reaching the
    window's edge is open space beside the staircase; a wider one is a void (a stairwell).

    Parameters
    ----------
    evidence : _ColumnEvidence
    known : (nx, ny) bool
        Cells of the measured surface (gaps bridged, strips to the edge added).
    span_cells : int
        Widest patch filled [cells].

    Returns
    -------
    (nx, ny) bool
        The cells to add.

    Examples
    --------
    >>> occupied = np.zeros((5, 7), bool); occupied[:, 0] = occupied[:, 6] = True   # the two walls
    >>> known = np.zeros((5, 7), bool); known[[0, 4], 1:6] = True; known[1:4, 4:6] = True
    >>> _enclosed_unseen(_ColumnEvidence(occupied, occupied), known, span_cells=3).astype(int)[2].tolist()
    [0, 1, 1, 1, 0, 0, 0]
    >>> _enclosed_unseen(_ColumnEvidence(occupied, occupied), known, span_cells=1).astype(int)[2].tolist()
    [0, 0, 0, 0, 0, 0, 0]
    >>> floor = np.ones((5, 5), bool); floor[2, 2] = False          # a hole in a floor beside the flight
    >>> int(_enclosed_unseen(_ColumnEvidence(floor, floor), np.zeros((5, 5), bool), span_cells=3).sum())
    0
    """
    empty = ~evidence.occupied & ~known
    if span_cells <= 0 or not empty.any():
        return np.zeros(known.shape, dtype=bool)
    label, count = ndimage.label(np.pad(empty, 1, constant_values=True))
    # the widest part of a patch: twice the largest distance of its cells from the cells round it
    depth = ndimage.distance_transform_edt(label > 0)
    widest = np.zeros(count + 1)
    np.maximum.at(widest, label.ravel(), depth.ravel())
    # a gap in the staircase: measured surface on both sides of it along x or y (a hole in a floor beside
    # the staircase, or in a floor above it, has only the floor's occupied cells round it)
    between = np.zeros(count + 1, dtype=bool)
    inner = label[1:-1, 1:-1]
    for axis in (0, 1):
        run = _EmptyRun.along(empty, axis)
        between[inner[run.closed & run.before(known) & run.after(known)]] = True
    enclosed = (2.0 * widest - 1.0 <= span_cells) & between
    enclosed[0] = False
    enclosed[label[0, 0]] = False  # the padding and everything that reaches the window's edge
    return enclosed[inner]


def _walking_surface(surface_z_m: np.ndarray, walkable: np.ndarray) -> np.ndarray:
    """The median height of each walkable cell's 3 x 3 walkable neighbourhood, the cell itself counted
    twice: the tread a cell stands on.

    A leaf's mean height on a sparse flight is that of the few points it holds, which may lie on the riser
    below its tread or the nosing above, so neighbouring cells would differ by two risers where the walker
    climbs one; the median over the cells around keeps a tread's height and a riser's step, as long as a
    tread is at least a cell deep (a going of 0.22 m or more against leaves of 5-16 cm).

    Examples
    --------
    >>> z = np.repeat([[0.0, 0.0, 0.17, 0.17, 0.34, 0.34]], 3, axis=0).astype(np.float32)
    >>> z[1, 3] = 0.51                                  # one cell holding points of the nosing above
    >>> _walking_surface(z, np.ones(z.shape, bool))[1].astype(float).round(2).tolist()
    [0.0, 0.0, 0.17, 0.17, 0.34, 0.34]
    >>> top = np.repeat([[0.0, 0.17, 0.34]], 3, axis=0).astype(np.float32)   # the flight's last row
    >>> _walking_surface(top, np.ones(top.shape, bool))[1].astype(float).round(2).tolist()
    [0.0, 0.17, 0.34]
    """
    nx, ny = surface_z_m.shape
    padded = np.pad(np.where(walkable, surface_z_m, np.nan), 1, constant_values=np.nan)
    # the cell itself counts twice: at the last row of treads (three cells of its level, three a riser
    # below, none beyond) the median keeps the row's own height
    windows = np.stack([padded[dx:dx + nx, dy:dy + ny] for dx in range(3) for dy in range(3)]
                       + [padded[1:-1, 1:-1]])
    median = surface_z_m.copy()
    around = np.sort(windows[:, walkable], axis=0)  # NaN last; never empty: the cell itself counts
    lower = (np.isfinite(around).sum(axis=0) - 1) // 2  # the lower median: no half-riser averages
    median[walkable] = np.take_along_axis(around, lower[None, :], axis=0)[0]
    return median.astype(np.float32)


def _seen_through(surface_z_m: np.ndarray, *, depth_m: float) -> np.ndarray:
    """Measured cells more than ``depth_m`` below the tread their neighbourhood stands on
    (:func:`_walking_surface` of the measured cells): a lower surface seen through the flight.

    Examples
    --------
    >>> z = np.repeat([[0.34, 0.34, 0.51, 0.51, 0.68, 0.68]], 3, axis=0).astype(np.float32)
    >>> z[1, 3] = 0.02                         # the floor under an open riser, amid the third tread
    >>> z[1, 0] = 0.17                         # the edge of the tread below: one riser down is a tread
    >>> _seen_through(z, depth_m=0.27).astype(int).tolist()[1]
    [0, 0, 0, 1, 0, 0]
    """
    seen = np.isfinite(surface_z_m)
    tread = _walking_surface(np.where(seen, surface_z_m, np.nan).astype(np.float32), seen)
    with np.errstate(invalid="ignore"):
        return seen & (surface_z_m < tread - depth_m)


def _height_jumps(surface_z_m: np.ndarray, walkable: np.ndarray, max_jump_m: float) -> np.ndarray:
    """Walkable cells with a walkable face neighbour more than ``max_jump_m`` higher or lower.

    Examples
    --------
    >>> z = np.array([[0.0, 0.17, 0.34, 1.2, 1.37]], np.float32)
    >>> _height_jumps(z, np.ones(z.shape, bool), 0.5).astype(int).tolist()
    [[0, 0, 1, 1, 0]]
    """
    jump = np.zeros(surface_z_m.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        ta, tb = tuple(a), tuple(b)
        step = walkable[ta] & walkable[tb] & (np.abs(surface_z_m[ta] - surface_z_m[tb]) > max_jump_m)
        jump[ta] |= step
        jump[tb] |= step
    return jump


def _bridge_gaps(seen: np.ndarray, *, gap_cells: float) -> np.ndarray:
    """The measured walking surface with its unseen gaps up to ``gap_cells`` across closed: the treads a
    sparse scan saw no point on, between treads it saw. A morphological closing with a disk, which bridges
    gaps and notches up to twice its radius wide but never grows the surface past its outer edge (the
    radius whose bridged width is nearest ``gap_cells``); then the small holes it encloses
    (:func:`_enclosed_holes`).

    Examples
    --------
    >>> seen = np.zeros((3, 9), bool); seen[:, :3] = seen[:, 5:] = True; seen[1, 7] = False
    >>> _bridge_gaps(seen, gap_cells=2.0).astype(int).tolist()[1]     # a two-cell gap, a one-cell hole
    [1, 1, 1, 1, 1, 1, 1, 1, 1]
    >>> _bridge_gaps(seen, gap_cells=1.0).astype(int).tolist()[1]
    [1, 1, 1, 0, 0, 1, 1, 1, 1]
    """
    # at 16 cm leaves a 0.3 m foot bridges gaps of two cells, not none
    radius = int(np.floor(gap_cells / 2 + 0.5 - 1e-9))
    closed = seen.copy()
    if radius >= 1:
        disk = np.hypot(*np.mgrid[-radius:radius + 1, -radius:radius + 1]) <= radius
        pad = radius + 1
        closed |= ndimage.binary_closing(np.pad(seen, pad), structure=disk)[pad:-pad, pad:-pad]
    return closed | _enclosed_holes(closed, max_cells=max(1, round(gap_cells**2)))


def _enclosed_holes(known: np.ndarray, *, max_cells: int) -> np.ndarray:
    """Unseen patches of a measured walking surface that it surrounds on every side, of at most ``max_cells``
    cells each: treads the scanner saw no point on. The well between the flights of a U-stair and the line
    of a railing are no holes: they run out to the surface's edge.

    Parameters
    ----------
    known : (nx, ny) bool
        Measured cells.
    max_cells : int
        Largest hole filled [cells].

    Returns
    -------
    (nx, ny) bool
        The cells of the filled holes.

    Examples
    --------
    >>> known = np.ones((5, 7), bool); known[2, 2] = False; known[1:4, 4] = False   # a hole, a strip
    >>> known[0, 4] = known[4, 4] = True; known[1:, 6] = False                   # ... and a notch at the edge
    >>> _enclosed_holes(known, max_cells=3).astype(int).tolist()[2]
    [0, 0, 1, 0, 1, 0, 0]
    """
    label, count = ndimage.label(np.pad(~known, 1, constant_values=True))
    size = np.bincount(label.ravel(), minlength=count + 1)
    small = size <= max_cells
    small[0] = False
    small[label[0, 0]] = False  # the padding and everything that reaches the edge
    return small[label[1:-1, 1:-1]]


def landing_layer(landing: LandingLike, columns: LeafColumns, cfg: GraphConfig) -> tuple[Layer, np.ndarray]:
    """The layer of one flat landing; its clearance takes in the flights it meets on every side."""
    frame = columns.frame
    box = footprint_cells(landing.footprint_m, columns)
    margin = frame.cells_covering(cfg.stair_margin_m)
    tolerance = frame.cells_covering(cfg.stair_end_tolerance_m, whole_exact=True)
    window = box + np.array([-margin, margin])
    shape = tuple(int(v) for v in window[:, 1] - window[:, 0])
    own = np.zeros(shape, dtype=bool)
    own[
        margin - tolerance : shape[0] - margin + tolerance, margin - tolerance : shape[1] - margin + tolerance
    ] = True
    footprint = np.zeros(shape, dtype=bool)
    footprint[margin : shape[0] - margin, margin : shape[1] - margin] = True
    layer = measure_layer(
        columns,
        kind=NODE_STAIR,
        storey=int(landing.storey),
        origin_cell=(int(window[0, 0]), int(window[1, 0])),
        own=own,
        ref_z_m=np.full(shape, landing.z_m, dtype=np.float32),
        band_m=cfg.surface_band_m,
        flat=False,
        rule=ColumnRule.from_config(cfg, columns.frame),
        known_surface=footprint,
    )
    return layer, np.ones(shape, dtype=bool)
