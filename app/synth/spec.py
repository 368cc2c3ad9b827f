"""What a synthetic building looks like: one frozen :class:`BuildingSpec` and a suite of named buildings."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from app.constants import DIRECTIONS
from app.errors import InvalidConfig


@dataclass(frozen=True)
class BuildingSpec:
    """A synthetic multi-storey building and how it is scanned.

    Lengths in metres, densities in points per square metre of surface.
    """

    storeys: int = 2
    """Number of storeys. [Units: -] [Limit: 1 .. 4]"""
    storey_height_m: float = 3.0
    """Floor-top to floor-top height. [Units: m] [Limit: 2.4 .. 5]"""
    slab_thickness_m: float = 0.3
    """Thickness of a floor slab. [Units: m] [Limit: 0.1 .. 0.6]"""
    footprint_m: tuple[float, float] = (20.0, 12.0)
    """Outer size along local x and y. [Units: m] [Limit: x >= 14, y >= 10, both <= 200]"""
    stair_directions: tuple[str, ...] = ("+x",)
    """Run direction of each flight between consecutive storeys ('+x', '-x', '+y', '-y'); with a landing,
    the direction of the first run. [Units: -] [Limit: storeys - 1 entries]"""
    landing: bool = False
    """Build each flight as a U-turn: two runs joined by a landing at half storey height. [Units: -]"""
    open_risers: bool = False
    """Leave out the riser faces (thin treads only). [Units: -]"""
    stair_width_m: float = 1.1
    """Clear width of one run. [Units: m] [Limit: 0.8 .. 1.6]"""
    riser_target_m: float = 0.175
    """Wanted riser height; the actual riser divides the storey height evenly.
    [Units: m] [Limit: 0.12 .. 0.21]"""
    tread_m: float = 0.27
    """Going of one tread. [Units: m] [Limit: 0.185 .. 0.35]"""
    furniture_density: float = 0.5
    """Share of the furniture slots of a room that are filled. [Units: -] [Limit: 0 .. 1]"""
    pillars: bool = True
    """Put a free-standing pillar in the largest room of every storey. [Units: -]"""
    dropped_ceiling: bool = False
    """Give every other room a dropped ceiling below the slab. [Units: -]"""
    dropped_ceiling_depth_m: float = 0.5
    """Distance of a dropped ceiling below the slab underside. [Units: m] [Limit: 0.2 .. 1]"""
    narrow_door_width_m: float | None = 0.75
    """Width of one narrow door (first room of storey 0); None for none. [Units: m] [Limit: 0.5 .. 0.9]"""
    entrance_width_m: float | None = None
    """Width of an entrance through the -x exterior wall of storey 0, at the corridor's end (an exit to the
    outside); None for none. [Units: m] [Limit: 0.8 .. 1.6]"""
    rotation_deg: float = 0.0
    """Rotation of the building about z (counter-clockwise). [Units: degrees] [Limit: -180 .. 180]"""
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Offset added after rotation, e.g. RD-like (85000, 445000, 0). [Units: m] [Limit: |x|,|y| <= 1e7]"""
    noise_m: float = 0.005
    """Standard deviation of isotropic Gaussian point noise. [Units: m] [Limit: 0 .. 0.1]"""
    density_per_m2: float = 400.0
    """Mean sample density on visible surfaces. [Units: points/m^2] [Limit: > 0 .. 1e6]"""
    floor_hole_fraction: float = 0.0
    """Share of floor area dropped in random round patches (occlusion gaps). [Units: -] [Limit: 0 .. 0.5]"""
    outlier_fraction: float = 0.0
    """Stray points anywhere inside the building, as a share of the surface points; truth class 1.
    [Units: -] [Limit: 0 .. 0.05]"""
    scanner_height_m: float = 1.5
    """Height of the hand-held scanner above the walking surface. [Units: m] [Limit: 1.2 .. 1.8]"""
    write_trajectory: bool = True
    """Produce and write the walking trajectory. [Units: -]"""
    seed: int = 0
    """Seed of every random choice (layout variation, furniture, sampling, noise). [Units: -]"""

    def __post_init__(self) -> None:
        checks: list[tuple[bool, str]] = [
            (isinstance(self.storeys, int) and 1 <= self.storeys <= 4, "storeys must be an integer 1 .. 4"),
            (2.4 <= self.storey_height_m <= 5.0, "storey_height_m must be within 2.4 .. 5"),
            (0.1 <= self.slab_thickness_m <= 0.6, "slab_thickness_m must be within 0.1 .. 0.6"),
            (len(self.footprint_m) == 2, "footprint_m must be (x, y)"),
            (len(self.stair_directions) == self.storeys - 1,
             f"stair_directions needs storeys - 1 = {self.storeys - 1} entries, "
             f"got {len(self.stair_directions)}"),
            (all(d in DIRECTIONS for d in self.stair_directions),
             f"stair_directions entries must be one of {sorted(DIRECTIONS)}"),
            (0.8 <= self.stair_width_m <= 1.6, "stair_width_m must be within 0.8 .. 1.6"),
            (0.12 <= self.riser_target_m <= 0.21, "riser_target_m must be within 0.12 .. 0.21"),
            (0.185 <= self.tread_m <= 0.35, "tread_m must be within 0.185 .. 0.35"),
            (0.0 <= self.furniture_density <= 1.0, "furniture_density must be within 0 .. 1"),
            (0.2 <= self.dropped_ceiling_depth_m <= 1.0, "dropped_ceiling_depth_m must be within 0.2 .. 1"),
            (self.narrow_door_width_m is None or 0.5 <= self.narrow_door_width_m <= 0.9,
             "narrow_door_width_m must be None or within 0.5 .. 0.9"),
            (self.entrance_width_m is None or 0.8 <= self.entrance_width_m <= 1.6,
             "entrance_width_m must be None or within 0.8 .. 1.6"),
            (-180.0 <= self.rotation_deg <= 180.0, "rotation_deg must be within -180 .. 180"),
            (len(self.offset_m) == 3 and abs(self.offset_m[0]) <= 1e7 and abs(self.offset_m[1]) <= 1e7
             and abs(self.offset_m[2]) <= 1e4, "offset_m must be (x, y, z) with |x|,|y| <= 1e7, |z| <= 1e4"),
            (0.0 <= self.noise_m <= 0.1, "noise_m must be within 0 .. 0.1"),
            (0.0 < self.density_per_m2 <= 1e6, "density_per_m2 must be within (0, 1e6]"),
            (0.0 <= self.floor_hole_fraction <= 0.5, "floor_hole_fraction must be within 0 .. 0.5"),
            (0.0 <= self.outlier_fraction <= 0.05, "outlier_fraction must be within 0 .. 0.05"),
            (1.2 <= self.scanner_height_m <= 1.8, "scanner_height_m must be within 1.2 .. 1.8"),
        ]
        if len(self.footprint_m) == 2:
            checks.append((14.0 <= self.footprint_m[0] <= 200.0 and 10.0 <= self.footprint_m[1] <= 200.0,
                           "footprint_m must be at least (14, 10) and at most 200 m per side"))
        for ok, message in checks:
            if not ok:
                raise InvalidConfig(f"BuildingSpec: {message}")

    def replace(self, **changes: object) -> BuildingSpec:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


