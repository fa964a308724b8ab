"""The frames of the linearised models of Eq. (8): global, or turned with the rigid motion.

``GlobalFrame`` (the ``"linear"`` kind) reads the displacement as it is: F ~ I in the global
frame, so a rigid rotation by alpha strains the body by (cos alpha - 1) I.

``CorotationalFrame`` (``"linear-corotational"``, and the condensed solver's tangent) is the
paper's split chi = eta + u of Eq. (6): with the rigid motion eta(X) = D(alpha) (X - X_c) + z
fitted to the current positions x (z the mass centre, alpha the least-squares angle of
``rigid_body``), the elastic displacement in the frame of eta is
    u~ = D(alpha)^T (x - z) - (X - X_c),
and its rate u~' = D^T (v - z' - alpha' e_z x (x - z)). In 3D the frame turns about the axle
(z) only: a tilt of the axle (camber, yaw; small on a rolling wheel) is read as strain, of its
angle squared.

A frame works on the owned rows (n, gdim) of dof arrays; ``state`` returns (u~, u~', frame)
with ``frame`` what the force needs to be turned back (None for the global frame).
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

    def _mean(self, vec: PETSc.Vec) -> np.ndarray:
        """Mass-weighted mean of a field (gdim components)."""
        return np.array([self._vectors[a].dot(vec) for a in "xyz"[:self.gdim]]) / self._mass

    def fit(self, d: np.ndarray):
        """Rigid motion fitted to the owned displacement rows d: (z, alpha, (c, s)), with c and s
        the weighted sums whose atan2 is alpha (``grad_alpha`` takes them)."""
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

    def state(self, d: np.ndarray, v: np.ndarray):
        """(u~, u~', (D, w, cs)): the elastic displacement and rate, the rotation D(alpha), the
        moment arms w = e_z x (x - z) and the fit (c, s) for grad alpha."""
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

    def rotation_at(self, d: np.ndarray) -> np.ndarray:
        """D(alpha) of the displacement rows d."""
        return rotation(self.fit(d)[1], self.gdim)
