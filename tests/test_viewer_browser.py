"""Headless Chromium opens the standalone viewer of a processed building, draws it and routes on it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from viewer_support import (
    ROUTE_RGB,
    chromium_or_skip,
    colour_pixels,
    processed_dir,
    render_page,
    route_ends_input,
    xyz_text,
)

from app.outputs.route_geojson import route_from_dir
from app.viewer.page import CLASS_COLOURS, write_view

pytestmark = pytest.mark.slow


def hex_rgb(colour: str) -> tuple[int, int, int]:
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


def test_viewer_draws_the_building_and_the_route_of_the_url(tmp_path_factory: pytest.TempPathFactory,
                                                            tmp_path: Path) -> None:
    chromium = chromium_or_skip()
    out_dir = processed_dir(tmp_path_factory)
    page = write_view(out_dir, tmp_path / "view.html")
    start, goal = route_ends_input(out_dir)
    # storey 0 only: the upper floor would hide the route's first part from the default camera
    url = f"{page.as_uri()}#from={xyz_text(start)}&to={xyz_text(goal)}&profile=person&storey=0"
    dom = render_page(chromium, url, tmp_path / "view.png")

    marker = re.search(r'<div id="route-info" data-route="drawn" data-length-m="([\d.]+)"', dom)
    info = re.findall(r"<div id=.route-info.*?</div>", dom)
    assert marker is not None, f"no route drawn; route info: {info}"
    # the page routes on node centres, the server pulls the path taut: a little longer, never shorter
    server = route_from_dir(out_dir, start, goal, "person")["properties"]["length_m"]
    assert server * 0.97 <= float(marker.group(1)) <= server * 1.5

    rgb = np.asarray(Image.open(tmp_path / "view.png").convert("RGB"))
    canvas = rgb[:, 300:]  # right of the control panel
    drawn = np.any(canvas < 235, axis=-1).mean()
    assert drawn > 0.05 and canvas.std() > 20, f"canvas looks blank ({drawn:.1%} non-white)"
    for name in ("FLOOR", "WALL"):
        code = {"FLOOR": 64, "WALL": 66}[name]
        assert colour_pixels(canvas, hex_rgb(CLASS_COLOURS[code])) > 500, f"no {name.lower()} cells drawn"
    assert colour_pixels(canvas, ROUTE_RGB) > 150, "no route-coloured pixels"
