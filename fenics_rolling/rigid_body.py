"""The rigid-body motion of Eq. (6), recovered by averaging over the body.

The centre z is the mass-weighted mean of x; the rotation is the least-squares fit of x - z to
D(alpha)(X - X_c) (in 2D alpha = atan2(sum of cross, sum of dot products)), the minimiser of
Eq. (6) read as a squared norm; omega_z = L / I_c is the rate of a rigid rotation with the body's
angular momentum L and polar inertia I_c about z. In 3D the rotation about the axle is the 2D
fit of every section, mass-weighted; the axle's tilt (camber, yaw) is the polar factor of the
mass-weighted covariance of x and X; omega_x, omega_y = L_x / I_xx, L_y / I_yy.

Linear functionals of the state are precomputed vectors and quadratic ones precomputed matrices,
so every quantity costs MPI-global dot products, not an assembly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import ufl
from dolfinx import fem

from fenics_rolling import compat
from fenics_rolling.physics import kinematics
from fenics_rolling.scalar_set import ScalarSet


@dataclasses.dataclass
class RigidBody:
    """Rigid-body motion eta(X) = D(alpha) X + z of Eq. (6), from averages over the body.

    ``centre`` and ``velocity`` have gdim components; ``angle_wrapped`` and ``omega_z`` are the
    rotation about the axle (z). In 3D ``omega_x``, ``omega_y`` are the rates about the other
    axes, and ``camber`` (axle tilted up at +z) and ``yaw`` (axle turned towards +x at +z) the
    tilt of the best-fit rotation's axle.
    """

    centre: tuple
    velocity: tuple
    angle_wrapped: float
    omega_z: float
    angular_momentum: float = 0.0
    polar_inertia: float = 0.0
    omega_x: float = 0.0
    omega_y: float = 0.0
    camber: float = 0.0
    yaw: float = 0.0


class RigidBodyIntegrals:
    """The precomputed vectors and matrices of the body's averages (assembled once).

    ``vectors``: "x", "y" ("z"): rho phi_i; "cos", "sin": the rotation fit's dot and cross
    products with X - X_c; "gravity": the weight's work per unit u_y; in 3D "Hij" and "Lx",
    "Ly". ``matrix`` assembles (and counts) a bilinear form.
    """

    def __init__(self, V, measures, params, line_mass, comm, matrix):
        msh = V.mesh
        self.comm, self.gdim = comm, msh.geometry.dim
        dx, ds_hub = measures.dx, measures.ds_hub
        rho = params.density
        X = ufl.SpatialCoordinate(msh)
        phi, trial = ufl.TestFunction(V), ufl.TrialFunction(V)
        one = fem.Constant(msh, np.float64(1.0))
        gdim = self.gdim
        # the mass and its first moments, then the second moments about the centre: two
        # compiled forms (``ScalarSet``)
        first = ScalarSet(msh, {"mass": rho * one * dx,
                                **{i: rho * X[i] * dx for i in range(gdim)}}, comm).evaluate()
        self.mass = first["mass"]
        self.mass_centre = tuple(first[i] / self.mass for i in range(gdim))
        params.mass_centre.value[:] = self.mass_centre
        Xc = X - params.mass_centre
        Xc_xy, phi_xy = ufl.as_vector((Xc[0], Xc[1])), ufl.as_vector((phi[0], phi[1]))
        second = {"inertia0": rho * ufl.inner(Xc_xy, Xc_xy) * dx}
        if gdim == 3:
            second.update({(i, j): rho * Xc[i] * Xc[j] * dx for i in range(3) for j in range(3)})
        second = ScalarSet(msh, second, comm).evaluate()
        self.inertia0 = second["inertia0"]
        linear = {axis: rho * phi[i] * dx for i, axis in enumerate("xyz"[:gdim])}
        linear.update({
            "cos": rho * ufl.inner(Xc_xy, phi_xy) * dx,
            "sin": rho * kinematics.cross_2d(Xc, phi) * dx,
            "gravity": rho * phi[1] * dx + line_mass * phi[1] * ds_hub,
        })
        if gdim == 3:
            # H_ij = int rho x_i (X - X_c)_j: linear in u (H0 + h_ij . u); its polar factor is
            # the best-fit 3D rotation (camber, yaw). L_x, L_y: angular momentum about x, y.
            for i in range(3):
                for j in range(3):
                    linear[f"H{i}{j}"] = rho * phi[i] * Xc[j] * dx
            linear["Lx"] = rho * (Xc[1] * phi[2] - Xc[2] * phi[1]) * dx
            linear["Ly"] = rho * (Xc[2] * phi[0] - Xc[0] * phi[2]) * dx
            self.H0 = np.array([[second[i, j] for j in range(3)] for i in range(3)])
        self.vectors = {k: compat.assemble_vector_new(compat.create_form(f))
                        for k, f in linear.items()}
        mass = rho * ufl.inner(trial, phi) * dx
        self.M_body = matrix(mass)
        self.M_total = matrix(mass + line_mass * ufl.inner(trial, phi) * ds_hub)
        self.C_cross = matrix(rho * kinematics.cross_2d(trial, phi) * dx)
        # the in-plane mass, for the polar inertia about the axle: the body's in 2D
        self.M_plane = self.M_body
        if gdim == 3:
            self.M_plane = matrix(rho * ufl.inner(ufl.as_vector((trial[0], trial[1])), phi_xy)
                                  * dx)
            self.C_cross_x = matrix(rho * (trial[1] * phi[2] - trial[2] * phi[1]) * dx)
            self.C_cross_y = matrix(rho * (trial[2] * phi[0] - trial[0] * phi[2]) * dx)
            # int rho u_i u_j for the inertia tensor: the scalar mass matrix on one component's
            # space (a ninth of a vector one), and each component's dofs in V's array
            component, first = V.sub(0).collapse()
            # V is blocked: every component's collapse numbers the nodes alike, at dof 3 node + i
            self.component_dofs = [np.asarray(first) + i for i in range(3)]
            if not np.array_equal(np.asarray(V.sub(2).collapse()[1]), self.component_dofs[2]):
                raise RuntimeError("rigid_body: the vector space's components are not blocked")
            self._components = [fem.Function(component) for _ in range(3)]
            self.M_scalar = matrix(rho * ufl.TrialFunction(component)
                                   * ufl.TestFunction(component) * dx)
        self._work = self.M_body.createVecRight()
        if gdim == 3:
            self._scalar_works = [self.M_scalar.createVecRight() for _ in range(3)]

    def quadratic(self, A, x: fem.Function, y: fem.Function) -> float:
        """x^T A y."""
        A.mult(compat.petsc_vector(x), self._work)
        return self._work.dot(compat.petsc_vector(y))

    def dot(self, name: str, f: fem.Function) -> float:
        return self.vectors[name].dot(compat.petsc_vector(f))

    def second_moments(self, u: fem.Function, ubar) -> np.ndarray:
        """S_ij = int rho r_i r_j with r = x - z (3D): H0 + h_ij.u + h_ji.u + int rho u_i u_j
        - m ubar_i ubar_j."""
        for f, dofs in zip(self._components, self.component_dofs):
            f.x.array[:] = u.x.array[dofs]
        Hu = np.array([[self.dot(f"H{i}{j}", u) for j in range(3)] for i in range(3)])
        for f, work in zip(self._components, self._scalar_works):
            self.M_scalar.mult(compat.petsc_vector(f), work)        # 3 products, not 9
        uu = np.array([[work.dot(compat.petsc_vector(f)) for f in self._components]
                       for work in self._scalar_works])
        return self.H0 + Hu + Hu.T + uu - self.mass * np.outer(ubar, ubar)

    def kinetic_energy(self, v: fem.Function) -> float:
        """1/2 int rho |v|^2 dX, axle mass included (J/m)."""
        return 0.5 * self.quadratic(self.M_total, v, v)

    def motion(self, u: fem.Function, v: fem.Function) -> RigidBody:
        """The rigid-body motion of Eq. (6) of the state (u, v)."""
        mass = self.mass
        axes = "xyz"[:self.gdim]
        ubar = tuple(self.dot(a, u) / mass for a in axes)
        vbar = tuple(self.dot(a, v) / mass for a in axes)
        centre = tuple(x0 + du for x0, du in zip(self.mass_centre, ubar))
        c = self.inertia0 + self.dot("cos", u)
        s = self.dot("sin", u)
        ang_mom = (self.dot("sin", v) + self.quadratic(self.C_cross, u, v)
                   - mass * (ubar[0] * vbar[1] - ubar[1] * vbar[0]))
        # int rho |(x - z)_xy|^2, the polar inertia about the axle through the centre
        polar = (self.inertia0 + 2.0 * self.dot("cos", u)
                 + self.quadratic(self.M_plane, u, u) - mass * (ubar[0]**2 + ubar[1]**2))
        body = RigidBody(centre, vbar, math.atan2(s, c), ang_mom / polar, ang_mom, polar)
        if self.gdim == 3:
            L = np.array([self.dot(f"L{a}", v) + self.quadratic(C, u, v)
                          - mass * (ubar[i] * vbar[j] - ubar[j] * vbar[i])
                          for a, C, (i, j) in zip("xy", (self.C_cross_x, self.C_cross_y),
                                                  ((1, 2), (2, 0)))] + [ang_mom])
            S = self.second_moments(u, np.array(ubar))
            inertia = np.trace(S) * np.eye(3) - S
            body.omega_x, body.omega_y, body.omega_z = np.linalg.solve(inertia, L)
            H = self.H0 + np.array([[self.dot(f"H{i}{j}", u) for j in range(3)]
                                    for i in range(3)])
            left, _, right = np.linalg.svd(H)
            rotation = left @ right
            if np.linalg.det(rotation) < 0.0:
                left[:, -1] *= -1.0
                rotation = left @ right
            axle = rotation[:, 2]
            body.camber = math.asin(max(-1.0, min(1.0, axle[1])))
            body.yaw = math.atan2(axle[0], axle[2])
        return body
