"""Off-screen pictures of the wheel from a run folder: PNGs at chosen times and a drive GIF.

What is drawn. The deformed wheel x = X + u in the xy plane (a parallel projection, framed on
the wheel), as VTK quadratic triangles (the fields as ``post.fields`` reads them), coloured
either

- cell by cell by the von Mises stress (Pa) at the cell centroid (``fields.von_mises``: the
  plane-strain St. Venant–Kirchhoff Cauchy stress of the model), or
- node by node by the bedding pressure p_n = k max(level - y, 0) (Pa), as stored by the run,

with the bedding line y = level drawn a little wider than the wheel, a scalar bar with the unit
and a title with t and the model kind. Colours run from 0 to the largest value of the picture;
``drive.gif`` keeps one range (and one framing, the wheel's whole path) for all its frames.

In the pressure pictures the same colours also draw p_n as a diagram under the bedding line
(a stem per node in contact, its length proportional to p_n).

The drawing functions import pyvista (off-screen VTK; a private Xvfb where the VTK build draws
on X only, see ``display``) when called, and draw in a child process when this one has imported
dolfinx (see ``_draw``).
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np

from fenics_rolling.post import display
from fenics_rolling.post.fields import (Fields, NothingToDraw, RunInfo, State, default_times,
                                        phase_times, read_fields, read_run_info, von_mises)

VON_MISES_TITLE = "von Mises stress (Pa)"
PRESSURE_TITLE = "contact pressure (Pa)"
#: Viewport box (x0, x1, y0, y1, as fractions of the window) the wheel is framed into: the
#: title sits above it, the scalar bar to its right.
_CONTENT_BOX = (0.03, 0.78, 0.05, 0.86)
#: How far the bedding line reaches beyond the wheel on each side, as a fraction of its width.
_LINE_OVERHANG = 0.15
#: Depth of the peak of the pressure diagram under the bedding line, per wheel height.
_DIAGRAM_DEPTH = 0.12


# -- drawing ----------------------------------------------------------------------------------
def _pyvista():
    """pyvista, imported on demand; VTK logs only errors (not "bad X server connection")."""
    try:
        import pyvista as pv
        from vtkmodules.vtkCommonCore import vtkLogger
    except ImportError as err:
        raise RuntimeError("pyvista is not installed: run make setup") from err
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    display.ensure_display()
    return pv


def _deformed(pv, fields: Fields, state: State):
    """The deformed wheel x = X + u (z = 0) as a grid of VTK quadratic triangles."""
    x = np.zeros((len(fields.points), 3))
    x[:, :2] = fields.points + state.displacement
    return pv.UnstructuredGrid({pv.CellType.QUADRATIC_TRIANGLE: fields.cells}, x)


def _content_bounds(grids, level: float) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) (m) of the wheels in ``grids`` and the bedding line under them."""
    b = np.array([g.bounds[:4] for g in grids])
    x0, x1, y0, y1 = b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max()
    overhang = _LINE_OVERHANG * (x1 - x0)
    return x0 - overhang, x1 + overhang, min(y0, level), max(y1, level)


def _draw_bedding(pv, plotter, bounds, level: float) -> None:
    """The bedding line y = level across the picture, just in front of the wheel."""
    x0, x1 = bounds[:2]
    z = 1e-3 * (x1 - x0)     # in front of the wheel, so its part under the level stays visible
    plotter.add_mesh(pv.Line((x0, level, z), (x1, level, z)), color="black", line_width=3,
                     name="bedding", render=False)


def _frame(plotter, bounds, window_size) -> None:
    """Look at the xy plane in parallel projection with ``bounds`` filling _CONTENT_BOX."""
    x0, x1, y0, y1 = bounds
    bx0, bx1, by0, by1 = _CONTENT_BOX
    aspect = window_size[0] / window_size[1]
    scale = max((x1 - x0) / (2.0 * aspect * (bx1 - bx0)), (y1 - y0) / (2.0 * (by1 - by0)))
    fx = 0.5 * (x0 + x1) + (0.5 - 0.5 * (bx0 + bx1)) * 2.0 * aspect * scale
    fy = 0.5 * (y0 + y1) + (0.5 - 0.5 * (by0 + by1)) * 2.0 * scale
    plotter.view_xy()
    plotter.enable_parallel_projection()
    plotter.camera_position = [(fx, fy, 10.0 * (x1 - x0)), (fx, fy, 0.0), (0.0, 1.0, 0.0)]
    plotter.camera.parallel_scale = scale


def _plotter(pv, window_size):
    """An off-screen plotter with a white background."""
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    return plotter


def _font_size(window_size) -> int:
    """Font size (points) for labels, in proportion to the window height."""
    return max(8, round(window_size[1] / 60))


def _scalar_bar(title: str, window_size) -> dict:
    """A vertical scalar bar on the right, titled with the quantity and its unit."""
    size = _font_size(window_size)
    return dict(title=title, vertical=True, position_x=0.84, position_y=0.1, width=0.05,
                height=0.72, color="black", fmt="%.3g", n_labels=5,
                title_font_size=size, label_font_size=size)


