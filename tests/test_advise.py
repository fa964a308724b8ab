"""The model advisor (``fenics-rolling advise``): its targets, Richardson's estimate, its rules,
and its advice on a real calibration of a small stiff rolling wheel."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from fenics_rolling import advise, run_folder, study
from fenics_rolling.scene import load_scene

ROOT = pathlib.Path(__file__).resolve().parent.parent
serial = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


# -- targets -----------------------------------------------------------------------------------
def test_targets_relative_and_absolute():
    t = advise.Target.parse("friction_ratio=1%")
    assert (t.quantity, t.tolerance, t.relative) == ("friction_ratio", 0.01, True)
    assert t.allowed(-0.5) == pytest.approx(0.005)
    t = advise.Target.parse("slip_velocity=2e-3")
    assert (t.tolerance, t.relative, t.allowed(10.0)) == (2e-3, False, 2e-3)


@pytest.mark.parametrize(("args", "message"), [
    (["--target", "mu=1%"], "the quantity must be one of slip_velocity, tangential_force"),
    (["--target", "z1=-1%"], "the tolerance must be a number > 0"),
    (["--target", "z1=0"], "the tolerance must be a number > 0"),
    (["--target", "z1=abc"], "the tolerance must be a number > 0"),
    (["--target", "z1"], "as quantity=tolerance"),
    ([], "give at least one --target"),
    (["--target", "z1=1%", "--target", "z1=2%"], "each quantity once"),
    (["--target", "z1=1%", "--set", "mesh.degree=3"], "scene error: mesh.degree = 3"),
    (["--target", "z1=1%", "--calibration-time", "5"], "--calibration-time 5: must be > 0"),
    (["--target", "z1=1%", "--fix", "colour"], "invalid choice: 'colour'"),
    (["--target", "z1=1%", "--slowest-mode", "0"], "--slowest-mode 0: must be a frequency > 0"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, capsys, tmp_path):
    assert advise.main([*args, "--out", str(tmp_path / "a")]) == advise.BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fenics-rolling advise: ")
    assert message in err
    assert not (tmp_path / "a").exists()


def test_an_out_folder_holding_files_is_one_line_and_exit_2(capsys, tmp_path):
    """An --out that holds files is refused before any run, in one line (not the study's
    line and then the advisor's), naming --force and --reuse; the file is kept."""
    (tmp_path / "kept.txt").write_text("mine")
    assert advise.main(["--target", "z1=1%", "--out", str(tmp_path)]) == advise.BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--force" in err and "--reuse" in err
    assert (tmp_path / "kept.txt").read_text() == "mine"
    assert not (tmp_path / "calibration").exists()


@serial
def test_bad_target_from_the_command_line():
    """The same through the console command: exit status 2, one line, no traceback."""
    result = subprocess.run([sys.executable, "-m", "fenics_rolling", "advise", "--target",
                             "speed=0%"], capture_output=True, text=True, env=study.ENV)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


# -- Richardson's estimate ---------------------------------------------------------------------
@pytest.mark.parametrize("h", [(2.0, 1.0, 0.5), (1.5, 1.0, 0.5)])
@pytest.mark.parametrize("p", [0.7, 1.5])
def test_richardson_recovers_the_limit_and_order(h, p):
    """Q_k = Q* + C h_k^p: the limit and the order come back to round-off, on the ladder's
    ratios and on a capped coarse level (unequal ratios)."""
    q = [3.0 - 0.2 * x**p for x in h]
    star, order, u, observed = advise.extrapolate(h, q)
    assert observed and order == pytest.approx(p, rel=1e-9)
    assert star == pytest.approx(3.0, rel=1e-12)
    assert u == pytest.approx(0.2 * 0.5**p, rel=1e-9)


def test_richardson_without_an_observable_order_assumes_one():
    """Differences that grow (not yet asymptotic), or two levels: p = ORDER_ASSUMED and Q*
    from the finest two; an order above the bound is held to it (a smaller, safer step)."""
    star, order, u, observed = advise.extrapolate((2.0, 1.0, 0.5), (1.0, 1.1, 1.3))
    assert not observed and order == advise.ORDER_ASSUMED
    assert star == pytest.approx(1.5) and u == pytest.approx(0.2)
    star, order, u, observed = advise.extrapolate((1.0, 0.5), (1.0, 1.1))
    assert (star, order, observed) == (pytest.approx(1.2), advise.ORDER_ASSUMED, False)
    _, order, _, _ = advise.extrapolate((2.0, 1.0, 0.5), (1.0 - 0.2 * 2**4, 0.8, 1.0 - 0.2 / 16))
    assert order == advise.ORDER_MAX


# -- the rules, on made-up runs ----------------------------------------------------------------
#: The made-up runs hold their values constant over a 0.1 s drive after the 0.05 s ramp: a
#: slowest mode of 60 Hz puts three of its periods in that window, so that the window itself
#: is no reason to doubt them (``advise_ladder.window_doubt``).
MADE_UP_MODE = 60.0


def fake_case(values: dict, rate: float, tmp: pathlib.Path, warnings=()) -> study.Case:
    """A completed run whose drive (0.1 s) holds the quantities ``values`` constant (z1 rising
    linearly by values["z1"]) and that took ``rate`` s per simulated second."""
    t = np.concatenate([np.linspace(0.0, 0.2, 11), 0.2 + np.linspace(0.01, 0.1, 10)])
    phase = np.array(["settle"] * 11 + ["drive"] * 10)
    drive = phase == "drive"
    series = {"t": t, "phase": phase, "alpha": np.where(drive, t - 0.2, 0.0),
              "omega": np.ones_like(t), "v1": np.full_like(t, values["speed"]),
              "z1": np.where(drive, values["z1"] * (t - 0.2) / 0.1, 0.0) + values["z1"] / 10}
    for q in ("slip_velocity", "tangential_force", "normal_force", "friction_ratio"):
        series[q] = np.full_like(t, values[q])
    meta = {"status": "completed", "warnings": list(warnings), "validity_angle": None,
            "timings": {"total": rate * 0.3, "mesh": 0.0, "jit_and_setup": 0.0}}
    return study.Case([], tmp, "completed", 0, rate * 0.3,
                      run_folder.Run(tmp, meta, series, {}, {}))


def made_up(plan: advise.Plan, tmp: pathlib.Path, width: float = 1.0,
            solid: float = 0.0) -> dict:
    """Made-up calibration runs of a plan: each level's error halving (order 1), the
    linearised kinds off by 0.3 % (corotational) and 20 % (linear), 3D runs off by ``solid``
    from 2D (where the plan calibrates both), cost 4x per level and 5x in 3D."""
    cases = {}
    for name, c in plan.cases().items():
        error = 0.01 * c.factor * (1.0 if c.degree == plan.scene.mesh.degree else 3.0)
        shift = {"nonlinear": 0.0, "linear-corotational": 0.003, "linear": 0.2}[c.kind]
        value = 1.0 + error + shift + (solid if c.dim == 3 and not plan.lateral else 0.0)
        values = {q: value for q in advise.QUANTITIES}
        for q in advise.FORCES:
            values[q] = value * (width if c.dim == 3 else 1.0)
        cost = 10.0 / c.factor**2 * (0.9 if c.kind != "nonlinear" else 1.0) * (
            5.0 if c.dim == 3 else 1.0)
        cases[name] = fake_case(values, cost, tmp)
    return cases


def test_a_scene_with_a_lateral_force_is_never_advised_2d(tmp_path):
    """2D cannot carry a lateral axle force: the plan calibrates 3D only, and the 2D
    candidate is rejected with that reason, whatever the targets."""
    scene = load_scene(ROOT / "demos/scenes/lateral_3d.toml")
    plan = advise.Plan(scene, 0.1, MADE_UP_MODE)
    assert {c.dim for c in plan.cases().values()} == {3}
    cases = made_up(plan, tmp_path, scene.wheel.width)
    for text in ("speed=50%", "speed=0.1%", "friction_ratio=2%"):
        advice = advise.analyse(plan, cases, [advise.Target.parse(text)])
        chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
        assert chosen["config"]["dim"] == 3, text
        flat = [c for c in advice["candidates"] if c["config"]["dim"] == 2]
        assert flat and all("lateral axle force" in c["reasons"][0] for c in flat)


def test_a_free_sided_tyre_is_advised_2d_only_where_plane_strain_is_close_enough(tmp_path):
    """A 3D scene with free sides: the plan runs 3D on the coarse level beside the 2D ladder.
    Made-up 3D runs 2 % off the 2D ones (the cost of plane strain): for a 5 % target the
    cheaper 2D model is advised, for 1.4 % the 3D one on the fine level (its estimate, the 2D
    ladder's discretisation error there, 1 %, meets it where 2D's 1 % + 2 % does not)."""
    scene = load_scene(None, ["mesh.dim=3", "wheel.width=0.1", "time.drive_time=0.1"])
    plan = advise.Plan(scene, 0.1, MADE_UP_MODE)
    dims = [c.dim for c in plan.cases().values()]
    assert dims.count(3) == 1 and dims.count(2) >= 5
    cases = made_up(plan, tmp_path, 0.1, solid=0.02)
    loose = advise.analyse(plan, cases, [advise.Target.parse("friction_ratio=5%")])
    assert loose["advised"].startswith("2d-")
    tight = advise.analyse(plan, cases, [advise.Target.parse("friction_ratio=1.4%")])
    assert tight["advised"] == "3d-nonlinear-p2-x0.5" and tight["met"]
    flat = [c for c in tight["candidates"] if c["config"]["dim"] == 2 and not c["reasons"]]
    assert flat and not any(c["meets"] for c in flat)


def test_the_advice_on_made_up_runs_follows_its_rules(tmp_path):
    """Made-up runs with known errors (1 % h on the ladder): the corotational kind (0.3 % off)
    is taken for a 3 % target on the coarse level, where its estimate is 2 % + 0.3 % + u* =
    2.8 % and it costs 0.9 of the nonlinear kind; not for 0.1 %, which nothing meets (the most
    accurate is advised); Q* = 1 exactly (order 1 recovered)."""
    plan = advise.Plan(load_scene(None, ["time.drive_time=0.1"]), 0.1, MADE_UP_MODE)
    cases = made_up(plan, tmp_path)
    advice = advise.analyse(plan, cases, [advise.Target.parse("friction_ratio=3%")])
    assert advice["reference"]["friction_ratio"]["value"] == pytest.approx(1.0, rel=1e-9)
    assert advice["advised"] == "2d-linear-corotational-p2-x2"
    tight = advise.analyse(plan, cases, [advise.Target.parse("friction_ratio=0.1%")])
    kinds = {c["config"]["kind"] for c in tight["candidates"] if c["meets"]}
    assert "linear-corotational" not in kinds and not tight["met"]
    assert tight["advised"] == "2d-nonlinear-p2-x0.5"     # the most accurate


# -- a real calibration ------------------------------------------------------------------------
#: A small stiff wheel rolling (demos/scenes/stiff_rolling.toml on the coarsest mesh the wheel
#: allows, dt = 4 ms, a short settle): its strains are ~1e-3, where the corotational kind is
#: within 0.1 % of the nonlinear one on F_N and the speed.
SMALL = ["mesh.size=0.06", "time.dt=4e-3", "time.settle_time=0.08", "loads.ramp_time=0.04",
         "time.drive_time=1.0"]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """One calibration (5 runs, ~15 s) and a fine run of the calibration scene (h and dt a
    quarter of the scene's) to measure the true errors against; advised twice (--reuse)."""
    out = tmp_path_factory.mktemp("advice")
    scene = ROOT / "demos/scenes/stiff_rolling.toml"
    common = [str(scene), "--out", str(out), "--calibration-time", "0.08", "--fix", "degree",
              *[a for o in SMALL for a in ("--set", o)]]
    runs = {}
    for name, targets in (("loose", ["speed=2%", "normal_force=2%"]),
                          ("tight", ["speed=0.1%", "normal_force=0.1%"])):
        code = advise.main([*common, *(a for t in targets for a in ("--target", t)),
                            *(["--reuse"] if runs else [])])
        runs[name] = (code, json.loads((out / "advice.json").read_text()),
                      (out / "advised.toml").read_text())
    plan = advise.Plan(load_scene(scene, SMALL), 0.08)
    fine = advise.Config(2, "nonlinear", 2, 0.25)
    case = study.run_case([*SMALL, *plan.overrides(fine)], out / "fine", scene=scene)
    assert case.completed, case.last_error
    # the same window as the calibration's (after the ramp, SMALL's 0.04 s)
    return runs, advise.measure(case, 1.0, load_scene(scene, SMALL).loads.ramp_time)


@pytest.mark.slow
@serial
def test_the_two_level_ladder_cannot_tell_but_ranks_the_corotational_kind(calibrated):
    """The stiff wheel's mesh is the coarsest the wheel allows: its ladder has two levels and
    cannot check its order, so the advice marks no target as met (issue 28), says why, and
    exits 1 with the finest nonlinear level. Its estimates still rank the candidates: the
    corotational kind is within 2 % on the speed and F_N (``within``), and at 0.1 % it is not.
    advised.toml is a scene that loads, with the full drive."""
    runs, _ = calibrated
    code, loose, toml = runs["loose"]
    assert code == advise.NOT_MET and not loose["met"]
    assert all("cannot check its order" in why for why in loose["cannot_tell"].values())
    assert set(loose["cannot_tell"]) == {"speed=2%", "normal_force=2%"}
    assert loose["advised"] == "2d-nonlinear-p2-x0.5"
    assert any(c["within"] for c in loose["candidates"]
               if c["config"]["kind"] == "linear-corotational" and not c["reasons"])
    assert not any(c["meets"] for c in loose["candidates"])
    scene = load_scene(None, data=__import__("tomllib").loads(toml))
    assert scene.model.kind == "nonlinear" and scene.mesh.degree == 2
    assert scene.time.drive_time == 1.0            # the full drive, not the calibration's
    assert "CANNOT TELL" in toml.splitlines()[1]
    code, tight, _ = runs["tight"]
    assert code == advise.NOT_MET and not tight["met"]
    assert tight["advised"].startswith("2d-nonlinear")
    assert not any(c["within"] for c in tight["candidates"]
                   if c["config"]["kind"] == "linear-corotational")
    # the linear kind: the wheel turns five radians, past its validity angle
    linear = [c for c in loose["candidates"] if c["config"]["kind"] == "linear"]
    assert linear and all("validity angle" in c["reasons"][0] for c in linear)


@pytest.mark.slow
@serial
def test_where_an_estimate_misses_the_true_error_the_advice_says_it_cannot_tell(calibrated):
    """Every run of the calibration (but the linear kind's, rejected by its validity angle),
    against a fine run (h and dt a quarter of the scene's) measured over the same window: where
    its estimated error |Q - Q*| + u* is below its distance to the fine run (the P1 run's F_N
    is, on this two-level ladder, with the window after the ramp), the advice doubts that
    quantity, so no target on it is marked met. Where it does not doubt, the bound holds."""
    runs, fine = calibrated
    advice = runs["loose"][1]
    checked = 0
    for name, run in advice["calibration"]["cases"].items():
        if run["config"]["kind"] == "linear":
            continue
        estimate = next(c for c in advice["candidates"] if c["name"] == name)["errors"]
        for q in advise.QUANTITIES:
            if q in advise.LATERAL:
                continue
            true = abs(run["values"][q] - fine[q])
            if estimate[q] < true:
                assert advice["reference"][q]["doubt"], (name, q, estimate[q], true)
            checked += 1
    assert checked >= 4 * 6


# -- what the ladder can vouch for (advise_ladder) ---------------------------------------------
#: The review's made-up ladders at h = 2, 1, 0.5, each with Q* = 0: the finest level's true
#: error is its value. Before issue 28 the advice estimated it 0.02, 0.32 and 0.10.
H = (2.0, 1.0, 0.5)
REVIEW_LADDERS = {"stagnant": (0.30, 0.29, 0.28), "order 0.1": tuple(x**0.1 for x in H),
                  "crossing": tuple(x - 0.6 * x * x for x in H)}


@pytest.mark.parametrize("name", REVIEW_LADDERS)
def test_the_reviews_ladders_are_doubted(name):
    """Each of the three ladders is doubted (no order observed, or one below ORDER_MIN), and
    where an order is observed the estimate is not below the true error (no clamp to 0.5)."""
    q = REVIEW_LADDERS[name]
    why = advise.doubt(H, q)
    assert why and ("no order observed" in why or "below" in why), why
    star, p, u, observed = advise.extrapolate(H, q)
    if observed:
        assert p == pytest.approx(0.1, rel=1e-6)
        assert abs(q[-1] - star) + u >= abs(q[-1])


def test_a_converging_ladder_is_not_doubted():
    """Order 1 on three levels a factor 2 apart, a long enough window: no doubt."""
    assert advise.doubt(H, [1.0 + 0.1 * x for x in H], None) is None


@pytest.mark.parametrize(("h", "words"), [((1.0, 0.5), "cannot check its order"),
                                          ((1.4, 1.0, 0.5), "under 1.5")])
def test_two_levels_or_close_levels_are_doubted(h, words):
    """A two-level ladder, or a coarse level 1.4 times the next: doubted on any values."""
    assert words in advise.doubt(h, [1.0 + 0.1 * x for x in h])


def test_the_window_spans_three_periods_after_the_ramp():
    """Default scene (ramp 0.05 s, pitch 16 Hz): a 0.2 s calibration leaves 0.15 s after the
    ramp, under 3 periods (0.1875 s), and is doubted; the default calibration drive is
    lengthened to 0.2375 s, whose window is exactly those 3 periods after the ramp. A ramp of
    0.15 s on a 1 s drive: the window starts at 0.75 s (the last quarter), after it."""
    from fenics_rolling import advise_ladder as al
    assert "fewer than 3 periods" in al.window_doubt(0.2, 0.05, 16.0)
    ct = al.calibration_time(1.0, 0.05, 0.2, 16.0)
    assert ct == pytest.approx(0.05 + 3 / 16.0)
    assert al.window_start(ct, 0.05, 16.0) == pytest.approx(0.05)
    assert al.window_doubt(ct, 0.05, 16.0) is None
    assert al.window_start(1.0, 0.15, 16.0) == pytest.approx(0.75)
    assert al.window_start(0.2, 0.15, 16.0) == pytest.approx(0.15)


def ladder_cases(plan: advise.Plan, ladder: dict, tmp: pathlib.Path) -> dict:
    """Made-up runs: the scene's nonlinear ladder holds ``ladder`` (factor -> value), every
    other case the finest value plus 0.01 (cost as ``made_up``)."""
    cases = {}
    finest = ladder[min(ladder)]
    for name, c in plan.cases().items():
        on = c.kind == "nonlinear" and c.degree == plan.scene.mesh.degree and c.dim == 2
        value = ladder[c.factor] if on else finest + 0.01
        cases[name] = fake_case(dict.fromkeys(advise.QUANTITIES, value),
                                10.0 / c.factor**2, tmp)
    return cases


@pytest.mark.parametrize("name", REVIEW_LADDERS)
def test_the_advice_cannot_tell_on_the_reviews_ladders(name, tmp_path):
    """On each review ladder no candidate is marked as meeting even a loose absolute target
    (5) on the friction ratio (its estimated error is within it, but the ladder cannot
    vouch): the advice is not met, says why per target, and is the finest nonlinear level."""
    plan = advise.Plan(load_scene(None, ["time.drive_time=0.1"]), 0.1, MADE_UP_MODE)
    assert plan.factors == list(H)
    cases = ladder_cases(plan, dict(zip(H, REVIEW_LADDERS[name])), tmp_path)
    advice = advise.analyse(plan, cases, [advise.Target.parse("friction_ratio=5")])
    assert not advice["met"] and not any(c["meets"] for c in advice["candidates"])
    assert "friction_ratio=5 -" in advice["cannot_tell"]
    assert any("cannot tell" in n for n in advice["notes"])
    assert advice["advised"] == "2d-nonlinear-p2-x0.5"
    told = [c for c in advice["candidates"] if c["within"] and not c["reasons"]]
    assert told and all(c["cannot_tell"] for c in told)


def test_accumulated_quantities_are_scaled_to_the_full_drive(tmp_path):
    """A 0.1 s calibration of a 0.5 s drive: the speed's estimated errors are 5 times those
    of the friction ratio (the made-up runs give the speed the same values), F_N's equal; the
    advice notes the assumption. A speed target that the calibration's own estimate meets
    (2.4 % on the corotational coarse level, x5 = 12 %) is then missed at 5 %."""
    plan = advise.Plan(load_scene(None, ["time.drive_time=0.5"]), 0.1, MADE_UP_MODE)
    cases = made_up(plan, tmp_path)
    advice = advise.analyse(plan, cases, [advise.Target.parse("speed=5%")])
    for c in advice["candidates"]:
        e = c["errors"]
        if np.isfinite(e["friction_ratio"]):
            assert e["speed"] == pytest.approx(5.0 * e["friction_ratio"], rel=1e-9)
            assert e["normal_force"] == pytest.approx(e["friction_ratio"], rel=1e-9)
    assert any("accumulates over the drive" in n and "5" in n for n in advice["notes"])
    coarse = next(c for c in advice["candidates"] if c["name"] == "2d-linear-corotational-p2-x2")
    assert not coarse["meets"] and coarse["errors"]["friction_ratio"] < 0.05
