"""Ray casting on a :class:`~app.sim.scene.Scene` with Intel Embree (through trimesh and embreex).

One :class:`RayCaster` per scene builds the acceleration structure once; first hits come back as distance
and face index, vertical multi-hit columns as sorted hit lists (the multi-level heightfield the reference
planner stands on).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.sim.scene import Scene


@dataclass(frozen=True)
class Hits:
    """First hits of n rays: ``distance_m`` (n,) float64 (inf on a miss) and ``face`` (n,) int64 (-1)."""

    distance_m: np.ndarray
    face: np.ndarray


class RayCaster:
    """Embree intersector over the scene's triangles (trimesh's ``ray_pyembree`` backend)."""

    def __init__(self, scene: Scene) -> None:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        self.scene = scene
        # process=False keeps face order (and so the per-face truth) exactly as in the scene
        self.mesh = trimesh.Trimesh(scene.vertices, scene.faces, process=False, validate=False)
        self._intersector = RayMeshIntersector(self.mesh, scale_to_box=False)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray,
                   max_range_m: float | np.ndarray = np.inf) -> Hits:
        """First triangle each ray meets.

        Parameters
        ----------
        origins, directions : (n, 3) float64
            Ray starts and unit directions.
        max_range_m : float or (n,) float64
            Hits farther than this (per ray, or one for all) count as misses.

        Returns
        -------
        Hits
        """
        origins = np.ascontiguousarray(origins, np.float64)
        directions = np.ascontiguousarray(directions, np.float64)
        n = len(origins)
        distance = np.full(n, np.inf)
        face = np.full(n, -1, np.int64)
        if n == 0 or len(self.scene.faces) == 0:
            return Hits(distance, face)
        tri, ray, loc = self._intersector.intersects_id(origins, directions, multiple_hits=False,
                                                        return_locations=True)
        d = np.einsum("ij,ij->i", loc - origins[ray], directions[ray])
        keep = d <= np.broadcast_to(np.asarray(max_range_m, np.float64), (n,))[ray]
        distance[ray[keep]] = d[keep]
        face[ray[keep]] = tri[keep]
        return Hits(distance, face)

    def all_hits(self, origins: np.ndarray,
                 directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every triangle each ray crosses: (ray index, face index, distance), sorted by ray then distance."""
        origins = np.ascontiguousarray(origins, np.float64)
        directions = np.ascontiguousarray(directions, np.float64)
        if len(origins) == 0 or len(self.scene.faces) == 0:
            empty = np.zeros(0, np.int64)
            return empty, empty, np.zeros(0)
        tri, ray, loc = self._intersector.intersects_id(origins, directions, multiple_hits=True,
                                                        return_locations=True)
        d = np.einsum("ij,ij->i", loc - origins[ray], directions[ray])
        order = np.lexsort((d, ray))
        return ray[order].astype(np.int64), tri[order].astype(np.int64), d[order]
