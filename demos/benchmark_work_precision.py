# # Work-precision benchmark: which discretisation buys the most accuracy per second?
#
# On one fixed benchmark scene (the default driven wheel, `fenics_rolling/scenes/default.toml`,
# with a short drive), this script runs a grid of discretisations and model kinds:
#
# - the mesh size, as (`mesh.size`, `mesh.tread_size`) pairs (m);
# - the element degree `mesh.degree` (1 or 2, geometry and displacement);
# - the time step `time.dt` (s; `time.dt_min` is kept <= dt);
# - the integrator `time.integrator` ("generalized-alpha" or "newmark");
# - the model kind `model.kind` ("nonlinear", "linear-corotational" or "linear").
#
# Every case is measured against a *reference solution* that the script computes first: degree
# 2, half the finest mesh size of the grid, half its smallest time step, the nonlinear kind and
# generalised-alpha. The errors are those of the quantities a user reads, over the drive phase
# aligned on its own clock tau = t - (start of the drive); the settle phase lasts until the wheel
# is at rest, so its end moves a little from case to case.
#
# | column | error measure | unit |
# |---|---|---|
# | `err_slip` | relative RMS error of s̄(tau) (`slip_velocity`) over the window | - |
# | `err_ft` | relative RMS error of F_T(tau) (`tangential_force`) over the window | - |
# | `err_mu` | absolute error of μ̄, time mean of F_T/F_N over the drive's last half | - |
# | `err_z1` | abs. error of z̄₁(end) - z̄₁(drive start), over the reference's distance | - |
#
# The window is tau in [`loads.ramp_time`, drive end]: the moment and F_Z are ramped in before
# it. When the drive is shorter than twice the ramp (the smoke mode), the window starts at half
# the drive instead. The distance travelled is the path length of z̄₁ over the reference's
# drive, sum |Δz̄₁|: the wheel first rolls back a little while F_Z ramps in faster than the
# friction, so the net displacement alone can pass through zero. A case that diverged, failed
# or did not finish gets nan errors and keeps its status.
#
# Each case is its own `fenics-rolling run` process (`fenics_rolling.study.run_case`, under
# `mpirun -n RANKS` when RANKS > 1), so the cost is what a user pays: `wall_total` is run.json's
# `timings.total` (set-up, JIT from the cache, time loop, output), `process_wall` the launcher's
# wall clock including the interpreter start-up, `per_step` the solver's time per step.
#
# Outputs in `--out` (default `results/work_precision`):
#
# - `work_precision.csv`: one row per case (and a last row, `role = reference`, for the
#   reference itself, with zero errors): parameters, dofs, status, times, Newton statistics
#   and the four errors;
# - `orders.csv`: observed orders p (error ~ dt^p, error ~ h^p, a least-squares slope by
#   `study.observed_order`) of `err_slip` and `err_ft`, for every series of cases that differ only
#   in dt (time) or only in the mesh (space, h = `mesh.size`);
# - `work_precision.png`: error against wall time (log-log), one panel per error measure, with
#   the Pareto front of each panel (the cases no other case beats in both time and error) as a
#   step line with its points circled;
# - `convergence.png`: the errors of s̄ and F_T against dt and against h, with the fitted slopes;
# - `reference/` and `cases/<name>/`: the run folders.
#
# ## The grids
#
# - `--smoke` (under a minute, serial, the test's mode): the coarsest mesh allowed (0.06, 0.03),
#   degree 2, a 0.03 s drive; dt in {8e-3, 4e-3} s with generalised-alpha, plus Newmark and
#   the linear kind at 8e-3 s. Reference (0.03, 0.015), dt 2e-3 s. Why these: see the text
#   above `smoke_cases`. About 15 s serially.
# - `--quick` (about 5 minutes on 2 cores): one factor at a time around the base point
#   (degree 2, mesh (0.036, 0.018), dt 2e-3 s, generalised-alpha, nonlinear), with a 0.2 s drive:
#   dt in {8e-3, 4e-3, 2e-3, 1e-3}; mesh in {(0.06, 0.03), (0.048, 0.024), (0.036, 0.018),
#   (0.024, 0.012)}; degree 1; Newmark; the two linear kinds. Extra points make more series:
#   Newmark at dt 4e-3 and 1e-3 (time), degree 1 on the other three meshes (space), the other
#   three meshes again at dt 1e-3 (space, with a smaller time error) and the corotational kind
#   at 4e-3 (time): 20 cases. The reference is (0.012, 0.006) at dt 5e-4 s (20k dofs); it costs
#   about as much as all the cases together. Measured: 2 min 50 s with `--ranks 1` on the
#   2-core machine while another job used it (reference 51 s, cases 1.4-10.6 s each). These
#   costs are those of the package's default solver, `condensed` since 2026-12-13 (`solver`
#   column); with `newtontr` the nonlinear cases cost 3-6 times more.
# - full mode (a night): the full factorial of meshes {(0.036, 0.018), (0.018, 0.009),
#   (0.012, 0.006)} x degree {1, 2} x dt {4e-3, 2e-3, 1e-3} x both integrators x the three kinds
#   (108 cases), with a 0.5 s drive. Reference (0.006, 0.003), dt 5e-4 s.
#
# Every case gets the same base overrides (the drive time, no probes); `--set section.key=value`
# (repeatable) adds overrides to every case and to the reference. They are applied after the
# base and before the grid's own factors, so a `--set mesh.size=...` cannot break the grid.
# The solver (`solver.snes_type`) is the package default.
#
# A caveat on the orders: the reference is finer in space *and* in time. A time series at a
# mesh h therefore also carries the spatial error of h against the reference mesh, and flattens
# once dt is small enough for it to dominate (and vice versa for the space series). The orders
# are only meaningful where one error dominates; the convergence chart shows it.
#
# Usage (SI units throughout):
#
# ```bash
# PYTHONPATH=. .venv/bin/python demos/benchmark_work_precision.py --quick [--ranks 2]
#     [--out results/work_precision] [--force] [--set section.key=value ...] [--timeout S]
# PYTHONPATH=. .venv/bin/python demos/benchmark_work_precision.py --smoke --ranks 1 --out /tmp/wp
# ```
#
# Exit status: 0 when the study ran (even if some cases diverged: that is a result), 1 when the
# reference failed, 2 for bad flags or a non-empty `--out` without `--force`. The script only
# launches subprocesses and reads their files; it never imports dolfinx and is run serially
# (not under mpirun). It is not a `demo_*.py`, so `tests/test_demos.py` leaves it to
# `tests/test_work_precision.py`, which runs the smoke mode.

