"""A hard kill or a full disk loses no data (issue 30): CLI runs are SIGKILLed at several moments
and resumed, or run into a file system that fills up and resumed once there is room; the resumed
run equals the uninterrupted one, its fields included. These tests start their own processes
(serial pytest only)."""

import errno
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from conftest import COARSE, SUBPROCESS_ENV
from fenics_rolling import checkpoint, field_parts, output, run_folder
from fenics_rolling.field_parts import field_times
from fenics_rolling.post.fields import read_fields
from fenics_rolling.runner import EXIT_DISK_FULL

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")

#: the coarse scene of test_checkpoint with the fields on: 5 settle + 2.5 drive field parts
SCENE = COARSE + ["time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.1",
                  "output.fields=true", "output.every=5", "output.checkpoint_every=8"]
ARGS = [item for key in SCENE for item in ("--set", key)]
MPI_ENV = dict(SUBPROCESS_ENV, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMP_NUM_THREADS="1")
TMPS = ("checkpoint.npz.tmp.npz", "fields.xdmf.tmp", "run.json.tmp")
#: the one line of a full device (the run's own words, issue 30)
FULL = re.compile(r"fenics-rolling: no space left on device while writing (\S+); the run "
                  r"stopped at step (\d+); the files written so far are readable; free space "
                  r"and resume with `run --resume (\S+)`")


def _command(*args, ranks=1):
    command = [sys.executable, "-m", "fenics_rolling", "run", "--quiet", *args]
    return (["mpirun", "-n", str(ranks)] if ranks > 1 else []) + command


def _start(*args, ranks=1, nice=0):
    """The run as a process; ``nice``: at a lower priority than the test's polling."""
    return subprocess.Popen(_command(*args, ranks=ranks), env=MPI_ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=(lambda: os.nice(nice)) if nice else None)


def _run(*args, ranks=1):
    return subprocess.run(_command(*args, ranks=ranks), env=MPI_ENV, text=True,
                          capture_output=True, timeout=600)


def _rows(folder: pathlib.Path) -> list[list[str]]:
    """The whole rows of timeseries.csv so far (split at the commas; the header left out)."""
    try:
        text = (folder / run_folder.TIMESERIES).read_text()
    except FileNotFoundError:
        return []
    return [line.split(",") for line in text.splitlines(keepends=True)[1:] if line[-1] == "\n"]


def _kill_when(proc, ready, victim=None, tight=False) -> bool:
    """SIGKILL ``victim`` (default ``proc``) once ``ready()`` holds; wait for ``proc`` to end.
    False if the run ended first. ``tight``: poll without sleeping (to catch a short write)."""
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if ready():
            os.kill((victim or proc).pid, signal.SIGKILL)
            proc.communicate(timeout=120)
            return True
        if not tight:
            time.sleep(0.002)
    proc.kill()
    proc.communicate()
    return False


def _meta(folder):
    return json.loads((folder / run_folder.SUMMARY).read_text())


def _assert_fields_readable(folder):
    """Every dataset fields.xdmf names opens with h5py, has the shape the XDMF says and is
    finite; each field's times are listed once, in order; the reader agrees."""
    domain = ET.parse(folder / field_parts.INDEX).getroot().find("Domain")
    for collection in domain.findall("Grid[@CollectionType='Temporal']"):
        times = [float(g.find("Time").get("Value")) for g in collection.findall("Grid")]
        assert len(times) and np.all(np.diff(times) > 0), collection.get("Name")
        for item in collection.iter("DataItem"):
            name, _, dataset = item.text.strip().partition(":")
            with h5py.File(folder / name, "r") as h5:
                values = np.asarray(h5[dataset])
            assert values.shape == tuple(int(n) for n in item.get("Dimensions").split())
            assert np.all(np.isfinite(values))
    fields = read_fields(folder)
    assert list(fields.times) == field_times(folder)
    return fields


