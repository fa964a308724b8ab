"""Checkpoint and restart (``checkpoint.py``, ``fenics-rolling run --resume``): a run stopped and
resumed, once in the settle and once in the drive, reproduces the uninterrupted run, also on
another number of processes; a checkpoint of another scene is refused with one line."""

import subprocess
import sys

import pytest
from mpi4py import MPI

from conftest import (COARSE, OTHER_PARTITION, SAME_PARTITION, SOLVER_COUNTS, SUBPROCESS_ENV,
                      assert_runs_agree)
from fenics_rolling import checkpoint, run_folder
from fenics_rolling.scene import load_scene
from fenics_rolling.simulation import RunInterrupted, Simulation

SCENE = COARSE + ["time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.1"]


def _simulation(folder=None, stop_at=None, law="arctan"):
    stop = None if stop_at is None else (lambda: sim.stats["steps"] >= stop_at)
    sim = Simulation.from_scene(load_scene(None, SCENE + [f"friction.law={law}"]),
                                MPI.COMM_WORLD, stop_requested=stop)
    if folder is not None:
        sim.checkpointer = checkpoint.Checkpointer(folder, MPI.COMM_WORLD, 0)
    return sim


@pytest.mark.mpi
def test_a_resumed_run_reproduces_the_uninterrupted_one(shared_tmp):
    """Stopped at step 30 (settling, "auto" damping adapting) and at step 115 (driving, stick
    and slip), resumed each time from the checkpoint written at the stop: every column of every
    row equals the uninterrupted run's to round-off (the state, the integrator's history, the
    audit, the step control and the condensed solver's cached factors are all restored, and
    exact Coulomb's stick anchors: the run is exact Coulomb's, the state that holds more than
    the arctan law's). Serially and on 2 ranks. Round-off: SAME_PARTITION, 1e-8 of each
    column's physical scale (conftest.physical_scales); measured 0 serially, up to 1e-12 on 2
    ranks, where the order of MPI's and MUMPS' sums changes from run to run."""
    law = "coulomb"
    reference = _simulation(law=law)
    reference.run()
    first = _simulation(shared_tmp, stop_at=30, law=law)
    with pytest.raises(RunInterrupted):
        first.run()
    assert first.phase == "settle"
    second = _simulation(shared_tmp, stop_at=115, law=law)
    checkpoint.restore(second, *checkpoint.load(shared_tmp))
    with pytest.raises(RunInterrupted):
        second.run()
    assert second.phase == "drive"
    last = _simulation(shared_tmp, law=law)
    checkpoint.restore(last, *checkpoint.load(shared_tmp))
    last.run()
    assert_runs_agree(reference.scene, reference.rows, last.rows, SAME_PARTITION)
    assert [s["step"] for s in last.resumes] == [30, 115]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "fenics_rolling", *args], env=SUBPROCESS_ENV,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")
def test_resume_continues_a_completed_run_in_place_and_refuses_another_scene(tmp_path):
    """fenics-rolling run --resume DIR --set time.drive_time=...: the run goes on in DIR, its
    CSV files continue where the checkpoint was (the same rows as a run of the longer drive
    from the start, to round-off), here resumed under mpirun -n 2 from a serial run (serial =
    2 ranks to round-off: OTHER_PARTITION, 1e-6 of each column's physical scale; measured
    1e-12); another scene key, or a folder without
    a checkpoint, is refused with one line and exit status 2."""
    keys = [item for key in SCENE for item in ("--set", key)]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert _cli("run", "--out", str(whole), "--quiet", *keys,
                "--set", "time.drive_time=0.15").returncode == 0
    assert _cli("run", "--out", str(part), "--quiet", *keys).returncode == 0
    resumed = subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable, "-m", "fenics_rolling", "run",
                              "--resume", str(part), "--quiet", "--set", "time.drive_time=0.15"],
                             env=SUBPROCESS_ENV, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    a = run_folder.read_csv(whole / "timeseries.csv")
    b = run_folder.read_csv(part / "timeseries.csv")
    assert len(a["t"]) == len(b["t"])
    assert_runs_agree(load_scene(None, SCENE + ["time.drive_time=0.15"]), a, b, OTHER_PARTITION,
                      skip=SOLVER_COUNTS)
    meta = run_folder.read_json(part / "run.json")
    assert meta["status"] == "completed" and len(meta["resumed"]) == 1
    # the timings per step count the steps this process took, not those before the resume
    steps, since = meta["newton"]["steps"], meta["resumed"][0]["step"]
    assert 0 < since < steps and meta["timings"]["timed_steps"] == steps - since
    assert meta["timings"]["wall_per_step"] == meta["timings"]["total"] / (steps - since)
    refused = _cli("run", "--resume", str(part), "--set", "material.young_modulus=1e7")
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        f"fenics-rolling: --resume {part}: the checkpoint was made with "
        "material.young_modulus = 5000000.0, this run has 10000000.0; a resumed run may change "
        "only " + ", ".join(checkpoint.RESUMABLE)]
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "run.json").write_text("{}")
    missing = _cli("run", "--resume", str(empty))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1
    assert "no checkpoint.npz there" in missing.stderr
