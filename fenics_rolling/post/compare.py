"""Compare finished runs: ``fenics-rolling compare DIR [DIR ...] --out FOLDER [--force]``.

Every run folder (``timeseries.csv`` and ``run.json``, as ``fenics-rolling run`` writes them)
is compared with the first one, the reference. A run's drive-phase z1, slip velocity, normal
and tangential force and friction ratio are interpolated linearly onto the reference's
drive-phase time points, over the part of that window the run's drive phase covers (runs may
use another dt, settle for longer or stop early). NaN samples are left out: an interpolated
value that involves one is not compared.

FOLDER receives ``comparison.csv`` and ``comparison.md`` (one row per run, the reference
included), ``overlay.png`` (the quantities against t) and ``differences.png`` (their
differences to the reference against t). Runs that did not complete are compared over what
they have and flagged. The run folders are read with ``fenics_rolling.run_folder`` (a cut
last row of a stopped run is left out), and only numpy and matplotlib are used (no dolfinx, no
MPI import); given a communicator, rank 0 reads and writes and broadcasts the result.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fenics_rolling import run_folder

#: The files written into the output folder.
FILES = ("comparison.csv", "comparison.md", "overlay.png", "differences.png")


class CompareError(ValueError):
    """Bad input to ``compare``: reported as one line, exit status 2."""


@dataclass(frozen=True)
class Quantity:
    """A compared timeseries.csv column, its symbol (markdown and TeX) and its unit."""

    column: str
    symbol: str
    tex: str
    unit: str

    def label(self, prefix: str = "") -> str:
        """Axis label, e.g. ``$\\Delta F_N$ (N/m)``."""
        return f"${prefix}{self.tex}$" + (f" ({self.unit})" if self.unit else "")

    def header(self, statistic: str) -> str:
        """Markdown column header, e.g. ``max \\|ΔF_N\\| (N/m)``."""
        name = f"max \\|Δ{self.symbol}\\|" if statistic == "max" else f"RMS Δ{self.symbol}"
        return name + (f" ({self.unit})" if self.unit else "")


QUANTITIES = (
    Quantity("z1", "z₁", "z_1", "m"),
    Quantity("slip_velocity", "s̄", r"\bar s", "m/s"),
    Quantity("normal_force", "F_N", "F_N", "N/m"),
    Quantity("tangential_force", "F_T", "F_T", "N/m"),
    Quantity("friction_ratio", "μ̄", r"\bar\mu", ""),
)
#: The numeric timeseries.csv columns a compared run must have (see output.TIMESERIES_COLUMNS).
COLUMNS = ("t", "v1", "energy_residual") + tuple(q.column for q in QUANTITIES)


@dataclass
class Run(run_folder.Run):
    """One run folder (``run_folder.Run``: run.json and the CSV files) and its name in the
    tables."""

    name: str = ""

    @property
    def kind(self) -> str:
        return _lookup(self.meta, "scene", "model", "kind") or "nonlinear"

    @property
    def label(self) -> str:
        """``name (kind)``, and the status if the run did not complete."""
        return f"{self.name} ({self.kind}" \
            + (")" if self.status == "completed" else f", {self.status})")

    def drive(self, column: str) -> np.ndarray:
        """The values of ``column`` over the drive phase."""
        return self.series[column][self.series["phase"] == "drive"]


def _lookup(meta: dict, *keys: str):
    """``meta[k1][k2]...``; None where a key is missing."""
    for key in keys:
        if not isinstance(meta, dict) or key not in meta:
            return None
        meta = meta[key]
    return meta


def _number(value) -> float:
    return float(value) if isinstance(value, (int, float)) else math.nan


def _checked_series(run: run_folder.Run) -> dict[str, np.ndarray]:
    """The run's time series, with the phase and the numeric ``COLUMNS`` (empty arrays if it
    has no row yet) and t increasing."""
    path = run.folder / run_folder.TIMESERIES
    if not run.series:
        return {"phase": np.zeros(0, dtype=str)} | {c: np.zeros(0) for c in COLUMNS}
    missing = [c for c in ("phase",) + COLUMNS if c not in run.series]
    if missing:
        raise CompareError(f"'{path}' has no column {', '.join(missing)}")
    if np.any(np.diff(run.series["t"]) <= 0.0):
        raise CompareError(f"'{path}': t does not increase from row to row")
    return run.series


def _load(path: pathlib.Path, name: str) -> Run:
    try:
        run = run_folder.load(path, need_series=False)
    except run_folder.FolderError as err:
        raise CompareError(str(err)) from None
    return Run(run.folder, run.meta, _checked_series(run), run.probes, run.patch, name)


def _names(paths: list[pathlib.Path]) -> list[str]:
    """Folder names; the path where names collide, and its position where paths collide too."""
    names = [p.resolve().name for p in paths]
    names = [str(p) if names.count(n) > 1 else n for p, n in zip(paths, names)]
    return [f"{n} [{i + 1}]" if names.count(n) > 1 else n for i, n in enumerate(names)]


def load_runs(dirs: list[str]) -> list[Run]:
    """Read the run folders; the first must have a drive phase (it is the reference)."""
    if not dirs:
        raise CompareError("no run folder given")
    paths = [pathlib.Path(d) for d in dirs]
    try:
        for path in paths:                  # all folders are there before any is read
            run_folder.check(path)
    except run_folder.FolderError as err:
        raise CompareError(str(err)) from None
    runs = [_load(path, name) for name, path in zip(_names(paths), paths)]
    if not runs[0].drive("t").size:
        raise CompareError(f"reference run '{paths[0]}' has no drive-phase rows in "
                           "timeseries.csv")
    return runs


def _covered(reference: Run, run: Run) -> np.ndarray:
    """Mask of the reference's drive times that lie within the run's drive phase."""
    t_ref, t_run = reference.drive("t"), run.drive("t")
    if not t_run.size:
        return np.zeros(t_ref.shape, dtype=bool)
    return (t_ref >= t_run[0]) & (t_ref <= t_run[-1])


def differences(reference: Run, run: Run, column: str) -> np.ndarray:
    """run - reference of ``column`` at the reference's drive times (the run interpolated
    linearly); NaN outside the run's drive phase and where a NaN sample is involved."""
    inside = _covered(reference, run)
    delta = np.full(inside.shape, np.nan)
    if np.any(inside):
        delta[inside] = np.interp(reference.drive("t")[inside], run.drive("t"),
                                  run.drive(column)) - reference.drive(column)[inside]
    return delta


