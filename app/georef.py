"""Georeferencing a building from control points: a least-squares similarity transform (pure numpy + pyproj).

Model (what a surveyor fits for a building): a 2-D Helmert / similarity transform in the horizontal plane
(rotation about the vertical, one scale, a shift) plus a height offset,

    X, Y = s R(theta) [x, y] + [tx, ty]        Z = z + tz

from the building's *input* coordinates (those of ``labelled.laz`` and every GeoJSON output) to a projected
world CRS given by its EPSG code. Heights are not scaled and the building is never tilted: the scan's z is
already vertical, and a projection's grid scale factor distorts horizontal distances only. A full 3-D
Helmert (Umeyama in 3-D) would let noisy control heights tilt the whole building.

The horizontal part is Umeyama's closed form (1991, the 2-D case of Horn's absolute orientation): centre both
point sets, SVD of their cross-covariance, reflection guard, scale from the singular values.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from app.errors import InvalidConfig

METHOD = "similarity-2d+dz"
MIN_CONTROL_POINTS = 3
#: control points whose spread across their best-fit line is below this are collinear [m]
MIN_SPREAD_M = 0.01
#: largest control point coordinate [m]: beyond every projected CRS, and far from float overflow
MAX_COORDINATE_M = 1e9
WGS84_EPSG = 4326


@functools.lru_cache(maxsize=64)
def _crs(epsg: int) -> CRS:
    """The CRS of an EPSG code, or :class:`InvalidConfig` (cached: parsing one costs milliseconds)."""
    try:
        return CRS.from_epsg(int(epsg))
    except (CRSError, ValueError, TypeError, OverflowError) as exc:
        raise InvalidConfig(f"unknown EPSG code {epsg!r}: {exc}") from exc


def _east_north(crs: CRS) -> bool:
    """Whether the first two axes of ``crs`` point east and north (in either order)."""
    return {axis.direction.lower() for axis in crs.axis_info[:2]} == {"east", "north"}


def _projected_crs(epsg: int) -> CRS:
    """The projected CRS of ``epsg`` with metre axes pointing east and north, or :class:`InvalidConfig`.

    World coordinates are always read and written easting first (pyproj's ``always_xy``), whatever order
    the EPSG definition gives its axes.
    """
    crs = _crs(epsg)
    if not crs.is_projected:
        raise InvalidConfig(
            f"EPSG:{epsg} ({crs.name}) is not a projected CRS; control points need metric world "
            "coordinates (e.g. EPSG:28992 RD New, a UTM zone such as EPSG:32631)"
        )
    units = {axis.unit_name for axis in crs.axis_info}
    if units - {"metre"}:
        raise InvalidConfig(f"EPSG:{epsg} ({crs.name}) has axis units {sorted(units)}, need metres")
    if not _east_north(crs):
        raise InvalidConfig(f"EPSG:{epsg} ({crs.name}) has no east and north axes; choose a grid CRS")
    return crs


def output_crs(epsg: int) -> CRS:
    """A CRS octonav can write: geographic (longitude, latitude in degrees, heights passed through) or
    projected in metres with east and north axes; easting or longitude first either way.

    Raises
    ------
    InvalidConfig
        An unknown code, or a geocentric, vertical or other CRS whose coordinates are not a map's.
    """
    crs = _crs(epsg)
    if crs.is_geocentric:
        raise InvalidConfig(
            f"EPSG:{epsg} ({crs.name}) is geocentric (x, y, z from the earth's centre); ask for a "
            "geographic CRS such as EPSG:4326 or a projected one"
        )
    if crs.is_geographic and _east_north(crs):
        return crs
    if not crs.is_projected:
        raise InvalidConfig(
            f"EPSG:{epsg} ({crs.name}) is neither a geographic nor a projected CRS (e.g. a vertical one); "
            "ask for EPSG:4326 or a projected CRS"
        )
    return _projected_crs(epsg)


def _check_spread(xy: np.ndarray, which: str) -> None:
    centred = xy - xy.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False) / math.sqrt(xy.shape[0])
    if singular[1] < MIN_SPREAD_M:
        raise InvalidConfig(
            f"the {which} control points are (nearly) collinear (spread across their line "
            f"{singular[1]:.4f} m < {MIN_SPREAD_M} m); choose points around the building, not along one wall"
        )


def fit_similarity(input_xyz: np.ndarray, world_xyz: np.ndarray) -> dict[str, Any]:
    """Least-squares 2-D similarity transform plus height offset from control points.

    Parameters
    ----------
    input_xyz : (n, 3) float
        Control points in the building's input coordinates [m].
    world_xyz : (n, 3) float
        The same points in the world CRS [m], row for row.

    Returns
    -------
    dict
        ``scale``, ``rotation_deg`` (counter-clockwise), ``translation`` [tx, ty, tz] and per point
        ``residuals`` (world minus transformed, (n, 3) list) with ``rms_horizontal_m``, ``rms_vertical_m``
        and ``max_horizontal_m``.

    Raises
    ------
    InvalidConfig
        Fewer than 3 points, shapes that differ, non-finite values, or collinear points.

    Examples
    --------
    >>> local = np.array([[0.0, 0, 0], [10, 0, 0], [0, 5, 3]])
    >>> world = local[:, [1, 0, 2]] * [-1, 1, 1] + [100, 200, 5]   # 90 degrees, shifted
    >>> fit = fit_similarity(local, world)
    >>> round(fit["rotation_deg"], 6), round(fit["scale"], 6), [round(t, 6) for t in fit["translation"]]
    (90.0, 1.0, [100.0, 200.0, 5.0])
    """
    src, dst = np.asarray(input_xyz, dtype=np.float64), np.asarray(world_xyz, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise InvalidConfig(
            f"control points need (n, 3) input and world coordinates of the same length, got "
            f"{src.shape} and {dst.shape}"
        )
    if src.shape[0] < MIN_CONTROL_POINTS:
        raise InvalidConfig(
            f"need at least {MIN_CONTROL_POINTS} control points (redundancy to compute residuals), "
            f"got {src.shape[0]}"
        )
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        raise InvalidConfig("control point coordinates must be finite numbers")
    if max(np.abs(src).max(), np.abs(dst).max()) > MAX_COORDINATE_M:
        raise InvalidConfig(f"control point coordinates must lie within {MAX_COORDINATE_M:g} m of the origin")
    _check_spread(src[:, :2], "input")
    _check_spread(dst[:, :2], "world")
    # centring the world points removes their large magnitudes (1e5 .. 1e6 m) before the SVD
    src_mean, dst_mean = src.mean(axis=0), dst.mean(axis=0)
    a, b = src[:, :2] - src_mean[:2], dst[:, :2] - dst_mean[:2]
    u, sigma, vt = np.linalg.svd(b.T @ a / src.shape[0])
    sign = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])  # a reflection is no building
    rotation = u @ sign @ vt
    scale = float(np.trace(np.diag(sigma) @ sign) / (a**2).sum(axis=1).mean())
    t_xy = dst_mean[:2] - scale * rotation @ src_mean[:2]
    t_z = float(dst_mean[2] - src_mean[2])
    fit = {
        "method": METHOD,
        "scale": scale,
        "rotation_deg": math.degrees(math.atan2(rotation[1, 0], rotation[0, 0])),
        "translation": [float(t_xy[0]), float(t_xy[1]), t_z],
    }
    residuals = dst - to_world(src, fit)
    horizontal = np.hypot(residuals[:, 0], residuals[:, 1])
    fit.update(
        residuals=residuals.tolist(),
        rms_horizontal_m=float(np.sqrt((horizontal**2).mean())),
        rms_vertical_m=float(np.sqrt((residuals[:, 2] ** 2).mean())),
        max_horizontal_m=float(horizontal.max()),
    )
    return fit


def georeference(control_points: Sequence[dict[str, Sequence[float]]], epsg: int) -> dict[str, Any]:
    """The georeference record stored with a building (``buildings.georeference``).

    Parameters
    ----------
    control_points : sequence of {"input": [x, y, z], "world": [X, Y, Z]}
        Input coordinates of the building and the same point in ``epsg`` [m].
    epsg : int
        Projected world CRS with metre axes.

    Raises
    ------
    InvalidConfig
        Unknown or non-metric EPSG code, or control points the fit rejects (see :func:`fit_similarity`).
    """
    crs = _projected_crs(epsg)
    try:
        input_xyz = np.array([p["input"] for p in control_points], dtype=np.float64).reshape(-1, 3)
        world_xyz = np.array([p["world"] for p in control_points], dtype=np.float64).reshape(-1, 3)
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidConfig(
            f"each control point needs 'input' and 'world' as [x, y, z] numbers ({exc})"
        ) from exc
    fit = fit_similarity(input_xyz, world_xyz)
    return {
        "epsg": int(epsg),
        "crs_name": crs.name,
        **fit,
        "control_points": [
            {"input": i.tolist(), "world": w.tolist()} for i, w in zip(input_xyz, world_xyz, strict=True)
        ],
    }


def to_world(xyz_input: np.ndarray, georef: dict[str, Any]) -> np.ndarray:
    """Input coordinates -> world CRS of ``georef`` ((n, 3) float64 in, (n, 3) float64 out) [m]."""
    xyz = np.asarray(xyz_input, dtype=np.float64).reshape(-1, 3)
    angle = math.radians(georef["rotation_deg"])
    c, s = math.cos(angle), math.sin(angle)
    scale, (tx, ty, tz) = georef["scale"], georef["translation"]
    out = np.empty_like(xyz)
    out[:, 0] = scale * (c * xyz[:, 0] - s * xyz[:, 1]) + tx
    out[:, 1] = scale * (s * xyz[:, 0] + c * xyz[:, 1]) + ty
    out[:, 2] = xyz[:, 2] + tz
    return out


@functools.lru_cache(maxsize=64)
def _transformer(source_epsg: int, target_epsg: int) -> Transformer:
    return Transformer.from_crs(_crs(source_epsg), output_crs(target_epsg), always_xy=True)


def to_crs(xyz_input: np.ndarray, georef: dict[str, Any], epsg: int) -> np.ndarray:
    """Input coordinates -> any CRS ``epsg`` via the world CRS of ``georef`` ((n, 3) float64).

    Axis order is always x/easting, y/northing (longitude, latitude for EPSG:4326, as GeoJSON wants); heights
    pass through unchanged (no geoid model is applied).

    Raises
    ------
    InvalidConfig
        Unknown target EPSG code or one :func:`output_crs` refuses.
    """
    world = to_world(xyz_input, georef)
    if int(epsg) == int(georef["epsg"]):
        return world
    transformer = _transformer(int(georef["epsg"]), int(epsg))
    x, y = transformer.transform(world[:, 0], world[:, 1])
    return np.column_stack([x, y, world[:, 2]])


def parse_crs(value: str) -> int:
    """``"EPSG:4326"`` (or ``"4326"``) -> 4326.

    Raises
    ------
    InvalidConfig
        Anything else.
    """
    match = re.fullmatch(r"(?:EPSG:)?([0-9]{1,9})", value.strip().upper())
    if match is None:  # ASCII digits only: str.isdigit() takes "²", which int() refuses
        raise InvalidConfig(f"crs must look like EPSG:4326, got {value[:40]!r}")
    return int(match.group(1))


def transform_geojson(obj: Any, georef: dict[str, Any], epsg: int) -> Any:
    """A copy of a GeoJSON Feature/FeatureCollection/geometry with input coordinates mapped to ``epsg``.

    Every position of the document goes through ONE transform call (a page of 10 000 leaves is one pyproj
    call, not 10 000). Positions without z keep their z out of the transform (z = 0 through it, then
    dropped); ``bbox`` members are left out (GeoJSON makes them optional).
    """
    arrays: list[np.ndarray] = []

    def gather(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "coordinates" and value is not None:
                    arrays.append(np.asarray(value, dtype=np.float64))
                elif key != "bbox":
                    gather(value)
        elif isinstance(node, list):
            for item in node:
                gather(item)

    gather(obj)
    flat = [a.reshape(-1, a.shape[-1]) if a.size else np.zeros((0, 3)) for a in arrays]
    xyz = np.zeros((sum(len(f) for f in flat), 3))
    row = 0
    for f in flat:
        xyz[row : row + len(f), : min(3, f.shape[1])] = f[:, :3]
        row += len(f)
    # degrees keep 8 decimals (1 mm), metres 4
    decimals = 8 if int(epsg) != int(georef["epsg"]) and output_crs(epsg).is_geographic else 4
    mapped = np.round(to_crs(xyz, georef, epsg), decimals) if len(xyz) else xyz
    replaced = iter(range(len(arrays)))
    starts = np.cumsum([0] + [len(f) for f in flat])

    def rebuild(node: Any) -> Any:
        if isinstance(node, dict):
            out = {}
            for key, value in node.items():
                if key == "coordinates" and value is not None:
                    i = next(replaced)
                    a = arrays[i]
                    part = mapped[starts[i] : starts[i + 1], : a.shape[-1]] if a.size else a
                    out[key] = part.reshape(a.shape).tolist()
                elif key != "bbox":
                    out[key] = rebuild(value)
            return out
        if isinstance(node, list):
            return [rebuild(item) for item in node]
        return node

    return rebuild(obj)
