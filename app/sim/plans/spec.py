"""The drawn parameters of one random building (:class:`PlanSpec`) and the draw shared by every family."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.sim.scene import FAMILIES

#: stair types a main stair cycles through (by seed); ramps join a raised floor area in hall buildings
MAIN_STAIR_TYPES = ("straight", "dog_leg", "l_shaped", "three_flight", "winder", "spiral")
#: families whose ground floor is open enough for a raised area reached by a ramp
RAMP_FAMILIES = ("open_plan", "mezzanine_hall", "basement_hall")
#: families whose stair may stand free in a hall instead of an enclosed stairwell
HALL_FAMILIES = ("open_plan", "mezzanine_hall", "atrium", "basement_hall")


@dataclass(frozen=True)
class PlanSpec:
    """Everything drawn for one building; :func:`~app.sim.plans.build_scene` turns it into a mesh.

    Lengths in metres, angles in degrees. ``storey_heights_m`` are floor-to-floor heights of the full
    storeys bottom-up; ``params`` holds the family's own draws (plain JSON values). Finer choices (room
    widths, door leaves, furniture) come from a generator seeded with ``seed``, so the spec fixes the mesh.
    """

    seed: int
    family: str
    rotation_deg: float
    offset_m: tuple[float, float, float]
    storey_heights_m: tuple[float, ...]
    slab_m: float
    exterior_wall_m: float
    interior_wall_m: float
    stair_type: str
    stair_width_m: float
    going_m: float
    open_risers: bool
    stair_enclosed: bool
    stair_turn: str
    spiral_diameter_m: float
    winder_turn_deg: float
    ramp: bool
    ramp_slope: float
    sloped_roof: bool
    glass_fraction: float
    glass_transmit: float
    dropped_ceiling_fraction: float
    shut_fraction: float
    params: dict = field(default_factory=dict)

    @property
    def n_storeys(self) -> int:
        return len(self.storey_heights_m)


def uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A drawn length or share, rounded to 3 decimals so a spec reads (and compares) cleanly as JSON."""
    return float(round(rng.uniform(lo, hi), 3))


def plan_rng(seed: int, stream: int) -> np.random.Generator:
    """Independent generator per purpose (0 the spec draw, 1 the build) so one never shifts the other."""
    return np.random.default_rng([int(seed), stream])


def draw_common(seed: int, family: str | None, rng: np.random.Generator) -> dict:
    """Draws every family shares; the family module adds its own and may override storeys."""
    family = FAMILIES[seed % len(FAMILIES)] if family is None else family
    stair_type = MAIN_STAIR_TYPES[(seed // len(FAMILIES)) % len(MAIN_STAIR_TYPES)]
    n_storeys = int(rng.integers(2, 5))
    return {
        "seed": int(seed), "family": family, "rotation_deg": float(rng.uniform(0, 360)),
        "offset_m": (uniform(rng, -1e5, 1e5), uniform(rng, -1e5, 1e5), uniform(rng, -50, 50)),
        "storey_heights_m": tuple(float(h) for h in rng.uniform(2.6, 4.0, n_storeys).round(3)),
        "slab_m": uniform(rng, 0.2, 0.35), "exterior_wall_m": uniform(rng, 0.25, 0.45),
        "interior_wall_m": uniform(rng, 0.1, 0.2), "stair_type": stair_type,
        "stair_width_m": uniform(rng, 0.9, 1.4), "going_m": uniform(rng, 0.25, 0.3),
        "open_risers": bool(rng.random() < 0.3),
        "stair_enclosed": bool(family not in HALL_FAMILIES or rng.random() < 0.4),
        "stair_turn": str(rng.choice(["left", "right"])), "spiral_diameter_m": uniform(rng, 1.6, 2.6),
        "winder_turn_deg": float(rng.choice([90.0, 180.0])),
        "ramp": bool(family in RAMP_FAMILIES and rng.random() < 0.6),
        "ramp_slope": float(round(1 / rng.uniform(12, 20), 4)),
        "sloped_roof": bool(rng.random() < 0.3), "glass_fraction": uniform(rng, 0.0, 0.3),
        "glass_transmit": uniform(rng, 0.6, 0.9),
        "dropped_ceiling_fraction": uniform(rng, 0.0, 0.6),
        "shut_fraction": uniform(rng, 0.1, 0.25),
    }
