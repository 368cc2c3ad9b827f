"""``octonav plot``: the diagnostic PNGs recomputed from a processed directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from viewer_support import ROUTE_RGB, colour_pixels, processed_dir

from app.plots import recompute, write_plots

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def building(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return processed_dir(tmp_path_factory)


def test_recomputed_evidence_agrees_with_the_summary(building: Path) -> None:
    import json

    d = recompute(building)
    summary = json.loads((building / "summary.json").read_text())
    z0 = d.frame.origin[2]
    found = [round(s.floor_z_m + z0, 2) for s in d.enrichment.storeys.storeys]
    assert found == [round(s["floor_z"], 2) for s in summary["storeys"]]
    h = d.enrichment.storeys.histogram
    assert h.counts[h.peak_bins].min() >= h.threshold
    assert len(d.enrichment.stairs.flights) == len(summary["stairs"])


def test_plots_are_written_per_storey_and_show_a_route(building: Path, tmp_path: Path) -> None:
    written = write_plots(building, tmp_path)
    names = {p.stem for p in written}
    assert {"z_histogram", "walls_storey_0", "walls_storey_1", "stairs_storey_0",
            "clearance_storey_0", "clearance_storey_1"} <= names
    for path in written:
        rgb = np.asarray(Image.open(path).convert("RGB"))
        assert rgb.shape[0] > 300 and rgb.std() > 10, f"{path.name} looks empty"
    # the example route crosses both storeys, so both clearance maps carry a part of it
    for storey in (0, 1):
        rgb = np.asarray(Image.open(tmp_path / f"clearance_storey_{storey}.png").convert("RGB"))
        assert colour_pixels(rgb, ROUTE_RGB) > 50
