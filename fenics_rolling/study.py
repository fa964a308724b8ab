"""Parameter studies: run scenes as separate processes and read back what they wrote.

The work-precision benchmark and the stability map (``demos/``) run dozens of scenes that differ
in a few ``--set`` overrides. Each case is its own ``fenics-rolling run`` process (optionally
under ``mpirun``), so a case that diverges or crashes cannot take the study down, PETSc's
options database starts clean, and the timings are the ones a user gets. This module does not
import dolfinx; it only reads ``run.json`` and ``timeseries.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

#: Exit statuses of ``fenics-rolling run`` (``cli.py``), by name.
STATUS_BY_CODE = {0: "completed", 2: "bad-input", 3: "diverged", 130: "interrupted"}

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")


@dataclasses.dataclass
class Case:
    """One finished (or failed) run of a study.

    ``status`` is the run's own status from run.json ("completed", "diverged", ...), or the exit
    status by name when run.json is missing, or "timeout". ``series`` holds the time-series
    columns as float arrays (``phase`` as an array of strings); ``summary`` is run.json.
    """

    overrides: list[str]
    folder: pathlib.Path
    status: str
    returncode: int
    wall_time: float
    summary: dict
    series: dict[str, np.ndarray]
    stderr: str = ""

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    @property
    def settle_end(self) -> float:
        """Time at which the drive phase began (nan if the run never reached it)."""
        if "phase" not in self.series:
            return math.nan
        drive = np.flatnonzero(self.series["phase"] == "drive")
        if not len(drive):
            return math.nan
        return float(self.series["t"][max(drive[0] - 1, 0)])

    def drive(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(tau, values) of one column over the drive phase, tau = t - start of the drive."""
        if "phase" not in self.series:
            return np.zeros(0), np.zeros(0)
        keep = self.series["phase"] == "drive"
        return self.series["t"][keep] - self.settle_end, self.series[name][keep]

    def timing(self, key: str) -> float:
        return float(self.summary.get("timings", {}).get(key, math.nan))


def read_series(path: pathlib.Path) -> dict[str, np.ndarray]:
    """timeseries.csv as arrays; a cut last line (a run killed mid-write) is dropped."""
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and None in rows[-1].values():
        rows = rows[:-1]
    columns: dict[str, np.ndarray] = {}
    for key in (rows[0].keys() if rows else ()):
        values = [r[key] for r in rows]
        try:
            columns[key] = np.array([float(v) for v in values])
        except ValueError:
            columns[key] = np.array(values)
    return columns


def run_case(overrides: list[str], folder: str | os.PathLike, *, ranks: int = 1,
             timeout: float | None = None, petsc_options: list[str] = ()) -> Case:
    """Run the default scene with ``overrides`` into ``folder`` (overwritten) and read it back.

    Output fields and progress lines are off; ``petsc_options`` (e.g. ``["-rolling_bulk_factor",
    "mumps"]``) go on the command line.
    """
    folder = pathlib.Path(folder)
    cmd = [sys.executable, "-m", "fenics_rolling", "run", "--out", str(folder), "--force",
           "--quiet"]
    for item in ["output.fields=false", *overrides]:
        cmd += ["--set", item]
    cmd += list(petsc_options)
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks)] + cmd
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)
        code, stderr = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as err:
        code, stderr = -1, (err.stderr or b"").decode() if isinstance(err.stderr, bytes) \
            else (err.stderr or "")
    wall = time.perf_counter() - start
    summary = {}
    if (folder / "run.json").exists():
        try:
            summary = json.loads((folder / "run.json").read_text())
        except json.JSONDecodeError:
            summary = {}
    if code == -1:
        status = "timeout"
    else:
        status = summary.get("status") or STATUS_BY_CODE.get(code, f"exit {code}")
        if status == "running":          # killed without writing its end
            status = STATUS_BY_CODE.get(code, f"exit {code}")
    return Case(list(overrides), folder, status, code, wall, summary,
                read_series(folder / "timeseries.csv"), stderr)


def relative_rms_error(tau: np.ndarray, values: np.ndarray, tau_ref: np.ndarray,
                       ref: np.ndarray, window: tuple[float, float] | None = None) -> float:
    """RMS of (values - ref) over the reference times in ``window``, divided by RMS(ref).

    ``values`` is interpolated linearly onto the reference times; the window defaults to the
    whole overlap of the two drive phases. A run that did not reach the window's end gives nan.
    """
    lo, hi = window if window is not None else (0.0, float(tau_ref[-1]))
    if len(tau) == 0 or tau[-1] < hi - 1e-9 * max(hi, 1.0):
        return math.nan
    keep = (tau_ref >= lo) & (tau_ref <= hi)
    if not keep.any():
        return math.nan
    diff = np.interp(tau_ref[keep], tau, values) - ref[keep]
    scale = math.sqrt(float(np.mean(ref[keep] ** 2)))
    return math.sqrt(float(np.mean(diff**2))) / scale if scale > 0 else math.nan


def observed_order(h: np.ndarray, error: np.ndarray) -> float:
    """Least-squares slope of log(error) against log(h): the observed order of convergence."""
    h, error = np.asarray(h, float), np.asarray(error, float)
    keep = np.isfinite(error) & (error > 0) & (h > 0)
    if keep.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(h[keep]), np.log(error[keep]), 1)[0])


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by rising cost."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    order = [i for i in np.argsort(cost, kind="stable") if np.isfinite(error[i])
             and np.isfinite(cost[i])]
    front, best = [], math.inf
    for i in order:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=int)
