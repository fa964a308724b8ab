"""The command line: bad input, refusing to overwrite, diverged and interrupted runs, and
serial = mpirun -n 2. These tests start the CLI as subprocesses (serial pytest only); the hand-over
of ``steady`` and ``stability`` to their solver is checked in-process, with a stand-in for it."""

import csv
import json
import signal
import subprocess
import sys
import time
import types
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from conftest import COARSE, OTHER_PARTITION, SOLVER_COUNTS, SUBPROCESS_ENV, assert_runs_agree
from fenics_rolling import cli as cli_module
from fenics_rolling import run_folder
from fenics_rolling.scene import MODEL_KINDS, load_scene

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")

CLI = [sys.executable, "-m", "fenics_rolling"]
TINY = COARSE + ["time.settle_time=0.08", "loads.ramp_time=0.04", "time.drive_time=0.02",
                 "output.every=2", "output.fields=true", "output.probes=[[0.0, 0.0]]"]
ENV = SUBPROCESS_ENV


def sets(overrides):
    return [a for o in overrides for a in ("--set", o)]


def cli(*args, timeout=600, **kw):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, env=ENV,
                          timeout=timeout, **kw)


def assert_readable(folder, status):
    """Every output file parses: CSV rows (time series, probes, patch), run.json with the
    status, XDMF XML and its HDF5."""
    with open(folder / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 1 and all(np.isfinite(float(r["t"])) for r in rows)
    with open(folder / "probes.csv") as f:
        list(csv.DictReader(f))
    with open(folder / "patch.csv") as f:
        patch = list(csv.DictReader(f))
    assert all(float(r["pressure"]) > 0.0 for r in patch)     # only nodes in contact
    meta = json.loads((folder / "run.json").read_text())
    assert meta["status"] == status
    grids = {g.get("Name") for g in ET.parse(folder / "fields.xdmf").iter("Grid")}
    assert {"displacement", "velocity", "contact_pressure"} <= grids, grids
    # the index lists closed field parts (fields/part_NNNN.h5), each with its own mesh
    parts = sorted((folder / "fields").glob("part_*.h5"))
    assert parts
    for part in parts:
        with h5py.File(part, "r") as h5:
            steps = list(h5["Function"]["displacement"].keys())
            assert steps
            # quadratic geometry: the mesh nodes and the P2 displacement share one layout
            assert h5["Function"]["displacement"][steps[-1]].shape[0] == h5["Mesh"]["mesh"][
                "geometry"].shape[0]
    return rows, meta


def assert_profile(meta, stdout):
    """The run printed its profile, and run.json's sections are disjoint and complete."""
    assert "profile of" in stdout and "residual assembly" in stdout
    profile = meta["profile"]
    timed = sum(v["seconds"] for k, v in profile.items() if k not in ("python", "total"))
    # serially the sections are disjoint parts of the run's wall time: nested or double-booked
    # timers would add up to more than the total
    assert 0.0 < timed <= profile["total"]["seconds"] * (1 + 1e-9)
    assert profile["python"]["seconds"] == pytest.approx(profile["total"]["seconds"] - timed)
    steps = meta["newton"]["steps"]
    # every step (and every retry) assembles at least one residual and one Jacobian
    assert profile["residual assembly"]["calls"] >= steps
    assert profile["jacobian assembly"]["calls"] >= meta["newton"]["iterations"]
    assert profile["factorisation"]["calls"] >= meta["factorisations"] >= 1
    assert meta["timings"]["per_step"] * steps == pytest.approx(sum(
        profile[k]["seconds"] for k in ("residual assembly", "jacobian assembly",
                                        "factorisation", "solve")))


@pytest.mark.parametrize("text, key", [
    ("[wheel]\nradius = 0.3\n", "wheel.radius"),
    ("[wheel]\nhub_radius = 0.4\n", "wheel.hub_radius"),
    ("[bedding]\nmodulus = -1.0\n", "bedding.modulus"),
    ("[material]\npoisson_ratio = 0.5\n", "material.poisson_ratio"),
    ("[time]\ndt = 0.0\n", "time.dt"),
    ("[mesh]\ndegree = 'two'\n", "mesh.degree"),
    ("[nonsense]\n", "nonsense"),
    ("[wheel\n", "TOML"),
])
def test_bad_scene_is_one_line_exit_2(tmp_path, text, key):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    for command in (["run", str(scene), "--out", str(tmp_path / "out")], ["check", str(scene)]):
        result = cli(*command)
        assert result.returncode == 2
        assert "Traceback" not in result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and key in lines[0], result.stderr
    assert not (tmp_path / "out").exists()


def test_unwritable_output_folder_is_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = cli("run", "--out", str(blocker / "sub"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_petsc_option_before_the_scene_file_keeps_the_scene(tmp_path):
    scene = tmp_path / "mine.toml"
    scene.write_text("[wheel]\nhub_radius = 0.4\n")   # invalid: must be reported, not ignored
    result = cli("run", "-rolling_snes_monitor", str(scene), "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "wheel.hub_radius" in result.stderr


@pytest.mark.parametrize("args, word", [
    (["--set", "time.dt"], "time.dt"),
    (["--set", "time.dt=-1"], "time.dt"),
    (["--set", "wheel.colour=red"], "wheel.colour"),
    (["--frobnicate"], "frobnicate"),
    (["no_such_scene.toml"], "no_such_scene.toml"),
])
def test_bad_command_line_is_one_line_exit_2(tmp_path, args, word):
    result = cli("run", *args, "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and word in result.stderr


@pytest.mark.parametrize("command", ["steady", "stability"])
@pytest.mark.parametrize("args, word", [
    (["--set", "steady.modes=0"], "steady.modes = 0: must be >= 1"),
    (["--set", "steady.moment=1450", "--set", "steady.slip_ratio=0.002"],
     "steady.moment = 1450.0: give exactly one of steady.angular_velocity, steady.slip_ratio, "
     "steady.moment (steady.slip_ratio = 0.002 is given too)"),
    (["--set", "steady.slip_ratio=1.5"], "steady.slip_ratio = 1.5: must be in (-1, 1)"),
    (["--set", "steady.speed=fast"], "steady.speed = 'fast': must be a number"),
    (["--frobnicate"], "frobnicate"),
])
def test_steady_commands_bad_input_is_one_line_exit_2(tmp_path, command, args, word):
    """Refused before the steady solver is imported: these need none."""
    result = cli(command, *args, "--out", str(tmp_path / "out"), "-rolling_snes_monitor")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fenics-rolling: ") and word in lines[0], \
        result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["steady", "stability"])
def test_steady_commands_hand_the_scene_to_the_solver(tmp_path, monkeypatch, command):
    """``steady`` and ``stability`` load the scene, initialise PETSc with the PETSc options and
    return what ``fenics_rolling.steady.commands`` returns (a stand-in here)."""
    calls, petsc = [], []

    def stand_in(name):
        def command_function(scene, out, **kw):
            calls.append((name, scene, out, kw))
            return 7
        return command_function

    commands = types.SimpleNamespace(steady=stand_in("steady"), stability=stand_in("stability"))
    monkeypatch.setitem(sys.modules, "fenics_rolling.steady",
                        types.SimpleNamespace(commands=commands))
    monkeypatch.setitem(sys.modules, "fenics_rolling.steady.commands", commands)
    import petsc4py

    monkeypatch.setattr(petsc4py, "init", lambda args: petsc.append(args))
    monkeypatch.chdir(tmp_path)
    assert cli_module.main([command, "--set", "steady.moment=1450", "-rolling_snes_rtol",
                            "1e-9"]) == 7
    name, scene, out, kw = calls.pop()
    assert (name, out) == (command, f"results/default-{command}")
    assert scene == load_scene(None, ["steady.moment=1450"]) and scene.steady.mode == "moment"
    assert kw == {"force": False, "progress": True, "scene_source": "<embedded default>"}
    assert petsc.pop()[1:] == ["-rolling_snes_rtol", "1e-9"]
    (tmp_path / "mine.toml").write_text("[steady]\nangular_velocity = 3.0\n")
    assert cli_module.main([command, "mine.toml", "--out", "there", "--force", "--quiet"]) == 7
    name, scene, out, kw = calls.pop()
    assert (out, scene.steady.mode) == ("there", "angular_velocity")
    assert kw == {"force": True, "progress": False, "scene_source": "mine.toml"}
    assert cli_module.main([command, "--out", "there", "mine.toml"]) == 7
    assert calls.pop()[2] == "there" and not (tmp_path / "results").exists()


def test_check_prints_the_resolved_scene(tmp_path):
    result = cli("check", "--set", "loads.moment=123.5")
    assert result.returncode == 0
    assert "moment = 123.5" in result.stdout
    # an old 3D file (its loads totals, no loads.basis): read as before, one note on stderr
    old = tmp_path / "old.toml"
    old.write_text("[mesh]\ndim = 3\n[loads]\naxle_load = 600.0\n")
    result = cli("check", str(old))
    assert result.returncode == 0, result.stderr
    assert 'basis = "total"' in result.stdout and "axle_load = 600.0" in result.stdout
    assert result.stderr.count("\n") == 1
    assert result.stderr.startswith("fenics-rolling: note: ") and "read as totals" in result.stderr


def test_run_writes_outputs_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "run"
    first = cli("run", "--out", str(out), "--quiet", *sets(TINY))
    assert first.returncode == 0, first.stderr
    rows, meta = assert_readable(out, "completed")
    assert {r["phase"] for r in rows} == {"settle", "drive"}
    for key in ("versions", "dofs", "newton", "timings", "profile", "scene", "processes"):
        assert key in meta
    assert_profile(meta, first.stdout)
    stamp = (out / "timeseries.csv").stat().st_mtime_ns
    second = cli("run", "--out", str(out), "--quiet", *sets(TINY))
    assert second.returncode == 2 and "--force" in second.stderr
    assert (out / "timeseries.csv").stat().st_mtime_ns == stamp
    third = cli("run", "--out", str(out), "--quiet", "--force", *sets(TINY))
    assert third.returncode == 0


def test_diverged_run_exits_3_and_leaves_readable_files(tmp_path):
    out = tmp_path / "diverged"
    # one Newton iteration and no retries cannot converge once the load ramps in
    result = cli("run", "--out", str(out), "--quiet",
                 *sets(TINY + ["solver.max_iterations=1", "solver.max_retries=0"]))
    assert result.returncode == 3
    assert "diverged" in result.stderr and "Traceback" not in result.stderr
    _, meta = assert_readable(out, "diverged")
    assert "did not converge" in meta["message"]
    assert_profile(meta, result.stdout)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_exits_130_and_leaves_readable_files(tmp_path, sig):
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(CLI + ["run", "--out", str(out), "--quiet",
                                   *sets(COARSE + ["time.drive_time=5.0", "output.every=1",
                                                   "output.fields=true"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.time() + 300
    while time.time() < deadline:
        series = out / "timeseries.csv"
        if series.exists() and len(series.read_text().splitlines()) > 6:
            break
        time.sleep(0.5)
    proc.send_signal(sig)
    try:
        _, stderr = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:        # where it is stuck (the CLI's faulthandler)
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2)
        proc.kill()
        _, stderr = proc.communicate()
        pytest.fail(f"no stop 120 s after signal {sig}; its stacks:\n{stderr[-6000:]}")
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    rows, _ = assert_readable(out, "interrupted")
    assert len(rows) > 5


@pytest.mark.parametrize(("kind", "law"), [(kind, "arctan") for kind in MODEL_KINDS]
                         + [("nonlinear", "coulomb")])
@pytest.mark.slow
def test_mpirun_two_ranks_reproduces_serial(tmp_path, kind, law):
    """The time series of a settle + drive with stick/slip on 2 ranks equals the serial one,
    for every model kind (the linear kinds gather the contact block and, by default, solve
    with a copy of the bulk factor on each rank), and for exact Coulomb (its stick anchors,
    updated at every local node, owned or ghost).

    Tolerance: 1e-6 relative to each column's scale. Partitioning changes only the order of
    floating-point sums and MUMPS' pivoting, i.e. round-off (1e-14). With Newton's tolerance
    set tight here (1e-9 of the weight on the residual), 100 steps of stick/slip amplify that to
    ~1e-8, not to the default tolerance's 1e-5, which would hide a real difference.
    """
    scene = COARSE + ["time.settle_time=0.1", "loads.ramp_time=0.04", "time.drive_time=0.1",
                      "output.fields=false", "solver.force_tolerance=1e-9",
                      "output.probes=[[0.0, 0.0], [0.25, 0.3]]", f"model.kind={kind}",
                      f"friction.law={law}"]
    serial = cli("run", "--out", str(tmp_path / "serial"), "--quiet", *sets(scene))
    assert serial.returncode == 0, serial.stderr
    parallel = subprocess.run(["mpirun", "--oversubscribe", "-n", "2"] + CLI + [
        "run", "--out", str(tmp_path / "mpi"), "--quiet", *sets(scene)],
        capture_output=True, text=True, env=ENV, timeout=900)
    assert parallel.returncode == 0, parallel.stderr
    meta = json.loads((tmp_path / "mpi" / "run.json").read_text())
    assert meta["processes"] == 2

    a, b = (run_folder.read_csv(tmp_path / name / "timeseries.csv") for name in ("serial", "mpi"))
    pa, pb = (run_folder.read_csv(tmp_path / name / "probes.csv") for name in ("serial", "mpi"))
    assert len(a["t"]) == len(b["t"]) and len(pa["t"]) == len(pb["t"]) > 0
    built = load_scene(None, scene)
    assert_runs_agree(built, pa, pb, OTHER_PARTITION)
    assert_runs_agree(built, a, b, OTHER_PARTITION, skip=SOLVER_COUNTS)
