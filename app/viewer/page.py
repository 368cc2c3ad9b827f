"""One self-contained HTML page of a processed building (``octonav view``, ``GET /v1/buildings/{id}/view``).

The page carries its data as base64 typed arrays in a JSON block and draws with the plotly.js bundle that
ships inside the plotly Python package: inlined in the standalone file, served by the API otherwise, never
from a CDN. The standalone page routes on the graph embedded in it; the served page asks the route endpoint.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from app.constants import CLASS_NAMES, LeafClass
from app.frame import LocalFrame
from app.graph.types import NavGraph, load_npz
from app.outputs.route_geojson import load_frame
from app.pipeline import GRAPH_FILE
from app.profiles import BUILTIN_PROFILES
from app.routing.profile_graph import profile_filter, with_corner_edges
from app.viewer.scene import MAX_CELLS_PER_CLASS, ClassCells, read_labelled, scene_cells

#: the thesis's colours: floor yellow, wall green, stair red, obstacle grey (ceiling: pale blue, hidden)
CLASS_COLOURS: dict[int, str] = {
    LeafClass.FLOOR: "#f2c80f",
    LeafClass.WALL: "#2ca02c",
    LeafClass.STAIR: "#d62728",
    LeafClass.OBSTACLE: "#8c8c8c",
    LeafClass.CEILING: "#9ecae1",
}
HIDDEN_BY_DEFAULT = frozenset({int(LeafClass.CEILING)})
#: folder of ``octonav plot`` inside a processed directory; the page links the PNGs found there
PLOTS_DIR = "plots"


@dataclass(frozen=True)
class RouteService:
    """How a served page reaches the route endpoint."""

    route_url: str
    """e.g. ``/v1/buildings/bld_3f2b9c0e6d1a4b7e8c5d2f1a0b9e8d7c/route``."""
    token: str | None
    """Short-lived view token passed on as ``token=`` (:mod:`app.api.tokens`), or None."""
    plotly_url: str
    """Where the plotly.js bundle is served."""


def plotly_bundle() -> str:
    """The plotly.js bundle shipped in the plotly Python package (no network)."""
    return resources.files("plotly").joinpath("package_data/plotly.min.js").read_text(encoding="utf-8")


def _b64(array: np.ndarray, dtype: type) -> str:
    return base64.b64encode(
        np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()
    ).decode("ascii")


def _planar_b64(xyz: np.ndarray) -> str:
    """x block, then y, then z (float32): the page takes each block as a typed-array view, no copy."""
    return _b64(np.asarray(xyz, np.float32).T.ravel(), np.float32)


def class_payload(cells: ClassCells) -> dict[str, Any]:
    """One class's cells sorted by storey, with the ``[storey, start, end)`` range of each storey."""
    order = np.argsort(cells.storey, kind="stable")
    storey = cells.storey[order]
    storeys, starts = np.unique(storey, return_index=True)
    ends = np.append(starts[1:], len(storey))
    return {
        "code": cells.code,
        "name": CLASS_NAMES[cells.code],
        "color": CLASS_COLOURS[cells.code],
        "visible": cells.code not in HIDDEN_BY_DEFAULT,
        "cell_m": cells.cell_m,
        "cell_count": len(storey),
        # marker sprites are sized in pixels: a little larger for coarser cells so surfaces stay closed
        "marker_px": round(2.0 + 8.0 * cells.cell_m, 1),
        "xyz": _planar_b64(cells.centres_m[order]),
        "storey_ranges": [[int(s), int(a), int(b)] for s, a, b in zip(storeys, starts, ends, strict=True)],
    }


def usable_payload(graph: NavGraph) -> dict[str, dict[str, str]]:
    """Per built-in profile, the nodes and edges the router's filter lets it use (corner edges included):
    the page routes on these, so it finds the server's routes."""
    edges = with_corner_edges(graph)
    usable = {}
    for name, profile in BUILTIN_PROFILES.items():
        allowed, index = profile_filter(graph, edges, profile)
        usable[name] = {
            "allowed": _b64(allowed, np.uint8),
            "edge_src": _b64(edges.src[index], np.int32),
            "edge_dst": _b64(edges.dst[index], np.int32),
            "edge_length_m": _b64(edges.length_m[index], np.float32),
        }
    return usable


