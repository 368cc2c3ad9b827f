"""Georeference a building from control points; its exits (GeoJSON) and its IndoorGML 1.0 document."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Query, Response
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field

from app import georef
from app.api.deps import DbUrl, Organisation, OwnedBuilding
from app.api.errors import error_responses
from app.api.validation import Coordinate
from app.db import api_repository, georef_repository
from app.db.graph_repository import load_graph
from app.errors import InvalidConfig
from app.frame import LocalFrame
from app.graph.types import NODE_FLOOR, NavGraph
from app.outputs.exits import exits_feature_collection, find_exits
from app.outputs.indoorgml import indoorgml_chunks
from app.public_ids import RowRef

router = APIRouter(tags=["georeference"])

#: body band above each floor whose occupied leaves may block a door (see app.outputs.exits)
EXIT_BAND_M = (0.3, 1.8)
#: margin around a floor layer's raster in which its walls are looked up [m]
EXIT_MARGIN_M = 3.0

CrsQuery = Annotated[
    str | None,
    Query(
        max_length=30,
        description="Output CRS, e.g. EPSG:4326 (longitude, latitude) or a projected CRS in metres; needs a "
        "georeference. Default: input coordinates.",
    ),
]


class ControlPoint(BaseModel):
    model_config = ConfigDict(extra="forbid")

    input: list[Coordinate] = Field(
        min_length=3, max_length=3, description="x, y, z in the building's input CRS"
    )
    world: list[Coordinate] = Field(min_length=3, max_length=3, description="X, Y, Z in the world CRS (epsg)")


class GeoreferenceRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    epsg: int = Field(
        ge=1, le=999_999_999, description="EPSG code of the projected world CRS (metres), e.g. 28992"
    )
    control_points: list[ControlPoint] = Field(min_length=1, max_length=1000)


@router.post(
    "/v1/buildings/{building_id}/georeference",
    summary="Fit and store a similarity transform from >= 3 control points",
    responses=error_responses(401, 404, 422),
)
def post_georeference(
    building: OwnedBuilding, body: GeoreferenceRequest, url: DbUrl, org: Organisation
) -> dict[str, Any]:
    record = georef.georeference([p.model_dump() for p in body.control_points], body.epsg)
    georef_repository.set_georeference(url, org, building.id, record)
    return record


def _required_georeference(url: str, org: str, building: RowRef) -> dict[str, Any]:
    """The building's georeference record; InvalidConfig when it has none (a ``crs`` needs one)."""
    record = georef_repository.get_georeference(url, org, building.id)
    if record is None:
        raise InvalidConfig(
            f"building {building.public_id} is not georeferenced; POST its control points first"
        )
    return record


def _output(url: str, org: str, building: RowRef, crs: str | None) -> tuple[Any, int | None]:
    """Local frame -> output coordinates, and the output EPSG code (None: the input coordinates)."""
    frame: LocalFrame = api_repository.building_frame(url, org, building.id)
    if crs is None:
        return frame.to_input, None
    record = _required_georeference(url, org, building)
    epsg = georef.parse_crs(crs)
    georef.output_crs(epsg)  # refused before any work
    return (lambda xyz: georef.to_crs(frame.to_input(xyz), record, epsg)), epsg


def in_crs(obj: Any, url: str, org: str, building: RowRef, crs: str | None) -> Any:
    """GeoJSON ``obj`` (input coordinates) mapped to ``crs``; ``obj`` itself when ``crs`` is None.

    Raises
    ------
    InvalidConfig
        ``crs`` asked for a building that has no georeference, or an unknown EPSG code.
    """
    if crs is None:
        return obj
    return georef.transform_geojson(obj, _required_georeference(url, org, building), georef.parse_crs(crs))


def building_exits(url: str, building_id: int, graph: NavGraph) -> Any:
    """The exits of a stored building: its graph plus the occupied leaves around each floor's band."""
    boxes = []
    for raster in graph.clearance_rasters:
        walkable = raster.clearance_m > 0
        if raster.kind != NODE_FLOOR or not walkable.any():
            continue
        floor_z = float(np.nanmedian(raster.surface_z_m[walkable]))
        lo = raster.origin_xy_m - EXIT_MARGIN_M
        hi = raster.origin_xy_m + np.array(raster.shape) * raster.cell_m + EXIT_MARGIN_M
        boxes.append(([*lo, floor_z + EXIT_BAND_M[0]], [*hi, floor_z + EXIT_BAND_M[1]]))
    blockers = georef_repository.occupied_leaf_centres(url, building_id, boxes)
    return find_exits(graph, blockers, band_m=EXIT_BAND_M)


@router.get(
    "/v1/buildings/{building_id}/exits",
    summary="Exits (floor nodes at exterior door openings) as GeoJSON Points",
    responses=error_responses(401, 404, 422),
)
def get_exits(building: OwnedBuilding, url: DbUrl, org: Organisation, crs: CrsQuery = None) -> dict[str, Any]:
    to_output, epsg = _output(url, org, building, crs)
    graph = load_graph(url, building.id)
    exits = building_exits(url, building.id, graph)
    return exits_feature_collection(exits, to_output(exits.xyz_m), crs=f"EPSG:{epsg}" if epsg else "input")


@router.get(
    "/v1/buildings/{building_id}/indoorgml",
    summary="IndoorGML 1.0 core document: walkable cells, states and transitions, one layer per storey "
    "(streamed, bounded memory)",
    response_class=Response,
    responses={200: {"content": {"application/xml": {}}}, **error_responses(401, 404, 422)},
)
def get_indoorgml(building: OwnedBuilding, url: DbUrl, org: Organisation, crs: CrsQuery = None) -> Response:
    to_output, epsg = _output(url, org, building, crs)
    srs = f"urn:ogc:def:crs:EPSG::{epsg}" if epsg else "urn:octonav:crs:input"
    name = str(api_repository.get_building(url, org, building.id)["name"])
    graph = load_graph(url, building.id)  # any error is raised here, before the response starts
    chunks = indoorgml_chunks(graph, to_output, srs_name=srs, name=name)
    return StreamingResponse(chunks, media_type="application/xml")
