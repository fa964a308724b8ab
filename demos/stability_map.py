# # Stability map: where the time integrators and the model kinds converge, diverge or blow up
#
# For each time integrator (`time.integrator`: generalised-alpha, Newmark) and each model kind
# (`model.kind`: nonlinear, linear-corotational, linear), this study runs the default wheel over a
# grid of time steps dt against one of three stiffness parameters, with everything else at the
# default scene's values:
#
# - the friction regularisation velocity nu (`friction.regularisation_velocity`): a sticking tread
#   point is a damper of slope (2/pi) kappa p_n / nu, so a small nu is a stiff friction law;
# - the Winkler modulus k (`bedding.modulus`), the contact penalty;
# - the tyre's Young's modulus E (`material.young_modulus`).
#
# Each case is classified as
#
# - **converged**: the run completed and its energy stayed bounded (`energy_measures` below);
# - **diverged**: the run stopped because Newton failed (status "diverged", exit 3);
# - **energy blow-up**: the run completed, but its energy audit does not close;
# - **error**: anything else (a crash, a timeout); the CSV keeps the last lines of stderr.
#
# **The adaptive step is switched off in the map runs**: `solver.max_retries = 0` and
# `time.dt_min = dt`, so the first step whose Newton solve fails ends the run, and each point of
# the map is the behaviour of that one step size. The retries are recorded anyway (they are 0 by
# construction; a non-zero value would mean the step control ignored the setting).
#
# A second study is the validity of the plain `linear` kind: Eq. (8) in the global frame reads a
# rigid rotation as strain, and the settled wheel's unturned stress acts as a spurious torsional
# spring. The study drives the wheel with the `linear` kind and with a reference kind
# (`linear-corotational` by default: it differs from `linear` only by the rotated frame, so the
# difference is the rotation error alone), and finds the rotation angle at which the error
# of F_T (and of the slip s and the speed v1) first passes a threshold. It compares that
# angle with the validity angle the `linear` run reports in run.json.
#
# Run it with
#
# ```bash
# PYTHONPATH=. .venv/bin/python demos/stability_map.py --quick      # a few minutes on 2 cores
# PYTHONPATH=. .venv/bin/python demos/stability_map.py              # all combinations: a night
# PYTHONPATH=. .venv/bin/python demos/stability_map.py --smoke      # a tiny run for the tests
# ```
#
# Options: `--out FOLDER` (default `results/stability_map`; a non-empty folder is refused unless
# `--force`), `--ranks N` (MPI processes per case, default 1), `--jobs J` (cases run at the same
# time, default: cores / ranks), `--threshold` (the linear kind's error threshold, default 0.05),
# `--energy-threshold` (default 0.1), `--reference` (the rotation study's reference kind),
# `--set SECTION.KEY=VALUE` (an override for every case, e.g. `solver.snes_type=newtontr` to
# map the nonlinear kind with PETSc's Newton instead of the default solver), `--timeout`.
#
# Outputs in the folder: `stability.csv` (one row per case), `map_regularisation_velocity.png`,
# `map_bedding_modulus.png`, `map_young_modulus.png`, `linear_rotation.csv` (one row per driving
# moment), `linear_rotation_curves.csv` (the error curves) and `linear_rotation.png`. Every case
# keeps its `run.json` and `timeseries.csv` under `cases/` (`patch.csv` and `probes.csv` are
# deleted after the case is read, to keep the full study's folder small).
#
# Each case is its own `fenics-rolling run` process (`fenics_rolling.study.run_case`), so a case
# that diverges or crashes cannot take the study down. The script itself uses only numpy, csv
# and matplotlib (Agg).

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import dataclasses
import math
import os
import pathlib
import sys
import time

import numpy as np

from fenics_rolling import study

# ## The base scene
#
# The default wheel (R = 0.3 m, r_h = 0.18 m, E = 5 MPa, k = 1e8 Pa/m, kappa = 1, nu = 1e-4 m/s,
# M = 1450 N m/m, F_Z = -4700 N/m, settle 0.25 s) on a coarser mesh than the default's
# (0.018 m / 0.009 m): element size 0.03 m in the bulk and 0.015 m at the tread, degree 2
# (3.8k dofs). No probes, no fields. The drive is short: the maps ask whether a step size
# survives the settle (the drop onto the bedding, the load ramp) and the start of the drive
# (the moment's ramp, the patch going from stick to slip), not where the wheel gets to.

BASE = ["mesh.size=0.03", "mesh.tread_size=0.015", "mesh.degree=2", "output.probes=[]"]

