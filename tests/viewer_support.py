"""Helpers of the viewer and plot tests: one processed synthetic building per session, headless Chromium.

No tests here; the viewer and plot test modules import these (pytest collects nothing from this file).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app import pipeline
from app.graph.types import load_npz
from app.outputs.route_geojson import load_frame
from app.plots.diagnostics import default_route_ends
from app.synth import SUITE, generate, write_scan

#: two storeys and a flight on the smallest footprint, rotated and far from the origin (input != local)
VIEWER_SPEC = SUITE["simple"].replace(
    footprint_m=(14.0, 10.0), rotation_deg=12.0, offset_m=(85000.0, 445000.0, 3.0), furniture_density=0.3
)
CHROMIUM = "/usr/bin/chromium"
#: the route colour of the viewer and of the clearance plots
ROUTE_RGB = (255, 0, 255)


def processed_dir(factory: pytest.TempPathFactory) -> Path:
    """The ``octonav process`` outputs of :data:`VIEWER_SPEC`, made once per test session."""
    work = factory.getbasetemp() / "viewer-building"
    out_dir = work / "out"
    if not (out_dir / "summary.json").is_file():
        work.mkdir(parents=True, exist_ok=True)
        write_scan(generate(VIEWER_SPEC), work / "building.laz")
        pipeline.process(work / "building.laz", out_dir)
    return out_dir


def route_ends_input(out_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """Start on the lowest storey and goal on the highest, in input coordinates (from the graph)."""
    ends = default_route_ends(load_npz(out_dir / pipeline.GRAPH_FILE))
    assert ends is not None
    frame = load_frame(out_dir)
    return frame.to_input(ends[0][None])[0], frame.to_input(ends[1][None])[0]


def xyz_text(xyz: np.ndarray) -> str:
    return ",".join(f"{v:.3f}" for v in xyz)


def chromium_or_skip() -> str:
    """Path of headless Chromium; skips only when it is not installed (``.ci/run`` installs it)."""
    path = shutil.which("chromium") or (CHROMIUM if os.access(CHROMIUM, os.X_OK) else None)
    if path is None:
        pytest.skip("Chromium is not installed (Debian package 'chromium'); the viewer browser test needs it")
    return path


def render_page(chromium: str, url: str, png: Path, *, size: tuple[int, int] = (1200, 800),
                budget_ms: int = 30_000) -> str:
    """Load ``url`` headless with software WebGL, save a screenshot to ``png``, return the final DOM.

    ``--virtual-time-budget`` lets the page run (decode, draw, route) until it is idle or the budget is
    spent, before the screenshot and the DOM dump are taken.
    """
    args = [
        chromium, "--headless", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio", "--no-first-run",
        f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={budget_ms}",
        f"--user-data-dir={png.parent / 'chromium-profile'}", f"--screenshot={png}", "--dump-dom", url,
    ]
    if os.geteuid() == 0:
        args.insert(1, "--no-sandbox")  # Chromium refuses to run its sandbox as root
    done = subprocess.run(args, capture_output=True, text=True, timeout=240, check=False)
    if done.returncode != 0 or not png.is_file():
        raise AssertionError(f"chromium failed ({done.returncode}): {done.stderr[-2000:]}")
    return done.stdout


def colour_pixels(rgb: np.ndarray, colour: tuple[int, int, int], tolerance: int = 40) -> int:
    """Pixels of an (h, w, 3) uint8 image within ``tolerance`` of ``colour`` in every channel."""
    return int(np.all(np.abs(rgb.astype(np.int16) - np.array(colour)) <= tolerance, axis=-1).sum())
