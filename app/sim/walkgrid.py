"""The reference planner: where a body fits on the true geometry, and the shortest way there.

A multi-level heightfield in the spirit of Recast's, built by ray casting instead of rasterising: one
vertical ray per xy cell (world axes, whatever the building's orientation) collects every surface of its
column. A **span** is a hit on an up-facing walkable face (normal z > cos 50°); its **headroom** reaches to
the next surface above. Spans in neighbouring columns connect for a profile when the step between them is at
most ``max_step_m`` and the body fits through the overlap of their headroom intervals (Recast's rule
``min(top_a, top_b) - max(z_a, z_b) >= height``). A **border** span misses a connected neighbour in one of
its four directions (a wall, a drop, an obstacle, a surface the profile may not use); the **clearance** of a
span is the straight-line distance from its centre to the edge of the walkable area beside its nearest
border span (found through the span graph; a short horizontal ray places a wall face inside the cell). A
body of width w stands where the clearance is at least w / 2. Routes are Dijkstra paths over those spans
pulled taut by line of sight, with the clearance interpolated between cell centres, so their lengths
approach the true geodesic (within about 1 % round a wall end at any angle to the grid) rather than the
octile one (up to 8 % longer).

This planner shares no code with octonav's navigation graph: it is what octonav's routes are judged against.

>>> from app.sim.scene import SceneBuilder, StoreyTruth, FLOOR, CEILING, WALL
>>> b = SceneBuilder()
>>> b.add_box((0, 0, -0.2), (6, 4, 0), top=FLOOR, bottom=CEILING, sides=WALL, storey=0, walkable_top=True)
>>> grid = WalkGrid.build(b.build(storeys=(StoreyTruth(0, 0.0, 2.6),)), cell_m=0.1)
>>> r = grid.route((1.0, 1.0, 0.0), (5.0, 3.0, 0.0), "person")
>>> r.reachable, round(r.length_m, 2)
(True, 4.47)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from app.profiles import ActorProfile, load_profile
from app.sim.raycast import RayCaster
from app.sim.scene import STAIR, Scene

#: steepest face a body can stand on (Recast's ``walkableSlopeAngle``)
MAX_WALKABLE_SLOPE_DEG = 50.0
#: steepest ramp an actor that may not use stairs (a wheelchair) takes: 1:12
MAX_RAMP_GRADIENT = 1.0 / 12.0
#: how far an end of a route may lie from a usable span
SNAP_HORIZONTAL_M = 0.5
SNAP_VERTICAL_M = 0.5
#: the first search of a route stops at this multiple of the straight distance plus the slack [-], [m]
SEARCH_BOUND_FACTOR = 3.0
SEARCH_BOUND_SLACK_M = 20.0
#: spacing of the samples of :meth:`WalkGrid.collision_fraction`
COLLISION_SAMPLE_M = 0.05
#: clearances beyond this (or the profile's radius, if larger) are not resolved: reported as inf
CLEARANCE_LIMIT_M = 1.0
#: shortcut-and-slide rounds of a route's polyline, and how far (cells) a corner slides per round
_TAUT_ROUNDS = 8
_PROBE_DOUBLINGS = 7
_SLIDE_CELLS = 2
#: faces steeper than this are parallel to the vertical rays: their hits are grazing noise
_VERTICAL_NZ = 1e-6
#: hits of one column closer than this in z with the same facing are one surface (shared triangle edges)
_SAME_SURFACE_M = 1e-6


@dataclass(frozen=True)
class ReferenceRoute:
    """A route on the true geometry: ``polyline`` (k, 3) world metres on the walking surface.

    ``length_m`` is its 3-D length (inf when not reachable); ``reason`` says why a route is missing.
    """

    reachable: bool
    length_m: float
    polyline: np.ndarray
    reason: str = ""


@dataclass(frozen=True)
class ProfileGraph:
    """Where one profile may stand and move on a :class:`WalkGrid`.

    ``usable`` (S,) bool: headroom, class and slope allow the profile; ``clearance_m`` (S,) float64
    distance to the edge of the walkable area (inf beyond :data:`CLEARANCE_LIMIT_M`, -inf where not
    usable); ``fits`` (S,) bool: usable with room for the body; ``graph`` (S, S) CSR of 3-D step lengths
    between fitting spans (both directions stored).
    """

    profile: ActorProfile
    usable: np.ndarray
    clearance_m: np.ndarray
    fits: np.ndarray
    graph: sp.csr_array


def _as_profile(profile: ActorProfile | str) -> ActorProfile:
    return profile if isinstance(profile, ActorProfile) else load_profile(profile)


class WalkGrid:
    """Spans of a scene on an xy grid, in flat arrays indexed CSR-style by column.

    Columns are numbered ``c = iy * nx + ix``; the centre of column (ix, iy) is
    ``origin_xy + (ix + 0.5, iy + 0.5) * cell_m``. Spans are sorted by column, then z; the spans of column c
    are ``span_*[span_start[c]:span_start[c + 1]]``. Solid intervals (the z ranges a body may not enter) are
    stored the same way in ``solid_*`` / ``solid_start``.

    Attributes
    ----------
    span_col : (S,) int64
    span_z_m, span_top_m : (S,) float64
        Walking surface and the underside of whatever is above it (inf: open sky).
    span_face : (S,) int64
        Face of the scene the span stands on (its class, storey, flight come from there).
    span_nz : (S,) float64
        z component of the face normal (1 on level floors).
    solid_lo_m, solid_hi_m : (H,) float64
        Solid z intervals per column; points for single surfaces.
    solid_terrain : (H,) bool
        The interval is topped by a walkable surface (a step, a tread, a floor): below head height it is
        ground to stand on rather than something to collide with.
    """

    def __init__(self, *, scene: Scene, origin_xy: np.ndarray, cell_m: float, nx: int, ny: int,
                 span_col: np.ndarray, span_z_m: np.ndarray, span_top_m: np.ndarray, span_face: np.ndarray,
                 span_nz: np.ndarray, solid_col: np.ndarray, solid_lo_m: np.ndarray, solid_hi_m: np.ndarray,
                 solid_terrain: np.ndarray) -> None:
        self.scene = scene
        self.origin_xy = np.asarray(origin_xy, np.float64)
        self.cell_m = float(cell_m)
        self.nx, self.ny = int(nx), int(ny)
        self.span_col, self.span_z_m, self.span_top_m = span_col, span_z_m, span_top_m
        self.span_face, self.span_nz = span_face, span_nz
        self.span_start = np.searchsorted(span_col, np.arange(self.nx * self.ny + 1)).astype(np.int64)
        self.solid_lo_m, self.solid_hi_m, self.solid_terrain = solid_lo_m, solid_hi_m, solid_terrain
        self.solid_start = np.searchsorted(solid_col, np.arange(self.nx * self.ny + 1)).astype(np.int64)
        self._profiles: dict[ActorProfile, ProfileGraph] = {}
        self._caster: RayCaster | None = None

    # -- construction ----------------------------------------------------------------------------------

    @classmethod
    def build(cls, scene: Scene, *, cell_m: float = 0.05) -> WalkGrid:
        """Cast one downward ray through the centre of every cell over the scene's bounds.

        Parameters
        ----------
        scene : Scene
        cell_m : float
            Cell size in metres (0.05 resolves door widths to a few centimetres).

        Returns
        -------
        WalkGrid
        """
        if not cell_m > 0:
            raise ValueError(f"cell_m must be positive, got {cell_m}")
        # one empty cell of margin, so spans at the edge of the mesh have a missing neighbour
        if len(scene.faces):
            lo, hi = scene.bounds()
        else:
            lo, hi = np.zeros(3), np.zeros(3)
        origin_xy = lo[:2] - cell_m
        nx, ny = (np.ceil((hi[:2] - lo[:2]) / cell_m).astype(np.int64) + 2).tolist()
        # Embree works in float32: cast in a frame local to the building so a georeferenced scene
        # (coordinates of 1e5 m) keeps millimetre precision
        vertices = scene.vertices - np.r_[origin_xy, 0.0]
        iy, ix = np.divmod(np.arange(nx * ny), nx)
        top_z = hi[2] + 1.0
        origins = np.column_stack([(ix + 0.5) * cell_m, (iy + 0.5) * cell_m, np.full(nx * ny, top_z)])
        directions = np.broadcast_to(np.array([0.0, 0.0, -1.0]), origins.shape)
        normal_z = scene.face_normals()[:, 2]
        # a multi-hit ray steps past each hit, so of two coincident faces (a wall standing on a slab, a
        # ceiling resting on a wall) it reports one; touching solids meet top against bottom, so casting
        # top faces and bottom faces separately reports both
        cols, faces, dists = [], [], []
        for subset in (np.flatnonzero(normal_z > _VERTICAL_NZ), np.flatnonzero(normal_z < -_VERTICAL_NZ)):
            if len(subset) == 0:
                continue
            part = dataclasses.replace(scene, vertices=vertices, faces=scene.faces[subset])
            c, f, d = RayCaster(part).all_hits(origins, directions)
            cols.append(c)
            faces.append(subset[f])
            dists.append(d)
        col = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        face = np.concatenate(faces) if faces else np.zeros(0, np.int64)
        dist = np.concatenate(dists) if dists else np.zeros(0)
        nz = normal_z[face]
        z = top_z - dist
        order = np.lexsort((face, z, col))  # each column bottom-up
        col, face, nz, z = col[order], face[order], nz[order], z[order]
        up = nz > 0
        dupe = np.r_[False, (col[1:] == col[:-1]) & (np.abs(z[1:] - z[:-1]) < _SAME_SURFACE_M)
                     & (up[1:] == up[:-1])]
        col, face, nz, z, up = col[~dupe], face[~dupe], nz[~dupe], z[~dupe], up[~dupe]

        same_col_above = np.r_[col[1:] == col[:-1], False]
        z_above = np.r_[z[1:], np.inf]
        up_above = np.r_[up[1:], False]
        # the air above a top face ends at the next underside; a top face right above means this surface
        # lies inside another solid (overlapping boxes, a tread resting on the slab)
        top = np.where(~same_col_above, np.inf, np.where(up_above, z, z_above))
        is_span = up & (nz > np.cos(np.radians(MAX_WALKABLE_SLOPE_DEG))) & scene.face_walkable[face]

        walkable_top = is_span  # a solid topped by a walkable surface is terrain (see solid_terrain)
        # between two hits of a column the ray runs through solid unless it leaves a top face and meets an
        # underside; single surfaces are solid points
        gap = same_col_above[:-1] & (~up[:-1] | up[1:]) if len(z) else np.zeros(0, bool)
        gi = np.flatnonzero(gap)
        solid_col = np.concatenate([col[gi], col])
        solid_lo = np.concatenate([z[gi], z])
        solid_hi = np.concatenate([z[gi + 1], z])
        solid_terrain = np.concatenate([walkable_top[gi + 1], walkable_top])
        s_order = np.argsort(solid_col, kind="stable")
        return cls(scene=scene, origin_xy=origin_xy, cell_m=cell_m, nx=nx, ny=ny,
                   span_col=col[is_span], span_z_m=z[is_span], span_top_m=top[is_span],
                   span_face=face[is_span], span_nz=nz[is_span], solid_col=solid_col[s_order],
                   solid_lo_m=solid_lo[s_order], solid_hi_m=solid_hi[s_order],
                   solid_terrain=solid_terrain[s_order])

    # -- geometry helpers ------------------------------------------------------------------------------

    @property
    def n_spans(self) -> int:
        return len(self.span_z_m)

    def span_xyz(self, spans: np.ndarray | None = None) -> np.ndarray:
        """(k, 3) float64 world coordinates of span centres (all spans when ``spans`` is None)."""
        spans = np.arange(self.n_spans) if spans is None else np.asarray(spans, np.int64)
        iy, ix = np.divmod(self.span_col[spans], self.nx)
        xy = self.origin_xy + (np.column_stack([ix, iy]) + 0.5) * self.cell_m
        return np.column_stack([xy, self.span_z_m[spans]])

    def column_of(self, xy: np.ndarray) -> np.ndarray:
        """(n,) int64 column containing each of the (n, 2) world points; -1 outside the grid."""
        ij = np.floor((np.asarray(xy, np.float64).reshape(-1, 2) - self.origin_xy) / self.cell_m)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < self.nx) & (ij[:, 1] >= 0) & (ij[:, 1] < self.ny)
        ij = np.where(inside[:, None], ij, 0).astype(np.int64)
        return np.where(inside, ij[:, 1] * self.nx + ij[:, 0], -1)

    def _expand(self, start: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For columns (n,) (-1 allowed): (owner index into cols, item index) of every item they hold."""
        cols = np.asarray(cols, np.int64)
        valid = cols >= 0
        first = np.where(valid, start[np.maximum(cols, 0)], 0)
        count = np.where(valid, start[np.maximum(cols, 0) + 1] - first, 0)
        owner = np.repeat(np.arange(len(cols)), count)
        offset = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
        return owner, first[owner] + offset

    def spans_of_columns(self, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every span standing in the given columns ((n,) int64, -1 for none).

        Returns
        -------
        owner : (m,) int64
            Index into ``columns`` of each span's column.
        span : (m,) int64
            The spans, column by column, bottom-up.
        """
        return self._expand(self.span_start, columns)

    def spans_near(self, xyz: np.ndarray, *, horizontal_m: float, vertical_m: float,
                   mask: np.ndarray | None = None) -> np.ndarray:
        """Nearest span (3-D distance) to each (n, 3) point within the given offsets; (n,) int64, -1 none.

        ``mask`` (S,) bool restricts the candidates (e.g. :attr:`ProfileGraph.fits`).
        """
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        reach = int(np.ceil(horizontal_m / self.cell_m)) + 1
        d = np.arange(-reach, reach + 1) * self.cell_m
        offsets = np.stack(np.meshgrid(d, d), -1).reshape(-1, 2)
        probe = (xyz[:, None, :2] + offsets[None]).reshape(-1, 2)
        owner, span = self._expand(self.span_start, self.column_of(probe))
        point = owner // len(offsets)
        delta = self.span_xyz(span) - xyz[point]
        ok = (np.hypot(delta[:, 0], delta[:, 1]) <= horizontal_m) & (np.abs(delta[:, 2]) <= vertical_m)
        if mask is not None:
            ok &= mask[span]
        point, span, dist = point[ok], span[ok], np.linalg.norm(delta[ok], axis=1)
        out = np.full(len(xyz), -1, np.int64)
        order = np.lexsort((dist, point))
        first = np.r_[True, point[order][1:] != point[order][:-1]] if len(order) else np.zeros(0, bool)
        out[point[order][first]] = span[order][first]
        return out

    def _surface_near(self, columns: np.ndarray, z: np.ndarray, within_m: float,
                      headroom_m: float = 0.0) -> np.ndarray:
        """(n,) float64: the span z of each column nearest to ``z`` if within ``within_m``, else ``z``.

        Only spans with at least ``headroom_m`` of headroom count.
        """
        out = np.array(z, np.float64, copy=True)
        owner, span = self._expand(self.span_start, columns)
        off = np.abs(self.span_z_m[span] - out[owner])
        near = (off <= within_m + 1e-9) & (self.span_top_m[span] - self.span_z_m[span] >= headroom_m)
        owner, span, off = owner[near], span[near], off[near]
        order = np.lexsort((off, owner))
        first = np.r_[True, owner[order][1:] != owner[order][:-1]] if len(order) else np.zeros(0, bool)
        out[owner[order][first]] = self.span_z_m[span[order][first]]
        return out

    # -- per-profile graph -----------------------------------------------------------------------------

    def profile_graph(self, profile: ActorProfile | str) -> ProfileGraph:
        """Usable spans, clearance and movement graph of one profile (built once, then cached)."""
        profile = _as_profile(profile)
        if profile not in self._profiles:
            self._profiles[profile] = self._build_profile_graph(profile)
        return self._profiles[profile]

    def _passable(self, a: np.ndarray, b: np.ndarray, profile: ActorProfile) -> np.ndarray:
        """(n,) bool: a body steps between spans a and b (Recast's rule on step and headroom overlap)."""
        za, zb = self.span_z_m[a], self.span_z_m[b]
        overlap = np.minimum(self.span_top_m[a], self.span_top_m[b]) - np.maximum(za, zb)
        return (np.abs(za - zb) <= profile.max_step_m + 1e-9) & (overlap >= profile.height_m)

    def _step_to(self, dx: int, dy: int, usable: np.ndarray, profile: ActorProfile) -> np.ndarray:
        """(S,) int64: the span a body steps to in the column (dx, dy) away (-1 none; not usable: -1).

        There is at most one: two usable spans of one column are a body height apart, more than twice
        any step.
        """
        out = np.full(self.n_spans, -1, np.int64)
        a = np.flatnonzero(usable)
        iy, ix = np.divmod(self.span_col[a], self.nx)
        inside = (ix + dx >= 0) & (ix + dx < self.nx) & (iy + dy >= 0) & (iy + dy < self.ny)
        a = a[inside]
        owner, b = self._expand(self.span_start, self.span_col[a] + dx + dy * self.nx)
        a = a[owner]
        ok = usable[b] & self._passable(a, b, profile)
        out[a[ok]] = b[ok]
        return out

    def _border_edges(self, spans: np.ndarray, missing: np.ndarray, profile: ActorProfile) -> np.ndarray:
        """Where the walkable area ends beside border spans: (b, 4, 2) world xy, NaN where it goes on.

        ``missing`` (b, 4) marks the directions east, north, west, south without a connected neighbour.
        A short horizontal ray at knee height finds a wall or obstacle face inside the cell; a drop, a
        step too high or a low lintel ends the area half way to the next cell centre.
        """
        row, direction = np.nonzero(missing)
        unit = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])[direction]
        centre = self.span_xyz(spans[row])
        knee_z = centre[:, 2] + min(profile.max_step_m + 0.05, profile.height_m / 2)
        origins = np.column_stack([centre[:, :2] - self.origin_xy, knee_z])
        hit = self._side_caster().first_hits(origins, np.column_stack([unit, np.zeros(len(row))]),
                                             max_range_m=self.cell_m).distance_m
        reach = np.where(np.isfinite(hit), hit, self.cell_m / 2)
        edges = np.full((len(spans), 4, 2), np.nan)
        edges[row, direction] = centre[:, :2] + unit * reach[:, None]
        return edges

    def _side_caster(self) -> RayCaster:
        """Ray caster over the whole mesh in the grid's local frame (for horizontal rays), built once."""
        if self._caster is None:
            local = dataclasses.replace(self.scene, vertices=self.scene.vertices - np.r_[self.origin_xy, 0.0])
            self._caster = RayCaster(local)
        return self._caster

    def _build_profile_graph(self, profile: ActorProfile) -> ProfileGraph:
        n = self.n_spans
        cls = self.scene.face_class[self.span_face]
        usable = self.span_top_m - self.span_z_m >= profile.height_m
        if not profile.stairs_allowed:
            # an actor that may not take stairs rolls: it also needs ramps no steeper than 1:12
            usable &= (cls != STAIR) & (self.span_nz >= 1.0 / np.hypot(1.0, MAX_RAMP_GRADIENT))
        east, north = (self._step_to(dx, dy, usable, profile) for dx, dy in ((1, 0), (0, 1)))

        def then(first: np.ndarray, second: np.ndarray) -> np.ndarray:
            return np.where(first >= 0, second[np.maximum(first, 0)], -1)

        def inverse(step: np.ndarray) -> np.ndarray:
            out = np.full(n, -1, np.int64)
            out[step[step >= 0]] = np.flatnonzero(step >= 0)
            return out

        west, south = inverse(east), inverse(north)
        # a diagonal step needs both orthogonal detours open, so no body cuts a corner
        diagonal = []
        for first, second in ((east, north), (west, north)):
            via = then(first, second)
            via[via != then(second, first)] = -1
            ok = via >= 0
            ok[ok] = self._passable(np.flatnonzero(ok), via[ok], profile)
            diagonal.append(np.where(ok, via, -1))
        north_east, north_west = diagonal
        # (S, 8) neighbour table, row by row, so the graphs are CSR without a sort
        neighbour = np.stack([east, north, west, south, north_east, north_west, inverse(north_east),
                              inverse(north_west)], axis=1)
        step_xy = self.cell_m * np.array([1.0] * 4 + [np.sqrt(2)] * 4)

        def graph_of(keep: np.ndarray, weight: np.ndarray) -> sp.csr_array:
            indptr = np.r_[0, np.cumsum(keep.sum(axis=1))]
            return sp.csr_array((weight[keep], neighbour[keep], indptr), shape=(n, n))

        border = usable & ((neighbour[:, :4] >= 0).sum(axis=1) < 4)
        clearance = np.full(n, -np.inf)
        if border.any():
            flat = graph_of(neighbour >= 0, np.broadcast_to(step_xy, neighbour.shape))
            border_spans = np.flatnonzero(border)
            _, _, source = csgraph.dijkstra(flat, indices=border_spans, min_only=True,
                                            return_predecessors=True,
                                            limit=max(CLEARANCE_LIMIT_M, profile.radius_m + self.cell_m))
            reached = source >= 0
            edges = self._border_edges(border_spans, neighbour[border_spans, :4] < 0, profile)
            # the graph finds the nearest border span; the distance is measured in a straight line to where
            # its edges really are, which removes both the octile bias and the cell's coarseness
            xy = self.span_xyz(np.flatnonzero(reached))[:, :2]
            nearest = edges[np.searchsorted(border_spans, source[reached])]  # (r, 4, 2)
            gap = np.linalg.norm(nearest - xy[:, None], axis=2)
            clearance[reached] = np.min(np.where(np.isnan(gap), np.inf, gap), axis=1)
            clearance[usable & ~reached] = np.inf
        fits = usable & (clearance >= profile.radius_m - 1e-9)
        move = (neighbour >= 0) & fits[:, None] & fits[np.maximum(neighbour, 0)]
        rise = self.span_z_m[np.maximum(neighbour, 0)] - self.span_z_m[:, None]
        graph = graph_of(move, np.hypot(step_xy, rise))
        return ProfileGraph(profile, usable, clearance, fits, graph)

    # -- routes ----------------------------------------------------------------------------------------

    def _segments_clear(self, a: np.ndarray, b: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        """(m,) bool: the body fits at every sample of each straight segment a→b ((m, 3) each).

        A segment may climb no steeper than a walkable face, plus one step. Samples are half a cell apart
        horizontally and half a step vertically. At each, the clearance is interpolated bilinearly between
        the four surrounding column centres, each contributing its usable span within ``max_step_m`` of the
        segment's height (none: a wall or a drop, counted as -cell); the body fits where that reaches its
        radius. Interpolating rather than taking the nearest column lets a route hug the true offset of a
        wall whatever the wall's angle to the grid.
        """
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        length = np.hypot(*(b[:, :2] - a[:, :2]).T)
        rise = np.abs(b[:, 2] - a[:, 2])
        step = pg.profile.max_step_m
        steep = rise > step + length * np.tan(np.radians(MAX_WALKABLE_SLOPE_DEG)) + 1e-9
        count = np.ceil(np.maximum(length / (self.cell_m / 2), rise / max(step / 2, 0.005))).astype(np.int64)
        count += 1
        count[steep] = 1  # refused below; no need to sample
        seg = np.repeat(np.arange(len(a)), count)
        t = (np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)) / np.maximum(count - 1, 1)[seg]
        p = a[seg] + (b[seg] - a[seg]) * t[:, None]
        return (np.bincount(seg[~self._fits_at(p, pg)], minlength=len(a)) == 0) & ~steep

    def _fits_at(self, xyz: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        """(n,) bool: the body fits at the (n, 3) points (see :meth:`_segments_clear`)."""
        grid_xy = (xyz[:, :2] - self.origin_xy) / self.cell_m - 0.5
        corner = np.floor(grid_xy).astype(np.int64)
        frac = grid_xy - corner
        value = np.zeros(len(xyz))
        # beyond the resolved range the field is flat (inf there would make the interpolation NaN)
        ceiling = max(CLEARANCE_LIMIT_M, pg.profile.radius_m + self.cell_m) + self.cell_m
        for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            ix, iy = corner[:, 0] + dx, corner[:, 1] + dy
            inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
            owner, span = self._expand(self.span_start, np.where(inside, iy * self.nx + ix, -1))
            level = np.abs(self.span_z_m[span] - xyz[owner, 2]) <= pg.profile.max_step_m + 1e-9
            near = pg.usable[span] & level
            here = np.full(len(xyz), -self.cell_m)
            np.maximum.at(here, owner[near], np.clip(pg.clearance_m[span[near]], -self.cell_m, ceiling))
            weight = (frac[:, 0] if dx else 1 - frac[:, 0]) * (frac[:, 1] if dy else 1 - frac[:, 1])
            value += weight * here
        return value >= pg.profile.radius_m - 1e-9

    def _pull_taut(self, nodes: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        """Line-of-sight shortcut of a path (k, 3), then its corners slid to shorten it further.

        Visibility along a grid path is nearly monotone, so from each kept node the farthest visible one is
        found by doubling then bisection: O(log k) vectorised segment tests per kept node. The kept nodes
        are grid-path nodes, and the geodesic's corners (round the body-radius arc at a wall end) need not
        be among them: :meth:`_slide_corners` moves each corner to the nearby span that shortens the path
        most, and the shortcut pass repeats until nothing changes. Where the grid path leaves a corner
        away from the geodesic, shortcutting from one end gets stuck on it but not from the other: both
        directions are pulled and the shorter result kept.
        """
        pulled = [self._pull_one_way(nodes, pg), self._pull_one_way(nodes[::-1], pg)[::-1]]
        length = [np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in pulled]
        return pulled[int(np.argmin(length))]

    def _pull_one_way(self, nodes: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        for _ in range(_TAUT_ROUNDS):
            pulled = self._pull_pass(nodes, pg)
            slid = self._slide_corners(pulled, pg)
            if len(slid) == len(nodes) and np.allclose(slid, nodes):
                break
            nodes = slid
        return nodes

    def _slide_corners(self, nodes: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        """Move interior nodes of a polyline (k, 3) to nearby fitting spans that shorten it, alternately.

        Odd and even nodes take turns so each move sees its neighbours fixed; a node stays put unless a
        candidate with both segments clear is shorter.
        """
        nodes = nodes.copy()
        reach = np.arange(-_SLIDE_CELLS, _SLIDE_CELLS + 1) * self.cell_m
        offsets = np.stack(np.meshgrid(reach, reach), -1).reshape(-1, 2)
        for parity in (1, 2):
            k = np.arange(parity, len(nodes) - 1, 2)
            if len(k) == 0:
                continue
            probe = (nodes[k, None, :2] + offsets[None]).reshape(-1, 2)
            owner, span = self.spans_of_columns(self.column_of(probe))
            vertex = k[owner // len(offsets)]
            near = pg.fits[span] & (np.abs(self.span_z_m[span] - nodes[vertex, 2]) <= pg.profile.max_step_m)
            vertex, candidate = vertex[near], self.span_xyz(span[near])
            clear = (self._segments_clear(nodes[vertex - 1], candidate, pg)
                     & self._segments_clear(candidate, nodes[vertex + 1], pg))
            vertex, candidate = vertex[clear], candidate[clear]
            length = (np.linalg.norm(candidate - nodes[vertex - 1], axis=1)
                      + np.linalg.norm(nodes[vertex + 1] - candidate, axis=1))
            now = (np.linalg.norm(nodes[vertex] - nodes[vertex - 1], axis=1)
                   + np.linalg.norm(nodes[vertex + 1] - nodes[vertex], axis=1))
            gain = now - length
            order = np.lexsort((-gain, vertex))
            first = np.r_[True, vertex[order][1:] != vertex[order][:-1]] if len(order) else np.zeros(0, bool)
            best = order[first]
            better = best[gain[best] > 1e-6]
            nodes[vertex[better]] = candidate[better]
        return nodes

    def _pull_pass(self, nodes: np.ndarray, pg: ProfileGraph) -> np.ndarray:
        keep = [0]
        i, last = 0, len(nodes) - 1
        while i < last:
            # probes reach a bounded number of nodes ahead, which bounds the samples per test; the passes
            # repeat over the kept nodes, so long straight runs still end up as one segment
            probes = np.unique(np.minimum(i + 2 ** np.arange(_PROBE_DOUBLINGS + 1), last))
            clear = self._segments_clear(np.repeat(nodes[i][None], len(probes), 0), nodes[probes], pg)
            visible = np.flatnonzero(clear)
            good = int(probes[visible[-1]]) if len(visible) else i + 1
            after = probes[probes > good]
            bad = int(after[0]) if len(after) else good
            while bad - good > 1:
                mid = (good + bad) // 2
                if self._segments_clear(nodes[i], nodes[mid], pg)[0]:
                    good = mid
                else:
                    bad = mid
            i = good
            keep.append(i)
        return nodes[keep]

    def route(self, start_xyz: np.ndarray, goal_xyz: np.ndarray, profile: ActorProfile | str
              ) -> ReferenceRoute:
        """Shortest route for ``profile`` between two points near the walking surface.

        Parameters
        ----------
        start_xyz, goal_xyz : (3,) float64
            World points on (or within 0.5 m of) a walking surface.
        profile : ActorProfile or str

        Returns
        -------
        ReferenceRoute
            Unreachable (with the reason) when an end has no span the body fits on within 0.5 m
            horizontally and vertically, or when no path joins them.
        """
        pg = self.profile_graph(profile)
        name = pg.profile.name
        ends = np.array([start_xyz, goal_xyz], np.float64).reshape(2, 3)
        snapped = self.spans_near(ends, horizontal_m=SNAP_HORIZONTAL_M, vertical_m=SNAP_VERTICAL_M,
                                  mask=pg.fits)
        for label, s in zip(("start", "goal"), snapped, strict=True):
            if s < 0:
                return ReferenceRoute(False, np.inf, np.zeros((0, 3)),
                                      f"{label}: no surface within 0.5 m where a {name} fits")
        start, goal = (int(s) for s in snapped)
        # a search bounded near the straight distance settles most pairs at a fraction of the cost, and
        # exactly (Dijkstra settles nodes in order of distance); only the rest search the whole graph
        bound = SEARCH_BOUND_FACTOR * float(np.linalg.norm(ends[1] - ends[0])) + SEARCH_BOUND_SLACK_M
        dist, pred = csgraph.dijkstra(pg.graph, indices=start, return_predecessors=True, limit=bound)
        if not np.isfinite(dist[goal]):
            dist, pred = csgraph.dijkstra(pg.graph, indices=start, return_predecessors=True)
        if not np.isfinite(dist[goal]):
            return ReferenceRoute(False, np.inf, np.zeros((0, 3)),
                                  f"no path for a {name}: start and goal are not connected")
        path = [goal]
        while path[-1] != start:
            path.append(int(pred[path[-1]]))
        nodes = self.span_xyz(np.array(path[::-1]))
        # begin and end at the requested xy where the body fits there, not at the nearest cell centre
        for index, end in ((0, ends[0]), (-1, ends[1])):
            exact = np.r_[end[:2], nodes[index, 2]]
            if self._segments_clear(exact, nodes[index], pg)[0]:
                nodes[index] = exact
        polyline = self._pull_taut(nodes, pg)
        length = float(np.linalg.norm(np.diff(polyline, axis=0), axis=1).sum())
        return ReferenceRoute(True, length, polyline)

    # -- collisions ------------------------------------------------------------------------------------

    def collision_fraction(self, polyline: np.ndarray, profile: ActorProfile | str) -> float:
        """Fraction of points every 5 cm along a route where the body overlaps solid geometry.

        The body is a vertical cylinder of radius ``width / 2`` from ``z + max_step`` to ``z + height`` over
        the walking surface z: the polyline's z, or the surface of the sample's column within ``max_step``
        of it (a straight segment over a stair runs up to half a riser off the treads). A sample collides
        when a column whose ray passes within the radius, less half a cell (the grid's resolution), has a
        solid interval in that z range. On a stair the body rises with the treads: in a column with its own
        standing surface (headroom for the body) within two steps of the body's, the range starts there.
        Solids topped by a walkable surface below head height (steps, treads) are ground, not collisions.

        Parameters
        ----------
        polyline : (k, 3) float64
        profile : ActorProfile or str

        Returns
        -------
        float
            In [0, 1]; 0 for an empty polyline.
        """
        body = _as_profile(profile)
        samples = resample_polyline(np.asarray(polyline, np.float64).reshape(-1, 3), COLLISION_SAMPLE_M)
        if len(samples) == 0:
            return 0.0
        samples[:, 2] = self._surface_near(self.column_of(samples[:, :2]), samples[:, 2], body.max_step_m)
        radius = max(body.radius_m - self.cell_m / 2, 0.0)
        reach = int(np.ceil(radius / self.cell_m)) + 1
        d = np.arange(-reach, reach + 1)
        offsets = np.stack(np.meshgrid(d, d), -1).reshape(-1, 2) * self.cell_m
        hit = np.zeros(len(samples), bool)
        chunk = max(1, 200_000 // len(offsets))
        for lo in range(0, len(samples), chunk):  # bounded memory on long routes
            s = samples[lo:lo + chunk]
            probe = (s[:, None, :2] + offsets[None]).reshape(-1, 2)
            col = self.column_of(probe)
            iy, ix = np.divmod(np.maximum(col, 0), self.nx)
            centre = self.origin_xy + (np.column_stack([ix, iy]) + 0.5) * self.cell_m
            owner = np.repeat(np.arange(len(s)), len(offsets))
            near = (col >= 0) & (np.linalg.norm(centre - s[owner, :2], axis=1) <= radius)
            col, owner = col[near], owner[near]
            base = self._surface_near(col, s[owner, 2], 2 * body.max_step_m, body.height_m)
            which, solid = self._expand(self.solid_start, col)
            owner, base = owner[which], base[which]
            z_low = base + body.max_step_m
            z_high = base + body.height_m
            overlap = (self.solid_lo_m[solid] <= z_high) & (self.solid_hi_m[solid] >= z_low)
            ground = self.solid_terrain[solid] & (self.solid_hi_m[solid] <= z_high)
            hit[lo:lo + chunk] = np.bincount(owner[overlap & ~ground], minlength=len(s)) > 0
        return float(hit.mean())


def resample_polyline(polyline: np.ndarray, step_m: float) -> np.ndarray:
    """Points every ``step_m`` of 3-D arc length along a (k, 3) polyline, both ends included."""
    if len(polyline) < 2:
        return polyline.copy()
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))]
    at = np.r_[np.arange(0.0, arc[-1], step_m), arc[-1]]
    return np.column_stack([np.interp(at, arc, polyline[:, k]) for k in range(3)])
