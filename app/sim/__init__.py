"""Simulated scans of buildings octonav did not design: labelled meshes, a walking scanner, IFC import.

Everything here is for measuring octonav, never used by the pipeline. A :class:`~app.sim.scene.Scene` is a
labelled triangle mesh in world metres (z up) with its truth tables (storeys, flights, doors); it comes
from the random plan generator (:mod:`app.sim.plans`) or from an IFC model (:mod:`app.sim.ifc`). The
scanner (:mod:`app.sim.scanner`) walks through it and casts rays, so occlusion, range-dependent density and
sensor effects are those of a real hand-held scan. The heavy dependencies (trimesh, embreex, ifcopenshell,
shapely, mapbox-earcut) come with the ``[sim]`` extra.
"""