# +
from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import math
import pathlib
import shutil
import sys

import numpy as np

from fenics_rolling import study

KINDS = ("nonlinear", "linear-corotational", "linear")
INTEGRATORS = ("generalized-alpha", "newmark")
SHORT = {"generalized-alpha": "ga", "newmark": "nm", "nonlinear": "nl",
         "linear-corotational": "lc", "linear": "lin"}
#: Overrides every case of every mode gets (the probes are not needed, and a coarse P1 mesh
#: may not contain the default probe at the lowest tread point).
COMMON = ["output.probes=[]"]
DEFAULT_DT_MIN = 1.0e-5
# -

# ## Cases
#
# A case is one point of the grid. Its overrides are those of the scene keys above; its name,
# which is also its run folder, spells them out.

# +


@dataclasses.dataclass(frozen=True)
class Spec:
    """One discretisation: mesh (size, tread size) in m, degree, dt in s, integrator, kind."""

    mesh: tuple[float, float]
    degree: int
    dt: float
    integrator: str = "generalized-alpha"
    kind: str = "nonlinear"

    @property
    def name(self) -> str:
        return (f"{SHORT[self.kind]}_{SHORT[self.integrator]}_p{self.degree}"
                f"_h{self.mesh[0]:g}-{self.mesh[1]:g}_dt{self.dt:g}")

    def overrides(self) -> list[str]:
        """The scene keys of this point of the grid (``--set`` strings)."""
        return [f"mesh.size={self.mesh[0]!r}", f"mesh.tread_size={self.mesh[1]!r}",
                f"mesh.degree={self.degree}", f"time.dt={self.dt!r}",
                f"time.dt_min={min(DEFAULT_DT_MIN, self.dt)!r}",
                f"time.integrator={self.integrator}", f"model.kind={self.kind}"]

    def but(self, **changes) -> "Spec":
        """This spec with some factors changed (one factor at a time)."""
        return dataclasses.replace(self, **changes)


