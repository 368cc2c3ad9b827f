"""Line-of-sight string pulling on the clearance rasters: straight legs where the body fits.

Graph paths run through node centres; pulling them taut on the leaf-resolution rasters (every half cell
walkable, with clearance and headroom for the body, no step above the actor's, no closure touched) makes
them as short as the space allows. Sight lines are tested in few large batches (:mod:`app.routing.sight`):
the runs of all the route's layers advance together, and tightening moves every other vertex at once.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from app.profiles import ActorProfile
from app.routing.closures import Closure
from app.routing.sight import Sight

__all__ = ["Sight", "drop_collinear", "pull_string", "tighten"]

#: sliding passes that move pulled vertices onto the taut line
TIGHTEN_PASSES = 1
#: fractions of the move towards the chord tried per round; two rounds give sixteenths (1/16 of the move)
TIGHTEN_SPLIT = 4
#: candidates between the last visible and the first blocked gallop step tested in one batch
REFINE_BATCH = 8


def drop_collinear(xyz: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """Indices of the vertices to keep: a vertex on the straight line between its neighbours on one layer
    goes, since the line of sight past it is the same two legs. Graph paths on a leaf grid are mostly such
    runs, so string pulling then tests far fewer sight lines."""
    if len(xyz) < 3:
        return np.arange(len(xyz))
    d0, d1 = xyz[1:-1] - xyz[:-2], xyz[2:] - xyz[1:-1]
    cross = np.linalg.norm(np.cross(d0, d1), axis=1)
    scale = np.linalg.norm(d0, axis=1) * np.linalg.norm(d1, axis=1)
    straight = (cross <= 1e-9 * np.maximum(scale, 1e-12)) & (np.einsum("ij,ij->i", d0, d1) > 0)
    straight &= (layer[:-2] == layer[1:-1]) & (layer[1:-1] == layer[2:])
    return np.flatnonzero(np.concatenate([[True], ~straight, [True]]))


def _runs(layer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last index of each run of equal layers."""
    breaks = np.flatnonzero(np.diff(layer) != 0)
    return np.concatenate([[0], breaks + 1]), np.append(breaks, len(layer) - 1)


