"""Compiled kernels of route smoothing: sight lines, string pulling, tightening, closures.

A route is pulled taut by testing a few hundred straight lines one after another, each depending on the
last answer; in numpy every test is a dozen array calls whose fixed cost dwarfs the samples they read (a
route took ~3 ms that way, most of a query). Compiled with numba (``cache=True``: compiled once per
checkout, then loaded), a line is a loop over its samples that stops at the first one where the body does not
fit, and a whole route smooths in tens of microseconds.

Rasters are passed as a :class:`~app.routing.sight.Stack`'s arrays: every layer raveled end to end, per
layer its first cell, shape, origin and cell size. Closures are passed as :class:`ClosureArrays`.

A position maps to its raster cell by the frame's position rule, :func:`app.frame.cells_containing`
(``floor((p - origin) / cell_m)``). Compiled code cannot call that numpy function, so :func:`surface_z` and
:func:`line_clearance` write the same formula inline; ``tests/test_routing_kernels.py`` checks that they pick
the cell :func:`~app.frame.cells_containing` picks.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from app.routing.jit import compiled

#: codes in ``fit_clearance_m``: the body does not fit, or it fits next to a step above its own
UNFIT, NEAR_STEP = -2.0, -1.0
#: slack on clearance, headroom and step comparisons [m]
EPS_M = 1e-6


class ClosureArrays(NamedTuple):
    """Closed boxes and polygon prisms as arrays (:func:`app.routing.closures.closure_arrays`)."""

    boxes: np.ndarray  # (b, 6) float64 x0, y0, z0, x1, y1, z1
    polygon_xy: np.ndarray  # (v, 2) float64 vertices of every polygon, end to end
    polygon_start: np.ndarray  # (p + 1,) int64 first vertex of each polygon, then v
    polygon_z: np.ndarray  # (p, 2) float64 z_min, z_max of each prism
    polygon_box: np.ndarray  # (p, 4) float64 x_min, y_min, x_max, y_max of each polygon (the pre-filter)


@compiled
def body_touches(x, y, z, grow_m, height_m, closed):  # type: ignore[no-untyped-def]
    """Whether a body on the surface at (x, y, z), its footprint grown by ``grow_m``, touches a closure."""
    boxes, polygon_xy, polygon_start, polygon_z, polygon_box = closed
    for b in range(boxes.shape[0]):
        if (
            x + grow_m >= boxes[b, 0]
            and x - grow_m <= boxes[b, 3]
            and y + grow_m >= boxes[b, 1]
            and y - grow_m <= boxes[b, 4]
            and z <= boxes[b, 5]
            and z + height_m >= boxes[b, 2]
        ):
            return True
    for p in range(polygon_z.shape[0]):
        if z > polygon_z[p, 1] or z + height_m < polygon_z[p, 0]:
            continue
        # a body away from the polygon's box cannot touch it: most bodies skip the edge loop
        if (
            x + grow_m < polygon_box[p, 0]
            or x - grow_m > polygon_box[p, 2]
            or y + grow_m < polygon_box[p, 1]
            or y - grow_m > polygon_box[p, 3]
        ):
            continue
        inside, nearest = False, math.inf
        first, stop = polygon_start[p], polygon_start[p + 1]
        for v in range(first, stop):
            w = v + 1 if v + 1 < stop else first
            ax, ay, bx, by = polygon_xy[v, 0], polygon_xy[v, 1], polygon_xy[w, 0], polygon_xy[w, 1]
            if (ay > y) != (by > y):
                dy = by - ay if by != ay else 1.0
                if x < (bx - ax) * (y - ay) / dy + ax:
                    inside = not inside
            ex, ey = bx - ax, by - ay
            t = ((x - ax) * ex + (y - ay) * ey) / max(ex * ex + ey * ey, 1e-12)
            t = min(max(t, 0.0), 1.0)
            nearest = min(nearest, math.hypot(x - (ax + t * ex), y - (ay + t * ey)))
        if inside or nearest <= grow_m:
            return True
    return False


@compiled
def bodies_touch(xyz, half_size_m, radius_m, height_m, closed):  # type: ignore[no-untyped-def]
    """(n,) bool :func:`body_touches` for footprints of half side ``half_size_m`` (n,) at ``xyz`` (n, 3)."""
    out = np.zeros(xyz.shape[0], np.bool_)
    for i in range(xyz.shape[0]):
        out[i] = body_touches(xyz[i, 0], xyz[i, 1], xyz[i, 2], half_size_m[i] + radius_m, height_m, closed)
    return out


@compiled
def surface_z(rasters, layer, x, y, fallback_z):  # type: ignore[no-untyped-def]
    """Walking-surface height of ``layer`` under (x, y); ``fallback_z`` off the raster or the surface."""
    _, _, surface, offset, shape, origin, cell = rasters
    # the cell containing (x, y): app.frame.cells_containing, inline (module docstring)
    i = math.floor((x - origin[layer, 0]) / cell[layer])
    j = math.floor((y - origin[layer, 1]) / cell[layer])
    if i < 0 or j < 0 or i >= shape[layer, 0] or j >= shape[layer, 1]:
        return fallback_z
    z = surface[offset[layer] + i * shape[layer, 1] + j]
    return z if math.isfinite(z) else fallback_z


@compiled
def line_clearance(rasters, layer, ax, ay, bx, by, max_step_m, radius_m, height_m, closed):  # type: ignore[no-untyped-def]
    """Least clearance along the line (ax, ay)-(bx, by) on ``layer``, NaN where the body does not fit.

    Samples every half cell (``n = max(2, ceil(2 * length in cells) + 1)`` samples, both ends included);
    each must be walkable with clearance and headroom for the body, the surface may not jump by more than
    ``max_step_m`` between two samples, and the body may not touch a closure. A line leaving the raster
    does not fit.
    """
    fit_clearance, clearance, surface, offset, shape, origin, cell = rasters
    size = cell[layer]
    # the line in continuous cell coordinates; floor of them is the cell containing a sample
    # (app.frame.cells_containing, inline: module docstring)
    sx, sy = (ax - origin[layer, 0]) / size, (ay - origin[layer, 1]) / size
    dx, dy = (bx - ax) / size, (by - ay) / size
    nx, ny = shape[layer, 0], shape[layer, 1]
    # a straight line leaves the box of its cells only at its ends
    if min(sx, sx + dx) < 0 or min(sy, sy + dy) < 0 or max(sx, sx + dx) >= nx or max(sy, sy + dy) >= ny:
        return math.nan
    n = max(2, math.ceil(2 * math.hypot(dx, dy)) + 1)
    check_closed = closed[0].shape[0] + closed[3].shape[0] > 0
    least, previous_code, previous_z = math.inf, 0.0, 0.0
    for k in range(n):
        t = k / (n - 1)
        c = offset[layer] + math.floor(sx + t * dx) * ny + math.floor(sy + t * dy)
        code = fit_clearance[c]
        if code == UNFIT:
            return math.nan
        if code == NEAR_STEP:
            # a jump above the step lies between two samples in cells next to that step
            z = surface[c]
            if previous_code == NEAR_STEP and abs(z - previous_z) > max_step_m + EPS_M:
                return math.nan
            previous_z, code = z, clearance[c]
            previous_code = NEAR_STEP
        else:
            previous_code = code
        if check_closed and body_touches(
            ax + t * (bx - ax), ay + t * (by - ay), surface[c], radius_m, height_m, closed
        ):
            return math.nan
        least = min(least, code)
    return least


@compiled
def lines_clearance(rasters, layers, a, b, max_step_m, radius_m, height_m, closed):  # type: ignore[no-untyped-def]
    """(m,) :func:`line_clearance` of the lines ``a[i]``-``b[i]`` ((m, 2+)) on ``layers`` (m,)."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = line_clearance(
            rasters, layers[i], a[i, 0], a[i, 1], b[i, 0], b[i, 1], max_step_m, radius_m, height_m, closed
        )
    return out


