"""Off-screen pictures of a 3D run: the deformed tyre and the contact footprint, as PNGs.

What is drawn, at each chosen output time (``post.fields.default_times``, as in 2D):

- ``tyre_von_mises_t<t>.png``: the deformed tyre x = X + u (VTK quadratic tetrahedra, the
  fields as ``post.fields`` reads them), seen from its +z side, a little ahead and below
  the axle so that the flattened tread shows, coloured cell by cell by the von Mises stress
  (Pa) at the cell centroid (``post.stress_3d``: the model's St. Venant–Kirchhoff Cauchy
  stress); the bedding plane y = level as a black outline around the tyre.
- ``tyre_pressure_t<t>.png``: the same view, coloured node by node by the stored bedding
  pressure p_n = k max(level - y, 0) (Pa).
- ``footprint_t<t>.png``: the support plane seen from below (``post.footprint``): x - z̄₁
  along the rolling direction to the right (z̄₁ the centre's x), z across the width upwards
  (seen from below, with x to the right the axle's +z points up: no mirror image). The lower
  tread projected onto the plane, coloured by the nodal p_n; black arrows, the tangential
  traction (p_tx, p_tz) the support exerts on each tread node in contact (patch.csv), the
  longest the largest |p_t|, whose value the title gives; a white dot on each sticking node,
  a green one on each slipping node (the stick criterion of the time series' stick fraction);
  the title also gives the integral of p_n over the plane against the time series' F_N.

The tyre pictures are lit (their colours shaded by the lights, so that the shape shows); the
footprint is flat (its colours exactly the scalar bar's). Each colour range runs from 0 to the
largest value of the picture. Like ``post.pictures`` (whose framing, scalar bar and title this
module shares), it imports pyvista when called and draws in a child process when this one has
imported dolfinx.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from fenics_rolling import run_folder
from fenics_rolling.post import footprint as contact_footprint
from fenics_rolling.post import pictures as flat
from fenics_rolling.post import stress_3d
from fenics_rolling.post.fields import RunInfo, State, read_fields, read_run_info
from fenics_rolling.post.footprint import Footprint

VON_MISES_TITLE = flat.VON_MISES_TITLE
PRESSURE_TITLE = flat.PRESSURE_TITLE
#: The tyre pictures' view direction (from the focal point towards the camera): from the +z
#: side, ahead (+x) and a little below the bedding, so that the flattened tread shows.
_VIEW = np.array([0.4, -0.5, 1.0])
#: How far the bedding outline reaches beyond the tyre, as a fraction of its diameter.
_PLANE_OVERHANG = 0.12
#: The footprint frame's margin around the contact patch, as a fraction of its length.
_PATCH_MARGIN = 0.35
#: The longest traction arrow, as a fraction of the frame's length along x.
_ARROW_LENGTH = 0.08
STICK_COLOUR, SLIP_COLOUR = "white", "lime"
_CELL_TYPES = {"Tetrahedron_10": "QUADRATIC_TETRA", "Tetrahedron": "TETRA"}


def _tyre_grid(pv, fields, state: State, info: RunInfo):
    """The deformed tyre with the von Mises stress (cells) and the pressure (nodes)."""
    cell_type = getattr(pv.CellType, _CELL_TYPES[fields.cell_type])
    grid = pv.UnstructuredGrid({cell_type: fields.cells}, fields.points + state.displacement)
    grid.cell_data[VON_MISES_TITLE] = stress_3d.von_mises(
        fields.points, fields.cells, state.displacement, info.young_modulus, info.poisson_ratio)
    grid.point_data[PRESSURE_TITLE] = state.pressure
    return grid


def _bedding_outline(pv, grid, level: float):
    """The rectangle y = level under the tyre, a little larger than its extent in x and z."""
    x0, x1, _, _, z0, z1 = grid.bounds
    dx, dz = _PLANE_OVERHANG * (x1 - x0), 0.5 * (z1 - z0)
    corners = np.array([[x0 - dx, level, z0 - dz], [x1 + dx, level, z0 - dz],
                        [x1 + dx, level, z1 + dz], [x0 - dx, level, z1 + dz]])
    return pv.PolyData(corners, lines=np.array([5, 0, 1, 2, 3, 0]))


def _tyre_picture(pv, grid, scalars: str, cmap: str, title: str, level: float, window_size,
                  path: pathlib.Path) -> None:
    """One PNG of the tyre coloured by ``scalars`` (see the module docstring)."""
    plotter = flat._plotter(pv, window_size)
    try:
        plotter.add_mesh(grid, scalars=scalars, clim=flat._clim(grid[scalars]), cmap=cmap,
                         scalar_bar_args=flat._scalar_bar(scalars, window_size), name="tyre",
                         render=False)
        plotter.scalar_bars[scalars].SetVerticalTitleSeparation(flat._font_size(window_size))
        plotter.add_mesh(_bedding_outline(pv, grid, level), color="black", line_width=2,
                         name="bedding", render=False)
        flat._title(plotter, title, window_size)
        focus = np.array(grid.center)
        view = _VIEW / np.linalg.norm(_VIEW)
        plotter.camera_position = [tuple(focus + 4.0 * grid.length * view), tuple(focus),
                                   (0.0, 1.0, 0.0)]
        plotter.reset_camera()
        # the scalar bar takes the right fifth of the window: shift the tyre left of it
        plotter.camera.zoom(1.15)
        plotter.screenshot(str(path))
    finally:
        plotter.close()


def _frame_bounds(fp: Footprint, width: float) -> tuple[float, float, float, float]:
    """(x0, x1, z0, z1) (m) of the footprint picture: the patch with a margin, the tread's
    width with a margin (the whole lower tread when nothing is in contact)."""
    used = np.unique(fp.faces)
    contact = used[fp.pressure[used] > 0.0]
    where = fp.plane[contact if len(contact) else used]
    x0, x1 = where[:, 0].min(), where[:, 0].max()
    margin = _PATCH_MARGIN * max(x1 - x0, 0.5 * width)
    z0, z1 = fp.plane[used, 1].min(), fp.plane[used, 1].max()
    return x0 - margin, x1 + margin, z0 - 0.15 * width, z1 + 0.15 * width


#: A Triangle_6 (VTK order) as four straight triangles through its nodes.
_SUBTRIANGLES = ((0, 3, 5), (3, 1, 4), (5, 4, 2), (3, 4, 5))


def _plane_grid(pv, fp: Footprint, bounds):
    """The lower tread's faces on the plane (x - z̄₁, z, 0), with the nodal p_n, cut to
    ``bounds``; a P2 face as four straight triangles through its nodes (how VTK draws it)."""
    points = np.column_stack([fp.plane, np.zeros(len(fp.plane))])
    faces = fp.faces[:, _SUBTRIANGLES].reshape(-1, 3) if fp.faces.shape[1] == 6 else fp.faces
    grid = pv.UnstructuredGrid({pv.CellType.TRIANGLE: faces}, points)
    grid.point_data[PRESSURE_TITLE] = fp.pressure
    x0, x1, z0, z1 = bounds
    return grid.clip_box((x0, x1, z0, z1, -1.0, 1.0), invert=False)


def _footprint_picture(pv, fp: Footprint, title: str, window_size, path: pathlib.Path) -> None:
    """One PNG of the footprint (see the module docstring)."""
    used = np.unique(fp.faces)
    bounds = _frame_bounds(fp, float(np.ptp(fp.plane[used, 1])))
    grid = _plane_grid(pv, fp, bounds)
    plotter = flat._plotter(pv, window_size)
    try:
        flat._add_wheel(plotter, grid, PRESSURE_TITLE, flat._clim(fp.pressure[used]), "plasma",
                        window_size)
        patch, lift = fp.patch, 1e-3 * (bounds[1] - bounds[0])    # in front of the colours
        if not patch.empty:
            at = np.column_stack([patch.position, np.full(len(patch.stick), lift)])
            for mask, colour, name in ((patch.stick, STICK_COLOUR, "stick"),
                                       (~patch.stick, SLIP_COLOUR, "slip")):
                if np.any(mask):
                    plotter.add_points(at[mask], color=colour, point_size=9,
                                       render_points_as_spheres=True, name=name, render=False)
            size = np.hypot(*patch.traction.T)
            if size.max() > 0.0:
                direction = np.column_stack([patch.traction, np.zeros(len(size))])
                scale = _ARROW_LENGTH * (bounds[1] - bounds[0]) / size.max()
                plotter.add_arrows(at + [0.0, 0.0, lift], direction, mag=scale, color="black",
                                   name="traction", render=False)
        flat._title(plotter, title, window_size)
        flat._frame(plotter, bounds, window_size)
        plotter.screenshot(str(path))
    finally:
        plotter.close()


def _footprint_title(head: str, fp: Footprint) -> str:
    """Three lines: what is seen, and the numbers (the integral of p_n, F_N, the largest p_t)."""
    lines = [f"{head}: footprint seen from below",
             "x - centre along rolling (right), z across (up); integral of p_n "
             f"{fp.integral:.4g} N, F_N {fp.normal_force:.4g} N"]
    if fp.patch.empty:
        lines.append("no patch.csv rows at this time: no traction or stick shown")
    else:
        top = float(np.hypot(*fp.patch.traction.T).max())
        lines.append(f"arrows: traction p_t (longest {top:.3g} Pa); dots: {STICK_COLOUR} stick, "
                     f"{SLIP_COLOUR} slip")
    return "\n".join(lines)


def _draw_pictures_3d(folder: str, out_dir: str, times: list[float],
                      window_size: list[int]) -> list[str]:
    """The three PNGs at each of ``times`` (output times); their paths."""
    pv = flat._pyvista()
    fields, info = read_fields(folder), read_run_info(folder)
    support = contact_footprint.read_support(folder)
    series = run_folder.read_csv(pathlib.Path(folder) / run_folder.TIMESERIES)
    patch = run_folder.read_csv(pathlib.Path(folder) / run_folder.PATCH)
    written = []
    for t in times:
        state = fields.at(t)
        grid = _tyre_grid(pv, fields, state, info)
        head = f"t = {state.time:.4f} s, {info.kind} model"
        for scalars, cmap, what, stem in flat.picture_kinds("tyre"):
            path = pathlib.Path(out_dir) / f"{stem}_t{state.time:.4f}.png"
            _tyre_picture(pv, grid, scalars, cmap, f"{head}: {what}", info.level, window_size,
                          path)
            written.append(str(path))
        fp = contact_footprint.footprint(fields, state, support, series, patch)
        path = pathlib.Path(out_dir) / f"footprint_t{state.time:.4f}.png"
        _footprint_picture(pv, fp, _footprint_title(head, fp), window_size, path)
        written.append(str(path))
    return written


def render_tyre(folder: str | os.PathLike, out_dir: str | os.PathLike,
                times: list[float] | None = None,
                window_size: tuple[int, int] = (1000, 800)) -> list[pathlib.Path]:
    """PNGs of a 3D run at ``times`` (snapped to output times; default ``default_times``):
    ``tyre_von_mises_t<t>.png``, ``tyre_pressure_t<t>.png`` and ``footprint_t<t>.png`` each."""
    return flat.render_at_times(_draw_pictures_3d, folder, out_dir, times, window_size, dim=3)
