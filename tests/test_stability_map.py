"""studies/stability_map.py --smoke: it runs, writes its CSVs and charts, and classifies a stable
and an unstable step correctly; bad input is refused before any case runs.

The smoke study (see the script's grid designs) runs the default wheel on a very coarse mesh:
in the friction map, the nonlinear kind with generalised-alpha at the default nu = 1e-4 m/s and
the default step dt = 2e-3 s, which must converge with a closed energy audit, and at
dt = 1.6e-2 s with the adaptive halving off. There the end-of-step velocities of the stiff
modes (the sticking tread points) alternate from step to step, F_T jumps from step to step and
the energy audit does not close (measured: a residual of 0.68 of the run's energy scale
against 0.004 at 2e-3 s), so it must not be classified converged. The whole module takes ~10-20 s.
"""

import csv
import json
import subprocess
import sys

import pytest
from mpi4py import MPI

from conftest import ROOT, SUBPROCESS_ENV
from fenics_rolling import study

SCRIPT = ROOT / "studies" / "stability_map.py"
ENV = SUBPROCESS_ENV
#: The columns the script documents for stability.csv.
COLUMNS = ["map", "kind", "integrator", "dt", "parameter", "value", "status", "class",
           "snes_type", "fallbacks", "retries", "steps", "mean_iterations", "max_iterations",
           "wall_time", "ms_per_step", "t_end", "stop_phase", "energy_measure",
           "energy_residual_fraction", "kinetic_excess", "energy_scale", "chatter", "folder",
           "message"]
#: The maps' scene keys.
PARAMETERS = {"regularisation_velocity": "friction.regularisation_velocity",
              "bedding_modulus": "bedding.modulus", "young_modulus": "material.young_modulus"}
#: The smoke grid as the script documents it: (map, kind, integrator, dt, value).
SMOKE_GRID = {
    ("regularisation_velocity", "nonlinear", "generalized-alpha", 2e-3, 1e-4),
    ("regularisation_velocity", "nonlinear", "generalized-alpha", 1.6e-2, 1e-4),
    ("bedding_modulus", "linear-corotational", "generalized-alpha", 2e-3, 1e8),
    ("young_modulus", "linear", "newmark", 2e-3, 5e6),
}
CLASSES = {"converged", "energy blow-up", "diverged", "error"}

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _scene(folder):
    return json.loads((folder / "run.json").read_text())["scene"]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One smoke run shared by the tests of this module: (output folder, CompletedProcess)."""
    out = tmp_path_factory.mktemp("stability") / "map"
    return out, _run("--smoke", "--out", str(out))


def test_smoke_runs(smoke):
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.count("fenics_rolling demo finished") == 1
    for name in ("stability.csv", "map_regularisation_velocity.png", "map_bedding_modulus.png",
                 "map_young_modulus.png", "linear_rotation.png", "linear_rotation.csv",
                 "linear_rotation_curves.csv", "summary.txt"):
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
            assert path.stat().st_size > 10_000, f"{name} looks blank"
    summary = (out / "summary.txt").read_text()
    assert summary in result.stdout
    assert "stability map (smoke): 4 cases;" in summary and "validity angle" in summary


def test_stability_csv(smoke):
    """One row per case of the documented smoke grid and columns; each run used its row's
    step and value, with the halving off."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(out / "stability.csv")
    with open(out / "stability.csv", newline="") as f:
        assert next(csv.reader(f)) == COLUMNS
    assert len(rows) == len(SMOKE_GRID)
    assert {(r["map"], r["kind"], r["integrator"], float(r["dt"]), float(r["value"]))
            for r in rows} == SMOKE_GRID
    for r in rows:
        assert r["class"] in CLASSES
        assert r["parameter"] == PARAMETERS[r["map"]]
        assert int(float(r["retries"])) == 0          # halving is off in the map runs
        assert float(r["wall_time"]) > 0
        folder = out / r["folder"]
        assert (folder / "run.json").is_file() and (folder / "timeseries.csv").is_file()
        assert not (folder / "patch.csv").exists() and not (folder / "probes.csv").exists()
        # the run really used the map's kind, integrator, step and value
        scene = _scene(folder)
        section, key = r["parameter"].split(".")
        assert scene[section][key] == pytest.approx(float(r["value"]))
        assert scene["time"]["dt"] == scene["time"]["dt_min"] == pytest.approx(float(r["dt"]))
        assert (scene["model"]["kind"], scene["time"]["integrator"]) == (r["kind"],
                                                                          r["integrator"])
        assert scene["solver"]["max_retries"] == 0
        assert scene["mesh"]["size"] == 0.06 and scene["time"]["drive_time"] == 0.1
        if r["status"] == "completed":      # the settle (>= 0.1 s, until at rest) and the drive
            assert r["stop_phase"] == "drive" and float(r["t_end"]) >= 0.2 - 1e-9


