"""Reference path-finder on the true geometry of a synthetic building (for acceptance tests and benchmarks).

The generator's boxes are rasterised on a fine grid (2.5 cm) per walking layer: one per storey floor (slab
tops) and one per stair flight (tops of its steps and landing). The body is a vertical cylinder of radius
``width / 2`` standing on the surface. A cell is free when it has a surface under its centre and no box that
blocks the body lies within the radius horizontally. A box blocks a body standing at height ``z`` when

* it is a wall, pillar, obstacle or ceiling panel overlapping the body's height range
  ``(z + max_step, z + height)`` (anything lower can be stepped over), or
* it is a walking surface (slab, step, landing) whose underside hangs inside that range (a ceiling, the
  flight above); a surface rising beside the body is not in the way, only not reachable by a large step.

Moves go to the 8 neighbours (and between layers, to the cells that meet) when the surfaces differ by at most
``max_step``; costs are 3D distances. Shortest paths come from ``scipy.sparse.csgraph.dijkstra`` and are then
pulled taut by line of sight on the free cells, so the reference length is close to the true geodesic
instead of the octile grid length.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from app.profiles import ActorProfile
from app.synth import BuildingModel
from app.synth.geometry import LANDING, PLENUM, SLAB, STEP

SURFACE_KINDS = (SLAB, STEP, LANDING)
FLOOR_Z_TOLERANCE_M = 0.10  # a route vertex on a floor may be this far off the slab top (scan noise, leaf)
STAIR_Z_TOLERANCE_M = 0.25  # straight route segments over a flight cut the tread corners by up to a riser
HORIZONTAL_TOLERANCE_M = 0.05  # a leaf-size node at a riser or slab edge may overhang the true edge


def blocking(
    boxes_lo: np.ndarray, boxes_hi: np.ndarray, kind: np.ndarray, surface_z_m: float, profile: ActorProfile
) -> np.ndarray:
    """(k,) bool: which boxes block a body standing at ``surface_z_m`` (rule in the module docstring)."""
    low, high = surface_z_m + profile.max_step_m, surface_z_m + profile.height_m
    overlap = (boxes_lo[:, 2] < high) & (boxes_hi[:, 2] > low)
    is_surface = np.isin(kind, SURFACE_KINDS)
    return (kind != PLENUM) & overlap & (~is_surface | (boxes_lo[:, 2] > low))


@dataclass(frozen=True)
class Layer:
    storey: int
    flight: int  # -1 for a storey floor
    surface_z: np.ndarray  # (nx, ny) float64, NaN without a surface under the cell centre
    distance_m: np.ndarray  # (nx, ny) float64 horizontal distance to the nearest blocking box


class ReferenceGrid:
    """True walkable layers of ``model`` for one actor body (height, max step); radius chosen per query."""

    def __init__(self, model: BuildingModel, profile: ActorProfile, cell_m: float = 0.025) -> None:
        self.model, self.profile, self.cell_m = model, profile, cell_m
        x1, y1 = model.plan.footprint[2:]
        self.origin = np.array([-0.1, -0.1])
        self.shape = (int(np.ceil((x1 + 0.2) / cell_m)), int(np.ceil((y1 + 0.2) / cell_m)))
        centres = [self.origin[a] + (np.arange(self.shape[a]) + 0.5) * cell_m for a in (0, 1)]
        self._cx, self._cy = centres
        boxes = model.boxes
        self.layers: list[Layer] = []
        for storey, floor_z in enumerate(model.floor_z):
            support = self._cover((boxes.kind == SLAB) & (np.abs(boxes.hi[:, 2] - floor_z) < 0.01))
            stair_over = (
                np.isin(boxes.kind, (STEP, LANDING))
                & (boxes.hi[:, 2] > floor_z + 0.01)
                & (boxes.lo[:, 2] < floor_z + profile.height_m)
            )
            surface = np.where(support & ~self._cover(stair_over), float(floor_z), np.nan)
            self.layers.append(Layer(storey, -1, surface, self._distance(surface)))
        if profile.stairs_allowed:
            for flight in model.flights:
                mine = np.flatnonzero(np.isin(boxes.kind, (STEP, LANDING)) & (boxes.flight == flight.id))
                surface = np.full(self.shape, -np.inf)
                for b in mine:  # few dozen steps; max keeps the top where boxes touch
                    sx, sy = self._slices(boxes.lo[b], boxes.hi[b])
                    surface[sx, sy] = np.maximum(surface[sx, sy], boxes.hi[b, 2])
                surface[~np.isfinite(surface)] = np.nan
                self.layers.append(Layer(flight.storey, flight.id, surface, self._distance(surface)))

    # -- rasterisation -------------------------------------------------------------------------------------
    def _slices(self, lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice]:
        """Cells whose centres lie inside the box footprint."""
        i0 = np.ceil((lo[:2] - self.origin) / self.cell_m - 0.5).astype(int)
        i1 = np.floor((hi[:2] - self.origin) / self.cell_m - 0.5).astype(int) + 1
        return slice(max(i0[0], 0), max(i1[0], 0)), slice(max(i0[1], 0), max(i1[1], 0))

    def _cover(self, which: np.ndarray) -> np.ndarray:
        mask = np.zeros(self.shape, bool)
        for b in np.flatnonzero(which):
            mask[self._slices(self.model.boxes.lo[b], self.model.boxes.hi[b])] = True
        return mask

    def _distance(self, surface: np.ndarray) -> np.ndarray:
        """Distance from each cell centre to the nearest box blocking a body on that cell's surface."""
        distance = np.full(self.shape, np.inf)
        boxes = self.model.boxes
        for level in np.unique(np.round(surface[np.isfinite(surface)], 4)):
            cells = np.abs(surface - level) < 5e-4
            obstacle = self._cover(blocking(boxes.lo, boxes.hi, boxes.kind, float(level), self.profile))
            if obstacle.any():
                # centre-to-centre distance less half a cell approximates the distance to the box face
                d = ndimage.distance_transform_edt(~obstacle) * self.cell_m - self.cell_m / 2
                distance[cells] = np.maximum(d[cells], 0.0)
        return distance

    # -- graph -----------------------------------------------------------------------------------------------
    @functools.lru_cache(maxsize=4)  # noqa: B019 - a grid lives for one test module
    def graph(self, radius_m: float) -> tuple[np.ndarray, object, np.ndarray]:
        """(layers, nx, ny) node index (-1 not free), the CSR move graph and component labels per node."""
        surface = np.stack([layer.surface_z for layer in self.layers])
        free = np.isfinite(surface) & (np.stack([layer.distance_m for layer in self.layers]) >= radius_m)
        index = np.full(free.shape, -1, np.int64)
        index[free] = np.arange(int(free.sum()))
        # 16 neighbours (knight moves too): the grid metric is then within 3 % of Euclidean, so the
        # shortest grid path rounds obstacles on the same side as the true geodesic
        moves = ((1, 0), (0, 1), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1))
        links = [(a, a, off) for a in range(len(self.layers)) for off in moves]
        for a, la in enumerate(self.layers):
            for b, lb in enumerate(self.layers):
                if la.flight < 0 <= lb.flight and la.storey in (lb.storey, lb.storey + 1):
                    links += [(a, b, (dx, dy)) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
        src, dst, cost = [], [], []
        nx_, ny_ = self.shape
        for a, b, (dx, dy) in links:
            sa = (slice(max(0, -dx), nx_ - max(0, dx)), slice(max(0, -dy), ny_ - max(0, dy)))
            sb = (slice(max(0, dx), nx_ - max(0, -dx)), slice(max(0, dy), ny_ - max(0, -dy)))
            u, v = index[a][sa], index[b][sb]
            dz = surface[a][sa] - surface[b][sb]
            ok = (u >= 0) & (v >= 0) & (np.abs(dz) <= self.profile.max_step_m + 1e-6)
            if abs(dx) + abs(dy) == 3:  # a knight move passes the two cells beside its middle
                for ex, ey in (
                    (dx // 2 if abs(dx) == 2 else 0, dy // 2 if abs(dy) == 2 else 0),
                    (dx - dx // 2 if abs(dx) == 2 else dx, dy - dy // 2 if abs(dy) == 2 else dy),
                ):
                    ok &= np.roll(index[a], (-ex, -ey), axis=(0, 1))[sa] >= 0
            src.append(u[ok])
            dst.append(v[ok])
            cost.append(np.sqrt((dx * self.cell_m) ** 2 + (dy * self.cell_m) ** 2 + dz[ok] ** 2) + 1e-9)
        n = int(free.sum())
        csr = coo_matrix(
            (np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)
        ).tocsr()
        _, labels = connected_components(csr, directed=False)
        return index, csr, labels

    def locate(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Layer (-1 none), ix, iy of the true surface under each point (n, 3), nearest in height."""
        cells = np.floor((xyz[:, :2] - self.origin) / self.cell_m).astype(int)
        inside = np.all((cells >= 0) & (cells < np.array(self.shape)), axis=1)
        ix, iy = np.clip(cells[:, 0], 0, self.shape[0] - 1), np.clip(cells[:, 1], 0, self.shape[1] - 1)
        best, best_dz = np.full(len(xyz), -1), np.full(len(xyz), np.inf)
        for k, layer in enumerate(self.layers):
            dz = np.abs(layer.surface_z[ix, iy] - xyz[:, 2])
            tolerance = FLOOR_Z_TOLERANCE_M if layer.flight < 0 else STAIR_Z_TOLERANCE_M
            better = inside & (dz <= tolerance) & (dz < best_dz)
            best[better], best_dz[better] = k, dz[better]
        return best, ix, iy

    def node_of(self, xyz: np.ndarray, radius_m: float) -> np.ndarray:
        index = self.graph(radius_m)[0]
        layer, ix, iy = self.locate(xyz)
        return np.where(layer >= 0, index[np.maximum(layer, 0), ix, iy], -1)

    def connected(self, a: np.ndarray, b: np.ndarray, radius_m: float) -> np.ndarray:
        """(n,) bool: point pairs on free cells that are connected for a body of ``radius_m``."""
        labels = self.graph(radius_m)[2]
        na, nb = self.node_of(a, radius_m), self.node_of(b, radius_m)
        return (na >= 0) & (nb >= 0) & (labels[na] == labels[nb])

    def shortest(self, source: np.ndarray, targets: np.ndarray, radius_m: float) -> list[np.ndarray | None]:
        """Taut reference path (k, 3) from ``source`` (3,) to each target (t, 3); None when not connected."""
        index, csr, _ = self.graph(radius_m)
        s = int(self.node_of(source[None], radius_m)[0])
        if s < 0:
            raise ValueError(f"source {source} is not on a free reference cell")
        _, predecessors = dijkstra(csr, directed=False, indices=s, return_predecessors=True)
        layer_of, ix_of, iy_of = np.nonzero(index >= 0)  # node order equals C order of the free mask
        paths: list[np.ndarray | None] = []
        for t in self.node_of(targets, radius_m):
            if t < 0 or (t != s and predecessors[t] < 0):
                paths.append(None)
                continue
            chain = [int(t)]
            while chain[-1] != s:
                chain.append(int(predecessors[chain[-1]]))
            nodes = np.array(chain[::-1])
            layers, ix, iy = layer_of[nodes], ix_of[nodes], iy_of[nodes]
            z = np.array([self.layers[k].surface_z[i, j] for k, i, j in zip(layers, ix, iy, strict=True)])
            xyz = np.column_stack([self._cx[ix], self._cy[iy], z])
            paths.append(self._pull(xyz, layers, radius_m))
        return paths

    def _pull(self, xyz: np.ndarray, layers: np.ndarray, radius_m: float) -> np.ndarray:
        """Greedy line-of-sight string pulling within runs of one layer."""
        keep, i = [0], 0
        while i < len(xyz) - 1:
            j = i + 1
            while (
                j + 1 < len(xyz)
                and layers[j + 1] == layers[i]
                and self._visible(int(layers[i]), xyz[i], xyz[j + 1], radius_m)
            ):
                j += 1
            keep.append(j)
            i = j
        return xyz[keep]

    def _visible(self, k: int, a: np.ndarray, b: np.ndarray, radius_m: float) -> bool:
        layer = self.layers[k]
        n = max(2, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / (self.cell_m / 2))) + 1)
        xy = a[:2] + np.linspace(0, 1, n)[:, None] * (b[:2] - a[:2])
        c = np.floor((xy - self.origin) / self.cell_m).astype(int)
        z = layer.surface_z[c[:, 0], c[:, 1]]
        return bool(
            np.all(layer.distance_m[c[:, 0], c[:, 1]] >= radius_m)
            and np.all(np.isfinite(z))
            and np.all(np.abs(np.diff(z)) <= self.profile.max_step_m + 1e-6)
        )

    # -- checks of a route -------------------------------------------------------------------------------
    def route_check(self, xyz: np.ndarray, spacing_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """Sample a route (k, 3, model local) every ``spacing_m``; per sample the exact horizontal distance
        to the nearest box blocking the body on the true surface there, and whether such a surface exists
        (within ``HORIZONTAL_TOLERANCE_M`` of the sample)."""
        samples = densify(xyz, spacing_m)
        layer, ix, iy = self.locate(samples)
        for dx in (-HORIZONTAL_TOLERANCE_M, 0.0, HORIZONTAL_TOLERANCE_M):
            for dy in (-HORIZONTAL_TOLERANCE_M, 0.0, HORIZONTAL_TOLERANCE_M):
                missing = np.flatnonzero(layer < 0)
                moved = self.locate(samples[missing] + np.array([dx, dy, 0.0]))
                layer[missing], ix[missing], iy[missing] = moved
        on_surface = layer >= 0
        distance = np.full(len(samples), np.nan)
        boxes = self.model.boxes
        for k in np.unique(layer[on_surface]):
            level_of = np.round(self.layers[k].surface_z[ix, iy], 4)
            for level in np.unique(level_of[layer == k]):
                pick = (layer == k) & (level_of == level)
                block = blocking(boxes.lo, boxes.hi, boxes.kind, float(level), self.profile)
                lo, hi = boxes.lo[block, :2], boxes.hi[block, :2]
                gap = np.maximum(
                    np.maximum(lo[None] - samples[pick, None, :2], samples[pick, None, :2] - hi[None]), 0
                )
                distance[pick] = np.linalg.norm(gap, axis=2).min(axis=1) if len(lo) else np.inf
        return distance, on_surface

    def free_points(
        self,
        rng: np.random.Generator,
        n: int,
        radius_m: float,
        storey: int,
        rect: tuple[float, float, float, float] | None = None,
    ) -> np.ndarray:
        """``n`` random points (n, 3) on free cells of the floor of ``storey``, optionally inside ``rect``."""
        index = self.graph(radius_m)[0]
        floor = next(k for k, layer in enumerate(self.layers) if layer.flight < 0 and layer.storey == storey)
        ok = index[floor] >= 0
        if rect is not None:
            ok &= (self._cx[:, None] > rect[0]) & (self._cx[:, None] < rect[2])
            ok &= (self._cy[None, :] > rect[1]) & (self._cy[None, :] < rect[3])
        ix, iy = np.nonzero(ok)
        pick = rng.choice(len(ix), size=n, replace=len(ix) < n)
        return np.column_stack(
            [self._cx[ix[pick]], self._cy[iy[pick]], self.layers[floor].surface_z[ix[pick], iy[pick]]]
        )


def densify(xyz: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points along a polyline (k, 3) at most ``spacing_m`` apart, vertices included."""
    pieces = [
        np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / spacing_m)) + 1))
        for a, b in zip(xyz[:-1], xyz[1:], strict=True)
    ]
    return np.concatenate(pieces) if pieces else xyz.copy()


def path_length_m(xyz: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