def reference_spec(cases: list[Spec]) -> Spec:
    """Degree 2, half the finest mesh, half the smallest dt, nonlinear, generalised-alpha."""
    finest = min(cases, key=lambda s: s.mesh[0]).mesh
    return Spec(mesh=(finest[0] / 2, finest[1] / 2), degree=2,
                dt=min(s.dt for s in cases) / 2)


def unique(cases: list[Spec]) -> list[Spec]:
    """The cases in order, without repeats."""
    return list(dict.fromkeys(cases))
# -

# ### The three designs
#
# The smoke mode is what `tests/test_work_precision.py` runs. Its dt series is chosen so that
# the time error dominates. At dt = 8e-3 and 4e-3 s the 0.03 s drive takes 4 and 8 steps, and
# the ramp of the moment is resolved by a handful of them. The mesh error of (0.06, 0.03)
# against the reference's mesh is smaller: the same mesh at the reference's dt (2e-3 s, and
# 1e-3 s) gives err_slip = 0.023 and err_z1 = 0.011-0.013, against 0.081 and 0.065 at 8e-3 s
# and 0.030 and 0.023 at 4e-3 s (measured on 2026-12-13). Halving dt lowers both by a factor of
# about 2.7. F_T is not in the check: on this mesh it jumps as single tread nodes enter the
# patch, and its error is mostly that of the mesh (0.22 at both dt).

# +
SMOKE_MESH = (0.06, 0.03)
QUICK_BASE = Spec(mesh=(0.036, 0.018), degree=2, dt=2.0e-3)


def smoke_cases() -> list[Spec]:
    """A handful of tiny cases: a dt series of the nonlinear kind, and the linear kind."""
    base = Spec(mesh=SMOKE_MESH, degree=2, dt=8.0e-3)
    return [base, base.but(dt=4.0e-3), base.but(integrator="newmark"), base.but(kind="linear")]


def quick_cases() -> list[Spec]:
    """One factor at a time around QUICK_BASE, plus extra series (see the text above)."""
    b = QUICK_BASE
    others = ((0.06, 0.03), (0.048, 0.024), (0.024, 0.012))
    cases = [b]
    cases += [b.but(dt=dt) for dt in (8.0e-3, 4.0e-3, 1.0e-3)]
    cases += [b.but(mesh=m) for m in others]
    cases += [b.but(degree=1), b.but(integrator="newmark")]
    cases += [b.but(kind=k) for k in KINDS[1:]]
    # extra series: Newmark in time, degree 1 in space, space again at dt = 1e-3, and the
    # corotational kind in time
    cases += [b.but(integrator="newmark", dt=dt) for dt in (4.0e-3, 1.0e-3)]
    cases += [b.but(degree=1, mesh=m) for m in others]
    cases += [b.but(dt=1.0e-3, mesh=m) for m in others]
    cases += [b.but(kind="linear-corotational", dt=4.0e-3)]
    return unique(cases)


def full_cases() -> list[Spec]:
    """The full factorial."""
    meshes = ((0.036, 0.018), (0.018, 0.009), (0.012, 0.006))
    return [Spec(m, p, dt, integ, kind) for m, p, dt, integ, kind in itertools.product(
        meshes, (1, 2), (4.0e-3, 2.0e-3, 1.0e-3), INTEGRATORS, KINDS)]


MODES = {
    "smoke": dict(cases=smoke_cases, drive_time=0.03),
    "quick": dict(cases=quick_cases, drive_time=0.2),
    "full": dict(cases=full_cases, drive_time=0.5),
}
# -

# ## Error measures
#
# All four compare a case's drive phase with the reference's, on tau. `study.relative_rms_error`
# interpolates the case onto the reference's times in the window and returns nan for a run that
# did not reach the window's end.

# +


