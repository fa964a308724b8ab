"""The field output of a run folder, read with numpy and h5py: the wheel's nodes and cells,
the fields at each output time, the phase of each time, and the von Mises stress per cell.

What is read. ``fields.h5`` (dolfinx XDMF heavy data) holds the reference node coordinates X of
the quadratic mesh (Triangle_6: three vertices, then the midpoints of the edges (0, 1), (1, 2),
(2, 0), the VTK order), and at every output time t the node values of the displacement u, the
velocity and the contact pressure. The dataset of time t is named by t with '.' written as '_'.
A run that stopped early (diverged, interrupted) has fewer times: whatever is there is used.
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
    """The fields at one output time t (s): node displacement u (n, 2) (m), velocity (n, 2)
    (m/s) and contact pressure p_n (n,) (Pa)."""

    time: float
    displacement: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray


@dataclass(frozen=True)
class Fields:
    """The field output of a run: reference nodes X (n, 2) (m), Triangle_6 cells (m, 6) and
    the output times (s, sorted) with their h5 dataset names."""

    path: pathlib.Path
    points: np.ndarray
    cells: np.ndarray
    times: np.ndarray
    names: tuple[str, ...]

    def nearest(self, t: float) -> float:
        """The output time closest to ``t``."""
        return float(self.times[self._index(t)])

    def at(self, t: float) -> State:
        """The fields at the output time closest to ``t``."""
        i = self._index(t)
        with h5py.File(self.path, "r") as h5:
            u, v, p = (np.asarray(h5[f"Function/{name}/{self.names[i]}"]) for name in FIELD_NAMES)
        return State(float(self.times[i]), u[:, :2], v[:, :2], p.reshape(-1))

    def _index(self, t: float) -> int:
        if not len(self.times):
            raise NothingToDraw(f"{self.path}: no field output times")
        return int(np.argmin(np.abs(self.times - t)))


def _dataset_time(name: str) -> float:
    """Time of an h5 dataset name: the time with '.' written as '_' (``0_25`` -> 0.25)."""
    return float(name.replace("_", "."))


def read_fields(folder: str | os.PathLike) -> Fields:
    """The mesh and output times of ``folder/fields.h5``: the times at which all fields exist."""
    path = pathlib.Path(folder) / "fields.h5"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no field output (was output.fields false?)")
    with h5py.File(path, "r") as h5:
        points = np.asarray(h5["Mesh/mesh/geometry"], dtype=float)[:, :2]
        cells = np.asarray(h5["Mesh/mesh/topology"], dtype=np.int64)
        groups = [h5.get(f"Function/{name}") for name in FIELD_NAMES]
        names = set.intersection(*(set(g.keys()) if g is not None else set() for g in groups))
    names = sorted(names, key=_dataset_time)
    times = np.array([_dataset_time(n) for n in names], dtype=float)
    return Fields(path, points, cells, times, tuple(names))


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
