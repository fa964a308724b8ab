"""Stability map: where the time integrators and the model kinds converge, diverge or blow up.

For each ``time.integrator`` (generalised-alpha, Newmark) and ``model.kind`` (nonlinear,
linear-corotational, linear) this runs the default wheel over a grid of time steps dt against
one of three stiffness parameters of the paper's model, the rest at the default scene's values:

- the friction regularisation velocity ν (``friction.regularisation_velocity``): a sticking
  tread point is a damper of slope (2/π) κ p_n / ν, so a small ν is a stiff friction law;
- the Winkler modulus k (``bedding.modulus``), the contact penalty;
- the tyre's Young's modulus E (``material.young_modulus``).

Each case is **converged** (it completed and its energy audit closed, ``classify``),
**diverged** (Newton failed: status "diverged", exit 3), an **energy blow-up** (it completed,
but the audit misses more than ``--energy-threshold`` of the run's energy scale) or an
**error** (a crash, a timeout; the CSV keeps the last line of stderr). The adaptive step is off
in the map runs (``solver.max_retries = 0``, ``time.dt_min = dt``), so each point is the
behaviour of that one step size. The quantities read are the energy audit of timeseries.csv
(``energy_residual`` = Δ(K + U + B + V_g) - W_ext + D with the kinetic energy K, the work
W_ext and gravity's V_g), the forces F_T and F_N (the step-to-step ``chatter`` of F_T) and the
Newton iterations per step.

The script also runs the rotation study of the plain ``linear`` kind (``linear_rotation.py``:
the angle at which its error against ``--reference`` passes ``--threshold``, against the
validity angle in its run.json).

Outputs in ``--out`` (default ``results/stability_map``): ``stability.csv`` (a row per map
case, ``COLUMNS``), ``map_regularisation_velocity.png``, ``map_bedding_modulus.png`` and
``map_young_modulus.png``, the rotation study's ``linear_rotation.csv``,
``linear_rotation_curves.csv`` and ``linear_rotation.png``, ``summary.txt`` (classes, the
largest stable dt per value, the rotation angles), and each case's ``run.json`` and
``timeseries.csv`` under ``cases/``. Measured results: docs/performance.md.

    .venv/bin/python studies/stability_map.py --quick     # 3-5 minutes on 2 cores
    .venv/bin/python studies/stability_map.py             # all combinations: about an hour
    .venv/bin/python studies/stability_map.py --smoke     # a tiny run for the tests

``--ranks`` is per case (default 1), ``--jobs`` the cases at a time (default cores / ranks);
``--set SECTION.KEY=VALUE`` is for every case (e.g. ``solver.snes_type=newtontr``; the map's
own keys win), validated with every case's before anything runs. Exit status 2 for bad input
(one line on stderr), 1 if every map case ended in an error, else 0.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import sys
import time

import numpy as np

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.study_measures import chatter, energy_measures

import linear_rotation  # studies/linear_rotation.py, beside this script

PROG = "stability_map"

#: The base scene: the default wheel (R = 0.3 m, E = 5 MPa, k = 1e8 Pa/m, κ = 1, ν = 1e-4 m/s,
#: M = 1450 N m/m, F_Z = -4700 N/m) on a mesh coarser than the default's, 0.03 m in the bulk
#: and 0.015 m at the tread, P2 (3.8k dofs), no probes. The drive is short: a map asks whether
#: a step survives the settle (the drop onto the bedding, the load ramp) and the start of the
#: drive (the moment's ramp, the patch going from stick to slip), not where the wheel gets to.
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

# Grid designs (the costs measured on 2 cores):
# - full (about an hour; a few with `--set solver.snes_type=newtontr`): every kind x integrator,
#   dt from 1e-3 to 1.6e-2 s in 9 steps of sqrt 2, ν 1e-5 ... 1e-2 (7 values), k 1e7 ... 1e9 and
#   E 1e6 ... 1e8 (5 each): 918 cases, settle 0.25 s, drive 0.3 s; rotation M = 1450, 1000, 500
#   N m/m over 2 s.
# - quick (175-316 s): dt = 2e-3, 5.66e-3, 1.6e-2 s, 3 values of each parameter, settle 0.15 s
#   (extended until the wheel is at rest, to ~0.2 s), drive 0.15 s: 108 cases. It leaves the
#   plain `linear` kind out of the maps: it shares the condensed Newton, its stored factor and
#   the contact condensation with `linear-corotational`, and in a 0.15 s drive (|α| < 0.03
#   rad) the two differ by the spurious spring only. Rotation M = 1450, 500 N m/m over 1 s.
# - smoke (the test, 12-15 s): mesh 0.06 / 0.03 m (1.2k dofs), settle 0.1 s, drive 0.1 s. The ν
#   map runs the nonlinear kind with generalised-alpha at the default ν, at dt = 2e-3 s (it
#   must converge) and 1.6e-2 s (the end-of-step velocities of the stiff modes alternate from
#   step to step, F_T jumps, the audit does not close: it must not be classified converged);
#   the k and E maps one case each, linear-corotational with generalised-alpha and linear
#   with Newmark, so every kind and integrator runs; rotation M = 1450 N m/m for 0.1 s.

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
                f"time.integrator={self.integrator}", f"time.dt={float(self.dt)!r}",
                f"time.dt_min={float(self.dt)!r}", "solver.max_retries=0", f"{key}={float(self.value)!r}"]


def map_cases(mode: Mode) -> list[MapCase]:
    """Every point of every map of ``mode``."""
    return [MapCase(p, kind, integrator, dt, value)
            for p in PARAMETERS for kind, integrator in mode.combos[p]
            for dt in mode.dt[p] for value in mode.values[p]]


def cost(spec, mode: Mode) -> float:
    """A case's cost, roughly: its steps, twice for the nonlinear kind (so the most expensive
    cases start first and the last ones to finish are short)."""
    if isinstance(spec, MapCase):
        steps = (mode.settle_time + mode.drive_time) / spec.dt
    else:
        steps = (mode.settle_time + mode.rotation_drive) / mode.rotation_dt
    return steps * (2.0 if spec.kind == "nonlinear" else 1.0)


# A completed run is an "energy blow-up" when its energy audit misses more than the energy
# threshold (10 %, `--energy-threshold`) of the run's energy scale, at the end or in its
# kinetic excess at any step (`study_measures.energy_measures`), or a value is not finite.
# The blow-ups of the quick map were all generalised-alpha at the largest step: the
# end-of-step velocities of the stiff modes alternate from step to step, the audit's
# trapezoidal sums of the alternating viscous and friction powers run away, and F_T jumps
# from step to step (`chatter`) while the kinetic energy stays within its bound.

#: Columns that must stay finite in a converged run (friction_ratio and stick_fraction are nan
#: by definition while the wheel is out of contact).
FINITE_COLUMNS = ("z1", "z2", "alpha", "v1", "v2", "omega", "normal_force", "tangential_force",
                  "kinetic_energy", "external_work", "energy_residual")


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
    message = case.last_error if cls == "error" else summary.get("message", "") or ""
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


# -- drawing -----------------------------------------------------------------------------------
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
    plt = study.pyplot()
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


# -- the summary -------------------------------------------------------------------------------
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
    lines += linear_rotation.summary_lines(rotation)
    return lines


# -- the command line --------------------------------------------------------------------------
def main(argv=None) -> int:
    parser = study.arguments(PROG, "Stability map of the time integrators and model kinds.",
                             out="results/stability_map", ranks=1, timeout=1800.0)
    parser.add_argument("--jobs", type=int, default=None,
                        help="cases at the same time (default: cores / ranks)")
    parser.add_argument("--threshold", type=float, default=0.05,
                        help="relative error threshold of the linear kind (default 0.05)")
    parser.add_argument("--energy-threshold", type=float, default=0.1,
                        help="energy measure above which a run blew up (default 0.1)")
    parser.add_argument("--reference", default="linear-corotational",
                        choices=("linear-corotational", "nonlinear"),
                        help="reference kind of the rotation study")
    args = study.parse(parser, argv)
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs {args.jobs}: must be >= 1")
    if not (args.threshold > 0.0 and args.energy_threshold > 0.0):
        parser.error("--threshold and --energy-threshold must be > 0")
    mode = MODES[args.mode]
    maps = map_cases(mode)
    rotations = linear_rotation.rotation_cases(mode, args.reference)
    specs = sorted(maps + rotations, key=lambda s: cost(s, mode), reverse=True)
    runs = {s.name: s.overrides(mode, args.overrides) for s in specs}
    study.check_scenes(PROG, args.overrides, runs)
    out = study.prepare_out(PROG, args.out, args.force)
    jobs = args.jobs or max(1, (os.cpu_count() or 1) // args.ranks)
    start = time.perf_counter()
    print(f"stability map ({mode.name}): {len(maps)} map cases and {len(rotations)} rotation "
          f"runs, {args.ranks} rank(s) per case, {jobs} at a time, into {out}/", flush=True)
    cases = study.run_all(runs, out / "cases", ranks=args.ranks, jobs=jobs, width=70,
                          timeout=args.timeout, drop=("patch.csv", "probes.csv"))

    rows = [case_row(s, cases[s.name], out, args.energy_threshold) for s in maps]
    write_csv(out / "stability.csv", rows, COLUMNS)
    for p in PARAMETERS:
        plot_map(rows, p, mode, out / f"map_{p}.png")

    rotation_rows = linear_rotation.analyse(cases, mode, args.reference, args.threshold, out)

    lines = summary_lines(rows, rotation_rows, mode)
    lines.append(f"  wall time {time.perf_counter() - start:.0f} s; results in {out}/")
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    errors = [r for r in rows if r["class"] == "error"]
    if errors:
        print(f"{PROG}: {len(errors)} case(s) ended in an error, e.g. {errors[0]['folder']}: "
              f"{errors[0]['message']}", file=sys.stderr)
    print(study.FINISHED, flush=True)
    return 1 if rows and len(errors) == len(rows) else 0


if __name__ == "__main__":
    sys.exit(main())
