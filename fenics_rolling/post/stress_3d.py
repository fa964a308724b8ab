"""The von Mises stress of a 3D run's tetrahedra at their centroids, with numpy alone.

What is computed. The cells are the fields' (``post.fields``): Tetrahedron_10 (four vertices,
then the midpoints of the edges (0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3), the VTK and
XDMF order) or Tetrahedron (P1). At the centroid (r, s, t) = (1/4, 1/4, 1/4) of the reference
tetrahedron the isoparametric shape functions N_a give the Jacobian J = sum_a X_a (x) dN_a/dr
and the displacement gradient Grad u = (sum_a u_a (x) dN_a/dr) J^-1, so a curved P2 cell is
treated exactly. Then F = I + Grad u and the model's own St. Venant–Kirchhoff Cauchy stress
sigma = F S F^T / det F (``physics.materials.cauchy_stress``, with the Lamé constants of
``physics.materials.lame_constants``); the von Mises stress is

    sigma_vM = sqrt(3/2 s : s), s = sigma - tr(sigma) I / 3 (the deviator),

which is sqrt(((s_xx - s_yy)^2 + (s_yy - s_zz)^2 + (s_zz - s_xx)^2) / 2
+ 3 (s_xy^2 + s_yz^2 + s_zx^2)). The viscous (Kelvin–Voigt) stress is not included: the
pictures show the elastic stress, as in 2D.
"""

from __future__ import annotations

import numpy as np

from fenics_rolling.physics.materials import cauchy_stress, lame_constants

#: The edges of a Tetrahedron_10 whose midpoints are its nodes 4..9, in that order.
TET_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
#: Gradients of the barycentric coordinates (1 - r - s - t, r, s, t) with respect to (r, s, t).
_BARYCENTRIC_GRADIENTS = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                                   [0.0, 0.0, 1.0]])


def tet_shape_gradients(point, nodes: int = 10) -> np.ndarray:
    """Derivatives (nodes, 3) dN_a / d(r, s, t) of the P2 (10 nodes) or P1 (4 nodes)
    tetrahedron's shape functions at ``point`` = (r, s, t).

    With the barycentric coordinates l: P1 N_i = l_i; P2 N_i = l_i (2 l_i - 1) at the vertices
    and N = 4 l_i l_j at the midpoint of edge (i, j).
    """
    r, s, t = point
    lam = np.array([1.0 - r - s - t, r, s, t])
    grad = _BARYCENTRIC_GRADIENTS
    if nodes == 4:
        return grad.copy()
    if nodes != 10:
        raise ValueError(f"a tetrahedron has 4 or 10 nodes, not {nodes}")
    vertices = [(4.0 * lam[i] - 1.0) * grad[i] for i in range(4)]
    midpoints = [4.0 * (lam[i] * grad[j] + lam[j] * grad[i]) for i, j in TET_EDGES]
    return np.array(vertices + midpoints)


def deformation_gradient(points: np.ndarray, cells: np.ndarray,
                         displacement: np.ndarray) -> np.ndarray:
    """F = I + Grad u (m, 3, 3) at the centroid of every tetrahedron (P1 or isoparametric P2)."""
    dN = tet_shape_gradients((0.25, 0.25, 0.25), cells.shape[1])
    X = np.asarray(points, dtype=float)[cells]                     # (m, nodes, 3)
    U = np.asarray(displacement, dtype=float)[cells]
    J = np.einsum("cai,aj->cij", X, dN)                            # dX_i / dr_j
    dU = np.einsum("cai,aj->cij", U, dN)                           # du_i / dr_j
    return np.eye(3) + dU @ np.linalg.inv(J)


def von_mises_of(sigma: np.ndarray) -> np.ndarray:
    """sqrt(3/2 s : s) of stresses sigma (..., 3, 3), s the deviator (Pa)."""
    dev = sigma - np.trace(sigma, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) / 3.0
    return np.sqrt(1.5 * np.einsum("...ij,...ij->...", dev, dev))


def von_mises(points: np.ndarray, cells: np.ndarray, displacement: np.ndarray,
              young_modulus: float, poisson_ratio: float) -> np.ndarray:
    """Von Mises stress (m,) (Pa) of the St. Venant–Kirchhoff Cauchy stress at every
    tetrahedron's centroid."""
    lmbda, mu = lame_constants(young_modulus, poisson_ratio)
    F = deformation_gradient(points, cells, displacement)
    return von_mises_of(cauchy_stress(F, lmbda, mu))
