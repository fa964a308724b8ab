"""The field output of a run folder, read with numpy and h5py: the wheel's nodes and cells,
the fields at each output time, the phase of each time, and the von Mises stress per cell
(of a 2D run's triangles; a 3D run's tetrahedra are ``post.stress_3d``'s).

What is read. ``fields.xdmf``, the index of the field parts (``fenics_rolling.field_parts``),
names for every output time t the HDF5 datasets of the node values of the displacement u, the
velocity and the contact pressure, and the part's mesh: the reference node coordinates X of the
quadratic mesh (Triangle_6: three vertices, then the midpoints of the edges (0, 1), (1, 2),
(2, 0), the VTK order; in 3D Tetrahedron_10 or Tetrahedron, their nodes in three coordinates).
A run that stopped early (diverged, interrupted, killed) has fewer
times: whatever the index lists is used.
``run.json`` gives the material, the bedding level and the model kind; ``timeseries.csv`` the
phase ("settle" or "drive") of every step (both read through ``fenics_rolling.run_folder``).

The stress. At the centroid (r, s) = (1/3, 1/3) of the reference triangle the isoparametric P2
shape functions N_a give the Jacobian J = sum_a X_a (x) dN_a/d(r, s) and the displacement
gradient Grad u = (sum_a u_a (x) dN_a/d(r, s)) J^-1, so a curved cell is treated exactly. Then
F = I + Grad u and the plane-strain St. Venant–Kirchhoff Cauchy stress sigma, sigma_zz is the
model's own law (``physics.materials.plane_strain_cauchy_stress``, with the 3D Lamé constants
of ``physics.materials.lame_constants``). The von Mises stress is

    sigma_vM = sqrt(((s_xx - s_yy)^2 + (s_yy - s_zz)^2 + (s_zz - s_xx)^2) / 2 + 3 s_xy^2).
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass

import xml.etree.ElementTree as ET

import h5py
import numpy as np

from fenics_rolling import run_folder
from fenics_rolling.physics.materials import lame_constants, plane_strain_cauchy_stress

#: The fields a run writes at every output time (h5 group names under /Function).
FIELD_NAMES = ("displacement", "velocity", "contact_pressure")
_EDGES = ((0, 1), (1, 2), (2, 0))


class NothingToDraw(RuntimeError):
    """The run folder holds no field output for what was asked (a run stopped early)."""


@dataclass(frozen=True)
class State:
    """The fields at one output time t (s): node displacement u (n, d) (m), velocity (n, d)
    (m/s) and contact pressure p_n (n,) (Pa); d the mesh's dimension, 2 or 3."""

    time: float
    displacement: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray


@dataclass(frozen=True)
class Source:
    """Where the fields of one output time are: the HDF5 file, its datasets by field name, and
    the file whose mesh they are on (each field part holds its own copy)."""

    h5: pathlib.Path
    datasets: dict
    mesh: pathlib.Path


@dataclass(frozen=True)
class Fields:
    """The field output of a run: reference nodes X (n, d) (m), cells (m, 6) Triangle_6 (d = 2)
    or (m, 10) Tetrahedron_10 (d = 3) (of the first part's mesh), the output times (s, sorted)
    and where each is (``Source``)."""

    path: pathlib.Path
    points: np.ndarray
    cells: np.ndarray
    times: np.ndarray
    sources: tuple[Source, ...]
    mesh: pathlib.Path | None = None       # the file of points and cells

    @property
    def dim(self) -> int:
        """The mesh's dimension, 2 or 3 (the points' coordinates)."""
        return self.points.shape[1]

    @property
    def cell_type(self) -> str:
        """The XDMF name of the cells: Triangle_6, Tetrahedron_10 (or Triangle, Tetrahedron)."""
        return {(2, 3): "Triangle", (2, 6): "Triangle_6", (3, 4): "Tetrahedron",
                (3, 10): "Tetrahedron_10"}[(self.dim, self.cells.shape[1])]

    def nearest(self, t: float) -> float:
        """The output time closest to ``t``."""
        return float(self.times[self._index(t)])

    def at(self, t: float) -> State:
        """The fields at the output time closest to ``t``, on the reference nodes (a part
        written on another number of processes orders its nodes otherwise: matched by their
        coordinates)."""
        i = self._index(t)
        source = self.sources[i]
        with h5py.File(source.h5, "r") as h5:
            u, v, p = (np.asarray(h5[source.datasets[name]]) for name in FIELD_NAMES)
        own = self.points
        if source.mesh != self.mesh:
            with h5py.File(source.mesh, "r") as h5:
                own = np.asarray(h5["Mesh/mesh/geometry"], dtype=float)[:, :self.dim]
        if own.shape != self.points.shape or not np.array_equal(own, self.points):
            from scipy.spatial import cKDTree

            where = cKDTree(own).query(self.points)[1]
            u, v, p = u[where], v[where], p.reshape(len(own), -1)[where]
        d = self.dim
        return State(float(self.times[i]), u[:, :d], v[:, :d], p.reshape(-1))

    def _index(self, t: float) -> int:
        if not len(self.times):
            raise NothingToDraw(f"{self.path}: no field output times")
        return int(np.argmin(np.abs(self.times - t)))


