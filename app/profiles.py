"""Actor profiles: the body and abilities a route is planned for.

A profile filters the one navigation graph of a building at query time (width/2 <= clearance,
height <= headroom, stairs allowed, step <= max step), so adding a profile never rebuilds the graph.
Built-in profiles are those of docs/architecture.md; a custom profile is a JSON file with the same fields.

>>> load_profile("wheelchair").stairs_allowed
False
>>> load_profile("person").radius_m
0.25
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from app.constants import MAX_RISER_M
from app.errors import InvalidConfig, UnknownProfile


@dataclass(frozen=True)
class ActorProfile:
    """Body size, step ability and speeds of an actor."""

    name: str
    """Name shown in route outputs. [Units: -]"""
    width_m: float
    """Shoulder (or wheelchair) width; the route keeps width/2 from walls. [Units: m] [Limit: 0.2 .. 3]"""
    height_m: float
    """Free height needed above the walking surface. [Units: m] [Limit: 0.5 .. 3]"""
    max_step_m: float
    """Largest height difference between neighbouring surfaces the actor can take. [Units: m]
    [Limit: 0 .. 0.5]"""
    stairs_allowed: bool
    """Whether the actor may use stairs at all. [Units: -]"""
    walking_speed_mps: float
    """Speed on level floors. [Units: m/s] [Limit: 0.1 .. 5]"""
    stair_speed_mps: float
    """Speed along the walking line of a stair. [Units: m/s] [Limit: 0.1 .. 5]"""

    def __post_init__(self) -> None:
        limits = {
            "width_m": (0.2, 3.0),
            "height_m": (0.5, 3.0),
            "max_step_m": (0.0, 0.5),
            "walking_speed_mps": (0.1, 5.0),
            "stair_speed_mps": (0.1, 5.0),
        }
        for name, (low, high) in limits.items():
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
                or not low <= value <= high
            ):
                raise InvalidConfig(
                    f"profile {self.name!r}: {name} must be a number within {low} .. {high}, got {value!r}"
                )
        if not isinstance(self.stairs_allowed, bool):
            raise InvalidConfig(f"profile {self.name!r}: stairs_allowed must be true or false")
        if not isinstance(self.name, str) or not self.name:
            raise InvalidConfig("profile: name must be a non-empty string")

    @property
    def radius_m(self) -> float:
        """Half the width: the horizontal clearance the actor needs around its centre line."""
        return self.width_m / 2


#: the profiles of docs/architecture.md; 0.21 m is the Bouwbesluit maximum riser
BUILTIN_PROFILES: dict[str, ActorProfile] = {
    "person": ActorProfile("person", 0.50, 1.80, MAX_RISER_M, True, 1.3, 0.6),
    "firefighter": ActorProfile("firefighter", 0.80, 2.00, MAX_RISER_M, True, 1.0, 0.5),
    "wheelchair": ActorProfile("wheelchair", 0.90, 1.50, 0.03, False, 1.0, 0.5),
}

_FIELDS = tuple(f.name for f in dataclasses.fields(ActorProfile))


def profile_from_dict(values: dict[str, object], *, default_name: str = "custom") -> ActorProfile:
    """Build a profile from a mapping; a ``base`` key names a built-in profile supplying missing fields.

    Raises
    ------
    InvalidConfig
        Unknown keys, missing fields without a base, or values outside their limits.
    UnknownProfile
        ``base`` is not a built-in profile.
    """
    values = dict(values)
    base_name = values.pop("base", None)
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise InvalidConfig(f"profile: unknown field(s) {unknown}; allowed: {list(_FIELDS)} and 'base'")
    merged: dict[str, object] = {"name": default_name}
    if base_name is not None:
        if base_name not in BUILTIN_PROFILES:
            raise UnknownProfile(f"profile base {base_name!r} is not one of {sorted(BUILTIN_PROFILES)}")
        merged.update(dataclasses.asdict(BUILTIN_PROFILES[str(base_name)]))
        merged["name"] = default_name
    merged.update(values)
    missing = [f for f in _FIELDS if f not in merged]
    if missing:
        raise InvalidConfig(f"profile: missing field(s) {missing}; give them or a 'base' profile")
    return ActorProfile(**merged)  # type: ignore[arg-type]


def load_profile(name_or_path: str | Path) -> ActorProfile:
    """A built-in profile by name, or a custom profile from a JSON file.

    Parameters
    ----------
    name_or_path
        ``person``, ``firefighter``, ``wheelchair`` or the path of a JSON object with the fields of
        :class:`ActorProfile` (``name`` optional, defaulting to the file stem; ``base`` optional).

    Raises
    ------
    UnknownProfile
        Neither a built-in name nor a readable file.
    InvalidConfig
        The file is not a JSON object of valid profile fields.
    """
    key = str(name_or_path)
    if key in BUILTIN_PROFILES:
        return BUILTIN_PROFILES[key]
    path = Path(key)
    if not path.is_file():
        raise UnknownProfile(
            f"unknown profile {key!r}: use one of {sorted(BUILTIN_PROFILES)} "
            f"or the path of a JSON profile file"
        )
    try:
        values = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidConfig(f"profile file {path}: not readable JSON ({exc})") from exc
    if not isinstance(values, dict):
        raise InvalidConfig(f"profile file {path}: expected a JSON object of profile fields")
    return profile_from_dict(values, default_name=path.stem)
