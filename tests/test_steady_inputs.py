"""``fenics-rolling steady`` and ``stability`` on every input the scene allows: a result, or one
line and exit status 2 (bad input) or 3 (no steady state), never a traceback; the wheel at rest
included (``fenics_rolling.steady``).

Each test is one CLI run (a subprocess, as a user runs it) on the suite's coarse mesh.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest

from conftest import COARSE, ROOT, SUBPROCESS_ENV
from fenics_rolling.physics.contact import rigid_winkler_half_width
from fenics_rolling.scene import load_scene

#: At rest: no speed, no spin.
AT_REST = ["steady.speed=0", "steady.angular_velocity=0"]


def cli(tmp_path, command, overrides, name="out"):
    """(exit status, stdout lines, stderr lines, the output folder) of one CLI run."""
    out = tmp_path / name
    sets = [f"--set={o}" for o in overrides]
    done = subprocess.run([sys.executable, "-m", "fenics_rolling", command, "--out", str(out),
                           *sets], env=SUBPROCESS_ENV, cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    return done.returncode, done.stdout.splitlines(), done.stderr.splitlines(), out


def library_noise(lines):
    """stderr without the JIT compiler's lines (FFCx's INFO and gcc's warnings on a first
    compile, which a warm cache does not print): what the command itself said."""
    return [line for line in lines if line.startswith("fenics-rolling")]


def eigenvalues(folder):
    with open(folder / "eigenvalues.csv", newline="") as f:
        return [{k: v if k == "status" else float(v) for k, v in row.items()}
                for row in csv.DictReader(f)]


def test_the_default_wheel_at_rest_is_stable(tmp_path):
    """The issue's command: stability at rest (Omega = v = 0) with friction. At rest no power
    enters the linearised wheel (the friction is a dashpot on the patch, Kelvin-Voigt damps, the
    bedding and the weight are conservative), so no mode may grow: the verdict is "stable" and
    every mode's Re lambda is at most its error bar. Once the relabelling generator was
    Omega F w, zero at rest, and the rigid share's Gram matrix was singular (a traceback)."""
    code, out, err, folder = cli(tmp_path, "stability", COARSE + AT_REST + ["steady.modes=6"])
    assert code == 0, err
    assert not any("Traceback" in line for line in err) and library_noise(err) == []
    assert out[-1].startswith("fenics-rolling: stable"), out
    result = json.loads((folder / "stability.json").read_text())
    assert result["verdict"] == "stable" and result["stable"]
    for row in eigenvalues(folder):
        assert row["real"] <= row["tolerance"], row


def test_a_stiff_wheel_at_rest_bounces_at_the_winkler_rate(tmp_path):
    """Frictionless and undamped at rest, a wheel 1000 times stiffer than the tyre bounces on
    its bedding as a rigid cylinder: omega^2 = k 2a / m, 2a the contact width of the rigid
    cylinder under the weight (the bedding's stiffness dF_N/d(sink) = k 2a; 26.76 Hz here).
    The wheel's own compliance in series lowers it (measured 0.6 % on the 1 cm tread at
    E = 5e9 Pa, 3.3 % at 5e8): within 1.5 %, and not above. The neutral motions at rest (the
    shift and the wheel turning in place) do not count against steady.modes. (Undamped:
    Kelvin-Voigt on so stiff a wheel puts real eigenvalues at -1/tau near the target and the
    eigen-solve took 90 s.)"""
    overrides = COARSE + AT_REST + ["mesh.tread_size=0.01", "friction.law=none",
                                    "material.young_modulus=5e9", "material.retardation_time=0",
                                    "steady.modes=2"]
    code, out, err, folder = cli(tmp_path, "stability", overrides)
    assert code == 0, err
    scene = load_scene(None, overrides)
    steady = json.loads((folder / "steady.json").read_text())
    mass = scene.material.density * math.pi * (scene.wheel.outer_radius**2
                                               - scene.wheel.hub_radius**2) + scene.loads.axle_mass
    weight = steady["normal_force"]
    a = rigid_winkler_half_width(weight, scene.wheel.outer_radius, scene.bedding.modulus)
    bounce = math.sqrt(2.0 * a * scene.bedding.modulus / mass) / (2.0 * math.pi)
    rows = [r for r in eigenvalues(folder) if r["rigid_share"] < 0.99 and r["frequency_hz"] > 0]
    lowest = min(r["frequency_hz"] for r in rows)
    assert 0.985 * bounce <= lowest <= bounce, (lowest, bounce)


