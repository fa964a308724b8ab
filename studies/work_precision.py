"""Work-precision study: which discretisation buys the most accuracy per second?

On the default driven wheel (``scenes/default.toml``, short drive) it runs a grid of
``mesh.size``/``mesh.tread_size`` pairs (m), ``mesh.degree`` (1, 2), ``time.dt`` (s),
``time.integrator`` (generalized-alpha, newmark) and ``model.kind`` (nonlinear,
linear-corotational, linear), and measures every case against a reference run first: degree
2, half the grid's finest mesh and smallest dt, nonlinear, generalised-alpha. The errors are
those of the paper's quantities, over the drive on its own clock tau = t - (drive start):

| column | error measure (-) |
|---|---|
| ``err_slip`` | relative RMS error of the slip velocity s̄(tau) (``slip_velocity``) |
| ``err_ft`` | relative RMS error of the tangential force F_T(tau) (``tangential_force``) |
| ``err_mu`` | absolute error of μ̄, the time mean of F_T/F_N over the drive's last half |
| ``err_z1`` | error of the axle's travel z̄₁(end) - z̄₁(start) over the reference's path |

The RMS window is tau in [``loads.ramp_time``, drive end], or the last half of a drive shorter
than twice the ramp. The path length sum |Δz̄₁| is used because the wheel first rolls back a
little while F_Z ramps in. A case that failed gets nan errors and keeps its status. Each case
is its own ``fenics-rolling run`` process on ``--ranks`` ranks, one at a time, so the cost is
what a user pays: ``wall_total`` is run.json's ``timings.total``, ``process_wall`` the
launcher's clock, ``per_step`` the solver's time per step.

Outputs in ``--out`` (default ``results/work_precision``): ``work_precision.csv`` (a row per
case, parameters, dofs, status, times, Newton statistics and the errors, and a last row
``role = reference``); ``orders.csv`` (observed orders p, error ~ dt^p or h^p, of ``err_slip``
and ``err_ft`` for every series of cases that differ only in dt or only in the mesh, and for
dt series Richardson's order, which needs no reference); ``work_precision.png`` (each error
against wall time, with the Pareto front); ``convergence.png`` (the errors against dt and h,
with the fits); the run folders ``reference/`` and ``cases/<name>/``.

Grids: ``--smoke`` (the test's, ~15 s serially, ``smoke_cases``), ``--quick`` (one factor at a
time, 20 cases with a 0.2 s drive, 1.6-3 min on 2 cores, ``quick_cases``), and the full
factorial (108 cases, 0.5 s drive, a night). ``--set section.key=value`` adds overrides to
every case and the reference, after the base (drive time, no probes) and before the grid's
keys, which win; all are validated before anything runs. Since the reference is finer in
space *and* time, a dt series flattens on its mesh's error once dt is small (and vice versa).
The measured results are in docs/performance.md.

    .venv/bin/python studies/work_precision.py --quick [--ranks 2] [--out DIR] [--force]
        [--set section.key=value ...] [--timeout S]

Exit status: 0 when the study ran (diverged cases are results), 1 when the reference failed,
2 for bad flags or overrides or a non-empty ``--out`` without ``--force`` (one stderr line).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import pathlib
import sys

import numpy as np

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.study_measures import (observed_order, pareto_front, relative_rms_error,
                                           richardson_order, time_mean)

PROG = "work_precision"
KINDS = ("nonlinear", "linear-corotational", "linear")
INTEGRATORS = ("generalized-alpha", "newmark")
SHORT = {"generalized-alpha": "ga", "newmark": "nm", "nonlinear": "nl",
         "linear-corotational": "lc", "linear": "lin"}
#: Overrides of every case (a coarse P1 mesh may not contain the default probe).
COMMON = ["output.probes=[]"]
DEFAULT_DT_MIN = 1.0e-5


# -- the cases: one point of the grid each, named (and foldered) by its factors -----------------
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
                f"mesh.degree={self.degree}", f"time.dt={float(self.dt)!r}",
                f"time.dt_min={float(min(DEFAULT_DT_MIN, self.dt))!r}",
                f"time.integrator={self.integrator}", f"model.kind={self.kind}"]

    def but(self, **changes) -> "Spec":
        """This spec with some factors changed (one factor at a time)."""
        return dataclasses.replace(self, **changes)


def reference_spec(cases: list[Spec]) -> Spec:
    """Degree 2, half the finest mesh, half the smallest dt, nonlinear, generalised-alpha."""
    finest = min(cases, key=lambda s: s.mesh[0]).mesh
    return Spec(mesh=(finest[0] / 2, finest[1] / 2), degree=2,
                dt=min(s.dt for s in cases) / 2)


SMOKE_MESH = (0.06, 0.03)
QUICK_BASE = Spec(mesh=(0.036, 0.018), degree=2, dt=2.0e-3)


def smoke_cases() -> list[Spec]:
    """A dt series (8e-3, 4e-3 s) of the nonlinear kind, and Newmark and the linear kind at
    8e-3 s, on the coarsest mesh allowed, P2; the reference is (0.03, 0.015) m at 2e-3 s.

    The time error dominates this series: the 0.03 s drive takes 4 and 8 steps. The same mesh
    at the reference's dt gives err_slip = 0.023 and err_z1 = 0.011-0.013, against 0.081 and
    0.065 at 8e-3 s and 0.030 and 0.023 at 4e-3 s (measured 2026-12-13). F_T is not in the
    test's check: on this mesh it jumps as single tread nodes enter the patch (error 0.22)."""
    base = Spec(mesh=SMOKE_MESH, degree=2, dt=8.0e-3)
    return [base, base.but(dt=4.0e-3), base.but(integrator="newmark"), base.but(kind="linear")]