def max_and_rms(delta: np.ndarray) -> tuple[float, float]:
    """max |delta| and the RMS of delta over its non-NaN entries (NaN if there are none)."""
    valid = delta[~np.isnan(delta)]
    if not valid.size:
        return math.nan, math.nan
    return float(np.max(np.abs(valid))), float(np.sqrt(np.mean(valid**2)))


def _window(reference: Run, run: Run) -> tuple[float, float]:
    """First and last reference drive time that the run's drive phase covers (NaN if none)."""
    covered = reference.drive("t")[_covered(reference, run)]
    return (float(covered[0]), float(covered[-1])) if covered.size else (math.nan, math.nan)


def _last(run: Run, column: str) -> float:
    """The last row's value (run.json's "final" has the same numbers)."""
    values = run.series[column]
    return float(values[-1]) if values.size else math.nan


def table_row(reference: Run, run: Run) -> dict:
    """One row of comparison.csv: the run's numbers and its differences to the reference."""
    per_step = _number(_lookup(run.meta, "timings", "per_step"))
    reference_per_step = _number(_lookup(reference.meta, "timings", "per_step"))
    t_from, t_to = _window(reference, run)
    row = {
        "run": run.name, "path": str(run.folder.resolve()), "kind": run.kind,
        "status": run.status, "warnings": len(run.meta.get("warnings") or []),
        "dofs": run.meta.get("dofs"), "processes": run.meta.get("processes"),
        "steps": _lookup(run.meta, "newton", "steps"),
        "iterations_per_step": _number(_lookup(run.meta, "newton", "mean_iterations_per_step")),
        "ms_per_step": 1e3 * per_step,
        "speedup": reference_per_step / per_step if per_step > 0.0 else math.nan,
        "total_s": _number(_lookup(run.meta, "timings", "total")),
        "t_from": t_from, "t_to": t_to,
    }
    for q in QUANTITIES:
        row[f"max_abs_d_{q.column}"], row[f"rms_d_{q.column}"] = \
            max_and_rms(differences(reference, run, q.column))
    row["final_speed"] = _last(run, "v1")
    row["d_final_speed"] = row["final_speed"] - _last(reference, "v1")
    row["final_energy_residual"] = _last(run, "energy_residual")
    return row