def window(drive_time: float, ramp_time: float) -> tuple[float, float]:
    """The error window in tau: after the loads' ramp, or the last half of a short drive."""
    return (min(ramp_time, 0.5 * drive_time), drive_time)


def time_mean(tau: np.ndarray, values: np.ndarray, lo: float, hi: float) -> float:
    """Time-weighted (trapezoid) mean of values over tau in [lo, hi]; nan without 2 samples."""
    keep = (tau >= lo - 1e-12) & (tau <= hi + 1e-12) & np.isfinite(values)
    if keep.sum() < 2:
        return math.nan
    t, v = tau[keep], values[keep]
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def drive_z1(case: study.Case, drive_time: float) -> np.ndarray | None:
    """z̄₁ from the start of the drive (the last settle row) to its end; None if unfinished."""
    tau, _ = case.drive("z1")
    if len(tau) == 0 or tau[-1] < drive_time * (1 - 1e-9):
        return None
    start = np.flatnonzero(case.series["phase"] == "drive")[0] - 1
    return case.series["z1"][start:]


def errors(case: study.Case, ref: study.Case, drive_time: float, ramp_time: float) -> dict:
    """The four error measures of ``case`` against ``ref`` (nan where not computable)."""
    nan = dict(err_slip=math.nan, err_ft=math.nan, err_mu=math.nan, err_z1=math.nan)
    if not case.completed or not ref.completed or "phase" not in case.series:
        return nan
    win = window(drive_time, ramp_time)
    out = {}
    for key, column in (("err_slip", "slip_velocity"), ("err_ft", "tangential_force")):
        out[key] = study.relative_rms_error(*case.drive(column), *ref.drive(column), win)
    half = (0.5 * drive_time, drive_time)
    out["err_mu"] = abs(time_mean(*case.drive("friction_ratio"), *half)
                        - time_mean(*ref.drive("friction_ratio"), *half))
    z1, z1_ref = drive_z1(case, drive_time), drive_z1(ref, drive_time)
    distance = float(np.sum(np.abs(np.diff(z1_ref)))) if z1_ref is not None else 0.0
    out["err_z1"] = abs((z1[-1] - z1[0]) - (z1_ref[-1] - z1_ref[0])) / distance \
        if z1 is not None and distance > 0 else math.nan
    return out
# -

# ## Running the study
#
# The reference runs first (every error needs it), then the cases, one after the other: each
# uses all the ranks it is given, and the timings would not mean much if cases shared cores.

# +
COLUMNS = ["role", "name", "kind", "integrator", "degree", "mesh_size", "tread_size", "dt",
           "dofs", "status", "returncode", "solver", "steps", "wall_total", "process_wall",
           "per_step", "newton_mean", "newton_max", "retried_steps", "failed_solves",
           "newton_fallbacks", "settle_end",
           "err_slip", "err_ft", "err_mu", "err_z1"]
ERRORS = ("err_slip", "err_ft", "err_mu", "err_z1")
LABELS = {"err_slip": "s̄: relative RMS error", "err_ft": "F_T: relative RMS error",
          "err_mu": "μ̄ (last half): absolute error", "err_z1": "z̄₁ travel: relative error"}


def record(role: str, spec: Spec, case: study.Case) -> dict:
    """One CSV row: the parameters, the run's status, times and Newton statistics."""
    newton = case.summary.get("newton", {}) or {}
    return dict(role=role, name=spec.name, kind=spec.kind, integrator=spec.integrator,
                degree=spec.degree, mesh_size=spec.mesh[0], tread_size=spec.mesh[1],
                dt=spec.dt, dofs=case.summary.get("dofs", ""), status=case.status,
                returncode=case.returncode, solver=case.summary.get("snes_type", ""),
                steps=newton.get("steps", ""),
                wall_total=case.timing("total"), process_wall=case.wall_time,
                per_step=case.timing("per_step"),
                newton_mean=newton.get("mean_iterations_per_step", math.nan),
                newton_max=newton.get("max_iterations", ""),
                retried_steps=newton.get("retried_steps", ""),
                failed_solves=newton.get("failed_solves", ""),
                newton_fallbacks=case.summary.get("newton_fallbacks", ""),
                settle_end=case.settle_end if len(case.series.get("t", ())) else math.nan)