def quick_cases() -> list[Spec]:
    """One factor at a time around QUICK_BASE: dt in {8, 4, 2, 1} ms, meshes (0.06, 0.03) to
    (0.024, 0.012), degree 1, Newmark, the two linear kinds; then extra series: Newmark in time
    (4, 1 ms), degree 1 in space, space again at dt = 1 ms and the corotational kind at 4 ms."""
    b = QUICK_BASE
    others = ((0.06, 0.03), (0.048, 0.024), (0.024, 0.012))
    cases = [b]
    cases += [b.but(dt=dt) for dt in (8.0e-3, 4.0e-3, 1.0e-3)]
    cases += [b.but(mesh=m) for m in others]
    cases += [b.but(degree=1), b.but(integrator="newmark")]
    cases += [b.but(kind=k) for k in KINDS[1:]]
    cases += [b.but(integrator="newmark", dt=dt) for dt in (4.0e-3, 1.0e-3)]
    cases += [b.but(degree=1, mesh=m) for m in others]
    cases += [b.but(dt=1.0e-3, mesh=m) for m in others]
    cases += [b.but(kind="linear-corotational", dt=4.0e-3)]
    return list(dict.fromkeys(cases))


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


# -- the errors of a case against the reference, on tau ---------------------------------------
def window(drive_time: float, ramp_time: float) -> tuple[float, float]:
    """The error window in tau: after the loads' ramp, or the last half of a short drive."""
    return (min(ramp_time, 0.5 * drive_time), drive_time)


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
        out[key] = relative_rms_error(*case.drive(column), *ref.drive(column), win)
    half = (0.5 * drive_time, drive_time)
    out["err_mu"] = abs(time_mean(*case.drive("friction_ratio"), *half)
                        - time_mean(*ref.drive("friction_ratio"), *half))
    z1, z1_ref = drive_z1(case, drive_time), drive_z1(ref, drive_time)
    distance = float(np.sum(np.abs(np.diff(z1_ref)))) if z1_ref is not None else 0.0
    out["err_z1"] = abs((z1[-1] - z1[0]) - (z1_ref[-1] - z1_ref[0])) / distance \
        if z1 is not None and distance > 0 else math.nan
    return out


# -- running the study: the reference first (every error needs it), then the cases ------------
COLUMNS = ["role", "name", "kind", "integrator", "degree", "mesh_size", "tread_size", "dt",
           "dofs", "status", "returncode", "solver", "steps", "wall_total", "process_wall",
           "per_step", "newton_mean", "newton_max", "retried_steps", "failed_solves",
           "newton_fallbacks", "settle_end",
           "err_slip", "err_ft", "err_mu", "err_z1"]
ORDER_COLUMNS = ["order_in", "kind", "integrator", "degree", "fixed", "values", "n", "p_slip",
                 "p_ft", "p_slip_self", "p_ft_self"]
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


def run_study(specs: list[Spec], ref_spec: Spec, out: pathlib.Path, base: list[str],
              drive_time: float, ramp: float, args) -> tuple[list[dict], dict]:
    """Run the reference and the cases, one at a time (each uses all the ranks it is given:
    timings of cases sharing cores would mean little); the case rows and the reference row."""
    print(f"reference {ref_spec.name}:", flush=True)
    ref = study.run_all({"reference": base + ref_spec.overrides()}, out, ranks=args.ranks,
                        timeout=args.timeout)["reference"]
    ref_row = record("reference", ref_spec, ref)
    ref_row.update(errors(ref, ref, drive_time, ramp))
    print(f"{len(specs)} cases:", flush=True)
    cases = study.run_all({s.name: base + s.overrides() for s in specs}, out / "cases",
                          ranks=args.ranks, timeout=args.timeout)
    rows = []
    for spec in specs:
        row = record("case", spec, cases[spec.name])
        row.update(errors(cases[spec.name], ref, drive_time, ramp), _case=cases[spec.name])
        rows.append(row)
    return rows, ref_row


# -- observed orders: a series is the cases equal in every factor but dt or but the mesh --------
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
    """Richardson's order from the three finest completed runs of a dt series; nan unless
    their steps halve."""
    finest = [r for r in group if r["status"] == "completed"][:3]
    if len(finest) < 3:
        return math.nan
    dts = [r["dt"] for r in finest]
    if not (math.isclose(dts[1], 2 * dts[0], rel_tol=1e-6)
            and math.isclose(dts[2], 2 * dts[1], rel_tol=1e-6)):
        return math.nan
    fine, mid, coarse = (r["_case"] for r in finest)
    return richardson_order(coarse, mid, fine, column, win)