def _heavy(folder: pathlib.Path, item) -> tuple[pathlib.Path, str]:
    """(HDF5 file, dataset) of an XDMF DataItem's text ``file.h5:/path``."""
    name, _, dataset = item.text.strip().partition(":")
    return folder / name, dataset


def read_fields(folder: str | os.PathLike) -> Fields:
    """The mesh and output times of ``folder/fields.xdmf`` (the index of the field parts, or the
    one file of a run folder of an older version): the times at which all fields exist."""
    folder = pathlib.Path(folder)
    path = folder / "fields.xdmf"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no field output (was output.fields false?)")
    domain = ET.parse(path).getroot().find("Domain")
    mesh = next(g for g in domain if g.get("GridType") == "Uniform")
    dim = 3 if mesh.find("Topology").get("TopologyType", "").startswith("Tetrahedron") else 2
    mesh_h5, geometry = _heavy(folder, mesh.find("Geometry/DataItem"))
    entries: dict[float, dict] = {}
    for collection in domain:
        name = collection.get("Name")
        if collection.get("CollectionType") != "Temporal" or name not in FIELD_NAMES:
            continue
        for grid in collection.findall("Grid"):
            h5, dataset = _heavy(folder, grid.find("Attribute/DataItem"))
            own = grid.find("Geometry/DataItem")
            entry = entries.setdefault(float(grid.find("Time").get("Value")), {
                "h5": h5, "mesh": mesh_h5 if own is None else _heavy(folder, own)[0],
                "datasets": {}})
            entry["datasets"][name] = dataset
    present = {}                       # the datasets each HDF5 file holds (a part may lack some)
    for h5name in {e["h5"] for e in entries.values()}:
        try:
            with h5py.File(h5name, "r") as h5:
                present[h5name] = {f"/Function/{n}/{k}" for n in FIELD_NAMES
                                   if f"Function/{n}" in h5 for k in h5[f"Function/{n}"]}
        except OSError:
            present[h5name] = set()
    times = sorted(t for t, e in entries.items() if len(e["datasets"]) == len(FIELD_NAMES)
                   and set(e["datasets"].values()) <= present[e["h5"]])
    with h5py.File(mesh_h5, "r") as h5:
        points = np.asarray(h5[geometry], dtype=float)[:, :dim]
        cells = np.asarray(h5[_heavy(folder, mesh.find("Topology/DataItem"))[1]],
                           dtype=np.int64)
    sources = tuple(Source(entries[t]["h5"], entries[t]["datasets"], entries[t]["mesh"])
                    for t in times)
    return Fields(path, points, cells, np.array(times, dtype=float), sources, mesh_h5)


@dataclass(frozen=True)
class RunInfo:
    """What the pictures need from ``run.json``: E (Pa), nu (-), bedding level (m), kind."""

    young_modulus: float
    poisson_ratio: float
    level: float
    kind: str


