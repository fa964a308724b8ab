"""demos/stability_map.py --smoke: it runs, writes its CSVs and charts, and classifies a stable
and an unstable step correctly.

The smoke study (see the script's "Grid designs") runs the default wheel on a very coarse mesh:
in the friction map, the nonlinear kind with generalised-alpha at the default nu = 1e-4 m/s and
the default step dt = 2e-3 s, which must converge with a closed energy audit, and at
dt = 1.6e-2 s with the adaptive halving off. There the end-of-step velocities of the stiff
modes (the sticking tread points) alternate from step to step, F_T jumps from step to step and
the energy audit does not close (measured: a residual of 0.68 of the run's energy scale
against 0.004 at 2e-3 s), so it must not be classified converged. The whole module takes ~10-20 s.
"""

import csv
import importlib.util
import json
import subprocess
import sys

import pytest
from mpi4py import MPI

from conftest import ROOT, SUBPROCESS_ENV

SCRIPT = ROOT / "demos" / "stability_map.py"
ENV = SUBPROCESS_ENV

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


def _script_module():
    """The script as a module (for its column names and grid), without running it."""
    if "stability_map" not in sys.modules:
        spec = importlib.util.spec_from_file_location("stability_map", SCRIPT)
        module = importlib.util.module_from_spec(spec)
        sys.modules["stability_map"] = module    # its dataclasses look their module up
        spec.loader.exec_module(module)
    return sys.modules["stability_map"]


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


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


def test_stability_csv(smoke):
    """One row per case of the smoke grid, the documented columns, values that parse."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    module = _script_module()
    rows = _rows(out / "stability.csv")
    with open(out / "stability.csv", newline="") as f:
        header = next(csv.reader(f))
    assert tuple(header) == module.COLUMNS
    expected = module.map_cases(module.MODES["smoke"])
    assert len(rows) == len(expected)
    assert {(r["map"], r["kind"], r["integrator"], float(r["dt"]), float(r["value"]))
            for r in rows} == {(c.parameter, c.kind, c.integrator, c.dt, c.value)
                               for c in expected}
    for r in rows:
        assert r["class"] in module.CLASSES
        assert r["parameter"] == module.PARAMETERS[r["map"]][0]
        assert int(float(r["retries"])) == 0          # halving is off in the map runs
        assert float(r["wall_time"]) > 0
        assert (out / r["folder"] / "run.json").is_file()
        assert not (out / r["folder"] / "patch.csv").exists()
        # the run really used the map's step and value
        scene = json.loads((out / r["folder"] / "run.json").read_text())["scene"]
        section, key = r["parameter"].split(".")
        assert scene[section][key] == pytest.approx(float(r["value"]))
        assert scene["time"]["dt"] == scene["time"]["dt_min"] == pytest.approx(float(r["dt"]))
        assert scene["solver"]["max_retries"] == 0


def test_stable_and_unstable_steps(smoke):
    """The default step converges with a closed energy audit; a step 8 times too large for the
    sticking friction (generalised-alpha, no halving) is not classified converged."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    nu_map = sorted((r for r in _rows(out / "stability.csv")
                     if r["map"] == "regularisation_velocity"), key=lambda r: float(r["dt"]))
    small, large = nu_map[0], nu_map[-1]
    assert float(small["dt"]) == pytest.approx(2e-3) and float(large["dt"]) == pytest.approx(1.6e-2)
    assert small["class"] == "converged", small
    assert float(small["energy_measure"]) < 0.02      # measured 0.004
    assert 1.0 <= float(small["mean_iterations"]) < 6.0
    assert large["class"] != "converged", large
    # the failure is the step-to-step chatter of F_T, not a crash
    assert large["class"] in ("energy blow-up", "diverged")
    if large["class"] == "energy blow-up":          # chatter measured 0.40-0.68 against 0.04
        assert float(large["chatter"]) > 3 * float(small["chatter"])


def test_linear_rotation_outputs(smoke):
    """A row per moment with the run's validity angle; the error curves are non-negative."""
    out, result = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    module = _script_module()
    rows = _rows(out / "linear_rotation.csv")
    assert [float(r["moment"]) for r in rows] == list(module.MODES["smoke"].moments)
    for r in rows:
        assert r["linear_status"] == r["reference_status"] == "completed"
        assert float(r["validity_angle"]) > 0
        assert float(r["axle_force"]) == pytest.approx(-4700.0 * float(r["moment"]) / 1450.0)
    curves = _rows(out / "linear_rotation_curves.csv")
    assert curves
    errors = [float(c["error_tangential_force"]) for c in curves
              if c["error_tangential_force"] not in ("", "nan")]
    assert errors and min(errors) >= 0.0


def test_refuses_non_empty_out(smoke):
    """A non-empty --out without --force: one line on stderr, exit 2, no traceback."""
    out, _ = smoke
    result = _run("--smoke", "--out", str(out), timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert str(out) in result.stderr and "--force" in result.stderr
