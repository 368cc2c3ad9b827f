"""octonav: indoor point cloud to semantically enriched octree and multi-storey navigation graph."""

__version__ = "0.1.0"