def graph_payload(graph: NavGraph) -> dict[str, Any]:
    """Nodes and edges for drawing, and each profile's usable edges for routing in the page."""
    return {
        "usable": usable_payload(graph),
        "xyz": _planar_b64(graph.node_xyz),
        "clearance_m": _b64(graph.node_clearance_m, np.float32),
        "headroom_m": _b64(graph.node_headroom_m, np.float32),
        "node_kind": _b64(graph.node_kind, np.int8),
        "node_storey": _b64(graph.node_storey, np.int16),
        "edge_src": _b64(graph.edge_src, np.int32),
        "edge_dst": _b64(graph.edge_dst, np.int32),
        "edge_kind": _b64(graph.edge_kind, np.int8),
    }


def plot_links(out_dir: Path, page_dir: Path | None, href_prefix: str | None = None) -> list[dict[str, str]]:
    """Links to the PNGs of ``out_dir/plots``: relative to ``page_dir``, or ``href_prefix + name``."""
    pngs = sorted((Path(out_dir) / PLOTS_DIR).glob("*.png"))
    if href_prefix is not None:
        return [{"name": p.stem, "href": href_prefix + p.name} for p in pngs]
    base = Path(page_dir or out_dir).resolve()
    return [{"name": p.stem, "href": Path(os.path.relpath(p.resolve(), base)).as_posix()} for p in pngs]


def view_payload(out_dir: Path, *, max_cells_per_class: int = MAX_CELLS_PER_CLASS) -> dict[str, Any]:
    """Everything the page draws, from the files of ``octonav process`` in ``out_dir``.

    Raises
    ------
    NotFound
        ``summary.json`` or ``labelled.laz`` is missing.
    """
    out_dir = Path(out_dir)
    frame: LocalFrame = load_frame(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    recorded = summary["frame"]
    points = read_labelled(out_dir / "labelled.laz", frame)
    cells = scene_cells(
        points,
        grid_origin_m=np.asarray(recorded.get("octree_origin_local", [0, 0, 0])),
        leaf_size_m=float(recorded["leaf_size_m"]),
        max_cells_per_class=max_cells_per_class,
    )
    graph_path = out_dir / GRAPH_FILE
    z0 = float(frame.origin[2])
    return {
        "title": summary.get("name") or Path(summary["input"]["path"]).stem,
        "frame": {"origin": frame.origin.tolist(), "rotation_rad": frame.rotation_rad},
        "storeys": [
            {"number": s["number"], "floor_z": s["floor_z"] - z0, "landing": s["landing"]}
            for s in summary["storeys"]
            if not s["landing"]
        ],
        "classes": [class_payload(c) for c in cells if len(c.centres_m)],
        "graph": graph_payload(load_npz(graph_path)) if graph_path.is_file() else None,
        "profiles": {name: dataclasses.asdict(p) for name, p in BUILTIN_PROFILES.items()},
        "route_url": None,
        "token": None,
        "plots": [],
    }


def _script_safe(text: str) -> str:
    # a JSON string may contain "</": inside <script> it would end the element
    return text.replace("</", "<\\/")


def render_html(payload: dict[str, Any], service: RouteService | None = None) -> str:
    """The page for ``payload`` (:func:`view_payload`): standalone, or wired to the service."""
    payload = dict(payload)
    if service is not None:
        payload.update(route_url=service.route_url, token=service.token)
        plotly_tag = f'<script src="{service.plotly_url}"></script>'
    else:
        plotly_tag = f"<script>{plotly_bundle()}</script>"
    template = resources.files("app.viewer").joinpath("viewer.html").read_text(encoding="utf-8")
    script = "\n".join(
        resources.files("app.viewer").joinpath(name).read_text(encoding="utf-8")
        for name in ("route.js", "viewer.js")
    )
    values = {
        "TITLE": html.escape(str(payload["title"])),
        "PLOTLY": plotly_tag,
        "VIEWER_JS": script,
        "PAYLOAD": _script_safe(json.dumps(payload, separators=(",", ":"))),
    }
    # one pass over the template: the inserted code and data are never searched for placeholders
    return re.sub(r"__(TITLE|PLOTLY|VIEWER_JS|PAYLOAD)__", lambda m: values[m.group(1)], template)


def write_view(out_dir: Path, html_path: Path, *, max_cells_per_class: int = MAX_CELLS_PER_CLASS) -> Path:
    """Write the standalone page of processed directory ``out_dir`` to ``html_path``; returns the path."""
    html_path = Path(html_path)
    payload = view_payload(out_dir, max_cells_per_class=max_cells_per_class)
    payload["plots"] = plot_links(out_dir, html_path.parent)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(render_html(payload), encoding="utf-8")
    return html_path