def pull_string(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    leg_clearance: np.ndarray,
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> tuple[np.ndarray, list[float]]:
    """Greedy line-of-sight shortcuts within each run of vertices on one layer.

    ``leg_clearance`` (k - 1,) bounds each leg between consecutive vertices (kept when no shortcut is seen).
    From each kept vertex the farthest visible vertex of its run is found by galloping (the run's end and
    2, 4, 8, ... ahead, one batch) and refining between the last visible and the first blocked step (one or
    two batches of up to ``REFINE_BATCH``). The runs of all layers advance together, so a route over several
    layers costs as many batches as its longest run needs, not their sum.
    Returns the indices of the vertices kept and the minimum clearance of every kept segment.
    """
    first, last = _runs(layer)
    at = first.copy()  # current kept vertex of each run
    reached: list[list[tuple[int, float]]] = [[] for _ in first]  # (kept index, clearance to it) per run
    active = np.flatnonzero(at < last)
    while len(active):
        # gallop: i + 2, i + 4, ... short of the run's end, then the end itself
        # (plain ints: a handful per run, cheaper than numpy calls on tiny arrays)
        gallops = []
        for r in active:
            i, end = int(at[r]), int(last[r])
            powers = range(1, max(1, (end - i).bit_length() - 1) + 1)  # 2 .. 2 ** floor(log2(end - i))
            ahead = [i + (1 << e) for e in powers if i + (1 << e) < end]
            gallops.append(ahead + [end] if end - i > 1 else [])
        between = []
        for r, ask, got in zip(
            active, gallops, _batch(sight, layer, xyz, at[active], gallops, profile, closures), strict=True
        ):
            i, got = int(at[r]), got.tolist()
            u = next((q for q, value in enumerate(got) if math.isnan(value)), None)  # first blocked step
            if u is None:  # the run's end is in sight (or next to i)
                reached[r].append((int(last[r]), got[-1] if got else float(leg_clearance[i])))
                between.append(np.zeros(0, np.int64))
                continue
            reached[r].append((ask[u - 1], got[u - 1]) if u else (i + 1, float(leg_clearance[i])))
            between.append(np.arange(reached[r][-1][0] + 1, ask[u]))
        _refine(sight, layer, xyz, at[active], [reached[r] for r in active], between, profile, closures)
        at[active] = [reached[r][-1][0] for r in active]
        active = active[at[active] < last[active]]
    keep, clearance = [0], []
    for run in range(len(first)):
        if run:  # the leg across a layer change is the graph's
            keep.append(int(first[run]))
            clearance.append(float(leg_clearance[first[run] - 1]))
        for index, clear in reached[run]:
            keep.append(index)
            clearance.append(clear)
    return np.asarray(keep), clearance


def _refine(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    sources: np.ndarray,
    reached: list[list[tuple[int, float]]],
    between: list[np.ndarray],
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> None:
    """Replace the last entry of each ``reached[q]`` by the farthest vertex of ``between[q]`` in sight of
    ``sources[q]`` (in place): all candidates when few, else ``REFINE_BATCH`` spread picks and then every
    candidate between the farthest visible pick and the next one."""
    for _ in range(2):
        asks = [c if len(c) <= REFINE_BATCH else c[np.linspace(0, len(c) - 1, REFINE_BATCH).astype(int)]
                for c in between]  # fmt: skip
        if not any(len(c) for c in asks):
            return
        narrower = []
        for q, (ask, got) in enumerate(
            zip(asks, _batch(sight, layer, xyz, sources, asks, profile, closures), strict=True)
        ):
            seen = np.flatnonzero(~np.isnan(got))
            if len(seen):
                reached[q][-1] = (int(ask[seen[-1]]), float(got[seen[-1]]))
            c, base = between[q], reached[q][-1][0]
            upper = ask[ask > base]
            coarse = len(c) > len(ask)
            narrower.append(c[(c > base) & (c < upper[0])] if coarse and len(upper) else c[:0])
        between = narrower


def _batch(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    sources: np.ndarray,
    targets: Sequence[Sequence[int]] | Sequence[np.ndarray],
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> list[np.ndarray]:
    """Sight lines from ``xyz[sources[q]]`` to each ``xyz[targets[q]]``, all in one call; per q (t_q,)."""
    counts = [len(t) for t in targets]
    if sum(counts) == 0:
        return [np.zeros(0) for _ in targets]
    src = np.repeat(np.asarray(sources, np.int64), counts)
    dst = np.concatenate([np.asarray(t, np.int64) for t in targets])
    seen = sight.sight_lines(layer[src], xyz[src], xyz[dst], profile, closures)
    ends = list(itertools.accumulate(counts))
    return [seen[stop - count : stop] for count, stop in zip(counts, ends, strict=True)]


def tighten(
    sight: Sight,
    layer: np.ndarray,
    xyz: np.ndarray,
    clearance: list[float],
    profile: ActorProfile,
    closures: tuple[Closure, ...],
) -> list[float]:
    """Slide inner vertices (in place) towards the chord of their neighbours while both sight lines hold.

    Pulled vertices sit on node centres, which near a corner may lie a cell or a large node away from
    the taut line; moving them puts them where the body just clears the corner. Odd and even vertices
    take turns (a vertex's neighbours stay put while it moves), so each turn is two batches over the
    whole route: quarters of the move up to the chord (which drops the vertex), then sixteenths past the
    farthest quarter that holds. The length through a vertex only shrinks as it nears the chord (it is
    convex along the move and least on the chord), so the farthest move that holds is the best one.
    """
    segment = np.asarray(clearance, np.float64)
    for _ in range(TIGHTEN_PASSES):
        for parity in (1, 0):
            k = np.arange(1, len(xyz) - 1)
            k = k[(k % 2 == parity) & (layer[k - 1] == layer[k]) & (layer[k] == layer[k + 1])]
            if len(k) == 0:
                continue
            a, v, b = xyz[k - 1], xyz[k].copy(), xyz[k + 1]
            chord = b[:, :2] - a[:, :2]
            t = np.einsum("ij,ij->i", v[:, :2] - a[:, :2], chord)
            t /= np.maximum(np.einsum("ij,ij->i", chord, chord), 1e-12)
            by = a[:, :2] + np.clip(t, 0.0, 1.0)[:, None] * chord - v[:, :2]
            ask, base = np.arange(len(k)), np.zeros(len(k))
            quarters = np.arange(1, TIGHTEN_SPLIT + 1) / TIGHTEN_SPLIT  # the last one is the chord
            for level, fractions in enumerate((quarters, np.arange(1, TIGHTEN_SPLIT) / TIGHTEN_SPLIT**2)):
                f = (base[ask, None] if level else 0.0) + fractions[None, :] * np.ones((len(ask), 1))
                q, m = np.repeat(ask, f.shape[1]), f.shape[1]
                at = sight.on_surface_many(layer[k[q]], v[q, :2] + f.reshape(-1, 1) * by[q], v[q, 2])
                seen = sight.sight_lines(
                    np.tile(layer[k[q]], 2), np.concatenate([a[q], at]), np.concatenate([at, b[q]]),
                    profile, closures,
                )  # fmt: skip
                into, out = seen[: len(q)].reshape(-1, m), seen[len(q) :].reshape(-1, m)
                ok = ~np.isnan(into) & ~np.isnan(out)
                pick = m - 1 - np.argmax(ok[:, ::-1], axis=1)  # farthest fraction that holds
                good = ok[np.arange(len(ask)), pick]
                row = np.arange(len(ask)) * m + pick
                moved, r = k[ask[good]], row[good]
                xyz[moved] = at[r]
                segment[moved - 1], segment[moved] = seen[r], seen[len(q) + r]
                base[ask[good]] = f[good, pick[good]]
                if level == 0:  # on the chord: nothing left to refine
                    ask = ask[~(good & (pick == m - 1))]
                if len(ask) == 0:
                    break
    return segment.tolist()