def _title(plotter, text: str, window_size) -> None:
    """The title line at the top (replacing an earlier one)."""
    plotter.add_text(text, position="upper_edge", font_size=round(0.8 * _font_size(window_size)),
                     color="black", name="title", render=False)


def _add_wheel(plotter, grid, scalars: str, clim, cmap: str, window_size) -> None:
    """The wheel coloured by ``scalars`` (flat colours: lighting would change them)."""
    plotter.add_mesh(grid, scalars=scalars, clim=clim, cmap=cmap, lighting=False,
                     scalar_bar_args=_scalar_bar(scalars, window_size), name="wheel",
                     render=False)
    plotter.scalar_bars[scalars].SetVerticalTitleSeparation(_font_size(window_size))


def _clim(values: np.ndarray) -> tuple[float, float]:
    """Colour range [0, max] of a non-negative quantity (round-off below 0 is clipped)."""
    top = float(np.max(values))
    return 0.0, top if top > 0.0 else 1.0


def _pressure_diagram(pv, grid, level: float):
    """The bedding pressure drawn under the line y = level, or None without contact.

    A stem from (x, level) down to (x, level - c p_n) at every node in contact, and the outline
    through their tips (nodes sorted by x); c makes the peak _DIAGRAM_DEPTH of the wheel's
    height. The stems carry p_n, so they share the wheel's colour scale.
    """
    p = np.asarray(grid[PRESSURE_TITLE])
    peak = float(p.max())
    if peak <= 0.0:
        return None
    contact = np.flatnonzero(p > 1e-9 * peak)
    contact = contact[np.argsort(grid.points[contact, 0])]
    depth = _DIAGRAM_DEPTH * (grid.bounds[3] - grid.bounds[2]) / peak
    x, k = grid.points[contact, 0], len(contact)
    top = np.column_stack([x, np.full(k, level), np.zeros(k)])
    tips = np.column_stack([x, level - depth * p[contact], np.zeros(k)])
    stems = np.column_stack([np.full(k, 2), np.arange(k), k + np.arange(k)]).ravel()
    outline = np.concatenate([[k], k + np.arange(k)])
    diagram = pv.PolyData(np.vstack([top, tips]), lines=np.concatenate([stems, outline]))
    diagram.point_data[PRESSURE_TITLE] = np.concatenate([p[contact], p[contact]])
    return diagram


def _picture(pv, grid, scalars: str, cmap: str, title: str, level: float, window_size,
             path: pathlib.Path) -> None:
    """One PNG of ``grid`` coloured by ``scalars``, with the pressure diagram for p_n."""
    plotter = _plotter(pv, window_size)
    try:
        clim = _clim(grid[scalars])
        extra = _pressure_diagram(pv, grid, level) if scalars == PRESSURE_TITLE else None
        bounds = _content_bounds([grid] + ([extra] if extra is not None else []), level)
        _add_wheel(plotter, grid, scalars, clim, cmap, window_size)
        if extra is not None:
            plotter.add_mesh(extra, scalars=scalars, clim=clim, cmap=cmap, line_width=2,
                             show_scalar_bar=False, name="diagram", render=False)
        _draw_bedding(pv, plotter, bounds, level)
        _title(plotter, title, window_size)
        _frame(plotter, bounds, window_size)
        plotter.screenshot(str(path))
    finally:
        plotter.close()


def _wheel_grid(pv, fields: Fields, state: State, info: RunInfo):
    """The deformed wheel with the von Mises stress (cells) and the pressure (nodes)."""
    grid = _deformed(pv, fields, state)
    grid.cell_data[VON_MISES_TITLE] = von_mises(fields.points, fields.cells, state.displacement,
                                                info.young_modulus, info.poisson_ratio)
    grid.point_data[PRESSURE_TITLE] = state.pressure
    return grid


def picture_kinds(body: str):
    """(scalars, colour map, title, file stem) of the two pictures of ``body`` at a time."""
    return ((VON_MISES_TITLE, "viridis", "von Mises stress", f"{body}_von_mises"),
            (PRESSURE_TITLE, "plasma", "bedding pressure", f"{body}_pressure"))


def _draw_pictures(folder: str, out_dir: str, times: list[float],
                   window_size: list[int]) -> list[str]:
    """The two PNGs at each of ``times`` (output times); their paths."""
    pv = _pyvista()
    fields, info = read_fields(folder), read_run_info(folder)
    written = []
    for t in times:
        state = fields.at(t)
        grid = _wheel_grid(pv, fields, state, info)
        head = f"t = {state.time:.4f} s, {info.kind} model"
        for scalars, cmap, what, stem in picture_kinds("wheel"):
            path = pathlib.Path(out_dir) / f"{stem}_t{state.time:.4f}.png"
            _picture(pv, grid, scalars, cmap, f"{head}: {what}", info.level, window_size, path)
            written.append(str(path))
    return written