def test_the_conservative_rolling_wheel_is_not_called_unstable(tmp_path):
    """The issue's command: the frictionless, undamped wheel rolling at 1 m/s (slip ratio 0).
    Conservative in the continuum (but for the vertical springs' tiny circulatory part), its
    modes came out at |Re lambda| <= 2.3e-6 |lambda| (9.5e-5 at |lambda| = 164 was printed as
    UNSTABLE): each is within its error bar (``mode_errors``), and the verdict is "marginal"
    (or "stable"), never "unstable". On the default mesh (the issue's command) the discrete
    relabelling is a real pair +-1.78 1/s, all of it the neutral motion's defect: within its
    bar too. The line names the band it covers."""
    overrides = ["friction.law=none", "material.retardation_time=0", "steady.speed=1",
                 "steady.slip_ratio=0", "output.probes=[]", "output.fields=false"]
    code, out, err, folder = cli(tmp_path, "stability", overrides)
    assert code == 0, err
    result = json.loads((folder / "stability.json").read_text())
    assert result["verdict"] in ("marginal", "stable")
    assert out[-1].startswith(f"fenics-rolling: {result['verdict']}: leading eigenvalue ")
    assert "Hz covered" in out[-1]
    assert "steady.max_frequency = 100 Hz reached" in out[-1], out[-1]
    assert result["band"]["reached"] and result["band"]["requested_hz"] == 100.0
    assert result["band"]["max_frequency_hz"] >= 100.0
    rows = eigenvalues(folder)
    assert sum(r["rigid_share"] < 0.99 for r in rows) >= 10
    for row in rows:
        assert abs(row["real"]) <= row["tolerance"], row
        assert row["status"] in ("marginal", "neutral"), row
        assert row["band_reached"] == 1 and row["band_max_frequency_hz"] >= 100.0, row
    # the bar is not so wide that it could hide Kelvin-Voigt damping (omega tau / 2 >= 1e-3)
    for row in rows:
        if row["rigid_share"] < 0.99:
            modulus = math.hypot(row["real"], row["imag"])
            assert row["tolerance"] <= 1e-4 * modulus, row


#: The conservative wheel of the band test: frictionless, undamped, rolling at 1 m/s.
CONSERVATIVE = COARSE + ["friction.law=none", "material.retardation_time=0", "steady.speed=1",
                         "steady.slip_ratio=0"]


def test_the_band_up_to_max_frequency_holds_every_mode_of_a_reference_solve():
    """The verdict covers the band up to steady.max_frequency (100 Hz: the tread modes): from
    steady.modes = 2 (8 pairs, a disc that reaches a few hertz) ``spectrum`` solves again with
    more pairs until the disc reaches 2 pi f_max, and keeps every converged mode. Against one
    large reference solve (124 pairs, to 250 Hz on this mesh): the same modes in the band, none
    missing and none extra, each to 1e-7 |lambda| (the eigen-solves' own error, 1e-12 to 1e-8
    |lambda|, ``mode_errors``). The conservative wheel has about 15 modes below 100 Hz on the
    coarse mesh (the bounce, the pitch, and from 26 Hz the wheel's flexural ones), so the test
    is about the modes above the first disc."""
    from mpi4py import MPI

    from fenics_rolling.steady import stability
    from fenics_rolling.steady.solver import SteadySolver

    scene = load_scene(None, CONSERVATIVE)
    f_max = scene.steady.max_frequency
    assert f_max == 100.0                  # the default
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    solver.solve(scene.steady)
    first, _, _ = stability.spectrum(solver, 2)
    assert stability.band(first)["max_frequency_hz"] < 0.5 * f_max    # one disc is not enough
    banded, _, _ = stability.spectrum(solver, 2, max_frequency=f_max)
    reference, _, _ = stability.spectrum(solver, 60)
    band = stability.band(banded)
    assert band["reached"] and band["max_frequency_hz"] >= f_max and band["solves"] >= 2
    assert band["requested_hz"] == f_max
    assert stability.band(reference)["max_frequency_hz"] > 2.0 * f_max

    def in_band(modes):
        return sorted((e.value for e in modes if e.frequency_hz <= f_max
                       and e.share < stability.NEUTRAL_SHARE), key=lambda z: (z.imag, z.real))

    found, wanted = in_band(banded), in_band(reference)
    print("band:", band, "modes up to f_max:", [round(z.imag / 6.283185, 2) for z in found])
    assert len(found) == len(wanted) >= 10
    for z, w in zip(found, wanted):
        assert abs(z - w) <= 1e-7 * abs(w), (z, w)
    assert band["modes_in_band"] >= len(found)
    # every converged mode kept: more modes than steady.modes asked for
    assert len(banded) > 2 + len(found) // 2


