"""Tests of the scene's [steady] section: the one-of rule of angular_velocity, slip_ratio and
moment, its checks, and old run folders (no [steady] table) loading and resuming."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from fenics_rolling.scene import Steady, SceneError, load_scene, scene_to_dict, scene_to_toml

ONE_OF = "give exactly one of steady.angular_velocity, steady.slip_ratio, steady.moment"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_default_gives_the_slip_ratio() -> None:
    steady = load_scene().steady
    assert (steady.mode, steady.value) == ("slip_ratio", 0.0)
    assert steady.angular_velocity == steady.moment == "none"
    assert (steady.speed, steady.modes, steady.continuation_steps) == (1.0, 12, 4)
    assert isinstance(steady.modes, int) and isinstance(steady.continuation_steps, int)


def test_setting_one_replaces_the_defaults_slip_ratio() -> None:
    steady = load_scene(None, ["steady.moment=1450"]).steady
    assert (steady.mode, steady.value) == ("moment", 1450.0)
    assert isinstance(steady.value, float)
    assert steady.slip_ratio == steady.angular_velocity == "none"


def test_a_file_giving_angular_velocity_only(tmp_path: Path) -> None:
    steady = load_scene(write(tmp_path, "[steady]\nangular_velocity = 3\nspeed = -0.9\n")).steady
    assert (steady.mode, steady.value, steady.speed) == ("angular_velocity", 3.0, -0.9)
    assert steady.slip_ratio == steady.moment == "none"


def test_the_overrides_replace_the_files_choice(tmp_path: Path) -> None:
    """The file and the --set overrides are two layers: what --set names wins, and a resolved
    scene written back (all three keys) takes an override of another key."""
    path = write(tmp_path, "[steady]\nslip_ratio = 0.01\n")
    assert load_scene(path, ["steady.angular_velocity=2.5"]).steady.mode == "angular_velocity"
    resolved = write(tmp_path, scene_to_toml(load_scene()))
    assert load_scene(resolved, ["steady.moment=-20"]).steady.value == -20.0
    assert load_scene(resolved) == load_scene()


def test_two_numbers_are_refused_naming_both(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as info:
        load_scene(None, ["steady.moment=1450", "steady.slip_ratio=0.002"])
    assert str(info.value) == (
        f"steady.moment = 1450.0: {ONE_OF} (steady.slip_ratio = 0.002 is given too)")
    assert info.value.key == "steady.moment"
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, "[steady]\nangular_velocity = 3.0\nslip_ratio = 0.1\n"))
    assert str(info.value) == (
        f"steady.slip_ratio = 0.1: {ONE_OF} (steady.angular_velocity = 3.0 is given too)")


def test_none_at_all_is_refused() -> None:
    with pytest.raises(SceneError) as info:
        load_scene(None, ["steady.slip_ratio=none"])
    assert str(info.value) == (
        "steady.angular_velocity = steady.slip_ratio = steady.moment = 'none': "
        f"{ONE_OF} as a number")


@pytest.mark.parametrize(("override", "message"), [
    ("steady.slip_ratio=1.5", "steady.slip_ratio = 1.5: must be in (-1, 1)"),
    ("steady.slip_ratio=-1", "steady.slip_ratio = -1.0: must be in (-1, 1)"),
    ("steady.modes=0", "steady.modes = 0: must be >= 1"),
    ("steady.modes=2.5", "steady.modes = 2.5: must be an integer"),
    ("steady.max_frequency=0", "steady.max_frequency = 0.0: must be in (0, 100000]"),
    ("steady.max_frequency=1e6", "steady.max_frequency = 1000000.0: must be in (0, 100000]"),
    ("steady.max_frequency=none", "steady.max_frequency = 'none': must be a number"),
    ("steady.continuation_steps=0", "steady.continuation_steps = 0: must be >= 1"),
    ("steady.moment=fast", "steady.moment = 'fast': must be 'none' or a number"),
    ("steady.angular_velocity=true", "steady.angular_velocity = true: must be a number"),
    ("steady.moment=inf", "steady.moment = inf: must be a finite number"),
    ("steady.speed=none", "steady.speed = 'none': must be a number"),
    ("steady.speed=nan", "steady.speed = nan: must be a finite number"),
])
def test_bad_values(override: str, message: str) -> None:
    with pytest.raises(SceneError) as info:
        load_scene(None, [override])
    assert str(info.value) == message


def test_a_slip_ratio_standing_still_is_refused_naming_what_to_give() -> None:
    """At v = 0 the ratio (v - omega h)/max(|v|, |omega h|) is 0 or -1/+1: no other value has
    a state (the search for omega would walk for ever); 0 itself is the wheel at rest."""
    with pytest.raises(SceneError) as info:
        load_scene(None, ["steady.speed=0", "steady.slip_ratio=-0.01"])
    assert str(info.value) == (
        "steady.slip_ratio = -0.01: at steady.speed = 0 the slip ratio is 0 (no spin) or -1/+1 "
        "(any spin); give steady.slip_ratio = 0, or steady.angular_velocity or steady.moment")
    assert load_scene(None, ["steady.speed=0", "steady.slip_ratio=0"]).steady.value == 0.0


def test_direct_construction_is_validated() -> None:
    steady = load_scene().steady
    with pytest.raises(SceneError, match=r"^steady.moment = 1.0: give exactly one of"):
        dataclasses.replace(steady, moment=1.0)
    replaced = dataclasses.replace(steady, moment=1, slip_ratio="none")
    assert isinstance(replaced, Steady) and (replaced.mode, replaced.value) == ("moment", 1.0)


def test_a_run_json_scene_without_steady_loads_and_resumes() -> None:
    """An older run.json's scene has no [steady] table: the default fills it in; the steady
    keys are resumable, so neither an old checkpoint nor a --set of them refuses a resume."""
    from fenics_rolling import checkpoint

    stored = scene_to_dict(load_scene())
    old = {name: table for name, table in stored.items() if name != "steady"}
    assert load_scene(None, [], data=old) == load_scene()
    new = load_scene(None, ["steady.moment=1450", "steady.modes=3"], data=stored)
    assert (new.steady.mode, new.steady.modes) == ("moment", 3)
    state = {"scene": checkpoint._fingerprint(load_scene())}   # as an old checkpoint's
    assert not any(key.startswith("steady.") for key in state["scene"])
    checkpoint.check_scene(state, new, "DIR")   # does not raise
    assert {f"steady.{f.name}" for f in dataclasses.fields(Steady)} <= set(checkpoint.RESUMABLE)
