"""Routes on synthetic buildings processed by the real pipeline, against a reference on the true geometry.

For route pairs drawn on the true free space (tests/reference_grid.py): a route exists exactly when the
reference connects the pair for the actor, every route keeps width/2 - 5 cm from true walls and obstacles in
the body's height range and stands on a true floor or stair surface, and it is at most 5 % longer than the
reference. Pairs whose connectivity changes when the body grows or shrinks by ``MARGIN_M`` are left out:
the answer there depends on centimetres the scan cannot resolve.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from reference_grid import ReferenceGrid, path_length_m

from app.profiles import load_profile
from app.synth import BuildingSpec, generate, write_scan

MARGIN_M = 0.02
CLEARANCE_TOLERANCE_M = 0.05
LENGTH_RATIO_LIMIT = 1.05
MAX_SNAP_M = 0.5

BUILDINGS = {
    "straight_narrow_door": BuildingSpec(
        storeys=2,
        stair_directions=("+x",),
        furniture_density=0.5,
        narrow_door_width_m=0.75,
        noise_m=0.005,
        seed=0,
    ),
    "rotated_landing": BuildingSpec(
        storeys=2,
        stair_directions=("-y",),
        landing=True,
        furniture_density=0.3,
        narrow_door_width_m=0.75,
        rotation_deg=25.0,
        offset_m=(85000.0, 445000.0, 2.0),
        noise_m=0.01,
        seed=3,
    ),
}


@dataclass
class Processed:
    spec: BuildingSpec
    out_dir: Path
    model: object
    grids: dict[str, ReferenceGrid]


@pytest.fixture(scope="module", params=sorted(BUILDINGS))
def processed(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Processed:
    from app.pipeline import process

    spec = BUILDINGS[request.param]
    scan = generate(spec)
    base = tmp_path_factory.mktemp(request.param)
    laz = write_scan(scan, base / "b.laz")[0]
    out_dir = base / "out"
    process(laz, out_dir)
    if not (out_dir / "graph.npz").is_file():
        pytest.skip("the pipeline does not write graph.npz yet")
    grids = {
        name: ReferenceGrid(scan.model, load_profile(name))
        for name in ("person", "firefighter", "wheelchair")
    }
    return Processed(spec, out_dir, scan.model, grids)


def route_pairs(
    p: Processed, profile_name: str, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs (model local) on robustly free cells: random ones, into the narrow-door room, across storeys."""
    grid, r = p.grids[profile_name], load_profile(profile_name).radius_m + MARGIN_M
    plan = p.model.plan
    pts = [grid.free_points(rng, 6, r, s) for s in range(p.spec.storeys)]
    corridor = grid.free_points(rng, 3, r, 0, plan.corridor)
    pairs = [(pts[0][i], pts[-1][i]) for i in range(3)] + [(pts[0][3], pts[0][4]), (pts[-1][4], pts[-1][5])]
    pairs += [(corridor[i], pts[-1][i]) for i in range(2)]
    narrow_room = plan.rooms[0]  # the first room gets the narrow door
    wide = load_profile("person").radius_m + MARGIN_M  # a spot where a person fits, whoever is asked
    inside = p.grids["person"].free_points(rng, 2, wide, 0, narrow_room)
    pairs += [(corridor[2], inside[0]), (inside[1], corridor[0])]
    return pairs


@pytest.mark.slow
@pytest.mark.parametrize("profile_name", ["person", "firefighter", "wheelchair"])
def test_routes_match_the_true_geometry(
    processed: Processed, profile_name: str, record_property: pytest.RecordProperty
) -> None:
    from app.outputs.route_geojson import route_from_dir

    profile = load_profile(profile_name)
    grid, r = processed.grids[profile_name], profile.radius_m
    rng = np.random.default_rng(zlib.crc32(profile_name.encode()))
    failures, ratios, checked = [], [], {"connected": 0, "not_connected": 0}
    for a, b in route_pairs(processed, profile_name, rng):
        robust_yes = bool(grid.connected(a[None], b[None], r + MARGIN_M)[0])
        robust_no = not bool(grid.connected(a[None], b[None], r - MARGIN_M)[0])
        if not (robust_yes or robust_no):
            continue
        a_in, b_in = processed.model.to_world(np.stack([a, b]))
        feature = route_from_dir(processed.out_dir, a_in.tolist(), b_in.tolist(), profile_name)
        label = f"{np.round(a, 2).tolist()} -> {np.round(b, 2).tolist()}"
        found = feature["properties"]["reachable"]
        if robust_no:
            checked["not_connected"] += 1
            if found:
                failures.append(f"{label}: route found but the reference has none")
            continue
        checked["connected"] += 1
        if not found:
            failures.append(f"{label}: no route ({feature['properties']['reason']})")
            continue
        route = processed.model.to_local(np.asarray(feature["geometry"]["coordinates"], np.float64))
        distance, on_surface = grid.route_check(route)
        if not on_surface.all():
            failures.append(f"{label}: {np.count_nonzero(~on_surface)} samples off every true surface")
        if np.nanmin(distance) < r - CLEARANCE_TOLERANCE_M:
            failures.append(f"{label}: comes within {np.nanmin(distance):.3f} m of a wall or obstacle")
        # snapping may move an end to where the graph says the body fits; that distance counts too
        moved_m = np.linalg.norm(route[[0, -1], :2] - np.stack([a, b])[:, :2], axis=1)
        if moved_m.max() > MAX_SNAP_M:
            failures.append(f"{label}: the route ends {moved_m.max():.2f} m from a query point")
        reference = grid.shortest(a, b[None], r)[0]
        if reference is not None:
            ratios.append((path_length_m(route) + moved_m.sum()) / path_length_m(reference))
            if ratios[-1] > LENGTH_RATIO_LIMIT:
                failures.append(f"{label}: {ratios[-1]:.3f} x the reference length")
    record_property("length_ratios", [round(x, 4) for x in ratios])
    spread = np.percentile(ratios, [0, 50, 100]) if ratios else np.full(3, np.nan)
    print(f"{profile_name}: pairs {checked}, length ratio min/median/max {spread.round(3).tolist()}")
    assert checked["connected"] + checked["not_connected"] >= 5, checked
    assert not failures, "\n".join(failures)


@pytest.mark.slow
def test_ground_truth_has_the_blocked_cases(processed: Processed) -> None:
    """The pair set really contains the cases the acceptance names (guards the generator and reference)."""
    plan = processed.model.plan
    rng = np.random.default_rng(1)
    person, firefighter = processed.grids["person"], processed.grids["firefighter"]
    wheelchair = processed.grids["wheelchair"]
    corridor = person.free_points(rng, 1, 0.45 + MARGIN_M, 0, plan.corridor)
    room = person.free_points(rng, 1, 0.25 + MARGIN_M, 0, plan.rooms[0])
    upstairs = person.free_points(rng, 1, 0.45 + MARGIN_M, processed.spec.storeys - 1, plan.corridor)
    assert person.connected(corridor, room, 0.25 + MARGIN_M)[0]
    assert not firefighter.connected(corridor, room, 0.40 - MARGIN_M)[0]
    assert firefighter.connected(corridor, upstairs, 0.40 + MARGIN_M)[0]
    assert not wheelchair.connected(corridor, upstairs, 0.45 - MARGIN_M)[0]