_RD = (85000.0, 445000.0, 0.0)

#: named buildings covering the variations the pipeline must handle
SUITE: dict[str, BuildingSpec] = {
    "simple": BuildingSpec(),
    "minus_x": BuildingSpec(stair_directions=("-x",), noise_m=0.0, seed=1),
    "plus_y": BuildingSpec(stair_directions=("+y",), open_risers=True, seed=2),
    "minus_y_landing": BuildingSpec(stair_directions=("-y",), landing=True, noise_m=0.01, seed=3),
    "single_storey": BuildingSpec(storeys=1, stair_directions=(), furniture_density=1.0, seed=4),
    "three_mixed": BuildingSpec(storeys=3, stair_directions=("+x", "+y"), dropped_ceiling=True,
                                rotation_deg=15.0, seed=5),
    "four_landings": BuildingSpec(storeys=4, stair_directions=("+x", "-y", "-x"), landing=True,
                                  footprint_m=(24.0, 14.0), rotation_deg=30.0, offset_m=_RD, seed=6),
    "rd_rotated": BuildingSpec(storeys=2, stair_directions=("-y",), rotation_deg=40.0, offset_m=_RD,
                               noise_m=0.02, seed=7),
    "open_risers_landing": BuildingSpec(storeys=3, stair_directions=("-x", "+x"), landing=True,
                                        open_risers=True, dropped_ceiling=True, seed=8),
    "cluttered": BuildingSpec(storeys=2, stair_directions=("+y",), furniture_density=1.0,
                              floor_hole_fraction=0.1, outlier_fraction=0.01, noise_m=0.01, seed=9),
    "empty_no_traj": BuildingSpec(storeys=2, stair_directions=("-x",), furniture_density=0.0, pillars=False,
                                  write_trajectory=False, narrow_door_width_m=None, seed=10),
    "four_straight": BuildingSpec(storeys=4, stair_directions=("+y", "-x", "-y"), dropped_ceiling=True,
                                  noise_m=0.01, rotation_deg=7.5, seed=11),
}
