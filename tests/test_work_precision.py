"""The work-precision study (studies/work_precision.py): its smoke mode, and bad input.

The script only launches `fenics-rolling run` processes, so it runs here as a subprocess,
serially; it is skipped under mpirun. One smoke run (15-30 s on 2 cores once the forms are in
the JIT cache; a cold cache adds the compile of each form set) is shared by the tests of its
outputs. The tests of bad input run no case.
"""

import ast
import csv
import json
import math
import pathlib
import subprocess
import sys

import pytest
from mpi4py import MPI

from conftest import ROOT, SUBPROCESS_ENV

SCRIPT = ROOT / "studies" / "work_precision.py"
ENV = SUBPROCESS_ENV
#: The columns the script documents for work_precision.csv.
COLUMNS = ["role", "name", "kind", "integrator", "degree", "mesh_size", "tread_size", "dt",
           "dofs", "status", "returncode", "solver", "steps", "wall_total", "process_wall",
           "per_step", "newton_mean", "newton_max", "retried_steps", "failed_solves",
           "newton_fallbacks", "settle_end",
           "err_slip", "err_ft", "err_mu", "err_z1"]
ERRORS = ("err_slip", "err_ft", "err_mu", "err_z1")
#: The smoke grid: a dt series (8e-3, 4e-3 s) of the nonlinear kind with generalised-alpha,
#: Newmark and the linear kind at 8e-3 s, on the (0.06, 0.03) mesh of degree 2, with a 0.03 s
#: drive: (kind, integrator, dt).
SMOKE_GRID = {("nonlinear", "generalized-alpha", 8e-3), ("nonlinear", "generalized-alpha", 4e-3),
              ("nonlinear", "newmark", 8e-3), ("linear", "generalized-alpha", 8e-3)}

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