def run_one(spec: Spec, folder: pathlib.Path, base: list[str], args) -> study.Case:
    """Run one spec (base overrides first, the grid's factors last) and say how it went."""
    case = study.run_case(base + spec.overrides(), folder, ranks=args.ranks,
                          timeout=args.timeout)
    last = (case.stderr.strip().splitlines() or [""])[-1]
    note = "" if case.completed else f"  <- {last[:120]}"
    print(f"  {spec.name:<44s} {case.status:<10s} {case.timing('total'):7.1f} s "
          f"(process {case.wall_time:6.1f} s){note}", flush=True)
    return case


def run_study(specs: list[Spec], ref_spec: Spec, out: pathlib.Path, base: list[str],
              drive_time: float, args) -> tuple[list[dict], dict]:
    """Run the reference and every case; return the case rows and the reference row."""
    print(f"reference {ref_spec.name}:", flush=True)
    ref = run_one(ref_spec, out / "reference", base, args)
    ref_row = record("reference", ref_spec, ref)
    ramp = float(ref.summary.get("scene", {}).get("loads", {}).get("ramp_time", math.nan))
    ref_row.update(errors(ref, ref, drive_time, ramp))
    ref_row["_ramp"] = ramp
    print(f"{len(specs)} cases:", flush=True)
    rows = []
    for spec in specs:
        case = run_one(spec, out / "cases" / spec.name, base, args)
        row = record("case", spec, case)
        row.update(errors(case, ref, drive_time, ramp))
        row["_case"] = case
        rows.append(row)
    return rows, ref_row


def write_csv(path: pathlib.Path, rows: list[dict], columns: list[str]) -> None:
    """Rows as CSV (floats with repr precision, nan as 'nan')."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in columns})
# -

# ## Observed orders
#
# A time series is a set of completed cases equal in every factor but dt, with at least two
# different dt; a space series, equal in every factor but the mesh. p is the least-squares
# slope of log(error) against log(dt) or log(h).

# +


def series(rows: list[dict], variable: str) -> dict[tuple, list[dict]]:
    """Groups of case rows that differ only in ``variable`` ("dt" or "mesh_size")."""
    fixed = ["kind", "integrator", "degree"] + (["mesh_size", "tread_size"] if variable == "dt"
                                                else ["dt"])
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if row["role"] == "case":
            groups.setdefault(tuple(row[f] for f in fixed), []).append(row)
    return {key: sorted(group, key=lambda r: r[variable]) for key, group in groups.items()
            if len({r[variable] for r in group}) >= 2}


def self_order(group: list[dict], column: str, win: tuple[float, float]) -> float:
    """Richardson's order from the three finest runs of a dt series that halves dt:
    p = log2(|q(4 dt) - q(2 dt)| / |q(2 dt) - q(dt)|), each difference the RMS over the window
    (relative, as the errors). It needs no reference, so the mesh's error does not enter: the
    order of the time integration alone. nan unless the three steps halve."""
    finest = [r for r in group if r["status"] == "completed"][:3]
    if len(finest) < 3:
        return math.nan
    dts = [r["dt"] for r in finest]
    if not (math.isclose(dts[1], 2 * dts[0], rel_tol=1e-6)
            and math.isclose(dts[2], 2 * dts[1], rel_tol=1e-6)):
        return math.nan
    fine, mid, coarse = (r["_case"] for r in finest)
    d_coarse = study.relative_rms_error(*coarse.drive(column), *mid.drive(column), win)
    d_fine = study.relative_rms_error(*mid.drive(column), *fine.drive(column), win)
    return math.log2(d_coarse / d_fine) if d_coarse > 0 and d_fine > 0 else math.nan


def orders(rows: list[dict], win: tuple[float, float]) -> list[dict]:
    """Observed orders of err_slip and err_ft for every time and space series, and for time
    series Richardson's self-convergence orders (``self_order``)."""
    out = []
    for variable, label in (("dt", "time"), ("mesh_size", "space")):
        for group in series(rows, variable).values():
            first = group[0]
            h = np.array([r[variable] for r in group])
            out.append(dict(
                order_in=label, kind=first["kind"], integrator=first["integrator"],
                degree=first["degree"],
                fixed=(f"h={first['mesh_size']:g}" if label == "time" else f"dt={first['dt']:g}"),
                values=" ".join(f"{v:g}" for v in h), n=len(group),
                p_slip=study.observed_order(h, np.array([r["err_slip"] for r in group])),
                p_ft=study.observed_order(h, np.array([r["err_ft"] for r in group])),
                p_slip_self=self_order(group, "slip_velocity", win) if label == "time"
                else math.nan,
                p_ft_self=self_order(group, "tangential_force", win) if label == "time"
                else math.nan))
    return out
