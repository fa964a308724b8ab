"""Tests of fenics_rolling.scene (pure Python, no dolfinx)."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import pytest

from fenics_rolling.scene import (
    SECTIONS,
    Scene,
    SceneError,
    load_scene,
    scene_to_dict,
    scene_to_toml,
)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_default_scene_loads() -> None:
    scene = load_scene()
    assert isinstance(scene, Scene)
    assert scene.wheel.outer_radius == 0.3
    assert scene.wheel.hub_radius == 0.18
    assert scene.mesh.degree == 2 and isinstance(scene.mesh.degree, int)
    assert scene.material.young_modulus == 5.0e6
    assert scene.friction.law == "arctan"
    assert scene.loads.axle_force == -4700.0
    assert scene.time.integrator == "generalized-alpha"
    assert scene.time.settle_damping == "auto"
    assert scene.model.kind == "nonlinear"
    assert scene.output.probes == ((0.0, 0.0), (0.0, 0.02), (0.3, 0.3))
    assert scene.output.fields is True
    assert scene.solver.snes_type == "auto"
    assert scene.reference_centre == (0.0, 0.3)


def test_default_toml_is_complete_and_commented() -> None:
    text = (Path(__file__).parents[1] / "fenics_rolling" / "scenes" / "default.toml").read_text()
    data = tomllib.loads(text)
    assert list(data) == list(SECTIONS)
    for name, cls in SECTIONS.items():
        assert set(data[name]) == {f.name for f in dataclasses.fields(cls)}
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert "#" in line, f"no unit comment: {line}"


def test_frozen() -> None:
    scene = load_scene()
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.wheel.outer_radius = 1.0  # type: ignore[misc]


def test_missing_keys_take_defaults_and_ints_become_floats(tmp_path: Path) -> None:
    path = write(tmp_path, "[wheel]\nouter_radius = 1\nhub_radius = 0.5\n[time]\ndt = 1\n")
    scene = load_scene(path)
    assert scene.wheel.outer_radius == 1.0 and isinstance(scene.wheel.outer_radius, float)
    assert isinstance(scene.time.dt, float)
    assert scene.wheel.initial_gap == 0.0
    assert scene.material == load_scene().material
    assert scene.reference_centre == (0.0, 1.0)


def test_empty_file_is_default(tmp_path: Path) -> None:
    assert load_scene(write(tmp_path, "")) == load_scene()


def test_round_trip(tmp_path: Path) -> None:
    scene = load_scene(
        None,
        [
            "material.poisson_ratio=0.1234567890123456789",
            "bedding.level=-0.1",
            "wheel.initial_gap=0.001",
            "time.settle_damping=12.5",
            "time.integrator=newmark",
            "output.probes=[]",
            "output.fields=false",
            "loads.moment=1e300",
        ],
    )
    text = scene_to_toml(scene)
    assert load_scene(write(tmp_path, text)) == scene
    assert load_scene(write(tmp_path, scene_to_toml(load_scene()))) == load_scene()


def test_scene_to_dict_is_plain_json() -> None:
    scene = load_scene()
    data = scene_to_dict(scene)
    assert data["output"]["probes"] == [[0.0, 0.0], [0.0, 0.02], [0.3, 0.3]]
    assert json.loads(json.dumps(data)) == data
    assert list(data) == list(SECTIONS)


def test_overrides_are_typed() -> None:
    scene = load_scene(
        None,
        [
            "mesh.degree=1",
            "time.dt=1e-3",
            "model.kind=nonlinear",
            "friction.law = none",
            "output.probes=[[0.0,0.0]]",
            "output.fields=false",
            "time.settle_damping=auto",
            'solver.snes_type="newtonls"',
            "loads.moment=2",
        ],
    )
    assert scene.mesh.degree == 1 and isinstance(scene.mesh.degree, int)
    assert scene.time.dt == 1e-3
    assert scene.friction.law == "none"
    assert scene.output.probes == ((0.0, 0.0),)
    assert scene.output.fields is False
    assert scene.time.settle_damping == "auto"
    assert scene.solver.snes_type == "newtonls"
    assert scene.loads.moment == 2.0 and isinstance(scene.loads.moment, float)


def test_overrides_apply_after_file_and_in_order(tmp_path: Path) -> None:
    path = write(tmp_path, "[time]\ndt = 0.004\n")
    assert load_scene(path).time.dt == 0.004
    assert load_scene(path, ["time.dt=0.001"]).time.dt == 0.001
    assert load_scene(path, ["time.dt=0.001", "time.dt=0.003"]).time.dt == 0.003


BAD_FILES = [
    ("[wheel]\nradius = 0.3\n", "unknown key 'wheel.radius' (allowed: hub_radius, initial_gap, "
     "outer_radius, width)"),
    ("[foo]\nx = 1\n", "unknown section 'foo' (allowed: "),
    ("wheel = 3\n", "wheel = 3: must be a table"),
    ('[mesh]\ndegree = "two"\n', "mesh.degree = 'two': must be an integer"),
    ("[mesh]\ndegree = 2.0\n", "mesh.degree = 2.0: must be an integer"),
    ("[mesh]\ndegree = 3\n", "mesh.degree = 3: must be one of 1, 2"),
    ("[mesh]\ndim = 4\n", "mesh.dim = 4: must be one of 2, 3"),
    ("[wheel]\nwidth = 0.0\n", "wheel.width = 0.0: must be > 0"),
    ("[loads]\nlateral_force = 10.0\n", "loads.lateral_force = 10.0: must be 0 in 2D"),
    ("[steady]\nslip_angle = 0.01\n", "steady.slip_angle = 0.01: must be 0 in 2D"),
    ("[mesh]\ndim = 3\n[model]\nsides = \"plane-strain\"\n[steady]\nslip_angle = 0.01\n",
     "steady.slip_angle = 0.01: must be 0 in 2D and with model.sides = 'plane-strain'"),
    ("[steady]\nslip_angle = 1.6\n", "steady.slip_angle = 1.6: must be in (-1.570796327, 1.570796327)"),
    ("[mesh]\nmirrored = true\n", "mesh.mirrored = true: must be false in 2D"),
    ('[model]\nsides = "plane-strain"\n', "model.sides = 'plane-strain': must be 'free' in 2D"),
    ('[model]\nsides = "fixed"\n', "model.sides = 'fixed': must be one of"),
    ('[solver]\nlinear_solver = "cg"\n', "solver.linear_solver = 'cg': must be one of"),
    ("[mesh]\nsize = 0.1\n", "mesh.size = 0.1: must be <= (wheel.outer_radius"),
    ("[wheel]\nhub_radius = 0.3\n", "wheel.hub_radius = 0.3: must be < wheel.outer_radius"),
    ("[wheel]\nouter_radius = [0.3]\n", "wheel.outer_radius = [0.3]: must be a number"),
    ("[bedding]\nmodulus = -1.0\n", "bedding.modulus = -1.0: must be > 0"),
    ("[material]\npoisson_ratio = 0.5\n", "material.poisson_ratio = 0.5: must be in (-1, 0.5)"),
    ("[material]\ndensity = true\n", "material.density = true: must be a number"),
    ("[material]\ndensity = nan\n", "material.density = nan: must be a finite number"),
    ("[loads]\nmoment = inf\n", "loads.moment = inf: must be a finite number"),
    ("[time]\ndt = 0.0\n", "time.dt = 0.0: must be > 0"),
    ("[time]\ndt = -1e-3\n", "time.dt = -0.001: must be > 0"),
    ("[time]\ndt_min = 0.01\n", "time.dt_min = 0.01: must be <= time.dt"),
    ("[time]\nsettle_time = 0.01\n", "time.settle_time = 0.01: must be >= loads.ramp_time"),
    ('[time]\nintegrator = "euler"\n',
     "time.integrator = 'euler': must be one of 'generalized-alpha', 'newmark'"),
    ("[time]\nrho_inf = 1.5\n", "time.rho_inf = 1.5: must be in [0, 1]"),
    ('[time]\nsettle_damping = "fast"\n', "time.settle_damping = 'fast': must be 'auto'"),
    ("[time]\nsettle_damping = -1\n", "time.settle_damping = -1.0: must be >= 0"),
    ('[model]\nkind = "small-strain"\n', "model.kind = 'small-strain': must be one of "
     "'nonlinear', 'linear', 'linear-corotational'"),
    ('[friction]\nlaw = "kalker"\n', "friction.law = 'kalker': must be one of 'arctan', "
     "'coulomb', 'stribeck', 'stribeck-arctan', 'none'"),
    ("[friction]\nstatic_coefficient = -0.1\n", "friction.static_coefficient = -0.1: must be >= 0"),
    ('[friction]\nstick_stiffness = "stiff"\n',
     "friction.stick_stiffness = 'stiff': must be 'auto' or a number"),
    ("[friction]\nstribeck_velocity = 0\n", "friction.stribeck_velocity = 0.0: must be > 0"),
    ('[friction]\nlaw = "coulomb"\n[solver]\ncontact_quadrature = "gauss"\n',
     "solver.contact_quadrature = 'gauss': must be 'nodal' or 'auto' with friction.law = "
     "'coulomb'"),
    ("[output]\nevery = 0\n", "output.every = 0: must be >= 1"),
    ("[output]\nfields = 1\n", "output.fields = 1: must be true or false"),
    ("[output]\nprobes = [[1.0, 1.0]]\n",
     "output.probes[0] = [1.0, 1.0]: must lie in the wheel (distance from the centre (0, 0.3) "
     "between hub_radius 0.18 and outer_radius 0.3)"),
    ("[output]\nprobes = [[0.0, 0.3]]\n", "output.probes[0] = [0.0, 0.3]: must lie in the wheel"),
    ("[output]\nprobes = [[1.0]]\n", "output.probes[0] = [1.0]: must be an [x, y] pair"),
    ('[output]\nprobes = [[0.0, "a"]]\n', "output.probes[0][1] = 'a': must be a number"),
    ("[output]\nprobes = 1.0\n", "output.probes = 1.0: must be 'auto' or a list of [x, y] pairs"),
    ('[solver]\nsnes_type = "ksponly"\n', "solver.snes_type = 'ksponly'"),
    ("[solver]\nmax_retries = -1\n", "solver.max_retries = -1: must be >= 0"),
]


@pytest.mark.parametrize(("text", "message"), BAD_FILES)
def test_bad_file_values(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, text))
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_probe_message_exact(tmp_path: Path) -> None:
    text = "[output]\nprobes = [[0.0, 0.0], [0.0, 0.02], [1.0, 1.0]]\n"
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, text))
    assert str(info.value) == (
        "output.probes[2] = [1.0, 1.0]: must lie in the wheel (distance from the centre (0, 0.3) "
        "between hub_radius 0.18 and outer_radius 0.3)"
    )


def test_probes_follow_the_reference_centre() -> None:
    scene = load_scene(None, ["bedding.level=1", "output.probes=[[0, 1.0], [0.2, 1.3]]"])
    assert scene.output.probes == ((0.0, 1.0), (0.2, 1.3))
    with pytest.raises(SceneError, match=r"centre \(0, 1.3\)"):
        load_scene(None, ["bedding.level=1", "output.probes=[[0.0, 0.0]]"])


BAD_OVERRIDES = [
    ("abc", "--set 'abc': expected section.key=value"),
    ("time.dt", "--set 'time.dt': expected section.key=value"),
    ("dt=1", "--set 'dt=1': expected section.key=value"),
    ("a.b.c=1", "--set 'a.b.c=1': expected section.key=value"),
    ("foo.bar=1", "unknown section 'foo'"),
    ("wheel.radius=1", "unknown key 'wheel.radius'"),
    ("time.dt=fast", "time.dt = 'fast': must be a number"),
    ("time.dt=true", "time.dt = true: must be a number"),
    ("time.dt=nan", "time.dt = nan: must be a finite number"),
    ("mesh.degree=1.5", "mesh.degree = 1.5: must be an integer"),
    ("time.integrator=euler",
     "time.integrator = 'euler': must be one of 'generalized-alpha', 'newmark'"),
    ("output.probes=[[5.0, 5.0]]", "output.probes[0] = [5.0, 5.0]: must lie in the wheel"),
]


@pytest.mark.parametrize(("override", "message"), BAD_OVERRIDES)
def test_bad_overrides(override: str, message: str) -> None:
    with pytest.raises(SceneError) as info:
        load_scene(None, [override])
    assert message in str(info.value)


def test_missing_file_and_bad_syntax(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="nope.toml") as info:
        load_scene(tmp_path / "nope.toml")
    assert "\n" not in str(info.value)
    with pytest.raises(SceneError, match=r"invalid TOML in '.*scene.toml': .*line 2") as info:
        load_scene(write(tmp_path, "[wheel]\nouter_radius = \n"))
    assert "\n" not in str(info.value)


def test_overrides_must_not_be_a_string() -> None:
    with pytest.raises(TypeError):
        load_scene(None, "time.dt=1e-3")


def test_direct_construction_is_validated() -> None:
    scene = load_scene()
    with pytest.raises(SceneError, match=r"time.dt_min = 0.1: must be <= time.dt"):
        dataclasses.replace(scene.time, dt_min=0.1)
    with pytest.raises(SceneError, match=r"mesh.size = 0.5"):
        dataclasses.replace(scene, mesh=dataclasses.replace(scene.mesh, size=0.5))


def test_lame_constants() -> None:
    overrides = ["material.young_modulus=2.6", "material.poisson_ratio=0.3"]
    material = load_scene(None, overrides).material
    assert material.lame_mu == pytest.approx(1.0)
    assert material.lame_lambda == pytest.approx(1.5)
    from fenics_rolling.physics.materials import lame_constants

    assert (material.lame_lambda, material.lame_mu) == lame_constants(2.6, 0.3)


def test_every_key_declares_its_unit_and_check() -> None:
    """Each field carries its unit (scene_to_toml's comment) and the check that validates it."""
    for cls in SECTIONS.values():
        for f in dataclasses.fields(cls):
            assert isinstance(f.metadata["unit"], str) and f.metadata["unit"], f.name
            assert callable(f.metadata["check"]), f.name
    assert {f.name: f.metadata["unit"] for f in dataclasses.fields(SECTIONS["loads"])}[
        "moment"] == "N m/m"


@pytest.mark.parametrize(("overrides", "message"), [
    (["mesh.degree=3", "mesh.tread_size=0.05"], "mesh.tread_size = 0.05: must be <= mesh.size"),
    (["mesh.dim=4", "mesh.tread_size=0"], "mesh.tread_size = 0.0: must be > 0"),
    (["time.settle_time=0", "time.dt_min=0.01"], "time.dt_min = 0.01: must be <= time.dt"),
    (["time.dt=0", "time.initial_speed=nan"], "time.initial_speed = nan: must be a finite"),
    (["time.settle_damping=fast", "time.rho_inf=2"], "time.rho_inf = 2.0: must be in [0, 1]"),
    (["wheel.hub_radius=0.4", "wheel.width=0"], "wheel.width = 0.0: must be > 0"),
])
def test_first_error_reported(overrides: list[str], message: str) -> None:
    """With several invalid keys in a section the first one in the order of the checks (not
    always the order of the keys) is reported."""
    with pytest.raises(SceneError) as info:
        load_scene(None, overrides)
    assert str(info.value).startswith(message)


def test_defaults_follow_the_users_wheel_and_mesh() -> None:
    """The default probes are placed on the user's wheel (the lowest tread point, a sixth of
    the tyre above it, the foremost tread point) and the default tread size is half the user's
    mesh size: a smaller wheel or a finer mesh needs no other key (issue 15 found both
    stopping the run on keys the user never set)."""
    scene = load_scene(None, ["wheel.outer_radius=0.25", "mesh.size=0.006"])
    cx, cy = scene.reference_centre
    assert scene.mesh.tread_size == 0.003
    assert scene.output.probes == ((cx, cy - 0.25), (cx, cy - 0.25 + 0.07 / 6), (cx + 0.25, cy))
    raised = load_scene(None, ["bedding.level=1.0", "wheel.initial_gap=0.01"])
    assert raised.output.probes[0] == (0.0, 1.01)          # on the tread, above the gap
    assert load_scene(None, ["mesh.tread_size=0.005"]).mesh.tread_size == 0.005


def test_an_error_on_a_default_says_so_and_what_to_set() -> None:
    """A default that conflicts with the user's values is named as a default, with the key to
    set; an error on a key the user set reads as before."""
    with pytest.raises(SceneError) as info:
        load_scene(None, ["wheel.outer_radius=0.2"])
    assert str(info.value) == (
        "mesh.size = 0.018: must be <= (wheel.outer_radius - wheel.hub_radius)/2 = 0.01 "
        "(mesh.size is the default's value, not one you set: set mesh.size to change it)")
    with pytest.raises(SceneError) as info:
        load_scene(None, ["wheel.outer_radius=0.2", "mesh.size=0.05"])
    assert str(info.value).endswith("= 0.01")
    with pytest.raises(SceneError) as info:
        load_scene(None, ["mesh.tread_size=fast"])
    assert str(info.value) == "mesh.tread_size = 'fast': must be 'auto' or a number"


def test_one_scene_is_one_wheel_in_2d_and_3d(tmp_path: Path) -> None:
    """Loads are per metre of width in 2D and 3D alike (``loads.basis``): a 3D scene's model
    gets them times the width (its own basis, totals), and a scene of totals gets them divided
    by the width in 2D. Exact: one multiplication (or division) each."""
    from fenics_rolling.scene import WIDTH_LOADS

    keys = [f"loads.{key}={value}" for key, value in zip(
        WIDTH_LOADS, (3000.0, 5.0, 1450.0, 200.0, -4700.0, 0.0, 100.0))]
    keys += ["loads.axle_force_frequency=10.0", "wheel.width=0.25"]
    flat = load_scene(None, keys)
    solid = load_scene(None, keys + ["mesh.dim=3", "loads.lateral_force=40.0"])
    assert flat.loads.basis == "per-width" and solid.loads.basis == "total"
    for key in WIDTH_LOADS:
        expected = 40.0 if key == "lateral_force" else getattr(flat.loads, key)
        assert getattr(solid.loads, key) == expected * 0.25, key
    assert solid.loads.gravity == flat.loads.gravity
    assert solid.loads.axle_force_frequency == 10.0
    # totals in 2D: divided by the width
    totals = load_scene(None, ["loads.basis=total", "loads.axle_load=750.0", "wheel.width=0.25"])
    assert totals.loads.axle_load == 3000.0 and totals.loads.basis == "per-width"
    # a built scene written out and read back is the same scene (its basis is written)
    again = load_scene(write(tmp_path, scene_to_toml(solid)))
    assert again == solid
    with pytest.raises(SceneError, match=r"loads.basis = 'perwidth': must be one of"):
        load_scene(None, ["loads.basis=perwidth"])


def test_an_old_3d_scene_file_is_read_as_totals_with_a_note(tmp_path: Path) -> None:
    """A file that says mesh.dim = 3 and gives loads without loads.basis was written when 3D
    loads were totals: they stay totals (the keys it does not give keep the per-width default
    times the width), and a one-line note says so; not a silent change of its physics."""
    path = write(tmp_path, "[mesh]\ndim = 3\n[wheel]\nwidth = 0.2\n[loads]\naxle_load = 600.0\n")
    notes: list[str] = []
    scene = load_scene(path, ["loads.moment=290.0"], notes=notes)
    assert scene.loads.axle_load == 600.0 and scene.loads.moment == 290.0
    assert scene.loads.axle_force == -4700.0 * 0.2
    assert len(notes) == 1 and "\n" not in notes[0]
    assert "loads.axle_load, loads.moment without loads.basis: read as totals" in notes[0]
    with pytest.warns(UserWarning, match="read as totals"):
        load_scene(path)
    # saying the basis, or a 2D file made 3D by --set (its loads per width, as in 2D): no note
    for text, overrides, load in (
            ("[mesh]\ndim = 3\n[loads]\nbasis = \"total\"\naxle_load = 600.0\n", [], 600.0),
            ("[loads]\naxle_load = 3000.0\n", ["mesh.dim=3"], 3000.0 * 0.2)):
        notes = []
        assert load_scene(write(tmp_path, text), overrides, notes=notes).loads.axle_load \
            == pytest.approx(load, rel=1e-15)
        assert notes == []


def test_the_patch_refinement_keys() -> None:
    """mesh.patch_size: 'none' (the default) or a size <= mesh.tread_size; patch_distance
    'auto' is 3 times the larger of the Winkler and Hertz half-widths (default wheel: the
    Winkler one, (3 W R / (2 k))^(1/3) with W = 3000 N/m + the tyre's weight); the fine zone
    and its grading must end short of the hub. One line each, naming the key."""
    assert load_scene(None, []).mesh.patch_size == "none"
    scene = load_scene(None, ["mesh.patch_size=0.003"])
    weight = 3000.0 + 9.81 * 1100.0 * math.pi * (0.3**2 - 0.18**2)
    winkler = (1.5 * weight * 0.3 / 1e8) ** (1.0 / 3.0)
    assert scene.mesh.patch_distance == pytest.approx(3.0 * winkler, rel=1e-12)
    assert load_scene(None, ["mesh.patch_size=0.003", "mesh.patch_distance=0.05"]
                      ).mesh.patch_distance == 0.05
    for overrides, message in (
            (["mesh.patch_size=0.01"], "mesh.patch_size = 0.01: must be 'none' or <= "
                                       "mesh.tread_size (0.009)"),
            (["mesh.patch_size=0"], "mesh.patch_size = 0.0: must be > 0"),
            (["mesh.patch_size=fine"], "mesh.patch_size = 'fine': must be 'none' or a number"),
            (["mesh.patch_size=0.003", "mesh.patch_distance=0.11"],
             "mesh.patch_distance = 0.11: with its grading to mesh.tread_size (0.13 m in all) "
             "must end short of the hub")):
        with pytest.raises(SceneError) as info:
            load_scene(None, overrides)
        assert str(info.value).startswith(message), str(info.value)