@compiled
def first_in_sight(rasters, layer, candidates, centre, body, closed):  # type: ignore[no-untyped-def]
    """The first of ``candidates`` (m, 2) from which the body fits in a straight line to ``centre`` (3,)
    on ``layer`` (a candidate on the centre itself does not count): (its index, its surface height; the
    centre's height off the surface), or (-1, NaN)."""
    cx, cy, cz = centre[0], centre[1], centre[2]
    for k in range(candidates.shape[0]):
        x, y = candidates[k, 0], candidates[k, 1]
        if math.hypot(x - cx, y - cy) <= 1e-9:
            continue
        if not math.isnan(line_clearance(rasters, layer, x, y, cx, cy, *body, closed)):
            return k, surface_z(rasters, layer, x, y, cz)
    return -1, math.nan


@compiled
def drop_collinear(xyz, layer):  # type: ignore[no-untyped-def]
    """(q,) int64 indices of the vertices of ``xyz`` (k, 3) to keep: a vertex on the straight line between
    its neighbours on one layer (``layer`` (k,)) goes, since the line of sight past it is the same two legs.
    """
    keep = np.ones(xyz.shape[0], np.bool_)
    for i in range(1, xyz.shape[0] - 1):
        if layer[i - 1] != layer[i] or layer[i] != layer[i + 1]:
            continue
        ux, uy, uz = xyz[i, 0] - xyz[i - 1, 0], xyz[i, 1] - xyz[i - 1, 1], xyz[i, 2] - xyz[i - 1, 2]
        vx, vy, vz = xyz[i + 1, 0] - xyz[i, 0], xyz[i + 1, 1] - xyz[i, 1], xyz[i + 1, 2] - xyz[i, 2]
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        scale = math.sqrt(ux * ux + uy * uy + uz * uz) * math.sqrt(vx * vx + vy * vy + vz * vz)
        straight = math.sqrt(cx * cx + cy * cy + cz * cz) <= 1e-9 * max(scale, 1e-12)
        keep[i] = not (straight and ux * vx + uy * vy + uz * vz > 0)
    return np.flatnonzero(keep)