# -

# ## Charts
#
# Marker shape by kind, colour by degree, filled for generalised-alpha and open for Newmark.

# +
MARKERS = {"nonlinear": "o", "linear-corotational": "s", "linear": "^"}
COLOURS = {1: "tab:blue", 2: "tab:orange"}


def style(row: dict) -> dict:
    """Matplotlib keyword arguments of one case's marker."""
    colour = COLOURS.get(int(row["degree"]), "k")
    filled = row["integrator"] == "generalized-alpha"
    return dict(marker=MARKERS.get(row["kind"], "x"), markeredgecolor=colour,
                markerfacecolor=colour if filled else "none", linestyle="none",
                markersize=7)


def legend_handles():
    """Proxy artists: kinds by shape, degrees by colour, integrators by filling."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="grey", marker=m, linestyle="none", label=k)
               for k, m in MARKERS.items()]
    handles += [Line2D([], [], color=c, marker="o", linestyle="none", label=f"degree {p}")
                for p, c in COLOURS.items()]
    handles += [Line2D([], [], color="grey", marker="o", linestyle="none", label="gen.-alpha"),
                Line2D([], [], color="grey", marker="o", markerfacecolor="none",
                       linestyle="none", label="Newmark"),
                Line2D([], [], color="k", linestyle="-", label="Pareto front")]
    return handles


def plot_work_precision(rows: list[dict], path: pathlib.Path) -> None:
    """2x2 panels: each error against wall time, log-log, the Pareto front marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    cost = np.array([r["wall_total"] for r in rows], float)
    for ax, key in zip(axes.flat, ERRORS):
        error = np.array([r[key] for r in rows], float)
        error = np.where(error > 0, error, np.nan)          # log axes
        for row, c, e in zip(rows, cost, error):
            if np.isfinite(c) and np.isfinite(e):
                ax.plot(c, e, **style(row))
        front = study.pareto_front(cost, error)
        if len(front):
            ax.step(cost[front], error[front], where="post", color="k", linewidth=1)
            ax.plot(cost[front], error[front], "o", markersize=14, markerfacecolor="none",
                    markeredgecolor="k")
        ax.set(xscale="log", yscale="log", xlabel="wall time, run.json timings.total (s)",
               ylabel=LABELS[key], title=LABELS[key].split(":")[0])
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(handles=legend_handles(), fontsize=8, loc="best")
    fig.suptitle("Work-precision of the discretisations (errors against the reference)")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def series_label(row: dict, variable: str) -> str:
    """Short name of a series: kind, integrator, degree and the factor held fixed."""
    fixed = f"h={row['mesh_size']:g}" if variable == "dt" else f"dt={row['dt']:g}"
    return f"{SHORT[row['kind']]} {SHORT[row['integrator']]} P{row['degree']} {fixed}"