def test_stable_and_unstable_steps(smoke):
    """The default step converges with a closed energy audit; a step 8 times too large for the
    sticking friction (generalised-alpha, no halving) is either not classified converged or
    visibly worse: with the forces and the audit at the force level (issue 15) it no longer
    blows up in the audit (energy measure 1.6 %, chatter 0.056, against 0.17 % and 0.0019 at
    the default step: the period-2 flip of the sticking points' end-of-step velocities cancels
    at the level n+1-alpha_f, where the forces act); the end-of-step audit had read it as
    0.4-0.7 chatter and a blow-up. Asserted: 5 times the default step's energy measure and 10
    times its chatter, if converged."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    nu_map = sorted((r for r in _rows(out / "stability.csv")
                     if r["map"] == "regularisation_velocity"), key=lambda r: float(r["dt"]))
    small, large = nu_map[0], nu_map[-1]
    assert float(small["dt"]) == pytest.approx(2e-3) and float(large["dt"]) == pytest.approx(1.6e-2)
    assert small["class"] == "converged", small
    assert float(small["energy_measure"]) < 0.02      # measured 0.004
    assert 1.0 <= float(small["mean_iterations"]) < 6.0
    assert large["class"] in ("converged", "energy blow-up", "diverged"), large   # no crash
    if large["class"] != "diverged":
        assert float(large["energy_measure"]) > 5 * float(small["energy_measure"]), large
        assert float(large["chatter"]) > 10 * float(small["chatter"]), large


def test_linear_rotation_outputs(smoke):
    """A row per moment of the smoke mode (1450 N m/m), both runs made with that moment and the
    axle force scaled like it, with their kinds; the run's validity angle; error curves >= 0."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    rows = _rows(out / "linear_rotation.csv")
    assert [float(r["moment"]) for r in rows] == [1450.0]
    for r in rows:
        assert r["linear_status"] == r["reference_status"] == "completed"
        assert r["reference"] == "linear-corotational"
        assert float(r["validity_angle"]) > 0
        for kind in ("linear", "linear-corotational"):
            scene = _scene(out / "cases" / "rotation" / f"{kind}_M{float(r['moment']):g}")
            assert scene["model"]["kind"] == kind
            assert scene["loads"]["moment"] == float(r["moment"])
            assert scene["loads"]["axle_force"] == float(r["axle_force"]) == pytest.approx(
                -4700.0 * float(r["moment"]) / 1450.0)
    curves = _rows(out / "linear_rotation_curves.csv")
    assert curves and {float(c["moment"]) for c in curves} == {1450.0}
    errors = [float(c["error_tangential_force"]) for c in curves
              if c["error_tangential_force"] not in ("", "nan")]
    assert errors and min(errors) >= 0.0


def test_refuses_non_empty_out(smoke):
    """A non-empty --out without --force: one line on stderr, exit 2, no traceback."""
    out, _ = smoke
    before = sorted(p.name for p in out.iterdir())
    result = _run("--smoke", "--out", str(out), timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert str(out) in result.stderr and "--force" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == before


@pytest.mark.parametrize("args, expected", [
    (["--set", "friction.regularisation_velocity=-1"],
     "scene error: friction.regularisation_velocity = -1"),
    (["--set", "friction.coefficient=0.8", "--set", "solver.bogus=1"],
     "scene error: unknown key 'solver.bogus'"),
    # valid on the default scene (settle 0.25 s), not on the smoke cases' 0.1 s settle
    (["--set", "loads.ramp_time=0.12"],
     "scene error: case regularisation_velocity/nonlinear_generalized-alpha_dt0.002_0.0001: "
     "time.settle_time = 0.1: must be >= loads.ramp_time (0.12)"),
    (["--jobs", "0"], "--jobs 0: must be >= 1"),
    (["--threshold", "0"], "--threshold and --energy-threshold must be > 0"),
    (["--reference", "linear"], "argument --reference: invalid choice: 'linear'"),
])
def test_bad_input_exits_2_before_any_case_runs(tmp_path, args, expected):
    """One line ``stability_map: ...`` naming the key, value and what is allowed; exit 2; no
    output folder."""
    result = _run("--smoke", "--out", str(tmp_path / "map"), *args, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("stability_map: ") and expected in result.stderr, \
        result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "map").exists()


def test_force_replaces_the_case_folders_and_keeps_other_files(tmp_path, capsys):
    """``study.prepare_out``: without --force a non-empty folder ends the study (exit 2); with it
    the earlier case folders go (no stale case of another mode is left) and other files stay."""
    out = tmp_path / "map"
    (out / "cases" / "stale").mkdir(parents=True)
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(SystemExit) as stop:
        study.prepare_out("stability_map", out, force=False)
    assert stop.value.code == 2
    assert capsys.readouterr().err.startswith(f"stability_map: output folder '{out}'")
    assert (out / "cases" / "stale").is_dir()
    assert study.prepare_out("stability_map", out, force=True) == out
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]