@compiled
def _sight(rasters, layer, xyz, i, j, body, closed):  # type: ignore[no-untyped-def]
    return line_clearance(rasters, layer, xyz[i, 0], xyz[i, 1], xyz[j, 0], xyz[j, 1], *body, closed)


@compiled
def pull_string(rasters, layer, xyz, leg_clearance, body, closed):  # type: ignore[no-untyped-def]
    """Greedy line-of-sight shortcuts within each run of vertices on one layer.

    ``layer`` (k,) int64 and ``xyz`` (k, 3) float64 are the path's vertices; ``leg_clearance`` (k - 1,)
    bounds each leg between consecutive vertices (kept when no shortcut is seen); ``body`` is the actor's
    (max step, radius, height) [m]. From each kept vertex i the search gallops (i + 2, i + 4, ... and the
    run's end) to the first vertex out of sight, then takes the farthest vertex in sight before it. A leg
    across a layer change is the graph's.
    Returns (kept indices (q,) int64, least clearance of each kept segment (q - 1,) float64).
    """
    k = xyz.shape[0]
    keep = np.empty(k, np.int64)
    clear = np.empty(k, np.float64)
    keep[0], q = 0, 1
    run_first = 0
    while run_first < k:
        run_last = run_first
        while run_last + 1 < k and layer[run_last + 1] == layer[run_first]:
            run_last += 1
        if run_first > 0:
            keep[q], clear[q - 1] = run_first, leg_clearance[run_first - 1]
            q += 1
        lay, i = layer[run_first], run_first
        while i < run_last:
            best, best_clear = i + 1, leg_clearance[i]
            blocked, step = -1, 2
            while best < run_last:
                j = min(i + step, run_last)
                seen = _sight(rasters, lay, xyz, i, j, body, closed)
                if math.isnan(seen):
                    blocked = j
                    break
                best, best_clear, step = j, seen, 2 * step
            if blocked >= 0:
                for j in range(blocked - 1, best, -1):
                    seen = _sight(rasters, lay, xyz, i, j, body, closed)
                    if not math.isnan(seen):
                        best, best_clear = j, seen
                        break
            keep[q], clear[q - 1] = best, best_clear
            q += 1
            i = best
        run_first = run_last + 1
    return keep[:q].copy(), clear[: q - 1].copy()


@compiled
def tighten(rasters, layer, xyz, clearance, body, closed, split):  # type: ignore[no-untyped-def]
    """Slide inner vertices of ``xyz`` (k, 3) (in place) towards the chord of their neighbours while both
    sight lines hold; ``clearance`` (k - 1,) per segment is updated in place.

    Odd and even vertices take turns (a vertex's neighbours stay put while it moves). A vertex tries the
    fractions 1/split .. 1 of the move onto the chord (1 drops it onto the chord), keeps the farthest that
    holds, then the ``split - 1`` finer fractions past it (1/split**2 apart). The length through a vertex only
    shrinks as it nears the chord (it is convex along the move and least on the chord), so the farthest move
    that holds is the best one.
    """
    for parity in (1, 0):
        for v in range(1, xyz.shape[0] - 1):
            if v % 2 != parity or layer[v - 1] != layer[v] or layer[v] != layer[v + 1]:
                continue
            lay = layer[v]
            ax, ay, bx, by = xyz[v - 1, 0], xyz[v - 1, 1], xyz[v + 1, 0], xyz[v + 1, 1]
            vx, vy, vz = xyz[v, 0], xyz[v, 1], xyz[v, 2]
            cx, cy = bx - ax, by - ay
            t = ((vx - ax) * cx + (vy - ay) * cy) / max(cx * cx + cy * cy, 1e-12)
            t = min(max(t, 0.0), 1.0)
            mx, my = ax + t * cx - vx, ay + t * cy - vy
            base = 0.0
            for level in range(2):
                tries = split if level == 0 else split - 1
                scale = 1.0 / split if level == 0 else 1.0 / (split * split)
                for s in range(tries, 0, -1):  # farthest first: the first that holds is the best
                    f = base + s * scale
                    px, py = vx + f * mx, vy + f * my
                    pz = surface_z(rasters, lay, px, py, vz)
                    into = line_clearance(rasters, lay, ax, ay, px, py, *body, closed)
                    if math.isnan(into):
                        continue
                    out = line_clearance(rasters, lay, px, py, bx, by, *body, closed)
                    if math.isnan(out):
                        continue
                    xyz[v, 0], xyz[v, 1], xyz[v, 2] = px, py, pz
                    clearance[v - 1], clearance[v] = into, out
                    base = f
                    break
                if base >= 1.0:  # on the chord: nothing left to refine
                    break