def _draw_animation(folder: str, out_dir: str, times: list[float], window_size: list[int],
                    fps: int) -> str:
    """drive.gif of the frames at ``times`` (output times), one colour range and framing."""
    pv = _pyvista()
    fields, info = read_fields(folder), read_run_info(folder)
    frames = [(fields.nearest(t), _wheel_grid(pv, fields, fields.at(t), info)) for t in times]
    clim = _clim(np.concatenate([g[VON_MISES_TITLE] for _, g in frames]))
    bounds = _content_bounds([g for _, g in frames], info.level)
    path = pathlib.Path(out_dir) / "drive.gif"
    plotter = _plotter(pv, window_size)
    try:
        plotter.open_gif(str(path), fps=fps)
        _draw_bedding(pv, plotter, bounds, info.level)
        _frame(plotter, bounds, window_size)
        for t, grid in frames:
            _add_wheel(plotter, grid, VON_MISES_TITLE, clim, "viridis", window_size)
            _title(plotter, f"t = {t:.4f} s, {info.kind} model: von Mises stress", window_size)
            plotter.write_frame()
    finally:
        plotter.close()
    return str(path)


def _draw(function, **kwargs):
    """``function(**kwargs)`` (JSON in, JSON out; a module-level function of this package, also
    of ``pictures_3d``), in a fresh Python process if need be.

    The PyPI VTK wheels are built with the pre-C++11 std::string ABI, Debian's dolfinx with the
    new one, and importing dolfinx leaves Python's dlopen flags at RTLD_GLOBAL: VTK's
    std::regex code (used for the scalar-bar labels) then binds to dolfinx's copies of the same
    template functions and aborts with std::bad_alloc. A process that has imported dolfinx
    therefore draws in a child process that has not.
    """
    if "dolfinx" not in sys.modules:
        return function(**kwargs)
    env = dict(os.environ)
    root = str(pathlib.Path(__file__).resolve().parents[2])      # the folder of the package
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
    code = ("import importlib, json, sys; module = importlib.import_module(sys.argv[1]); "
            "print(json.dumps(getattr(module, sys.argv[2])(**json.loads(sys.argv[3]))))")
    child = subprocess.run([sys.executable, "-c", code, function.__module__, function.__name__,
                            json.dumps(kwargs)],
                           capture_output=True, text=True, env=env)
    if child.returncode != 0:
        raise RuntimeError(f"drawing in a child process failed ({child.returncode}):\n"
                           + child.stderr[-3000:])
    return json.loads(child.stdout.strip().splitlines()[-1])


def render_wheel(folder: str | os.PathLike, out_dir: str | os.PathLike,
                 times: list[float] | None = None,
                 window_size: tuple[int, int] = (1000, 800)) -> list[pathlib.Path]:
    """PNGs of the deformed wheel at ``times`` (snapped to output times; default
    ``default_times``): ``wheel_von_mises_t<t>.png`` and ``wheel_pressure_t<t>.png`` each."""
    return render_at_times(_draw_pictures, folder, out_dir, times, window_size)


def render_at_times(draw, folder: str | os.PathLike, out_dir: str | os.PathLike,
                    times: list[float] | None, window_size: tuple[int, int],
                    dim: int | None = None) -> list[pathlib.Path]:
    """``draw``'s PNGs (a module-level drawing function: folder, out_dir, times, window_size ->
    paths, run by ``_draw``) at ``times`` snapped to output times (default
    ``default_times``); with ``dim``, NothingToDraw for fields of another dimension."""
    _pyvista()
    fields = read_fields(folder)
    if dim is not None and fields.dim != dim:
        raise NothingToDraw(f"{fields.path}: not a {dim}D run's fields")
    chosen = default_times(folder, fields) if times is None else sorted(
        {fields.nearest(t) for t in times})
    pathlib.Path(out_dir).mkdir(parents=True, exist_ok=True)
    written = _draw(draw, folder=str(folder), out_dir=str(out_dir), times=chosen,
                    window_size=list(window_size))
    return [pathlib.Path(p) for p in written]


def _frame_times(times: np.ndarray, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` of ``times``, evenly spread, the first and last included."""
    if len(times) <= max_frames:
        return times
    return times[np.unique(np.round(np.linspace(0, len(times) - 1, max_frames)).astype(int))]


def animate_drive(folder: str | os.PathLike, out_dir: str | os.PathLike,
                  max_frames: int = 120, window_size: tuple[int, int] = (640, 480),
                  fps: int = 10) -> pathlib.Path:
    """``drive.gif``: the wheel through the drive phase, coloured by the von Mises stress.

    Every output time of the drive phase, evenly thinned to at most ``max_frames``; the colour
    range and the framing (all of the wheel's path) are the same in every frame.
    """
    _pyvista()
    fields = read_fields(folder)
    times = _frame_times(phase_times(folder, fields)[1], max(1, max_frames))
    if not len(times):
        raise NothingToDraw(f"{fields.path}: no field output in the drive phase")
    pathlib.Path(out_dir).mkdir(parents=True, exist_ok=True)
    return pathlib.Path(_draw(_draw_animation, folder=str(folder), out_dir=str(out_dir),
                              times=[float(t) for t in times], window_size=list(window_size),
                              fps=fps))