def _fmt(value) -> str:
    """A markdown cell: %.3g for floats, a dash for missing numbers."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def _markdown_table(header: list[str], lines: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] \
        + ["| " + " | ".join(line) + " |" for line in lines]


def write_markdown(path: pathlib.Path, runs: list[Run], rows: list[dict]) -> None:
    """comparison.md: a header line, the runs table, the differences table, the warnings."""
    ref = runs[0]
    t = ref.drive("t")
    status = [r["status"] if r["status"] == "completed" else f"**{r['status']}**" for r in rows]
    runs_table = _markdown_table(
        ["run", "kind", "status", "warnings", "dofs", "processes", "steps",
         "Newton/inner it./step", "ms/step", "speed-up", "total (s)", "final speed (m/s)",
         "Δ final speed (m/s)", "final energy residual (J/m)"],
        [[r["run"], r["kind"], s] + [_fmt(r[k]) for k in (
            "warnings", "dofs", "processes", "steps", "iterations_per_step", "ms_per_step",
            "speedup", "total_s", "final_speed", "d_final_speed", "final_energy_residual")]
         for r, s in zip(rows, status)])
    diff_table = _markdown_table(
        ["run", "compared t (s)"] + [q.header(s) for q in QUANTITIES for s in ("max", "RMS")],
        [[r["run"], "–" if math.isnan(r["t_from"]) else f"{r['t_from']:.4g}–{r['t_to']:.4g}"]
         + [_fmt(r[f"{s}_{q.column}"]) for q in QUANTITIES for s in ("max_abs_d", "rms_d")]
         for r in rows])
    lines = [f"# Comparison against {ref.label}", "",
             f"Reference: **{ref.name}** (`{ref.folder}`); differences over its drive phase, "
             f"t = {t[0]:.4g}–{t[-1]:.4g} s ({t.size} time points), each run interpolated "
             "linearly onto them where its drive phase covers them. Speed-up = reference "
             "ms/step / run ms/step. A status in bold: the run did not complete.", "",
             "## Runs", ""] + runs_table + ["", "## Differences to the reference", ""] \
        + diff_table
    notes = [f"- {run.name}: {w}" for run in runs for w in run.meta.get("warnings") or []]
    if notes:
        lines += ["", "## Warnings", ""] + notes
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _figure(runs: list[Run]) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(8.0, 11.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(QUANTITIES), 1, sharex=True)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"drive phase; reference {runs[0].label}", fontsize="medium")
    return fig, axes


def _style(index: int) -> dict:
    """The reference in black, the other runs in the colour cycle."""
    if index == 0:
        return {"color": "k", "lw": 1.5}
    return {"color": f"C{(index - 1) % 10}", "lw": 1.0}


def _finish(fig: Figure, axes: np.ndarray, path: pathlib.Path) -> None:
    axes[0].legend(fontsize="small")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_overlay(path: pathlib.Path, runs: list[Run]) -> None:
    """overlay.png: the drive phase of every run; a run that did not complete ends in ×."""
    fig, axes = _figure(runs)
    for i, run in enumerate(runs):
        t = run.drive("t")
        for ax, q in zip(axes, QUANTITIES):
            values = run.drive(q.column)
            ax.plot(t, values, label=run.label + (", reference" if i == 0 else ""),
                    **_style(i))
            if run.status != "completed" and t.size:
                ax.plot(t[-1], values[-1], "x", color=_style(i)["color"])
            ax.set_ylabel(q.label())
    _finish(fig, axes, path)


def plot_differences(path: pathlib.Path, runs: list[Run]) -> None:
    """differences.png: run - reference against the reference's drive times."""
    fig, axes = _figure(runs)
    t = runs[0].drive("t")
    for ax, q in zip(axes, QUANTITIES):
        ax.axhline(0.0, label=f"{runs[0].label}, reference", **_style(0))
        for i, run in enumerate(runs[1:], start=1):
            ax.plot(t, differences(runs[0], run, q.column), label=run.label, **_style(i))
        ax.set_ylabel(q.label(r"\Delta "))
    if t[-1] > t[0]:
        axes[0].set_xlim(t[0], t[-1])
    _finish(fig, axes, path)


def _compare(dirs: list[str], out: str, force: bool) -> dict:
    runs = load_runs(dirs)
    rows = [table_row(runs[0], run) for run in runs]
    try:
        folder = run_folder.prepare(out, force, protect=[run.folder for run in runs])
    except run_folder.FolderError as err:
        raise CompareError(str(err)) from None
    files = [folder / name for name in FILES]
    run_folder.write_csv(files[0], rows)
    write_markdown(files[1], runs, rows)
    plot_overlay(files[2], runs)
    plot_differences(files[3], runs)
    t = runs[0].drive("t")
    return {"reference": runs[0].name, "window": (float(t[0]), float(t[-1])), "rows": rows,
            "files": [str(f) for f in files]}


def compare_runs(dirs: list[str], out: str, force: bool = False, comm=None) -> dict:
    """Compare the runs in ``dirs`` with the first and write ``FILES`` into ``out``.

    Returns {"reference": its name, "window": (first, last) reference drive time, "rows": the
    table rows (one dict per run, the keys of comparison.csv), "files": the paths written}.
    With an MPI ``comm`` (collective) rank 0 compares and every rank gets its result; without,
    this process compares. Raises CompareError on bad input, on every rank.
    """
    result = None
    if comm is None or comm.rank == 0:
        try:
            result = _compare(dirs, out, force)
        except CompareError as err:
            result = err
    if comm is not None:
        result = comm.bcast(result, root=0)
    if isinstance(result, CompareError):
        raise result
    return result
