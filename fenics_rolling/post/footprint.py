"""The contact footprint of a 3D run at one output time, with numpy alone: the tread, p_n on
the support plane, its integral, and the patch's tangential traction and stick/slip state.

What is read and how.

- The tread: the boundary faces of the fields' tetrahedra (``post.fields``; Tetrahedron_10 or
  Tetrahedron) whose nodes all lie on the reference tread cylinder, at the distance
  ``wheel.outer_radius`` from the axle (x, y) = ``(0, level + outer_radius + initial_gap)``
  (to 1e-6 R). A P2 face is a Triangle_6: its vertices, then the midpoints of its edges
  (0, 1), (1, 2), (2, 0) (the VTK order).
- The pressure on the support plane: the stored nodal field p_n = k max(level - y, 0)
  (``contact_pressure``), drawn on the deformed lower tread x = X + u projected onto the plane
  y = level: (x - z̄₁, z), z̄₁ the centre's x from timeseries.csv at that time.
- Its integral (``normal_force``), the force the bedding carries, is the model's own
  integrand evaluated from the displacement (not the nodal field): over each tread face, at
  the points of a collapsed Gauss rule (8 x 8, far finer than the run's degree-6 rule),
  k max(level - y, 0) |(x_r x x_s)_y| dr ds, the deformed face's area projected onto the
  support (Nanson's |(J F^-T N)_y| dS, ``physics.contact.support_measure``); with
  ``bedding.counted_per = "reference"`` the reference face's area |X_r x X_s| dr ds instead.
- The tangential traction p_t = (p_tx, p_tz) and the stick/slip state of the tread nodes in
  contact: ``patch.csv``'s rows at the output time (the model's own values: Eq. (9), or the
  exact laws' return mapping; a node sticks where ``FrictionLaw.sticking`` says so: for the
  regularised laws its slip speed |(v_x, v_z)| is below ``physics.contact.stick_velocity(nu)``
  = nu tan(0.45 pi), where the friction is below 90 % of kappa p_n, the threshold of the time
  series' stick fraction). The patch rows are at the step's force level (n + 1 - alpha_f), the
  fields at the stored state: at rest the two are one, in the drive they differ by a fraction
  of a step's motion.
"""

from __future__ import annotations

import math
import os
import pathlib
from dataclasses import dataclass

import numpy as np

from fenics_rolling import run_folder
from fenics_rolling.post.fields import Fields, State
from fenics_rolling.post.stress_3d import TET_EDGES

#: The faces of a tetrahedron (its vertices), each opposite one vertex.
_TET_FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
#: Relative distance from the tread cylinder within which a node counts as on it.
_ON_TREAD = 1e-6
#: Gauss-Legendre points per direction of the collapsed rule on the reference triangle.
_RULE_POINTS = 8


def tread_faces(points: np.ndarray, cells: np.ndarray, axle: tuple[float, float],
                radius: float) -> np.ndarray:
    """The tread's faces (f, 6) Triangle_6 (or (f, 3) of P1 tetrahedra) as node numbers: the
    boundary faces with every node at ``radius`` from the axle (x, y) = ``axle``."""
    p2 = cells.shape[1] == 10
    edge_node = {frozenset(e): 4 + k for k, e in enumerate(TET_EDGES)}
    local = [list(f) + ([edge_node[frozenset((f[i], f[j]))] for i, j in ((0, 1), (1, 2), (2, 0))]
                        if p2 else []) for f in _TET_FACES]
    faces = cells[:, local].reshape(-1, len(local[0]))           # (4 m, 6)
    key = np.sort(faces[:, :3], axis=1)
    _, first, count = np.unique(key, axis=0, return_index=True, return_counts=True)
    boundary = faces[first[count == 1]]
    r = np.hypot(points[:, 0] - axle[0], points[:, 1] - axle[1])
    on = np.abs(r - radius) <= _ON_TREAD * radius
    return boundary[np.all(on[boundary], axis=1)]


def triangle_shape(r: np.ndarray, s: np.ndarray, nodes: int):
    """Values (q, nodes) and derivatives (q, nodes, 2) of the Triangle_6 (VTK order) or
    Triangle shape functions at the points (r, s)."""
    lam = np.stack([1.0 - r - s, r, s], axis=-1)                 # (q, 3)
    grad = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    if nodes == 3:
        return lam, np.broadcast_to(grad, (len(r), 3, 2))
    edges = ((0, 1), (1, 2), (2, 0))
    N = [lam[:, i] * (2.0 * lam[:, i] - 1.0) for i in range(3)]
    N += [4.0 * lam[:, i] * lam[:, j] for i, j in edges]
    dN = [(4.0 * lam[:, i] - 1.0)[:, None] * grad[i] for i in range(3)]
    dN += [4.0 * (lam[:, i, None] * grad[j] + lam[:, j, None] * grad[i]) for i, j in edges]
    return np.stack(N, axis=-1), np.stack(dN, axis=1)


def triangle_rule(n: int = _RULE_POINTS):
    """Points (r, s) and weights of the collapsed (Duffy) Gauss rule with n x n points on the
    reference triangle (weights sum to 1/2; exact for polynomials of degree 2 n - 2)."""
    x, w = np.polynomial.legendre.leggauss(n)
    a, wa = 0.5 * (x + 1.0), 0.5 * w
    A, B = np.meshgrid(a, a, indexing="ij")
    W = np.outer(wa, wa) * (1.0 - A)
    return A.ravel(), (B * (1.0 - A)).ravel(), W.ravel()