def _killed(folder, checkpoint_steps):
    """After a kill: run.json says running, at the last checkpoint (or the one before: run.json
    follows the checkpoint, a kill may fall between the two); the fields read back."""
    meta = _meta(folder)
    assert meta["status"] == "running", meta["status"]
    step = checkpoint.load(folder)[0]["stats"]["steps"]
    assert step - meta["checkpoint"]["step"] in (0, 8)
    assert step % 8 == 0 and step <= len(_rows(folder)) - 1
    checkpoint_steps.append(step)
    _assert_fields_readable(folder)
    return step


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (started as the first of the module's processes)."""
    folder = tmp_path_factory.mktemp("hard_kill") / "reference"
    done = _run("--out", str(folder), *ARGS)
    assert done.returncode == 0, done.stderr
    return folder


def assert_same_run(folder, reference, atol=1e-9):
    """The time series and the fields of ``folder`` equal the reference's, to ``atol`` of the
    physics' scales: forces against the weight W, lengths against the radius R, speeds against
    sqrt(g R), rotation rates against sqrt(g / R), energies against W R, pressures against
    W / R (the mean pressure if the weight bore on one radius; the patch's is larger). A resumed
    run restores the whole state and the CSV holds full-precision floats, so serially they
    agree to round-off (1e-9 leaves room for the 2-rank resume's different sums)."""
    a, b = (run_folder.read_csv(f / run_folder.TIMESERIES) for f in (reference, folder))
    meta = _meta(reference)
    weight, radius = meta["total_weight"], meta["scene"]["wheel"]["outer_radius"]
    gravity = meta["scene"]["loads"]["gravity"]
    scales = {"normal_force": weight, "tangential_force": weight, "moment": weight * radius,
              "z1": radius, "z2": radius, "alpha": 1.0, "v1": np.sqrt(gravity * radius),
              "v2": np.sqrt(gravity * radius), "omega": np.sqrt(gravity / radius),
              "slip_velocity": np.sqrt(gravity * radius),
              **{name: weight * radius for name in a
                 if name.endswith(("_energy", "_work", "_dissipation", "_residual"))}}
    assert list(a["phase"]) == list(b["phase"])
    np.testing.assert_allclose(b["t"], a["t"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b["newton_iterations"], a["newton_iterations"])
    for name, scale in scales.items():
        assert np.max(np.abs(b[name] - a[name])) <= atol * scale, name
    fa, fb = read_fields(reference), _assert_fields_readable(folder)
    np.testing.assert_allclose(fb.times, fa.times, rtol=0, atol=1e-12)
    # the nodes of a mesh written on another number of processes are in another order
    distance, where = cKDTree(fb.points).query(fa.points)
    assert np.max(distance) <= 1e-12 * radius
    for t in (fa.times[1], fa.times[len(fa.times) // 2], fa.times[-1]):
        sa, sb = fa.at(t), fb.at(t)
        assert np.max(np.abs(sb.displacement[where] - sa.displacement)) <= atol * radius
        assert np.max(np.abs(sb.velocity[where] - sa.velocity)) <= atol * np.sqrt(
            gravity * radius)
        assert np.max(np.abs(sb.pressure[where] - sa.pressure)) <= atol * weight / radius


def test_killed_three_times_and_resumed_equals_the_uninterrupted_run(reference, tmp_path):
    """SIGKILL in the settle (a step after a checkpoint), in the drive, and as soon as a
    checkpoint's temporary file shows (the folder polled; up to four tries until the kill
    leaves one behind, i.e. hit the write itself; a near miss kills between the field part's
    close and the checkpoint's rename, also a moment to survive). After each kill run.json
    says "running" with the last checkpoint's step and every field fields.xdmf lists reads
    back; each resume says in one line what it dropped and removes it (no stray part, no
    .tmp); the run finally equals the uninterrupted one and run.json lists the resumes."""
    folder = tmp_path / "killed"
    steps: list[int] = []
    proc = _start("--out", str(folder), *ARGS)
    assert _kill_when(proc, lambda: len(_rows(folder)) >= 12)           # settle, step 11+
    assert _rows(folder)[-1][1] == "settle"
    first = _killed(folder, steps)
    assert first < len(_rows(folder)) - 1              # rows after the checkpoint to drop

    proc = _start("--resume", str(folder))
    assert _kill_when(proc, lambda: sum(r[1] == "drive" for r in _rows(folder)) >= 13)
    second = _killed(folder, steps)
    assert second > first and _rows(folder)[-1][1] == "drive"

    seen, attempts = [], 0
    tmps = [str(folder / name) for name in TMPS]
    series = folder / run_folder.TIMESERIES
    late = 0.97 * (reference / run_folder.TIMESERIES).stat().st_size
    while not seen and attempts < 3:                # a kill at a checkpoint's first .tmp
        attempts += 1
        size = series.stat().st_size        # the resume cuts it, then goes on past it

        def ready():
            if not any(map(os.path.exists, tmps)):
                # near the end, if the poll missed every write (this machine is shared)
                return series.stat().st_size > max(size, late)
            return series.stat().st_size > size

        proc = _start("--resume", str(folder), nice=10)
        assert _kill_when(proc, ready, tight=True)
        seen = [name for name in TMPS if (folder / name).exists()]   # still: the kill hit it
        _killed(folder, steps)
        if series.stat().st_size > late:
            break
    done = _run("--resume", str(folder))
    assert done.returncode == 0, done.stderr
    dropped = [line for line in done.stdout.splitlines() if "dropped what the run" in line]
    if seen:                               # (a kill just after a checkpoint leaves nothing)
        assert len(dropped) == 1 and all(name in dropped[0] for name in seen), (seen, dropped)
    assert not any((folder / name).exists() for name in TMPS)
    listed = {p["name"] for p in checkpoint.load(folder)[0]["field_parts"]}
    assert {p.stem for p in (folder / field_parts.DIRECTORY).iterdir()} == listed
    meta = _meta(folder)
    assert meta["status"] == "completed"
    assert [r["step"] for r in meta["resumed"]] == steps
    assert all(r["previous_status"] == "running" for r in meta["resumed"])
    assert_same_run(folder, reference)
    print(f"{len(steps)} kills: settle, drive, {attempts} tried at a checkpoint's write: "
          f"{f'caught in it {seen}' if seen else 'missed it'}; resumed from steps {steps}")


def test_under_mpirun_a_killed_rank_and_a_killed_launcher(reference, tmp_path):
    """mpirun -n 2: one rank SIGKILLed in the settle (the launcher then ends the other), resumed
    on 2 ranks and the launcher alone SIGKILLed in the drive (its ranks end soon, or finish
    the run), then resumed serially if it did not finish: the
    run equals the serial uninterrupted one (to 1e-9 of the scales: sums in another order)
    and the fields of both partitions read back onto one mesh."""
    folder = tmp_path / "mpi"
    steps: list[int] = []
    proc = _start("--out", str(folder), *ARGS, ranks=2)
    while proc.poll() is None and len(_rows(folder)) < 12:
        time.sleep(0.002)
    ranks = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                           text=True).stdout.split()
    assert len(ranks) == 2
    os.kill(int(ranks[-1]), signal.SIGKILL)             # one rank; the launcher ends the other
    proc.communicate(timeout=120)
    assert proc.returncode != 0
    _killed(folder, steps)
    proc = _start("--resume", str(folder), ranks=2)
    assert _kill_when(proc, lambda: sum(r[1] == "drive" for r in _rows(folder)) >= 5)
    # the ranks, orphaned, either end within seconds or run on to the end (Open MPI 4.1 does
    # either; a resume meanwhile is refused, see test_a_folder_that_cannot_be_resumed...)
    waited = time.monotonic()
    while subprocess.run(["pgrep", "-f", f"resume {folder}"]).returncode == 0:
        assert time.monotonic() - waited < 120, "orphaned ranks run on"
        time.sleep(0.1)
    after = _meta(folder)["status"]
    print(f"launcher killed: its ranks left the run {after}")
    assert after in ("running", "completed")
    if after == "running":
        _killed(folder, steps)
        done = _run("--resume", str(folder))
        assert done.returncode == 0, done.stderr
    meta = _meta(folder)
    assert meta["status"] == "completed"
    resumed = [r["step"] for r in meta["resumed"]]
    assert resumed == steps
    assert_same_run(folder, reference)


def _mount(where: pathlib.Path, size: int) -> bool:
    where.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True).returncode == 0


@pytest.mark.parametrize("ranks", [1, 2])
def test_a_full_disk_stops_the_run_in_one_line_and_it_resumes_once_there_is_room(
        reference, tmp_path, ranks):
    """The run writes into a tmpfs of half the reference folder's size: it stops with the one
    line of a full disk and exit status 4, no temporary file left, run.json saying "disk full"
    and every listed field readable; the tmpfs made larger, run --resume finishes it and it
    equals the uninterrupted run. Serially and under mpirun -n 2 (where HDF5 cannot close the
    part it was writing: dolfinx's destructor would abort, ``compat.close_or_keep_xdmf``)."""
    where = tmp_path / "small"
    size = sum(f.stat().st_size for f in reference.rglob("*") if f.is_file()) // 2
    if os.geteuid() != 0 or not _mount(where, size):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        folder = where / "run"
        full = _run("--out", str(folder), *ARGS, ranks=ranks)
        assert full.returncode == EXIT_DISK_FULL == 4, full.stderr
        # one line of ours, no traceback and no HDF5 error stack (compat.silence_hdf5_errors);
        # under mpirun the launcher adds its own banner on the exit status
        lines = [line for line in full.stderr.splitlines() if "fenics-rolling" in line]
        assert len(lines) == 1 and FULL.fullmatch(lines[0]), full.stderr
        assert "Traceback" not in full.stderr and "HDF5" not in full.stderr, full.stderr
        if ranks == 1:
            assert full.stderr.strip() == lines[0]
        assert FULL.fullmatch(lines[0]).group(3) == str(folder)
        assert not [f for f in folder.rglob("*tmp*")]
        meta = _meta(folder)
        assert meta["status"] == "disk full" and meta["message"] == lines[0].split(": ", 1)[1]
        _assert_fields_readable(folder)
        subprocess.run(["mount", "-o", f"remount,size={4 * size}", str(where)], check=True)
        done = _run("--resume", str(folder))
        assert done.returncode == 0, done.stderr
        assert _meta(folder)["resumed"][0]["previous_status"] == "disk full"
        assert_same_run(folder, reference)
    finally:
        subprocess.run(["umount", str(where)])


def test_a_folder_that_cannot_be_resumed_gets_one_line(reference, tmp_path):
    """A CSV file shorter than its checkpoint knew, a field part the checkpoint holds gone, or
    the run still going (run.json's process alive: an orphaned rank of a killed launcher):
    one line, exit status 2, no traceback, nothing changed."""
    still = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)",
                              "fenics_rolling"])        # a process named like a run
    try:
        for broken in ("timeseries", "part", "running"):
            folder = tmp_path / broken
            shutil.copytree(reference, folder)
            if broken == "timeseries":
                (folder / "timeseries.csv").write_text("t\n0\n")
            elif broken == "part":
                (folder / field_parts.DIRECTORY / "part_0001.h5").unlink()
            else:
                meta = dict(_meta(folder), status="running", pid=still.pid)
                (folder / run_folder.SUMMARY).write_text(json.dumps(meta))
            before = sorted((p.name, p.stat().st_size) for p in folder.rglob("*"))
            refused = _run("--resume", str(folder))
            assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, \
                refused.stderr
            assert ("the run there is still going" if broken == "running" else
                    "the run cannot be resumed") in refused.stderr
            assert sorted((p.name, p.stat().st_size) for p in folder.rglob("*")) == before
    finally:
        still.kill()
        still.wait()


