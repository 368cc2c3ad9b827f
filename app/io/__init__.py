"""LAS/LAZ input and output: validated reading, the scanner trajectory and the labelled point cloud."""

from app.io.header import LasHeaderInfo, validate_header
from app.io.labelled import write_labelled
from app.io.las import PointCloud, PointCloudReader, open_point_cloud, read_point_cloud
from app.io.trajectory import find_trajectory, read_trajectory

__all__ = [
    "LasHeaderInfo",
    "PointCloud",
    "PointCloudReader",
    "find_trajectory",
    "open_point_cloud",
    "read_point_cloud",
    "read_trajectory",
    "validate_header",
    "write_labelled",
]