def plot_convergence(rows: list[dict], order_rows: list[dict], path: pathlib.Path) -> None:
    """Errors of s̄ and F_T against dt (top) and h (bottom), every series with its fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    for i, (variable, label) in enumerate((("dt", "dt (s)"), ("mesh_size", "h = mesh.size (m)"))):
        groups = list(series(rows, variable).values())
        for j, (key, pkey) in enumerate((("err_slip", "p_slip"), ("err_ft", "p_ft"))):
            ax = axes[i, j]
            for k, group in enumerate(groups):
                h = np.array([r[variable] for r in group], float)
                e = np.array([r[key] for r in group], float)
                ok = np.isfinite(e) & (e > 0)
                if ok.sum() == 0:
                    continue
                line, = ax.plot(h[ok], e[ok], "-", color=f"C{k}", alpha=0.6)
                for r, hv, ev in zip(group, h, e):
                    if np.isfinite(ev) and ev > 0:
                        ax.plot(hv, ev, **style(r))
                p = study.observed_order(h, e)
                if np.isfinite(p):
                    c = np.exp(np.mean(np.log(e[ok]) - p * np.log(h[ok])))
                    ax.plot(h[ok], c * h[ok]**p, "--", color=line.get_color(),
                            label=f"{series_label(group[0], variable)}: p = {p:.2f}")
            ax.set(xscale="log", yscale="log", xlabel=label, ylabel=LABELS[key],
                   title=f"{LABELS[key].split(':')[0]} against {label.split(' ')[0]}")
            ax.grid(True, which="both", alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
            else:
                ax.text(0.5, 0.5, "no series of this kind in the grid", ha="center",
                        transform=ax.transAxes)
    fig.suptitle("Observed convergence (dashed: least-squares fit error = C x^p)")
    fig.savefig(path, dpi=120)
    plt.close(fig)
# -

# ## Command line

# +


class Refused(Exception):
    """A request the script declines with one line on stderr and exit status 2."""


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Flags; argparse itself exits 2 on bad ones."""
    parser = argparse.ArgumentParser(
        description="Work-precision benchmark of fenics_rolling's discretisations.")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="one factor at a time (~5 min)")
    mode.add_argument("--smoke", action="store_true", help="a handful of tiny cases (<1 min)")
    parser.add_argument("--ranks", type=int, default=None,
                        help="MPI ranks per case (default 2; 1 with --smoke)")
    parser.add_argument("--out", default="results/work_precision", help="output folder")
    parser.add_argument("--force", action="store_true", help="reuse a non-empty --out")
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="SECTION.KEY=VALUE", help="override for every case (repeatable)")
    parser.add_argument("--timeout", type=float, default=None,
                        help="seconds after which a case is stopped (default: none)")
    args = parser.parse_args(argv)
    args.mode = "smoke" if args.smoke else "quick" if args.quick else "full"
    if args.ranks is None:
        args.ranks = 1 if args.smoke else 2
    if args.ranks < 1:
        parser.error(f"--ranks {args.ranks}: must be >= 1")
    for item in args.overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            parser.error(f"--set {item}: expected section.key=value")
    if args.timeout is not None and not args.timeout > 0:
        parser.error(f"--timeout {args.timeout}: must be > 0")
    return args


