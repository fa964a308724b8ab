"""``fenics-rolling plot DIR``: the figures, the wheel pictures and the report of a run folder.

``plot_folder(folder)`` reads the run once (``fenics_rolling.run_folder``; a diverged or
interrupted run plots what it has), writes the figures (``post.figures``: the paper's Figs. 2-4,
the patch, the energy audit) and, for a run with field output and pyvista, the wheel pictures
into ``folder/figures``: in 2D the wheel and the drive animation (``post.pictures``), in 3D the
tyre and the footprint (``post.pictures_3d``; no animation); then ``report.md`` and
``report.html`` (``post.report``). It is the one module that imports them.
"""

from __future__ import annotations

import os
import pathlib

from fenics_rolling import run_folder
from fenics_rolling.post import figures, report
from fenics_rolling.post import pictures as wheel
from fenics_rolling.post import pictures_3d as tyre
from fenics_rolling.run_folder import Run


class PlotError(ValueError):
    """A run folder that cannot be plotted: one line, exit status 2."""


def load_run(folder: str | os.PathLike) -> Run:
    """Read a run folder; PlotError if it is not one or holds no time step yet."""
    try:
        return run_folder.load(folder)
    except run_folder.FolderError as err:
        raise PlotError(str(err)) from None


def plot_run(folder: str | os.PathLike,
             exaggeration: float = figures.DEFAULT_EXAGGERATION) -> list[pathlib.Path]:
    """Write the figures of a run into ``folder/figures``; returns their paths."""
    return _plot_run(load_run(folder), exaggeration)


def _plot_run(run: Run, exaggeration: float) -> list[pathlib.Path]:
    out = run.folder / "figures"
    out.mkdir(exist_ok=True)
    return figures.write_figures(run, out, exaggeration)


def plot_folder(folder: str | os.PathLike, exaggeration: float = figures.DEFAULT_EXAGGERATION,
                pictures: bool = True) -> tuple[list[pathlib.Path], str]:
    """Figures, wheel pictures (if pyvista and the fields are there) and the report.

    Returns the files written and a note on what was skipped ("" if nothing).
    """
    run = load_run(folder)
    drawn = _plot_run(run, exaggeration)
    out, note, shots = run.folder / "figures", "", []
    if pictures and not (run.folder / "fields.xdmf").exists():
        note = "no fields.xdmf: no wheel pictures"
    elif pictures and "lateral_force" in run.series:          # a 3D run's time series
        try:
            shots = tyre.render_tyre(folder, out)
        except RuntimeError as err:        # pyvista missing, or no field output times
            note = f"no tyre pictures: {err}"
    elif pictures:
        try:
            shots = wheel.render_wheel(folder, out) + [wheel.animate_drive(folder, out)]
        except RuntimeError as err:        # pyvista missing, or no field in the drive phase
            note = f"no wheel pictures: {err}"
    report.write_report(run, drawn, shots, note)
    return drawn + shots, note