def orders(rows: list[dict], win: tuple[float, float]) -> list[dict]:
    """The rows of orders.csv: every time and space series (Richardson's only in time)."""
    out = []
    for variable, label in (("dt", "time"), ("mesh_size", "space")):
        for group in series(rows, variable).values():
            first = group[0]
            h = np.array([r[variable] for r in group])
            timed = label == "time"
            out.append(dict(
                order_in=label, kind=first["kind"], integrator=first["integrator"],
                degree=first["degree"],
                fixed=(f"h={first['mesh_size']:g}" if timed else f"dt={first['dt']:g}"),
                values=" ".join(f"{v:g}" for v in h), n=len(group),
                p_slip=observed_order(h, np.array([r["err_slip"] for r in group])),
                p_ft=observed_order(h, np.array([r["err_ft"] for r in group])),
                p_slip_self=self_order(group, "slip_velocity", win) if timed else math.nan,
                p_ft_self=self_order(group, "tangential_force", win) if timed else math.nan))
    return out


# -- charts: marker shape by kind, colour by degree, filled for generalised-alpha --------------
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
    plt = study.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    cost = np.array([r["wall_total"] for r in rows], float)
    for ax, key in zip(axes.flat, ERRORS):
        error = np.array([r[key] for r in rows], float)
        error = np.where(error > 0, error, np.nan)          # log axes
        for row, c, e in zip(rows, cost, error):
            if np.isfinite(c) and np.isfinite(e):
                ax.plot(c, e, **style(row))
        front = pareto_front(cost, error)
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


def plot_convergence(rows: list[dict], path: pathlib.Path) -> None:
    """Errors of s̄ and F_T against dt (top) and h (bottom), every series with its fit."""
    plt = study.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    for i, (variable, label) in enumerate((("dt", "dt (s)"), ("mesh_size", "h = mesh.size (m)"))):
        groups = list(series(rows, variable).values())
        for j, key in enumerate(("err_slip", "err_ft")):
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
                p = observed_order(h, e)
                if np.isfinite(p):
                    first = group[0]
                    fixed = f"h={first['mesh_size']:g}" if variable == "dt" \
                        else f"dt={first['dt']:g}"
                    c = np.exp(np.mean(np.log(e[ok]) - p * np.log(h[ok])))
                    ax.plot(h[ok], c * h[ok]**p, "--", color=line.get_color(),
                            label=f"{SHORT[first['kind']]} {SHORT[first['integrator']]} "
                                  f"P{first['degree']} {fixed}: p = {p:.2f}")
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


# -- the command line ---------------------------------------------------------------------------
def print_table(rows: list[dict], ref_row: dict, order_rows: list[dict]) -> None:
    """The summary: every case's cost and errors, the reference's cost, the orders."""
    fmt = study.fmt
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
    parser = study.arguments(PROG, "Work-precision study of fenics_rolling's discretisations.",
                             out="results/work_precision", ranks=None)
    args = study.parse(parser, argv)
    mode = MODES[args.mode]
    specs = mode["cases"]()
    ref_spec = reference_spec(specs)
    base = COMMON + [f"time.drive_time={mode['drive_time']!r}"] + args.overrides
    scenes = study.check_scenes(PROG, args.overrides, {
        "reference": base + ref_spec.overrides(), **{s.name: base + s.overrides() for s in specs}})
    drive_time = scenes["reference"].time.drive_time
    ramp = scenes["reference"].loads.ramp_time
    out = study.prepare_out(PROG, args.out, args.force, owned=("reference", "cases"))
    print(f"work-precision study, {args.mode} mode: {len(specs)} cases + reference, "
          f"{args.ranks} rank(s) each, into {out}/", flush=True)
    rows, ref_row = run_study(specs, ref_spec, out, base, drive_time, ramp, args)
    write_csv(out / "work_precision.csv", rows + [ref_row], COLUMNS)
    order_rows = orders(rows, window(drive_time, ramp))
    write_csv(out / "orders.csv", order_rows, ORDER_COLUMNS)
    plot_work_precision(rows, out / "work_precision.png")
    plot_convergence(rows, out / "convergence.png")
    print_table(rows, ref_row, order_rows)
    print(f"\nreference: {ref_row['status']}, {study.fmt(ref_row['wall_total'], '.1f')} s "
          f"(process {study.fmt(ref_row['process_wall'], '.1f')} s), {ref_row['dofs']} dofs")
    print(f"files: {out}/work_precision.csv, orders.csv, work_precision.png, convergence.png")
    if ref_row["status"] != "completed":
        print(f"{PROG}: the reference ended with status {ref_row['status']}; no errors "
              "computed", file=sys.stderr)
        return 1
    print(study.FINISHED)
    return 0


if __name__ == "__main__":
    sys.exit(main())