def prepare(out: pathlib.Path, force: bool) -> None:
    """Refuse a non-empty folder without --force; with it, clear our own run folders."""
    if out.exists() and not out.is_dir():
        raise Refused(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise Refused(f"--out {out}: folder is not empty (use --force to overwrite)")
        for sub in ("reference", "cases"):
            shutil.rmtree(out / sub, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)


def fmt(value, spec: str = ".2e") -> str:
    """A number for the table, or '-' when missing."""
    width = int("".join(itertools.takewhile(str.isdigit, spec)) or 0)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "-".rjust(width)
    return format(value, spec) if math.isfinite(value) else "nan".rjust(width)


def print_table(rows: list[dict], ref_row: dict, order_rows: list[dict]) -> None:
    """The summary: every case's cost and errors, the reference's cost, the orders."""
    print(f"\n{'case':<44s} {'status':<10s} {'dofs':>6s} {'wall s':>7s} {'it/step':>7s} "
          f"{'err s':>9s} {'err F_T':>9s} {'err mu':>9s} {'err z1':>9s}")
    for row in rows + [ref_row]:
        name = row["name"] + (" (ref)" if row["role"] == "reference" else "")
        print(f"{name:<44s} {row['status']:<10s} {str(row['dofs']):>6s} "
              f"{fmt(row['wall_total'], '7.1f')} {fmt(row['newton_mean'], '7.2f')} "
              + " ".join(f"{fmt(row[k], '9.2e')}" for k in ERRORS))
    print("\nobserved orders (error ~ x^p):")
    for o in order_rows:
        print(f"  {o['order_in']:<5s} {o['kind']:<19s} {o['integrator']:<17s} P{o['degree']} "
              f"{o['fixed']:<10s} x = {o['values']:<26s} p(s) = {fmt(o['p_slip'], '5.2f')}"
              f"  p(F_T) = {fmt(o['p_ft'], '5.2f')}"
              + (f"   Richardson: p(s) = {fmt(o['p_slip_self'], '5.2f')}  p(F_T) = "
                 f"{fmt(o['p_ft_self'], '5.2f')}" if o["order_in"] == "time" else ""))
    if not order_rows:
        print("  (no series of two or more completed cases)")


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = pathlib.Path(args.out)
    try:
        prepare(out, args.force)
    except Refused as err:
        print(f"benchmark_work_precision: {err}", file=sys.stderr)
        return 2
    mode = MODES[args.mode]
    specs = mode["cases"]()
    ref_spec = reference_spec(specs)
    base = COMMON + [f"time.drive_time={mode['drive_time']!r}"] + args.overrides
    print(f"work-precision study, {args.mode} mode: {len(specs)} cases + reference, "
          f"{args.ranks} rank(s) each, into {out}/", flush=True)
    rows, ref_row = run_study(specs, ref_spec, out, base, mode["drive_time"], args)
    write_csv(out / "work_precision.csv", rows + [ref_row], COLUMNS)
    ramp = float(ref_row.get("_ramp", math.nan))
    order_rows = orders(rows, window(mode["drive_time"], ramp))
    write_csv(out / "orders.csv", order_rows,
              ["order_in", "kind", "integrator", "degree", "fixed", "values", "n", "p_slip",
               "p_ft", "p_slip_self", "p_ft_self"])
    plot_work_precision(rows, out / "work_precision.png")
    plot_convergence(rows, order_rows, out / "convergence.png")
    print_table(rows, ref_row, order_rows)
    print(f"\nreference: {ref_row['status']}, {fmt(ref_row['wall_total'], '.1f')} s "
          f"(process {fmt(ref_row['process_wall'], '.1f')} s), {ref_row['dofs']} dofs")
    print(f"files: {out}/work_precision.csv, orders.csv, work_precision.png, convergence.png")
    if ref_row["status"] != "completed":
        print(f"benchmark_work_precision: the reference ended with status "
              f"{ref_row['status']}; no errors computed", file=sys.stderr)
        return 1
    print("fenics_rolling demo finished")
    return 0


# ## What the quick run shows (2026-12-13, 0.2 s drive, 2 ranks, 1.6 min; README "Performance
# and accuracy")
#
# - **Time.** Generalised-alpha at the base mesh: err_slip 0.69, 0.20, 0.079, 0.049 for dt = 8,
#   4, 2, 1 ms; Richardson's order (no reference) 1.90. At dt >= 4e-3 s F_T drops for a step or
#   two to 20-50 % of its plateau where the patch passes from slip to stick (err_ft 0.085 at
#   4e-3 s, 0.0026 at 2e-3 s); Newmark at 4e-3 s has no such drops (0.0074). Below 2e-3 s the
#   s̄ series against the reference flattens on the mesh's error.
# - **Space.** s̄ converges irregularly in h: the contact patch (half-width about 2.8 cm) holds
#   only a few tread elements at these sizes, and which node enters it when matters. Degree 1
#   is an order of magnitude worse than degree 2 at equal cost (err_slip 0.33-0.93).
# - **Kinds.** The corotational kind's s̄ error stays at 0.14-0.18 whatever dt: it is its
#   constitutive error, not a discretisation error. The linear kind does not roll (err_z1 0.37).
# - **Pareto front.** For s̄, F_T and μ̄: degree 2, nonlinear, generalised-alpha, dt = 2e-3 or
#   1e-3 s, from the coarse meshes up to (0.024, 0.012), with Newmark on the F_T and μ̄ fronts at
#   2-4e-3 s. For z̄₁, Newmark and the corotational kind on (0.036, 0.018), by a cancellation of
#   errors rather than merit: their z̄₁ error does not fall with dt.

if __name__ == "__main__":
    sys.exit(main())
# -