#: The issue's stiff wheel (R 0.25 m, hub 0.16 m, E 60 MPa, kappa 0.6) rolling at 1 m/s.
STIFF_WHEEL = COARSE + ["wheel.outer_radius=0.25", "wheel.hub_radius=0.16",
                        "material.young_modulus=6e7", "friction.coefficient=0.6",
                        "steady.speed=1"]


def test_a_prescribed_slip_has_a_state_into_full_sliding():
    """With the slip ratio as input the creep curve goes on through saturation: -0.03 and
    -0.05 once ended in "no steady state: the friction is saturated". From free rolling
    (M = 0, slip ratio 0.004 here, 73 % of the patch sticking) through partial sliding (0.003,
    0.001) and the issue's slip ratios F_T/F_N rises monotonically, and in full sliding
    (no facet sticks) it is the regularised law at the patch's slip, kappa (2/pi)
    arctan(|s|/nu) with s the pressure-weighted mean slip: within 1e-4 kappa (measured 1e-5:
    the arctan's curvature over the patch's spread of slip), which is kappa to within the
    regularisation's own width 2 nu / (pi |s|) (4e-3 at -0.03)."""
    from mpi4py import MPI

    from fenics_rolling.steady.solver import SteadySolver

    scene = load_scene(None, STIFF_WHEEL + ["steady.moment=0"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    curve = [solver.solve(scene.steady)]
    # free rolling: F_T is the rolling resistance alone (Kelvin-Voigt's; measured 1.1e-3 kappa)
    assert abs(curve[0]["friction_ratio"]) < 1e-2 * scene.friction.coefficient
    for ratio in (0.003, 0.001, -0.002, -0.01, -0.03, -0.05):
        curve.append(solver.find_slip_ratio(ratio))
        assert curve[-1]["slip_ratio"] == pytest.approx(ratio, rel=1e-3)
    ratios = [c["friction_ratio"] for c in curve]
    print("creep curve: slip ratio, F_T/F_N, stick fraction:",
          [(round(c["slip_ratio"], 5), round(c["friction_ratio"], 5), round(c["stick_fraction"], 3))
           for c in curve])
    assert all(b > a for a, b in zip(ratios, ratios[1:])), ratios
    kappa, nu = scene.friction.coefficient, scene.friction.regularisation_velocity
    for state in curve[-2:]:
        assert state["stick_fraction"] == 0.0
        slip = abs(state["patch_slip_velocity"])
        law = kappa * 2.0 / math.pi * math.atan(slip / nu)
        assert state["friction_ratio"] == pytest.approx(law, abs=1e-4 * kappa)
        assert kappa - state["friction_ratio"] <= 1.01 * 2.0 * kappa * nu / (math.pi * slip)


def test_a_moment_is_judged_against_the_laws_largest_coefficient():
    """No steady state for a moment only where the law's largest coefficient cannot carry it:
    kappa_s under a Stribeck law whose static coefficient is the larger (its creep curve rises
    to near kappa_s before it falls to kappa_k), once kappa_k."""
    import types

    from fenics_rolling.steady.solver import SteadySolver

    def largest(*overrides):
        scene = load_scene(None, STIFF_WHEEL + list(overrides))
        return SteadySolver.max_coefficient(types.SimpleNamespace(scene=scene))

    assert largest() == 0.6
    assert largest("friction.law=stribeck-arctan", "friction.static_coefficient=0.9") == 0.9
    assert largest("friction.law=stribeck-arctan", "friction.static_coefficient=0.4") == 0.6
    assert largest("friction.law=none") == 0.0


def test_progress_lines_name_the_stage_the_iteration_and_the_residual(monkeypatch, capsys):
    """With progress on, the Newton iterations say where they are (at most every
    ``PROGRESS_INTERVAL`` seconds; here every iteration): the stage (the static solve's load
    factor, a continuation's target, the search's target), omega, v, the iteration and |R|
    against the tolerance; without it, nothing."""
    from mpi4py import MPI

    from fenics_rolling.steady import solver as steady_solver

    monkeypatch.setattr(steady_solver, "PROGRESS_INTERVAL", 0.0)
    scene = load_scene(None, COARSE)
    solver = steady_solver.SteadySolver(scene, MPI.COMM_WORLD, progress=True)
    solver.static()
    solver.at(-1.0, 0.3, 1)
    lines = capsys.readouterr().out.splitlines()
    if MPI.COMM_WORLD.rank != 0:
        assert lines == []
        return
    static = [line for line in lines if "static, load factor" in line]
    # the full load at once (``static``'s first try) holds on this wheel
    assert {line.split("load factor ")[1].split(":")[0] for line in static} == {"1"}
    assert any("continuation to omega = 1 rad/s, v = 0.3 m/s, 100% of the way" in line
               for line in lines)
    for line in lines:
        assert line.startswith("fenics-rolling: steady: ") and "Newton iteration" in line
        assert "|R| = " in line and "(tolerance " in line
    quiet = steady_solver.SteadySolver(scene, MPI.COMM_WORLD)
    quiet.static()
    assert capsys.readouterr().out == ""


def test_a_band_short_of_max_frequency_is_said_in_the_line():
    """Where the solves stop short of steady.max_frequency (``MAX_SOLVES``, ``MAX_PAIRS``) the
    line says so, with the band it did cover; ``band`` of a solve without a wanted band
    (``spectrum`` without max_frequency) reports the disc its modes reach."""
    import types

    from fenics_rolling.steady import stability
    from fenics_rolling.steady.commands import verdict_line

    covered = stability.Band(target=10.0, radius=400.0, reach_hz=63.6, wanted_hz=100.0,
                             solves=6, pairs=600)
    assert not covered.reached
    mode = types.SimpleNamespace(value=complex(-1.0, 55.0), frequency_hz=55.0 / (2 * math.pi),
                                 band=covered)
    band = stability.band([mode])
    assert band["reached"] is False and band["requested_hz"] == 100.0 and band["solves"] == 6
    lead = {"real": -1.0, "imag": 55.0, "tolerance": 1e-3, "frequency_hz": 8.75,
            "damping_ratio": 0.018, "status": "decaying", "rigid_share": 0.0}
    line = verdict_line({"verdict": "stable", "leading_eigenvalue": lead, "band": band})
    assert "the band 0 to 63.6 Hz covered" in line and "6 eigen-solves" in line
    assert "steady.max_frequency = 100 Hz NOT reached" in line


def test_the_patch_refinement_is_for_steady_alone_and_says_when_the_contact_leaves_it(
        tmp_path):
    """``mesh.patch_size`` refines where the steady patch stays. ``run`` refuses it in one line
    with exit status 2 (the transient wheel turns the fine zone away), before it writes
    anything. ``steady`` takes it, and a contact reaching beyond ``mesh.patch_distance`` is
    said on stderr and in steady.json (the default wheel's patch reaches ~3 cm: a 1 cm zone is
    too short; the auto zone, 3 a = 8.4 cm, holds it)."""
    patch = ["mesh.patch_size=0.01", "steady.speed=1", "steady.slip_ratio=-0.005"]
    done = subprocess.run([sys.executable, "-m", "fenics_rolling", "run", "--out",
                           str(tmp_path / "run"), *(f"--set={o}" for o in COARSE + patch)],
                          env=SUBPROCESS_ENV, cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "fenics-rolling: scene error: mesh.patch_size = 0.01: only steady and stability take it"
        " (the transient wheel turns the fine zone out of the contact); set mesh.patch_size = "
        "'none' and refine the whole tread with mesh.tread_size"]
    assert not (tmp_path / "run").exists()
    code, _, err, folder = cli(tmp_path, "steady", COARSE + patch + ["mesh.patch_distance=0.01"])
    assert code == 0, err
    result = json.loads((folder / "steady.json").read_text())
    assert 0.02 < result["contact_reach"] < 0.05, result["contact_reach"]
    assert library_noise(err) == ["fenics-rolling: warning: " + result["warning"]]
    assert "beyond the fine zone (mesh.patch_distance = 0.01 m)" in result["warning"]
    assert result["contact_reach"] < load_scene(None, COARSE + patch).mesh.patch_distance


def test_the_error_bars_hold_the_upwindings_sensitivity():
    """``steady.stabilisation_check`` (the default): each mode's bar adds how far its Re lambda
    moves when the friction's upwinding halves (``stability.stabilisation_spread``). Against
    an independent second solve at half the upwinding, each of the bounce and the pitch
    matched by the nearest eigenvalue: the same spread to 1e-9 |lambda| (one eigen-solve's
    error is 1e-12 to 1e-8 |lambda|, both solves come from the same states). The solver is left
    as it was: its upwinding, and F_T to 1e-9 of F_N. On this coarse mesh (2 cm tread) at 1 %
    slip the bounce's spread is 0.081 1/s of its -0.943 and the pitch's 0.005 of -2.54 (0.033
    and 0.016 on the default 9 mm tread): both stay "decaying", by at least five spreads."""
    from mpi4py import MPI

    from fenics_rolling.steady import stability
    from fenics_rolling.steady.solver import SteadySolver

    scene = load_scene(None, COARSE + ["steady.slip_ratio=-0.01"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    solver.solve(scene.steady)
    before = solver.summary()
    modal, shares, _ = stability.spectrum(solver, 4, max_frequency=30.0, stabilisation=True)
    assert float(solver.forms.upwind.value) == 1.0
    after = solver.summary()
    assert abs(after["tangential_force"] - before["tangential_force"]) <= (
        1e-9 * before["normal_force"])
    # the neutral motions (shift, relabelling) find no match: their discrete pair changes kind
    assert stability.verdict(modal, shares)["stabilisation_check"] in ("included", "partial")
    solver.forms.upwind.value = 0.5
    solver.newton()
    half, _, _ = stability.spectrum(solver, 4, max_frequency=30.0)
    swinging = sorted((e for e in modal if not e.neutral and e.value.imag > 1.0),
                      key=lambda e: e.value.imag)[:2]
    assert len(swinging) == 2
    for e in swinging:
        near = min(half, key=lambda f: abs(f.value - e.value))
        spread = abs(near.value.real - e.value.real)
        print(f"mode {e.value:.5g}: half the upwinding {near.value:.5g}, spread {spread:.4g},"
              f" measured {e.stabilisation:.4g}, bar {e.tolerance:.3g}")
        assert e.stabilisation == pytest.approx(spread, abs=1e-9 * abs(e.value))
        assert e.tolerance >= e.stabilisation > 0.0
        assert e.status == "decaying" and e.stabilisation < 0.2 * abs(e.value.real)


def test_the_static_solve_falls_back_to_load_steps(monkeypatch):
    """Where the full load at once fails (``SteadyDiverged``, forced here on the first try),
    the static solve goes on in ``LOAD_STEPS`` from zero and reaches the state that the full
    load gives: F_N = the weight to the solver's tolerance (1e-9 W), the centre at the same
    height to 1e-6 of the static sink (the same equations, the same residual tolerance)."""
    from mpi4py import MPI

    from fenics_rolling.steady import solver as steady_solver

    scene = load_scene(None, COARSE)
    direct = steady_solver.SteadySolver(scene, MPI.COMM_WORLD)
    direct.static()
    reference = direct.summary()
    stepped = steady_solver.SteadySolver(scene, MPI.COMM_WORLD)
    tried = []
    real = stepped._static

    def failing_first(factors):
        tried.append(tuple(factors))
        if len(tried) == 1:
            raise steady_solver.SteadyDiverged("forced: the full load at once failed")
        real(factors)

    monkeypatch.setattr(stepped, "_static", failing_first)
    stepped.static()
    state = stepped.summary()
    assert tried == [(1.0,), tuple(steady_solver.LOAD_STEPS)]
    weight = stepped.problem.weight
    assert abs(state["normal_force"] - weight) < 1e-6 * weight
    sink = scene.wheel.outer_radius - reference["centre_height"]
    assert abs(state["centre_height"] - reference["centre_height"]) < 1e-6 * sink
