"""Georeferencing: the similarity fit against a brute-force least-squares reference, errors, CRS output."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples
from scipy.optimize import least_squares

from app.errors import InvalidConfig
from app.georef import fit_similarity, georeference, parse_crs, to_crs, to_world, transform_geojson

RD_NEW = 28992


def _apply(xyz: np.ndarray, scale: float, angle_deg: float, shift: tuple[float, float, float]) -> np.ndarray:
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    xy = scale * xyz[:, :2] @ np.array([[c, s], [-s, c]])
    return np.column_stack([xy + shift[:2], xyz[:, 2] + shift[2]])


@settings(max_examples=examples(40), deadline=None)
@given(
    scale=st.floats(0.5, 2.0),
    angle=st.floats(-179.0, 179.0),
    shift=st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-100, 100)),
    seed=st.integers(0, 2**16),
)
def test_an_exact_similarity_is_recovered_with_zero_residuals(scale, angle, shift, seed) -> None:
    local = np.random.default_rng(seed).uniform(-30, 30, (5, 3))
    fit = fit_similarity(local, _apply(local, scale, angle, shift))
    assert fit["scale"] == pytest.approx(scale, rel=1e-9)
    assert (fit["rotation_deg"] - angle + 180) % 360 - 180 == pytest.approx(0, abs=1e-7)
    np.testing.assert_allclose(fit["translation"], shift, atol=1e-5)
    assert fit["rms_horizontal_m"] < 1e-5 and fit["rms_vertical_m"] < 1e-6


def test_noisy_fit_matches_a_brute_force_least_squares_solution() -> None:
    rng = np.random.default_rng(3)
    local = rng.uniform(0, 40, (8, 3))
    world = _apply(local, 1.0004, 37.0, (155000.0, 463000.0, 2.5)) + rng.normal(0, 0.02, (8, 3))
    fit = fit_similarity(local, world)

    def residual(p: np.ndarray) -> np.ndarray:
        return (world - _apply(local, p[0], p[1], (p[2], p[3], p[4]))).ravel()

    reference = least_squares(residual, x0=[1.0, 30.0, 155000.0, 463000.0, 0.0], x_scale="jac").x
    assert fit["scale"] == pytest.approx(reference[0], abs=1e-7)
    assert fit["rotation_deg"] == pytest.approx(reference[1], abs=1e-5)
    np.testing.assert_allclose(fit["translation"], reference[2:], atol=1e-4)
    residuals = np.array(fit["residuals"])
    np.testing.assert_allclose(residuals.sum(axis=0), 0, atol=1e-6)  # a fitted shift centres them
    expected_rms = math.sqrt((np.hypot(residuals[:, 0], residuals[:, 1]) ** 2).mean())
    assert fit["rms_horizontal_m"] == pytest.approx(expected_rms)
    assert 0.005 < fit["rms_horizontal_m"] < 0.05


def test_georeference_record_round_trips_through_to_world() -> None:
    local = np.array([[0.0, 0, 0], [20, 0, 0], [20, 12, 3], [0, 12, 3]])
    world = _apply(local, 1.0, -12.0, (85000.0, 445000.0, -1.2))
    record = georeference([{"input": i, "world": w} for i, w in zip(local, world, strict=True)], RD_NEW)
    assert record["epsg"] == RD_NEW and "Amersfoort" in record["crs_name"]
    assert len(record["control_points"]) == 4 and len(record["residuals"]) == 4
    np.testing.assert_allclose(to_world(local, record), world, atol=1e-6)


def test_to_crs_wgs84_gives_longitude_latitude_of_the_rd_origin() -> None:
    record = georeference(
        [
            {"input": p, "world": np.add(p, (155000.0, 463000.0, 0.0))}
            for p in ([0, 0, 0], [1, 0, 0], [0, 1, 0])
        ],
        RD_NEW,
    )
    lon, lat, z = to_crs(np.array([[0.0, 0.0, 7.0]]), record, 4326)[0]
    assert lat == pytest.approx(52.15517, abs=1e-4) and lon == pytest.approx(5.38721, abs=1e-4)
    assert z == 7.0
    feature = {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [0.0, 0.0, 7.0]},
        "properties": {},
    }
    moved = transform_geojson(feature, record, 4326)
    assert moved["geometry"]["coordinates"][:2] == pytest.approx([lon, lat], abs=1e-7)
    assert feature["geometry"]["coordinates"] == [0.0, 0.0, 7.0]  # the input is not modified


@pytest.mark.parametrize(
    ("points", "epsg", "message"),
    [
        ([[0, 0, 0], [5, 0, 0]], RD_NEW, "at least 3"),
        ([[0, 0, 0], [5, 0, 0], [10, 0.001, 0]], RD_NEW, "collinear"),
        ([[0, 0, 0], [5, 0, 0], [0, 5, 0]], 999999, "unknown EPSG"),
        ([[0, 0, 0], [5, 0, 0], [0, 5, 0]], 4326, "not a projected CRS"),
    ],
)
def test_unusable_control_points_raise_invalid_config(points, epsg, message) -> None:
    control = [{"input": p, "world": np.add(p, 1000.0)} for p in points]
    with pytest.raises(InvalidConfig, match=message):
        georeference(control, epsg)


def test_control_points_without_world_coordinates_are_rejected() -> None:
    with pytest.raises(InvalidConfig, match="'input' and 'world'"):
        georeference([{"input": [0, 0, 0]}] * 3, RD_NEW)


@pytest.mark.parametrize(("text", "code"), [("EPSG:4326", 4326), ("epsg:28992", 28992), ("3857", 3857)])
def test_parse_crs(text: str, code: int) -> None:
    assert parse_crs(text) == code


def test_parse_crs_rejects_other_spellings() -> None:
    with pytest.raises(InvalidConfig):
        parse_crs("WGS84")