def test_a_full_disk_while_writing_run_json_leaves_the_previous_one(tmp_path, monkeypatch):
    """In-process: run.json's write failing with ENOSPC keeps the previous run.json, leaves no
    run.json.tmp and raises DiskFull naming run.json; the end-of-run write tries again."""
    from fenics_rolling.scene import load_scene
    from fenics_rolling.models import create_problem

    problem = create_problem(load_scene(None, COARSE), MPI.COMM_SELF)
    files = output.RunOutput(tmp_path, MPI.COMM_SELF, problem.msh, False)
    files.write_json({"status": "running"})
    real = pathlib.Path.write_text

    def full(self, *args, **kwargs):
        real(self, "{\"cut", **kwargs)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    monkeypatch.setattr(pathlib.Path, "write_text", full)
    with pytest.raises(output.DiskFull) as err:
        files.write_json({"status": "later"})
    assert err.value.path == str(tmp_path / "run.json")
    assert not (tmp_path / "run.json.tmp").exists()
    monkeypatch.setattr(pathlib.Path, "write_text", real)
    files.write_row({"t": 0.0})                        # skipped: the device is full
    files.write_json({"status": "disk full"}, agree=False)
    files.close()
    assert json.loads((tmp_path / "run.json").read_text()) == {"status": "disk full"}
    assert (tmp_path / "timeseries.csv").read_text().count("\n") == 1
