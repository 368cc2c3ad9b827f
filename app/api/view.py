"""The browser viewer of a stored building, its diagnostic plots and the plotly.js bundle it draws with."""

from __future__ import annotations

import functools
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, HTMLResponse
from pydantic import BaseModel

from app import storage
from app.api import tokens
from app.api.deps import KeySha256, OwnedBuilding
from app.api.errors import error_responses
from app.errors import NotFound
from app.public_ids import RowRef
from app.viewer.page import PLOTS_DIR, RouteService, plot_links, plotly_bundle, render_html, view_payload

router = APIRouter(tags=["viewer"])

PLOTLY_PATH = "/v1/viewer/plotly.min.js"
#: names ``octonav plot`` writes; nothing else in the building folder is served
PLOT_NAME = r"^[a-z0-9_]+\.png$"
#: payloads kept per process (a large building's page data is a few megabytes)
CACHED_PAYLOADS = 4


@functools.lru_cache(maxsize=CACHED_PAYLOADS)
def _cached_payload(out_dir: str, _summary_mtime_ns: int) -> dict[str, Any]:
    return view_payload(Path(out_dir))


def _building_dir(building: RowRef) -> Path:
    """The output folder of a building, or NotFound."""
    out_dir = storage.building_dir(building.id)
    if not (out_dir / "summary.json").is_file():
        raise NotFound(
            f"building {building.public_id} has no processing outputs yet; wait for its job to finish"
        )
    return out_dir


@router.get(
    "/v1/buildings/{building_id}/view",
    response_class=HTMLResponse,
    responses=error_responses(401, 404),
    summary="3D viewer page: labelled cells, storeys, graph and routes (open it in a browser)",
)
def get_view(building: OwnedBuilding, key_hash: KeySha256, request: Request) -> HTMLResponse:
    out_dir = _building_dir(building)
    building_id = building.public_id
    payload = dict(_cached_payload(str(out_dir), (out_dir / "summary.json").stat().st_mtime_ns))
    # the page calls the route endpoint and links the plots with a short-lived token, never the key
    settings = request.app.state.settings
    token, _ = tokens.issue(request.app.state.token_secret, key_hash, building_id, settings.view_token_ttl_s)
    suffix = f"?token={quote(token)}"
    payload["title"] = f"building {building_id}"
    payload["plots"] = [
        {"name": link["name"], "href": link["href"] + suffix}
        for link in plot_links(out_dir, None, href_prefix=f"/v1/buildings/{building_id}/plots/")
    ]
    service = RouteService(
        route_url=f"/v1/buildings/{building_id}/route", token=token, plotly_url=PLOTLY_PATH
    )
    return HTMLResponse(render_html(payload, service))


class ViewToken(BaseModel):
    token: str
    """Signed token for ``?token=`` on this building's viewer, route and plots."""
    expires_at: datetime
    """When the token stops working."""
    view_url: str
    """The viewer page with the token, to open in a browser or share for its lifetime."""


@router.post(
    "/v1/buildings/{building_id}/view-token",
    response_model=ViewToken,
    responses=error_responses(401, 404),
    summary="A short-lived token for the viewer page, so links never carry the API key",
)
def post_view_token(building: OwnedBuilding, key_hash: KeySha256, request: Request) -> ViewToken:
    building_id = building.public_id
    settings = request.app.state.settings
    token, expires = tokens.issue(
        request.app.state.token_secret, key_hash, building_id, settings.view_token_ttl_s
    )
    return ViewToken(
        token=token,
        expires_at=datetime.fromtimestamp(expires, tz=UTC),
        view_url=f"/v1/buildings/{building_id}/view?token={quote(token)}",
    )


@router.get(
    "/v1/buildings/{building_id}/plots/{name}",
    response_class=FileResponse,
    responses=error_responses(401, 404),
    summary="One diagnostic PNG written by `octonav plot`",
)
def get_plot(
    building: OwnedBuilding, name: Annotated[str, PathParam(pattern=PLOT_NAME, max_length=80)]
) -> FileResponse:
    path = _building_dir(building) / PLOTS_DIR / name
    if not re.match(PLOT_NAME, name) or not path.is_file():
        raise NotFound(
            f"building {building.public_id} has no plot {name!r}; run `octonav plot` on its folder"
        )
    return FileResponse(path, media_type="image/png")


@functools.cache
def _bundle_bytes() -> bytes:
    return plotly_bundle().encode("utf-8")


@router.get(PLOTLY_PATH, summary="The plotly.js bundle the viewer page draws with (served locally, no CDN)")
def get_plotly() -> Response:
    return Response(
        _bundle_bytes(), media_type="text/javascript", headers={"Cache-Control": "public, max-age=86400"}
    )
