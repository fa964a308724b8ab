"""The frames of the linearised models of Eq. (8): global, or turned with the rigid motion.

``GlobalFrame`` (the ``"linear"`` kind) reads the displacement as it is: F ~ I in the global
frame, so a rigid rotation by alpha strains the body by (cos alpha - 1) I.

``CorotationalFrame`` (``"linear-corotational"``, and the condensed solver's tangent) is the
paper's split chi = eta + u of Eq. (6): with the rigid motion eta(X) = R (X - X_c) + z fitted to
the current positions x (z the mass centre, R the least-squares rotation of ``rigid_body``), the
elastic displacement in the frame of eta is
    u~ = R^T (x - z) - (X - X_c),
and its rate u~' = R^T (v - z' - Omega x (x - z)), Omega the rate of R.

In 2D, R = D(alpha) with alpha the least-squares angle, and Omega = alpha' e_z. In 3D, R is the
full best-fit rotation: the polar factor of H = int rho (x - z) (X - X_c)^T = H0 + [h_ij . d]
(H = R S, S symmetric), so that a tilted axle (camber, yaw) is turned as well as the rotation
about it. Its rate follows from the derivative of the polar factor: R^T dR = [w]x with
S [w]x + [w]x S = R^T dH - dH^T R, i.e. (tr(S) I - S) w = axial(R^T dH - dH^T R), and the
rate in the global frame is Omega = R w.

A frame works on the owned rows (n, gdim) of dof arrays; ``state`` returns (u~, u~', frame)
with ``frame`` what the force needs to be turned back (None for the global frame), its first
entry the rotation; ``remove_moment`` applies the projection P^T of ``models.linear``.
"""

from __future__ import annotations

import math

import numpy as np
from petsc4py import PETSc


def rotation(alpha: float, gdim: int = 2) -> np.ndarray:
    """D(alpha), counter-clockwise about z (in 3D the axle: z is left as it is)."""
    c, s = math.cos(alpha), math.sin(alpha)
    D = np.eye(gdim)
    D[:2, :2] = [[c, -s], [s, c]]
    return D


def perp(x: np.ndarray) -> np.ndarray:
    """e_z x x for rows x of an (n, 2) or (n, 3) array."""
    out = np.zeros_like(x)
    out[:, 0], out[:, 1] = -x[:, 1], x[:, 0]
    return out


class GlobalFrame:
    """F ~ I in the global frame: (u~, u~') = (u, v)."""

    corotational = False

    def __init__(self, problem):
        self.gdim = problem.gdim

    def state(self, d: np.ndarray, v: np.ndarray):
        return d, v, None

    def rotation_at(self, d: np.ndarray) -> np.ndarray:
        """D of the displacement rows d: the identity."""
        return np.eye(self.gdim)


