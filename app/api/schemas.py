"""Response and request models of the REST API (they make the OpenAPI schema; field docstrings describe).

Coordinates in every response are the building's input coordinates (the CRS of the uploaded file).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.api.validation import Coordinate, SafeText
from app.public_ids import BUILDING_ID_PATTERN, JOB_ID_PATTERN
from app.routing.closures import CLOSURE_BUDGET

Point3 = Annotated[list[Coordinate], Field(min_length=3, max_length=3)]
Point2 = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
BuildingId = Annotated[
    str, Field(pattern=BUILDING_ID_PATTERN, examples=["bld_3f2b9c0e6d1a4b7e8c5d2f1a0b9e8d7c"])
]
"""Public id of a building: random, not a count (see :mod:`app.public_ids`)."""
JobId = Annotated[str, Field(pattern=JOB_ID_PATTERN, examples=["job_0c4e1f7a9b2d4c6e8a1f3b5d7e9c2a4b"])]
"""Public id of a job."""


class ApiModel(BaseModel):
    model_config = ConfigDict(use_attribute_docstrings=True)


class Health(ApiModel):
    status: Literal["ok"]


class Ready(ApiModel):
    status: Literal["ready"]
    revision: str
    """Migration revision of the database (equals the head revision)."""


class JobRef(ApiModel):
    id: JobId
    state: Literal["queued", "running", "succeeded", "failed"]


class JobAccepted(ApiModel):
    job_id: JobId
    state: Literal["queued"] = "queued"
    status_url: str
    """Where to poll the job (``GET /v1/jobs/{id}``)."""


class Job(ApiModel):
    id: JobId
    state: Literal["queued", "running", "succeeded", "failed"]
    stage: str | None
    """Pipeline stage being run (or the last one run)."""
    progress_pct: float
    error_code: str | None
    error_message: str | None
    building_id: BuildingId | None
    """Set once the building exists (after a successful run, or for a re-processing job)."""
    attempts: int
    name: str
    filename: str | None
    """File name the client sent, verbatim; metadata only."""
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class BuildingListItem(ApiModel):
    id: BuildingId
    name: str
    status: str
    point_count: int
    source_sha256: str
    created_at: datetime
    updated_at: datetime
    latest_job: JobRef | None


class BuildingPage(ApiModel):
    buildings: list[BuildingListItem]
    next_cursor: str | None
    """Pass as ``cursor`` for the next page; null on the last page."""


class Storey(ApiModel):
    number: int
    floor_z: float
    ceiling_z: float | None = None
    landing: bool = False
    area_m2: float | None = None


class Stair(ApiModel):
    model_config = ConfigDict(extra="allow", use_attribute_docstrings=True)

    id: int
    footprint: list[Point2]
    """Closed ring of the flight's footprint (x, y)."""
    bottom_z: float
    top_z: float
    bottom_storey: int | None = None
    top_storey: int | None = None
    riser_m: float | None = None
    tread_m: float | None = None
    width_m: float | None = None


class Counts(ApiModel):
    points: int
    full_leaves: int | None
    empty_leaves: int | None
    storeys: int
    stairs: int
    graph_nodes: int
    graph_edges: int


class Frame(ApiModel):
    origin: Point3
    """Input coordinates of the local frame's origin (the cloud minimum)."""
    rotation_deg: float
    """Rotation about z from input to the axis-aligned local frame."""
    leaf_size_m: float
    depth: int
    srid: int | None


class Building(ApiModel):
    id: BuildingId
    name: str
    status: str
    source_sha256: str
    created_at: datetime
    updated_at: datetime
    counts: Counts
    frame: Frame
    storeys: list[Storey]
    stairs: list[Stair]
    timings_s: dict[str, float]
    """Seconds per pipeline stage of the last run."""
    latest_job: JobRef | None
    georeference: dict[str, Any] | None


class PointGeometry(ApiModel):
    type: Literal["Point"]
    coordinates: Point3


class LineGeometry(ApiModel):
    type: Literal["LineString"]
    coordinates: list[Point3]


class PolygonGeometry(ApiModel):
    type: Literal["Polygon"]
    coordinates: list[list[Point3]]


class Feature(ApiModel):
    type: Literal["Feature"]
    geometry: PointGeometry | LineGeometry | PolygonGeometry | None
    properties: dict[str, Any]


class LeafCollection(ApiModel):
    """Leaves as footprint polygons at their bottom height; properties: level, code, class, class_name,
    storey, point_count, z_min, z_max, normal."""

    type: Literal["FeatureCollection"]
    features: list[Feature]
    next_cursor: str | None
    """Pass as ``cursor`` for the next page; null on the last page."""


class GraphCollection(ApiModel):
    """Graph nodes (Point, ``properties.element = "node"``) and edges (LineString, ``"edge"``)."""

    type: Literal["FeatureCollection"]
    features: list[Feature]


class RouteFeature(ApiModel):
    """A route: LineString with Z on the walking surface; properties length_m, storeys, uses_stairs,
    min_clearance_m, walking_time_s, steps, target_index, profile, reachable."""

    type: Literal["Feature"]
    geometry: LineGeometry
    properties: dict[str, Any]


class CustomProfile(ApiModel):
    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True, allow_inf_nan=False)

    base: Literal["person", "firefighter", "wheelchair"] | None = None
    """Built-in profile supplying the fields not given."""
    name: SafeText = Field("custom", min_length=1, max_length=100)
    width_m: float | None = None
    height_m: float | None = None
    max_step_m: float | None = None
    stairs_allowed: bool | None = None
    walking_speed_mps: float | None = None
    stair_speed_mps: float | None = None


class BoxClosureIn(ApiModel):
    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True, allow_inf_nan=False)

    box: Annotated[list[float], Field(min_length=6, max_length=6)]
    """x0, y0, z0, x1, y1, z1 in input coordinates; any finite numbers (the box is clipped to the
    building)."""


class PolygonClosureIn(ApiModel):
    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True, allow_inf_nan=False)

    polygon: Annotated[list[Point2], Field(min_length=3, max_length=CLOSURE_BUDGET.max_polygon_vertices)]
    z_min: Coordinate
    z_max: Coordinate


class RouteRequest(ApiModel):
    """A route query with a custom profile, closed areas and several targets (the nearest is taken)."""

    model_config = ConfigDict(
        extra="forbid", populate_by_name=True, use_attribute_docstrings=True, allow_inf_nan=False
    )

    start: Point3 = Field(alias="from")
    to: Point3 | Annotated[list[Point3], Field(min_length=1, max_length=100)]
    """One target (x, y, z) or a list of them."""
    profile: Literal["person", "firefighter", "wheelchair"] | CustomProfile = "person"
    closures: Annotated[
        list[BoxClosureIn | PolygonClosureIn], Field(max_length=CLOSURE_BUDGET.max_closures)
    ] = []
    """Closed boxes and polygon prisms; boxes are clipped to the building, polygon vertices must lie within
    ``reach_m`` of it, and all polygons together may have at most ``max_total_vertices`` vertices."""