def normal_force(points: np.ndarray, displacement: np.ndarray, faces: np.ndarray, level: float,
                 modulus: float, counted_per: str = "support", rule=None) -> float:
    """The bedding's normal force (N) on the tread ``faces``: the integral of
    k max(level - y, 0) over the support area each face covers (see the module docstring);
    ``rule``: points (r, s) and weights on the reference triangle (default ``triangle_rule``)."""
    r, s, w = triangle_rule() if rule is None else rule
    N, dN = triangle_shape(r, s, faces.shape[1])
    x = (np.asarray(points) + np.asarray(displacement))[faces]    # (f, nodes, 3)
    y = np.einsum("qa,fa->fq", N, x[..., 1])
    pressure = modulus * np.maximum(level - y, 0.0)
    shape = x if counted_per == "support" else np.asarray(points)[faces]
    tangents = np.einsum("qaj,fai->fqij", dN, shape)              # (f, q, 3, 2)
    normal = np.cross(tangents[..., 0], tangents[..., 1])         # (f, q, 3)
    area = np.abs(normal[..., 1]) if counted_per == "support" else np.linalg.norm(normal, axis=-1)
    return float(np.sum(pressure * area * w))


@dataclass(frozen=True)
class Patch:
    """The patch rows of one step: the nodes' (x - z̄₁, z) (m), traction (p_tx, p_tz) (Pa),
    pressure (Pa) and stick (bool); empty when the run has none at that time."""

    position: np.ndarray
    traction: np.ndarray
    pressure: np.ndarray
    stick: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.stick) == 0


@dataclass(frozen=True)
class Footprint:
    """What the footprint picture of one output time draws (see the module docstring): the
    lower tread's faces on the support plane, ``plane`` (n, 2) = (x - z̄₁, z) (m) per field node
    and its nodal p_n (Pa); the patch rows; the integral of p_n (N) and the time series' F_N (N)
    at that time; the centre's x z̄₁ (m)."""

    time: float
    faces: np.ndarray
    plane: np.ndarray
    pressure: np.ndarray
    patch: Patch
    integral: float
    normal_force: float
    centre_x: float


@dataclass(frozen=True)
class Support:
    """What the footprint needs from run.json: bedding level (m) and modulus k (Pa/m), what p_n
    is counted per, the axle's reference (x, y) (m) and the tread radius R (m)."""

    level: float
    modulus: float
    counted_per: str
    axle: tuple[float, float]
    radius: float


def read_support(folder: str | os.PathLike) -> Support:
    """The bedding and the tread of the run in ``folder`` (from run.json)."""
    scene = run_folder.read_json(pathlib.Path(folder) / run_folder.SUMMARY,
                                 missing_ok=False)["scene"]
    bedding, wheel = scene["bedding"], scene["wheel"]
    level, radius = float(bedding["level"]), float(wheel["outer_radius"])
    return Support(level, float(bedding["modulus"]), str(bedding.get("counted_per", "support")),
                   (0.0, level + radius + float(wheel.get("initial_gap", 0.0))), radius)


def _nearest_row(times: np.ndarray, t: float) -> int | None:
    """Index of the time in ``times`` equal to ``t`` (to 1e-9 s), else None."""
    if not len(times):
        return None
    i = int(np.argmin(np.abs(times - t)))
    return i if abs(times[i] - t) <= 1e-9 * max(1.0, abs(t)) else None


def patch_at(patch: dict, t: float) -> Patch:
    """The rows of patch.csv (columns as arrays) at time t (empty if none, or 2D columns)."""
    times = np.unique(patch["t"]) if patch and "traction_z" in patch else np.zeros(0)
    i = _nearest_row(times, t)
    keep = (patch["t"] == times[i]) if i is not None else np.zeros(0, bool)
    if not np.any(keep):
        return Patch(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool))
    return Patch(np.column_stack([patch["x_rel"][keep], patch["z"][keep]]),
                 np.column_stack([patch["traction"][keep], patch["traction_z"][keep]]),
                 patch["pressure"][keep], patch["stick"][keep] > 0.5)


def footprint(fields: Fields, state: State, support: Support, series: dict,
              patch: dict) -> Footprint:
    """The footprint of ``state`` (a 3D run's fields at one output time); ``series`` and
    ``patch``: timeseries.csv's and patch.csv's columns (``run_folder.read_csv``)."""
    if fields.dim != 3:
        raise ValueError(f"{fields.path}: a footprint needs a 3D run's fields")
    faces = tread_faces(fields.points, fields.cells, support.axle, support.radius)
    x = fields.points + state.displacement
    row = _nearest_row(series.get("t", np.zeros(0)), state.time)
    centre_x = float(series["z1"][row]) if row is not None else float(np.mean(x[:, 0]))
    force = float(series["normal_force"][row]) if row is not None else math.nan
    lower = faces[np.mean(x[faces, 1], axis=1) < support.axle[1]]
    plane = np.column_stack([x[:, 0] - centre_x, x[:, 2]])
    return Footprint(state.time, lower, plane, state.pressure, patch_at(patch, state.time),
                     normal_force(fields.points, state.displacement, faces, support.level,
                                  support.modulus, support.counted_per), force, centre_x)