class CorotationalFrame:
    """The frame of the rigid motion eta of Eq. (6) (module docstring)."""

    corotational = True

    def __init__(self, problem):
        body = problem.body
        self.gdim = problem.gdim
        self._vectors, self._mass, self._inertia0 = body.vectors, body.mass, body.inertia0
        self.mass_centre = np.array(body.mass_centre)
        n = problem.V.dofmap.index_map.size_local
        self.X = problem.V.tabulate_dof_coordinates()[:n, :self.gdim]   # owned, reference
        self.r0 = self.X - self.mass_centre
        self._vec = body.M_body.createVecRight()
        self._arm = body.M_body.createVecRight()
        self._grad = body.M_body.createVecRight()
        if self.gdim == 3:
            # the owned rows of the nine vectors h_ij (H_ij = H0_ij + h_ij . d), as columns
            self._H0 = np.array(body.H0)
            self._h = np.column_stack([body.vectors[f"H{i}{j}"].array_r
                                       for i in range(3) for j in range(3)])
            self._comm = self._vec.getComm().tompi4py()

    def _mean(self, vec: PETSc.Vec) -> np.ndarray:
        """Mass-weighted mean of a field (gdim components)."""
        return np.array([self._vectors[a].dot(vec) for a in "xyz"[:self.gdim]]) / self._mass

    def fit(self, d: np.ndarray):
        """Rigid motion fitted to the owned displacement rows d: (z, alpha, (c, s)), with c and s
        the weighted sums whose atan2 is alpha (``grad_alpha`` takes them). In 3D alpha is the
        rotation about z of every section (``rigid_body``'s); the frame uses ``fit_3d``."""
        vec = self._vec
        vec.array[:] = d.ravel()
        z = self.mass_centre + self._mean(vec)
        c = self._inertia0 + self._vectors["cos"].dot(vec)
        s = self._vectors["sin"].dot(vec)
        return z, math.atan2(s, c), (c, s)

    def grad_alpha(self, cs, out: PETSc.Vec) -> None:
        """grad alpha = (c grad s - s grad c) / (c^2 + s^2) into ``out``."""
        c, s = cs
        norm = c * c + s * s
        out.array[:] = (c * self._vectors["sin"].array_r - s * self._vectors["cos"].array_r) / norm

    # -- 3D: the polar factor ----------------------------------------------------------------
    def _h_dot(self, x: np.ndarray) -> np.ndarray:
        """[h_ij . x] (3 x 3) for owned rows x."""
        return self._comm.allreduce(x.ravel() @ self._h).reshape(3, 3)

    def fit_3d(self, d: np.ndarray):
        """(z, R, S) of the owned displacement rows d (3D): the mass centre, the polar factor R
        of H = H0 + [h_ij . d] and S = R^T H (symmetric)."""
        self._vec.array[:] = d.ravel()
        z = self.mass_centre + self._mean(self._vec)
        H = self._H0 + self._h_dot(d)
        left, _, right = np.linalg.svd(H)
        R = left @ right
        if np.linalg.det(R) < 0.0:
            left[:, -1] *= -1.0
            R = left @ right
        S = R.T @ H
        return z, R, 0.5 * (S + S.T)

    @staticmethod
    def _spin_matrix(S: np.ndarray) -> np.ndarray:
        """tr(S) I - S: maps w to the axial vector of S [w]x + [w]x S."""
        return np.trace(S) * np.eye(3) - S

    def _rate_3d(self, R: np.ndarray, S: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Omega (global frame) of the polar factor along the velocity rows v."""
        B = R.T @ self._h_dot(v)
        A = B - B.T
        axial = np.array([A[2, 1], A[0, 2], A[1, 0]])
        return R @ np.linalg.solve(self._spin_matrix(S), axial)

    # -- the frame ---------------------------------------------------------------------------
    def state(self, d: np.ndarray, v: np.ndarray):
        """(u~, u~', frame): the elastic displacement and rate, and in 2D (D, w, cs): the rotation
        D(alpha), the moment arms w = e_z x (x - z) and the fit (c, s) for grad alpha; in 3D
        (R, y, S): the polar factor, the arms y = x - z and S = R^T H."""
        if self.gdim == 3:
            return self._state_3d(d, v)
        z, alpha, cs = self.fit(d)
        D = rotation(alpha, self.gdim)
        y = self.X + d - z
        w = perp(y)
        self._vec.array[:] = v.ravel()
        zdot = self._mean(self._vec)
        c, s = cs
        sdot, cdot = self._vectors["sin"].dot(self._vec), self._vectors["cos"].dot(self._vec)
        alpha_dot = (c * sdot - s * cdot) / (c * c + s * s)
        u_el = y @ D - self.r0                    # rows: D^T (x - z) - (X - X_c)
        u_rate = (v - zdot - alpha_dot * w) @ D
        return u_el, u_rate, (D, w, cs)

    def _state_3d(self, d: np.ndarray, v: np.ndarray):
        z, R, S = self.fit_3d(d)
        y = self.X + d - z
        self._vec.array[:] = v.ravel()
        zdot = self._mean(self._vec)
        omega = self._rate_3d(R, S, v)
        u_el = y @ R - self.r0                    # rows: R^T (x - z) - (X - X_c)
        u_rate = (v - zdot - np.cross(omega, y)) @ R
        return u_el, u_rate, (R, y, S)

    def remove_moment(self, turned, out: PETSc.Vec) -> None:
        """P^T on the turned force F = R K (...) in ``out``: F - sum_k grad(theta_k) m_k with m
        the moment of F about z and theta the rotation parameters, so that the result is the
        exact gradient and has no moment (about z in 2D, about every axis in 3D).

        In 3D, m . d(theta) = lambda . axial(R^T dH - dH^T R) with lambda = (tr(S) I - S)^-1
        R^T m, which is (R [lambda]x) : dH: the sum of the h_ij with those coefficients."""
        if self.gdim == 2:
            _, w, cs = turned
            self._arm.array[:] = w.ravel()
            moment = self._arm.dot(out)
            self.grad_alpha(cs, self._grad)
            out.axpy(-moment, self._grad)
            return
        R, y, S = turned
        F = out.array_r.reshape(-1, 3)
        moment = self._comm.allreduce(np.sum(np.cross(y, F), axis=0))
        lam = np.linalg.solve(self._spin_matrix(S), R.T @ moment)
        skew = np.array([[0.0, -lam[2], lam[1]], [lam[2], 0.0, -lam[0]],
                         [-lam[1], lam[0], 0.0]])
        out.array[:] -= self._h @ (R @ skew).ravel()

    def rotation_at(self, d: np.ndarray) -> np.ndarray:
        """The frame's rotation of the displacement rows d: D(alpha) in 2D, R in 3D."""
        if self.gdim == 3:
            return self.fit_3d(d)[1]
        return rotation(self.fit(d)[1], self.gdim)