def run_script(*args: str, cwd: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One smoke run: (completed process, output folder, CSV rows)."""
    tmp = tmp_path_factory.mktemp("work_precision")
    out = tmp / "out"
    result = run_script("--smoke", "--ranks", "1", "--out", str(out), cwd=tmp)
    rows = []
    if (out / "work_precision.csv").exists():
        with open(out / "work_precision.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    return result, out, rows


def cases(rows, role="case"):
    return [r for r in rows if r["role"] == role]


def scene_of(out: pathlib.Path, folder: str) -> dict:
    """The resolved scene a run of the study was made with (its run.json)."""
    return json.loads((out / folder / "run.json").read_text())["scene"]


def test_smoke_runs_and_writes_its_files(smoke):
    result, out, rows = smoke
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.count("fenics_rolling demo finished") == 1
    for name in ("work_precision.png", "convergence.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert (out / name).stat().st_size > 10_000, f"{name} looks blank"
    assert sorted(p.name for p in (out / "cases").iterdir()) == sorted(
        r["name"] for r in cases(rows))


def test_csv_has_one_row_per_case_with_the_documented_columns(smoke):
    _, out, rows = smoke
    with open(out / "work_precision.csv", newline="") as f:
        assert next(csv.reader(f)) == COLUMNS
    assert {(r["kind"], r["integrator"], float(r["dt"])) for r in cases(rows)} == SMOKE_GRID
    assert len(cases(rows)) == len({r["name"] for r in cases(rows)}) == len(SMOKE_GRID)
    (ref,) = cases(rows, "reference")
    assert rows[-1] is ref
    assert ref["status"] == "completed"
    assert float(ref["wall_total"]) > 0
    # the reference as run: degree 2, half the finest mesh and half the smallest dt of the grid
    scene = scene_of(out, "reference")
    assert (scene["mesh"]["degree"], scene["mesh"]["size"], scene["mesh"]["tread_size"],
            scene["time"]["dt"]) == (2, 0.03, 0.015, 0.002)
    assert (scene["model"]["kind"], scene["time"]["integrator"]) == ("nonlinear",
                                                                      "generalized-alpha")


def test_every_case_ran_with_its_row_s_parameters(smoke):
    """Each row's parameters are those its run.json says the run used, with the smoke drive."""
    _, out, rows = smoke
    for row in cases(rows):
        scene = scene_of(out, f"cases/{row['name']}")
        assert scene["mesh"]["size"] == float(row["mesh_size"]) == 0.06, row["name"]
        assert scene["mesh"]["tread_size"] == float(row["tread_size"]) == 0.03
        assert scene["mesh"]["degree"] == int(row["degree"]) == 2
        assert scene["time"]["dt"] == float(row["dt"])
        assert scene["time"]["dt_min"] <= scene["time"]["dt"]
        assert scene["time"]["integrator"] == row["integrator"]
        assert scene["model"]["kind"] == row["kind"]
        assert scene["time"]["drive_time"] == 0.03
        assert scene["output"]["probes"] == [] and scene["output"]["fields"] is False


def test_every_completed_case_has_finite_errors_and_timings(smoke):
    _, _, rows = smoke
    done = [r for r in cases(rows) if r["status"] == "completed"]
    assert done, "no case completed"
    for row in done:
        for key in ERRORS + ("wall_total", "process_wall", "per_step", "newton_mean"):
            assert math.isfinite(float(row[key])), (row["name"], key, row[key])
        assert all(float(row[k]) >= 0 for k in ERRORS)
        assert float(row["process_wall"]) >= float(row["wall_total"]) > 0
        assert int(row["dofs"]) > 0


def test_halving_dt_lowers_the_slip_and_travel_errors(smoke):
    """Physics: the smoke dt series is dominated by the time error.

    At dt = 8e-3 and 4e-3 s the 0.03 s drive has 4 and 8 steps over the ramp of the moment, while
    the error of the mesh (0.06 against the reference's 0.03) is smaller: the same coarse mesh at
    the reference's dt has err_slip = 0.023 and err_z1 ~ 0.012, against 0.081 and 0.065 at
    8e-3 s. Measured, halving dt lowers both by about 2.7 (to 0.030 and 0.023); the test asks
    for a factor below 0.7, which a floor of 0.023 cannot fake (0.7 x 0.081 = 0.057)."""
    _, _, rows = smoke
    series = {float(r["dt"]): r for r in cases(rows)
              if r["kind"] == "nonlinear" and r["integrator"] == "generalized-alpha"}
    coarse, fine = series[8e-3], series[4e-3]
    assert coarse["status"] == fine["status"] == "completed"
    for key in ("err_slip", "err_z1"):
        assert float(fine[key]) < 0.7 * float(coarse[key]), (key, coarse[key], fine[key])


def test_orders_are_written_for_the_dt_series(smoke):
    _, out, rows = smoke
    with open(out / "orders.csv", newline="") as f:
        orders = list(csv.DictReader(f))
    time = [o for o in orders if o["order_in"] == "time" and o["kind"] == "nonlinear"
            and o["integrator"] == "generalized-alpha"]
    assert len(time) == 1 and time[0]["n"] == "2" and time[0]["values"] == "0.004 0.008"
    # the slope of the two errors the CSV holds (log2(2.7) = 1.4 measured)
    series = {float(r["dt"]): float(r["err_slip"]) for r in cases(rows)
              if r["kind"] == "nonlinear" and r["integrator"] == "generalized-alpha"}
    assert float(time[0]["p_slip"]) == pytest.approx(math.log2(series[8e-3] / series[4e-3]))
    assert float(time[0]["p_slip"]) > 0.5
    assert "observed orders" in smoke[0].stdout


def test_a_non_empty_out_is_refused_without_force(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("user data\n")
    result = run_script("--smoke", "--out", str(out), cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--force" in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert (out / "keep.txt").read_text() == "user data\n"
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


@pytest.mark.parametrize("args, expected", [
    (["--ranks", "0"], "--ranks 0: must be >= 1"),
    (["--timeout", "-1"], "--timeout -1: must be > 0"),
    (["--set", "mesh.size=abc"], "scene error: mesh.size = 'abc': must be a number"),
    (["--set", "time.integrator=euler"], "scene error: time.integrator = 'euler': must be one of"),
    (["--set", "mesh.sizes=0.1"], "scene error: unknown key 'mesh.sizes' (allowed:"),
    (["--set", "meshsize"], "scene error: --set 'meshsize': expected section.key=value"),
])
def test_bad_input_exits_2_before_anything_runs(tmp_path, args, expected):
    """A bad flag or a --set the scene rejects: one line naming it, exit 2, no folder made."""
    result = run_script("--smoke", "--out", str(tmp_path / "x"), *args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("work_precision: ") and expected in result.stderr, \
        result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert result.stdout == ""
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("script", ["work_precision.py", "stability_map.py", "linear_rotation.py"])
def test_the_study_scripts_leave_running_and_writing_to_the_package(script):
    """Thin scripts over fenics_rolling.study: no argparse, processes, threads or CSV writing of
    their own, and no dolfinx (they only launch runs and read their files)."""
    tree = ast.parse((SCRIPT.parent / script).read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, (ast.Import, ast.ImportFrom))
                for alias in (node.names if isinstance(node, ast.Import) else
                              [ast.alias(node.module or "")])}
    assert not imported & {"argparse", "csv", "subprocess", "concurrent", "shutil", "dolfinx"}
    assert "fenics_rolling" in imported
