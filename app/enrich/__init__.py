"""Semantic enrichment of the octree: normals, storeys, walls, stairs, obstacles."""