#: The map parameters: file stem -> (scene key, axis label).
PARAMETERS = {
    "regularisation_velocity": ("friction.regularisation_velocity", "ν (m/s)"),
    "bedding_modulus": ("bedding.modulus", "k (Pa/m)"),
    "young_modulus": ("material.young_modulus", "E (Pa)"),
}
KINDS = ("nonlinear", "linear-corotational", "linear")
INTEGRATORS = ("generalized-alpha", "newmark")
#: Classes, in the order of the legend, with their marker and colour.
CLASSES = {
    "converged": ("o", "tab:green"),
    "energy blow-up": ("^", "tab:orange"),
    "diverged": ("X", "tab:red"),
    "error": ("s", "tab:gray"),
}
DEFAULT_MOMENT, DEFAULT_AXLE_FORCE = 1450.0, -4700.0
#: Column names of stability.csv.
COLUMNS = ("map", "kind", "integrator", "dt", "parameter", "value", "status", "class",
           "snes_type", "fallbacks", "retries", "steps", "mean_iterations", "max_iterations",
           "wall_time", "ms_per_step", "t_end", "stop_phase", "energy_measure",
           "energy_residual_fraction", "kinetic_excess", "energy_scale", "chatter", "folder",
           "message")


def log_grid(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """n log-spaced values from lo to hi, rounded to 3 significant digits."""
    return tuple(float(f"{v:.3g}") for v in np.geomspace(lo, hi, n))


@dataclasses.dataclass(frozen=True)
class Mode:
    """One study size.

    ``combos`` maps each map parameter to the (kind, integrator) pairs it runs, ``dt`` and
    ``values`` to its grid of steps (s) and parameter values; ``mesh`` are the mesh overrides;
    ``settle_time`` and ``drive_time`` the map runs' phases (s). The rotation study drives
    ``moments`` (N m/m, with the axle force scaled by the same factor from the default) for
    ``rotation_drive`` s at step ``rotation_dt``, and ``window`` is its error window (s).
    """

    name: str
    mesh: tuple[str, ...]
    settle_time: float
    drive_time: float
    dt: dict
    values: dict
    combos: dict
    moments: tuple[float, ...]
    rotation_drive: float
    rotation_dt: float
    window: float


ALL_COMBOS = tuple((k, i) for k in KINDS for i in INTEGRATORS)

# ## Grid designs
#
# - **full** (a night on 2 cores): every kind x integrator, dt from 1e-3 to 1.6e-2 s in 9
#   log-spaced steps (factor sqrt 2), the parameters in half-decade steps: nu 1e-5 ... 1e-2
#   (7 values), k 1e7 ... 1e9 and E 1e6 ... 1e8 (5 values each); 6 x 9 x (7 + 5 + 5) = 918
#   cases, settle 0.25 s, drive 0.3 s; the rotation study at M = 1450, 1000 and 500 N m/m
#   over 2 s. Estimated from the quick mode's cost per step: about an hour on 2 cores with the
#   default solvers, a few hours with `--set solver.snes_type=newtontr`.
# - **quick** (3-5 minutes on 2 cores: 175 s measured, 316 s beside another job): dt = 2e-3
#   (the default), 5.66e-3, 1.6e-2 s (factor 2.83); 3 values of each parameter (nu 1e-5,
#   1e-4, 1e-3; k 1e7, 1e8, 1e9; E 1e6, 5e6, 1e8); settle 0.15 s (extended by the code until
#   the wheel is at rest, to ~0.2 s), drive 0.15 s: 108 cases. It runs `nonlinear` and
#   `linear-corotational` with both integrators and **leaves the plain `linear` kind out of
#   the maps**: `linear` shares the condensed Newton, its stored factor and the contact
#   condensation with `linear-corotational`, and in a 0.15 s drive (|alpha| < 0.03 rad) the
#   two differ by the spurious spring only. The full mode maps it. The rotation study runs
#   M = 1450 and 500 N m/m over 1 s.
# - **smoke** (the test, 12-15 s on 2 cores): a very coarse mesh (0.06 m / 0.03 m, 1.2k dofs),
#   settle 0.1 s (extended to ~0.19 s), drive 0.1 s. The nu map runs `nonlinear` with
#   generalised-alpha at the default nu, with the default step 2e-3 s (it must converge) and
#   with 1.6e-2 s, where the end-of-step velocities of the stiff modes alternate from step to
#   step (F_T jumps, see `chatter`) and the energy audit does not close (it must not be
#   classified converged). The other two maps run one case each at the defaults and 2e-3 s,
#   `linear-corotational` with generalised-alpha (k map) and `linear` with Newmark (E map), so
#   that every kind and both integrators run; the rotation study runs M = 1450 N m/m for 0.1 s.

MODES = {
    "full": Mode(
        name="full", mesh=tuple(BASE), settle_time=0.25, drive_time=0.3,
        dt={p: log_grid(1e-3, 1.6e-2, 9) for p in PARAMETERS},
        values={"regularisation_velocity": log_grid(1e-5, 1e-2, 7),
                "bedding_modulus": log_grid(1e7, 1e9, 5),
                "young_modulus": log_grid(1e6, 1e8, 5)},
        combos={p: ALL_COMBOS for p in PARAMETERS},
        moments=(1450.0, 1000.0, 500.0), rotation_drive=2.0, rotation_dt=2e-3, window=0.02),
    "quick": Mode(
        name="quick", mesh=tuple(BASE), settle_time=0.15, drive_time=0.15,
        dt={p: (2e-3, 5.66e-3, 1.6e-2) for p in PARAMETERS},
        values={"regularisation_velocity": (1e-5, 1e-4, 1e-3),
                "bedding_modulus": (1e7, 1e8, 1e9),
                "young_modulus": (1e6, 5e6, 1e8)},
        combos={p: tuple((k, i) for k in ("nonlinear", "linear-corotational")
                         for i in INTEGRATORS) for p in PARAMETERS},
        moments=(1450.0, 500.0), rotation_drive=1.0, rotation_dt=2e-3, window=0.02),
    "smoke": Mode(
        name="smoke",
        mesh=("mesh.size=0.06", "mesh.tread_size=0.03", "mesh.degree=2", "output.probes=[]"),
        settle_time=0.1, drive_time=0.1,
        dt={"regularisation_velocity": (2e-3, 1.6e-2), "bedding_modulus": (2e-3,),
            "young_modulus": (2e-3,)},
        values={"regularisation_velocity": (1e-4,), "bedding_modulus": (1e8,),
                "young_modulus": (5e6,)},
        combos={"regularisation_velocity": (("nonlinear", "generalized-alpha"),),
                "bedding_modulus": (("linear-corotational", "generalized-alpha"),),
                "young_modulus": (("linear", "newmark"),)},
        moments=(1450.0,), rotation_drive=0.1, rotation_dt=2e-3, window=0.01),
}


# ## The cases


@dataclasses.dataclass(frozen=True)
class MapCase:
    """One point of a map: a kind and integrator, a step dt (s) and a parameter value."""

    parameter: str
    kind: str
    integrator: str
    dt: float
    value: float

    @property
    def name(self) -> str:
        return f"{self.parameter}/{self.kind}_{self.integrator}_dt{self.dt:.3g}_{self.value:.3g}"

    def overrides(self, mode: Mode, extra=()) -> list[str]:
        """The scene overrides: base scene, ``extra``, short drive, this point, no halving."""
        key = PARAMETERS[self.parameter][0]
        return [*mode.mesh, *extra, f"time.settle_time={mode.settle_time}",
                f"time.drive_time={mode.drive_time}", f"model.kind={self.kind}",
                f"time.integrator={self.integrator}", f"time.dt={self.dt!r}",
                f"time.dt_min={self.dt!r}", "solver.max_retries=0", f"{key}={self.value!r}"]


@dataclasses.dataclass(frozen=True)
class RotationCase:
    """One run of the rotation study: a kind at a driving moment (N m/m)."""

    kind: str
    moment: float

    @property
    def axle_force(self) -> float:
        """The default axle force scaled like the moment, F_Z = -4700 M / 1450 (N/m)."""
        return DEFAULT_AXLE_FORCE * self.moment / DEFAULT_MOMENT

    @property
    def name(self) -> str:
        return f"rotation/{self.kind}_M{self.moment:g}"

    def overrides(self, mode: Mode, extra=()) -> list[str]:
        """Base scene, ``extra``, the longer drive, the default (adaptive) step control."""
        return [*mode.mesh, *extra, f"time.settle_time={mode.settle_time}",
                f"time.drive_time={mode.rotation_drive}", f"time.dt={mode.rotation_dt!r}",
                f"model.kind={self.kind}", f"loads.moment={self.moment!r}",
                f"loads.axle_force={self.axle_force!r}"]


def map_cases(mode: Mode) -> list[MapCase]:
    """Every point of every map of ``mode``."""
    return [MapCase(p, kind, integrator, dt, value)
            for p in PARAMETERS for kind, integrator in mode.combos[p]
            for dt in mode.dt[p] for value in mode.values[p]]


def rotation_cases(mode: Mode, reference: str) -> list[RotationCase]:
    """The linear kind and the reference at each moment of ``mode``."""
    return [RotationCase(kind, m) for m in mode.moments for kind in ("linear", reference)]


def run_all(specs: list, mode: Mode, root: pathlib.Path, *, ranks: int, jobs: int,
            timeout: float, extra=()) -> dict:
    """Run every case, ``jobs`` at a time, each as its own process; returns {name: Case}.

    The most expensive cases (the smallest steps, the nonlinear kind) start first, so the
    last ones to finish are short. A line is printed as each case ends. ``patch.csv`` and
    ``probes.csv`` are deleted once the case has been read (the study reads only run.json and
    timeseries.csv). ``extra`` are overrides for every case (``--set``).
    """
    def cost(spec) -> float:
        dt = spec.dt if isinstance(spec, MapCase) else mode.rotation_dt
        duration = mode.settle_time + (mode.drive_time if isinstance(spec, MapCase)
                                       else mode.rotation_drive)
        return duration / dt * (2.0 if spec.kind == "nonlinear" else 1.0)   # steps, roughly

    order = sorted(specs, key=cost, reverse=True)
    done: dict = {}
    start = time.perf_counter()

    def one(spec):
        case = study.run_case(spec.overrides(mode, extra), root / spec.name, ranks=ranks,
                              timeout=timeout)
        for name in ("patch.csv", "probes.csv"):
            (case.folder / name).unlink(missing_ok=True)
        return spec, case

    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        for future in concurrent.futures.as_completed([pool.submit(one, s) for s in order]):
            spec, case = future.result()
            done[spec.name] = case
            print(f"  [{len(done):4d}/{len(order)}] {spec.name:70s} {case.status:10s} "
                  f"{case.wall_time:6.1f} s  (elapsed {time.perf_counter() - start:6.0f} s)",
                  flush=True)
    return done


# ## Classifying a case
#
# The energy audit of `timeseries.csv` is cumulative from t = 0, where the wheel is undeformed
# and at rest: `energy_residual` = Delta(K + U + B + V_g) - W_ext + D, zero for the exact
# solution (K kinetic, U strain, B bedding, V_g gravity energy, W_ext the work of the loads, D
# the dissipations, each >= 0). Two measures, both relative to an energy scale E of the run:
#
# - E = max(W_settle, |W_drive|, max K). W_settle = W_ext - V_g at the end of the settle is the
#   energy the weight (gravity and F_G) gives up as the wheel sinks into the bedding, W delta;
#   W_drive is the work of the axle loads over the drive; max K the largest kinetic energy.
#   These are the largest energies that pass through the run, so a residual measured against
#   E is a relative error of the energy balance, independent of the scene's size.
# - the residual measure |energy_residual(end)| / E: the discrete solution's energy balance at
#   the end, with every error the step made on the way (energy created by an unstable step,
#   or removed by the integrator's numerical dissipation, which also makes the results wrong).
# - the kinetic excess max_t (K - (W_ext - V_g)) / E: since U, B and D are >= 0 and K(0) = 0,
#   the exact solution has K(t) <= W_ext(t) - V_g(t) at every time: the wheel cannot move
#   faster than the work put in and the potential released allow. This bound uses only the
#   work and gravity terms, not the computed internal energies, and it is checked at every
#   step, so a blow-up in the middle of the run that later decays is caught too.
#
# A completed run is an "energy blow-up" when either measure exceeds the energy threshold
# (default 10 %, `--energy-threshold`) or a value is not finite. Measured in the quick map
# (2026-12-13): 0.1-0.4 % at the default step 2e-3 s, up to 4 % at 5.7e-3 s, 9.9 % for the
# stiff tyre (E = 100 MPa) at 1.6e-2 s, just inside, and the blow-ups from 59 % up. All blow-ups
# there were generalised-alpha at the largest step: the end-of-step velocities of the stiff
# modes (sticking tread points, a stiff tyre) alternate from step to step, the audit's
# trapezoidal sums of the alternating viscous and friction powers run away, and F_T jumps from
# step to step (`chatter`), while the kinetic energy stays within its bound (kinetic excess 0).


#: Columns that must stay finite in a converged run (friction_ratio and stick_fraction are nan
#: by definition while the wheel is out of contact).
FINITE_COLUMNS = ("z1", "z2", "alpha", "v1", "v2", "omega", "normal_force", "tangential_force",
                  "kinetic_energy", "external_work", "energy_residual")


def energy_measures(series: dict) -> dict:
    """The energy scale E (J/m), the residual and kinetic-excess measures of a run.

    Returns the keys ``energy_scale``, ``energy_residual_fraction`` (signed: positive when the
    books hold more energy, stored and dissipated, than was put in; negative when energy went
    missing, e.g. to numerical dissipation), ``energy_measure`` (its absolute value) and
    ``kinetic_excess``; nan when the series is empty.
    """
    nan = {"energy_scale": math.nan, "energy_residual_fraction": math.nan,
           "energy_measure": math.nan, "kinetic_excess": math.nan}
    if not series or len(series.get("t", ())) < 2:
        return nan
    work, gravity = series["external_work"], series["gravity_energy"]
    kinetic, residual = series["kinetic_energy"], series["energy_residual"]
    drive = np.flatnonzero(series["phase"] == "drive")
    settle_end = max(drive[0] - 1, 0) if len(drive) else len(work) - 1
    settle_work = work[settle_end] - gravity[settle_end]
    drive_work = work[-1] - work[settle_end]
    scale = max(abs(settle_work), abs(drive_work), float(np.max(kinetic)))
    if not scale > 0.0:
        return nan
    fraction = float(residual[-1]) / scale
    return {"energy_scale": scale, "energy_residual_fraction": fraction,
            "energy_measure": abs(fraction),
            "kinetic_excess": float(np.max(kinetic - (work - gravity))) / scale}


def chatter(series: dict) -> float:
    """Amplitude of the period-2 (step-to-step alternating) part of F_T over the drive,
    relative to F_N: RMS(F_T[n+1] - 2 F_T[n] + F_T[n-1]) / (4 RMS(F_N)).

    A tangential force that flips between +A and -A every step gives A / F_N (about kappa when
    the patch chatters between full forward and backward sliding); a force that varies
    smoothly over the step gives ~0. Diagnostic only, not used by the classification.
    """
    if not series or "phase" not in series:
        return math.nan
    keep = (series["phase"] == "drive") & (series["dt"] > 0)
    force, normal = series["tangential_force"][keep], series["normal_force"][keep]
    if len(force) < 3:
        return math.nan
    second = force[2:] - 2.0 * force[1:-1] + force[:-2]
    scale = 4.0 * math.sqrt(float(np.mean(normal**2)))
    return math.sqrt(float(np.mean(second**2))) / scale if scale > 0 else math.nan


def classify(case: study.Case, energy_threshold: float) -> tuple[str, dict]:
    """The class of a map case ("converged", "diverged", "energy blow-up", "error") and its
    energy measures (``energy_measures``)."""
    measures = energy_measures(case.series)
    if case.status == "diverged":
        return "diverged", measures
    if case.status != "completed":
        return "error", measures
    finite = all(np.all(np.isfinite(case.series[name])) for name in FINITE_COLUMNS
                 if name in case.series)
    bounded = (measures["energy_measure"] <= energy_threshold
               and measures["kinetic_excess"] <= energy_threshold)
    return ("converged" if finite and bounded else "energy blow-up"), measures


def case_row(spec: MapCase, case: study.Case, root: pathlib.Path,
             energy_threshold: float) -> dict:
    """One row of stability.csv.

    ``snes_type`` is the solver the run used (run.json), ``fallbacks`` how many steps the
    condensed solver of the nonlinear kind handed to exact Newton (run.json's
    ``newton_fallbacks``, empty where the package does not record it). ``mean_iterations`` is
    the mean Newton iterations per accepted step (the ``newton_iterations`` column),
    ``wall_time`` the wall time of the whole process (start-up, mesh and JIT included),
    ``ms_per_step`` run.json's solver time per step; ``t_end`` and ``stop_phase`` where the run
    got to; ``message`` run.json's message (why it diverged), or for an error the last line of
    stderr.
    """
    cls, measures = classify(case, energy_threshold)
    series, summary = case.series, case.summary
    newton = summary.get("newton", {})
    accepted = series["dt"] > 0 if "dt" in series else np.array([], bool)
    iterations = series["newton_iterations"][accepted] if accepted.any() else np.array([])
    message = summary.get("message", "") or ""
    if cls == "error":
        message = (case.stderr.strip().splitlines() or [f"exit {case.returncode}"])[-1]
    return {
        "map": spec.parameter, "kind": spec.kind, "integrator": spec.integrator,
        "dt": spec.dt, "parameter": PARAMETERS[spec.parameter][0], "value": spec.value,
        "status": case.status, "class": cls,
        "snes_type": summary.get("snes_type", ""),
        "fallbacks": summary.get("newton_fallbacks", ""),
        "retries": newton.get("retried_steps", math.nan),
        "steps": newton.get("steps", int(accepted.sum())),
        "mean_iterations": float(iterations.mean()) if len(iterations) else math.nan,
        "max_iterations": newton.get("max_iterations", math.nan),
        "wall_time": case.wall_time,
        "ms_per_step": 1e3 * case.timing("per_step"),
        "t_end": float(series["t"][-1]) if "t" in series and len(series["t"]) else math.nan,
        "stop_phase": str(series["phase"][-1]) if "phase" in series and len(series["phase"])
        else "",
        **measures,
        "chatter": chatter(series),
        "folder": str(case.folder.relative_to(root)),
        "message": message.replace("\n", " "),
    }


# ## The linear kind's rotation error
#
# Both runs of a moment are interpolated onto the reference's drive times tau. The running error
# of a quantity q (F_T, the slip s and the speed v1) is the RMS of q_linear - q_reference over
# the window [tau - w, tau] (w = 0.02 s, ten steps; 0.01 s in smoke mode), divided by the RMS of
# q_reference over the whole drive. That is a fixed scale (for F_T its plateau value), in the
# spirit of the validity angle's definition (the spurious moment against 5 % of the full axle
# moment), and not the 0/0 of a local ratio while the loads ramp in. The error is drawn
# against the reference's angle |alpha|, the wheel's true rotation: the linear wheel is held
# back by its spurious spring, so its own angle falls behind (its value at the crossing is in
# the CSV too; the run's warning compares the run's own angle with the validity angle).


#: The quantities of the rotation study: name -> timeseries column. F_T and the slip as asked,
#: and the speed v1, which shows the spurious spring's hold on the wheel most plainly.
ROTATION_QUANTITIES = {"tangential_force": "tangential_force", "slip": "slip_velocity",
                       "speed": "v1"}
#: Their labels and line styles in linear_rotation.png.
ROTATION_STYLES = {"tangential_force": ("F_T", "-"), "slip": ("s̄", "--"), "speed": ("v₁", "-.")}


def running_error(tau_ref: np.ndarray, ref: np.ndarray, tau: np.ndarray, values: np.ndarray,
                  window: float) -> np.ndarray:
    """RMS of (values - ref) over [tau_ref - window, tau_ref] / RMS(ref), at each tau_ref.

    ``values`` is interpolated linearly onto ``tau_ref``; reference times after the end of
    ``tau`` give nan.
    """
    scale = math.sqrt(float(np.mean(ref**2))) if len(ref) else 0.0
    if len(tau) < 2 or scale == 0.0:
        return np.full(len(tau_ref), math.nan)
    square = (np.interp(tau_ref, tau, values) - ref) ** 2
    out = np.full(len(tau_ref), math.nan)
    for i, t in enumerate(tau_ref):
        if t > tau[-1] + 1e-12:
            break
        keep = (tau_ref >= t - window) & (tau_ref <= t)
        out[i] = math.sqrt(float(np.mean(square[keep]))) / scale
    return out


def first_crossing(error: np.ndarray, threshold: float) -> int | None:
    """Index of the first error above ``threshold``, or None."""
    above = np.flatnonzero(np.nan_to_num(error, nan=-1.0) > threshold)
    return int(above[0]) if len(above) else None


def rotation_analysis(linear: study.Case, reference: study.Case, moment: float,
                      axle_force: float, threshold: float, window: float) -> tuple[dict, dict]:
    """The rotation study of one moment: a row of linear_rotation.csv and the curves.

    The row holds the crossing angles of F_T and of the slip (the reference's |alpha|, rad, and
    the linear run's own |alpha| at that time), the run's validity angles and both statuses;
    nan where the error never passes the threshold.
    """
    row = {"moment": moment, "axle_force": axle_force, "reference": reference.summary.get(
        "model", "?"), "linear_status": linear.status, "reference_status": reference.status,
        "threshold": threshold, "window": window}
    validity = linear.summary.get("validity", {}) or {}
    row.update(validity_angle=linear.summary.get("validity_angle") or math.nan,
               validity_strain=validity.get("strain", math.nan),
               validity_moment=validity.get("moment", math.nan),
               spurious_rotation_stiffness=linear.summary.get("spurious_rotation_stiffness")
               or math.nan,
               linear_warned=bool(linear.summary.get("warnings")))
    curves = {}
    if not (linear.series and reference.series):
        return row, curves
    tau_ref, alpha_ref = reference.drive("alpha")
    tau_lin, alpha_lin = linear.drive("alpha")
    curves = {"tau": tau_ref, "alpha_reference": np.abs(alpha_ref),
              "alpha_linear": np.abs(np.interp(tau_ref, tau_lin, alpha_lin))}
    for name, column in ROTATION_QUANTITIES.items():
        _, ref = reference.drive(column)
        tau, values = linear.drive(column)
        error = running_error(tau_ref, ref, tau, values, window)
        curves[f"error_{name}"] = error
        i = first_crossing(error, threshold)
        row[f"angle_{name}"] = float(curves["alpha_reference"][i]) if i is not None else math.nan
        row[f"linear_angle_{name}"] = float(curves["alpha_linear"][i]) if i is not None \
            else math.nan
        row[f"tau_{name}"] = float(tau_ref[i]) if i is not None else math.nan
        row[f"final_error_{name}"] = float(error[np.isfinite(error)][-1]) \
            if np.isfinite(error).any() else math.nan
    row["final_alpha_reference"] = float(np.abs(alpha_ref[-1])) if len(alpha_ref) else math.nan
    row["final_alpha_linear"] = float(np.abs(alpha_lin[-1])) if len(alpha_lin) else math.nan
    row["max_alpha_linear"] = float(np.max(np.abs(alpha_lin))) if len(alpha_lin) else math.nan
    return row, curves


# ## Writing and drawing


def write_csv(path: pathlib.Path, rows: list[dict], columns=None) -> None:
    """Rows as a CSV file, columns in the given order (default: the first row's keys)."""
    columns = list(columns or (rows[0].keys() if rows else ()))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _log_limits(values) -> tuple[float, float]:
    lo, hi = min(values), max(values)
    return lo / 1.6, hi * 1.6


def _grid_ticks(axis, values) -> None:
    """Ticks at the grid's values (at most 9 labelled), no minor ticks."""
    from matplotlib.ticker import FixedLocator, NullLocator
    values = sorted(values)
    labelled = values[::max(1, math.ceil(len(values) / 9))]
    axis.set_major_locator(FixedLocator(labelled))
    axis.set_major_formatter(lambda v, _: f"{v:.3g}")
    axis.set_minor_locator(NullLocator())


def plot_map(rows: list[dict], parameter: str, mode: Mode, path: pathlib.Path) -> None:
    """One map: a subplot per kind (rows) and integrator (columns), dt against the parameter
    on log axes, a marker per case by class. The converged cases are labelled with their mean
    Newton iterations per step, the diverged ones with the phase they stopped in."""
    plt = _pyplot()
    from matplotlib.lines import Line2D

    combos = mode.combos[parameter]
    kinds = [k for k in KINDS if any(c[0] == k for c in combos)]
    integrators = [i for i in INTEGRATORS if any(c[1] == i for c in combos)]
    fig, axes = plt.subplots(len(kinds), len(integrators), squeeze=False, sharex=True,
                             sharey=True, figsize=(4.6 * len(integrators) + 0.6,
                                                   3.3 * len(kinds) + 1.2))
    key, label = PARAMETERS[parameter]
    for r, kind in enumerate(kinds):
        for c, integrator in enumerate(integrators):
            ax = axes[r][c]
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlim(*_log_limits(mode.dt[parameter]))
            ax.set_ylim(*_log_limits(mode.values[parameter]))
            _grid_ticks(ax.xaxis, mode.dt[parameter])
            _grid_ticks(ax.yaxis, mode.values[parameter])
            ax.set_title(f"{kind}, {integrator}", fontsize=10)
            ax.grid(True, which="major", alpha=0.3)
            mine = [row for row in rows if row["map"] == parameter and row["kind"] == kind
                    and row["integrator"] == integrator]
            ax.tick_params(axis="x", labelsize=8, labelrotation=30)
            ax.tick_params(axis="y", labelsize=8)
            if not mine:
                ax.text(0.5, 0.5, "not run", transform=ax.transAxes, ha="center",
                        color="0.5")
            for cls, (marker, colour) in CLASSES.items():
                pts = [row for row in mine if row["class"] == cls]
                if pts:
                    ax.scatter([p["dt"] for p in pts], [p["value"] for p in pts], s=90,
                               marker=marker, color=colour, edgecolor="k", linewidth=0.5,
                               zorder=3)
            for pt in mine:
                if pt["class"] == "converged" and np.isfinite(pt["mean_iterations"]):
                    text = f"{pt['mean_iterations']:.1f}"
                elif pt["class"] == "diverged" and pt["stop_phase"]:
                    text = pt["stop_phase"][0].upper()
                else:
                    continue
                ax.annotate(text, (pt["dt"], pt["value"]), textcoords="offset points",
                            xytext=(7, 5), fontsize=7)
            solvers = {pt["snes_type"] for pt in mine if pt.get("snes_type")}
            if kind == "nonlinear" and len(solvers) == 1:
                ax.set_title(f"{kind} ({solvers.pop()}), {integrator}", fontsize=10)
            if r == len(kinds) - 1:
                ax.set_xlabel("time step dt (s)")
            if c == 0:
                ax.set_ylabel(f"{label}")
    handles = [Line2D([], [], linestyle="", marker=m, color=col, markeredgecolor="k",
                      markersize=9, label=cls) for cls, (m, col) in CLASSES.items()]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), frameon=False,
               bbox_to_anchor=(0.5, 0.995))
    fig.suptitle(f"{key}: stability without step halving (max_retries = 0)\nlabels: Newton "
                 f"iterations per step; diverged in the settle (S) or in the drive (D)",
                 y=0.96, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.925))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_rotation(rows: list[dict], curves: dict, threshold: float,
                  path: pathlib.Path) -> None:
    """The linear kind's running error of F_T (solid), s (dashed) and v1 (dash-dotted) against
    the reference's |alpha|, per moment, with the threshold, the crossings (dots) and run.json's
    validity angle (dotted vertical lines)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, row in enumerate(rows):
        colour = colours[n % len(colours)]
        curve = curves.get(row["moment"], {})
        if curve:
            alpha = curve["alpha_reference"]
            keep = alpha > 1e-4
            for name, (label, style) in ROTATION_STYLES.items():
                ax.plot(alpha[keep], curve[f"error_{name}"][keep], style, color=colour,
                        label=f"M = {row['moment']:g} N m/m: {label}")
                if np.isfinite(row.get(f"angle_{name}", math.nan)):
                    ax.plot(row[f"angle_{name}"], threshold, "o", color=colour, zorder=4)
        if np.isfinite(row["validity_angle"]):
            ax.axvline(row["validity_angle"], color=colour, linestyle=":", linewidth=1.5,
                       label=f"validity angle (run.json), M = {row['moment']:g}")
    ax.axhline(threshold, color="k", linewidth=0.8, label=f"threshold {threshold:.0%}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rotation |ᾱ| of the reference (rad)")
    ax.set_ylabel("running RMS error / RMS of the reference")
    reference = rows[0]["reference"] if rows else "?"
    ax.set_title(f"model.kind = linear against {reference}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ## The summary


def stability_limits(rows: list[dict]) -> dict:
    """For each (map, kind, integrator, value): the largest dt up to which every step size
    converged (nan if the smallest did not)."""
    groups: dict = {}
    for row in rows:
        groups.setdefault((row["map"], row["kind"], row["integrator"], row["value"]),
                          []).append(row)
    limits = {}
    for key, group in groups.items():
        limit = math.nan
        for row in sorted(group, key=lambda r: r["dt"]):
            if row["class"] != "converged":
                break
            limit = row["dt"]
        limits[key] = limit
    return limits


def summary_lines(rows: list[dict], rotation: list[dict], mode: Mode) -> list[str]:
    """A short text summary: classes per map, stability limits, the rotation angles."""
    lines = [f"stability map ({mode.name}): {len(rows)} cases; " + ", ".join(
        f"{sum(r['class'] == c for r in rows)} {c}" for c in CLASSES)]
    limits = stability_limits(rows)
    for p in PARAMETERS:
        for kind, integrator in mode.combos[p]:
            mine = [r for r in rows if r["map"] == p and r["kind"] == kind
                    and r["integrator"] == integrator]
            if not mine:
                continue
            parts = []
            for value in mode.values[p]:
                lim = limits.get((p, kind, integrator, value), math.nan)
                parts.append(f"{value:.3g}: {'none' if not np.isfinite(lim) else f'{lim:.3g}'}")
            lines.append(f"  {PARAMETERS[p][0]:34s} {kind:20s} {integrator:18s} largest stable "
                         f"dt by value: " + ", ".join(parts))
    for row in rotation:
        angles = [row.get(f"angle_{q}", math.nan) for q in ROTATION_QUANTITIES]
        text = ", ".join(f"{ROTATION_STYLES[q][0]} {a:.3g}" if np.isfinite(a) else
                         f"{ROTATION_STYLES[q][0]} never (up to "
                         f"{row.get('final_alpha_reference', math.nan):.3g})"
                         for q, a in zip(ROTATION_QUANTITIES, angles))
        lines.append(
            f"  linear vs {row['reference']}, M = {row['moment']:g} N m/m: the error passes "
            f"{row['threshold']:.0%} at |alpha| = {text} rad; run.json validity angle "
            f"{row['validity_angle']:.3g} rad; the linear wheel turns at most "
            f"{row.get('max_alpha_linear', math.nan):.3g} rad")
    return lines


# ## The command line


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a few minutes on 2 cores")
    size.add_argument("--smoke", action="store_true", help="tiny, for the tests")
    parser.add_argument("--out", default="results/stability_map", help="output folder")
    parser.add_argument("--force", action="store_true", help="write into a non-empty folder")
    parser.add_argument("--ranks", type=int, default=1, help="MPI processes per case")
    parser.add_argument("--jobs", type=int, default=None,
                        help="cases at the same time (default: cores / ranks)")
    parser.add_argument("--threshold", type=float, default=0.05,
                        help="relative error threshold of the linear kind (default 0.05)")
    parser.add_argument("--energy-threshold", type=float, default=0.1,
                        help="energy measure above which a run blew up (default 0.1)")
    parser.add_argument("--reference", default="linear-corotational",
                        choices=("linear-corotational", "nonlinear"),
                        help="reference kind of the rotation study")
    parser.add_argument("--timeout", type=float, default=1800.0, help="per case (s)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="an override for every case, e.g. solver.snes_type=newtontr "
                             "(repeatable; the map's own keys win)")
    return parser.parse_args(argv)


def fail(message: str) -> None:
    """One line on stderr, exit status 2 (bad input), no traceback."""
    print(f"stability_map: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(argv=None) -> int:
    args = parse_args(argv)
    mode = MODES["smoke" if args.smoke else "quick" if args.quick else "full"]
    if args.ranks < 1 or (args.jobs is not None and args.jobs < 1):
        fail("--ranks and --jobs must be >= 1")
    if not (args.threshold > 0.0 and args.energy_threshold > 0.0):
        fail("--threshold and --energy-threshold must be > 0")
    if any("=" not in item for item in args.set):
        fail("--set takes SECTION.KEY=VALUE")
    out = pathlib.Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not args.force:
        fail(f"output folder {out} exists and is not empty; use --force to write into it")
    out.mkdir(parents=True, exist_ok=True)
    jobs = args.jobs or max(1, (os.cpu_count() or 1) // args.ranks)
    maps, rotations = map_cases(mode), rotation_cases(mode, args.reference)
    start = time.perf_counter()
    print(f"stability map ({mode.name}): {len(maps)} map cases and {len(rotations)} rotation "
          f"runs, {args.ranks} rank(s) per case, {jobs} at a time, into {out}/", flush=True)
    cases = run_all(maps + rotations, mode, out / "cases", ranks=args.ranks, jobs=jobs,
                    timeout=args.timeout, extra=args.set)

    rows = [case_row(s, cases[s.name], out, args.energy_threshold) for s in maps]
    write_csv(out / "stability.csv", rows, COLUMNS)
    for p in PARAMETERS:
        plot_map(rows, p, mode, out / f"map_{p}.png")

    rotation_rows, curves, curve_rows = [], {}, []
    for m in mode.moments:
        lin, ref = (cases[RotationCase(k, m).name] for k in ("linear", args.reference))
        row, curve = rotation_analysis(lin, ref, m, RotationCase("linear", m).axle_force,
                                       args.threshold, mode.window)
        rotation_rows.append(row)
        curves[m] = curve
        for i in range(len(curve.get("tau", ()))):
            curve_rows.append({"moment": m, **{k: float(v[i]) for k, v in curve.items()}})
    write_csv(out / "linear_rotation.csv", rotation_rows)
    write_csv(out / "linear_rotation_curves.csv", curve_rows,
              ("moment", "tau", "alpha_reference", "alpha_linear",
               *(f"error_{name}" for name in ROTATION_QUANTITIES)))
    plot_rotation(rotation_rows, curves, args.threshold, out / "linear_rotation.png")

    lines = summary_lines(rows, rotation_rows, mode)
    lines.append(f"  wall time {time.perf_counter() - start:.0f} s; results in {out}/")
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    errors = [r for r in rows if r["class"] == "error"]
    if errors:
        print(f"stability_map: {len(errors)} case(s) ended in an error, e.g. {errors[0]['folder']}"
              f": {errors[0]['message']}", file=sys.stderr)
    print("fenics_rolling demo finished", flush=True)
    return 1 if rows and len(errors) == len(rows) else 0


if __name__ == "__main__":
    sys.exit(main())
