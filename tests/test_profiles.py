"""Actor profiles: built-ins, custom JSON files and their validation."""

from __future__ import annotations

import json

import pytest

from app.errors import InvalidConfig, OctonavError, UnknownProfile
from app.profiles import BUILTIN_PROFILES, ActorProfile, load_profile, profile_from_dict


@pytest.mark.parametrize(
    ("name", "width", "height", "step", "stairs"),
    [
        ("person", 0.50, 1.80, 0.21, True),
        ("firefighter", 0.80, 2.00, 0.21, True),
        ("wheelchair", 0.90, 1.50, 0.03, False),
    ],
)
def test_builtin_profiles_match_the_architecture_table(
    name: str, width: float, height: float, step: float, stairs: bool
) -> None:
    profile = load_profile(name)
    assert (profile.width_m, profile.height_m, profile.max_step_m, profile.stairs_allowed) == (
        width,
        height,
        step,
        stairs,
    )
    assert profile.radius_m == pytest.approx(width / 2)
    assert profile.stair_speed_mps < profile.walking_speed_mps


def test_custom_profile_from_json(tmp_path) -> None:
    path = tmp_path / "stretcher.json"
    path.write_text(
        json.dumps(
            {
                "width_m": 1.2,
                "height_m": 1.9,
                "max_step_m": 0.18,
                "stairs_allowed": True,
                "walking_speed_mps": 0.8,
                "stair_speed_mps": 0.3,
            }
        )
    )
    profile = load_profile(path)
    assert profile == ActorProfile("stretcher", 1.2, 1.9, 0.18, True, 0.8, 0.3)


def test_custom_profile_inherits_missing_fields_from_base(tmp_path) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"name": "crutches", "base": "person", "stairs_allowed": False}))
    profile = load_profile(str(path))
    assert profile.name == "crutches" and not profile.stairs_allowed
    assert profile.width_m == BUILTIN_PROFILES["person"].width_m


def test_profiles_are_hashable_for_the_graph_cache() -> None:
    assert len({load_profile("person"), load_profile("person"), load_profile("wheelchair")}) == 2


def test_unknown_profile_name_is_unknown_profile_and_a_key_error() -> None:
    with pytest.raises(UnknownProfile, match="person") as info:
        load_profile("astronaut")
    assert isinstance(info.value, KeyError) and isinstance(info.value, OctonavError)


@pytest.mark.parametrize(
    "values",
    [
        {"base": "person", "width_m": -1.0},
        {"base": "person", "height_m": float("nan")},
        {"base": "person", "max_step_m": 2.0},
        {"base": "person", "stairs_allowed": "yes"},
        {"base": "person", "walking_speed_mps": "fast"},
        {"base": "person", "wingspan_m": 2.0},
        {"width_m": 0.5},
    ],
)
def test_invalid_custom_profiles_raise_invalid_config(values: dict[str, object]) -> None:
    with pytest.raises(InvalidConfig):
        profile_from_dict(values)


def test_unknown_base_is_unknown_profile() -> None:
    with pytest.raises(UnknownProfile):
        profile_from_dict({"base": "robot"})


@pytest.mark.parametrize("content", ["{not json", "[1, 2]"])
def test_unreadable_profile_file_raises_invalid_config(tmp_path, content: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InvalidConfig, match="bad.json"):
        load_profile(path)