def read_run_info(folder: str | os.PathLike) -> RunInfo:
    """Material, bedding level and model kind of the run in ``folder`` (from run.json)."""
    scene = run_folder.read_json(pathlib.Path(folder) / run_folder.SUMMARY,
                                 missing_ok=False)["scene"]
    material = scene["material"]
    return RunInfo(float(material["young_modulus"]), float(material["poisson_ratio"]),
                   float(scene["bedding"]["level"]), str(scene["model"]["kind"]))


def _settle_end(folder: pathlib.Path) -> float | None:
    """Time of the last settle step, from timeseries.csv (the settle phase may have been
    extended past time.settle_time); None when unknown."""
    series = run_folder.read_csv(folder / run_folder.TIMESERIES)
    if "t" not in series or "phase" not in series:
        return None
    settle = series["t"][series["phase"] == "settle"]
    return float(np.max(settle)) if len(settle) else None


def phase_times(folder: str | os.PathLike, fields: Fields) -> tuple[np.ndarray, np.ndarray]:
    """The output times of the settle phase and of the drive phase (all of them drive when
    timeseries.csv tells no phase)."""
    end = _settle_end(pathlib.Path(folder))
    if end is None:
        return fields.times[:0], fields.times
    drive = fields.times > end + 1e-9 * max(1.0, abs(end))
    return fields.times[~drive], fields.times[drive]


def default_times(folder: str | os.PathLike, fields: Fields) -> list[float]:
    """The last output time of the settle phase, the middle and the last of the drive phase
    (those that exist)."""
    settle, drive = phase_times(folder, fields)
    picks = ([settle[-1]] if len(settle) else []) + (
        [drive[len(drive) // 2], drive[-1]] if len(drive) else [])
    if not picks:
        raise NothingToDraw(f"{fields.path}: no field output times")
    return sorted({float(t) for t in picks})


# -- stress -----------------------------------------------------------------------------------
def p2_shape_gradients(r: float, s: float) -> np.ndarray:
    """Derivatives (6, 2) d N_a / d(r, s) of the Triangle_6 shape functions at (r, s).

    With the barycentric coordinates l = (1 - r - s, r, s): N_i = l_i (2 l_i - 1) at the
    vertices and N = 4 l_i l_j at the midpoint of edge (i, j).
    """
    lam = np.array([1.0 - r - s, r, s])
    grad = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    vertices = [(4.0 * lam[i] - 1.0) * grad[i] for i in range(3)]
    midpoints = [4.0 * (lam[i] * grad[j] + lam[j] * grad[i]) for i, j in _EDGES]
    return np.array(vertices + midpoints)


_CENTROID_GRADIENTS = p2_shape_gradients(1.0 / 3.0, 1.0 / 3.0)


def deformation_gradient(points: np.ndarray, cells: np.ndarray,
                         displacement: np.ndarray) -> np.ndarray:
    """In-plane F = I + Grad u (m, 2, 2) at the centroid of every isoparametric P2 cell."""
    X = np.asarray(points, dtype=float)[:, :2][cells]             # (m, 6, 2)
    U = np.asarray(displacement, dtype=float)[:, :2][cells]
    J = np.einsum("cai,aj->cij", X, _CENTROID_GRADIENTS)           # dX_i / dr_j
    dU = np.einsum("cai,aj->cij", U, _CENTROID_GRADIENTS)          # du_i / dr_j
    return np.eye(2) + dU @ np.linalg.inv(J)


def von_mises(points: np.ndarray, cells: np.ndarray, displacement: np.ndarray,
              young_modulus: float, poisson_ratio: float) -> np.ndarray:
    """Von Mises stress (m,) (Pa) of the plane-strain Cauchy stress at every cell centroid."""
    lmbda, mu = lame_constants(young_modulus, poisson_ratio)
    F = deformation_gradient(points, cells, displacement)
    sigma, szz = plane_strain_cauchy_stress(F, lmbda, mu)
    sxx, syy, sxy = sigma[:, 0, 0], sigma[:, 1, 1], sigma[:, 0, 1]
    return np.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                   + 3.0 * sxy ** 2)
