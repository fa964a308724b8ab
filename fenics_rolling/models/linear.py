"""The linearised models of Eq. (8): bulk matrices computed once, in a global or turned frame.

The two kinds share the mesh, loads, bedding, friction, integrators and diagnostics of
``RollingProblem``; only the bulk (elastic, viscous, inertial) forces differ. With the frame's
elastic displacement u~ and rate u~' (``frames``) and the small-strain stiffness K (Hooke's law,
``physics.materials.hooke_stress``), C = tau K:
    U = 1/2 u~^T K u~,  Psi = 1/2 u~'^T C u~',  f = P^T D K (u~ + tau u~'),
with P^T = I - grad(alpha) w^T, w = e_z x (x - z), in the corotational frame (D = I, P = I in
the global one). In 3D D is the full best-fit rotation R (the polar factor of
``frames.CorotationalFrame``) and P^T = I - sum_k grad(theta_k) w_k^T over its three rotation
parameters, w_k = e_k x (x - z). f is exactly dU/du + dPsi/dv: the extra term removes the moment
that D K u~ has at finite deformation (w^T f = 0; in 3D about every axis), so a rigidly moving
body (in 3D also with a tilted axle) feels no force at any angle, the internal forces keep the
angular momentum, and the energy audit closes as in the nonlinear kind.

``"linear"`` is Eq. (8) literally (the global frame): a rigid rotation by alpha strains the body
by (cos alpha - 1) I, the spurious strain that makes the kind fail on a rolling wheel
(``spurious_rotation_strain``; ``validity.LinearValidity`` warns).

Both kinds assemble M and K once per scene (``matrix_assemblies`` counts them), and a step only
assembles the boundary terms that are nonlinear by nature: bedding, friction and the axle loads
(the follower moment keeps the full F on the hub). ``StoredTangent`` is what the condensed
solver (``solvers.condensed``) factorises: a_M M + a_K K in the frame, plus the contact block.
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from petsc4py import PETSc

from fenics_rolling import compat, profiling
from fenics_rolling.models.frames import rotation
from fenics_rolling.physics import materials, time_integration


def spurious_rotation_strain(alpha: float) -> float:
    """Size of the small strain of a rigid rotation by alpha: sym(D - I) = (cos a - 1) I."""
    return 1.0 - math.cos(alpha)


def spurious_rotation_energy(alpha: float, lame_lambda: float, lame_mu: float,
                             area: float) -> float:
    """Strain energy of a rigid rotation under the ``"linear"`` kind (J/m, plane strain).

    With eps = -(1 - cos alpha) I: 1/2 (lambda tr(eps)^2 + 2 mu eps:eps) = 2 (lambda + mu)
    (1 - cos alpha)^2 per unit area.
    """
    return 2.0 * (lame_lambda + lame_mu) * spurious_rotation_strain(alpha) ** 2 * area


class StoredTangent:
    """The bulk stiffness K (assembled once), the boundary terms' forms and the contact
    Jacobian, and the frame: what the condensed solver needs of a model."""

    def __init__(self, problem, frame):
        self.problem, self.frame = problem, frame
        c, m = problem.params, problem.measures
        phi, trial = ufl.TestFunction(problem.V), ufl.TrialFunction(problem.V)
        _, u_f, v_f = problem.time_levels()
        contact_terms, hub_terms = problem.boundary_terms(u_f, v_f, phi)
        self._boundary_terms, self._boundary_form = contact_terms + hub_terms, None
        with profiling.timer("jit"):
            self.contact_jacobian_form = compat.create_form(
                ufl.derivative(contact_terms, problem.u, trial))
            sigma = materials.hooke_stress(ufl.sym(ufl.grad(trial)), c.lame_lambda, c.lame_mu)
            self.K = problem.matrix(ufl.inner(sigma, ufl.sym(ufl.grad(phi))) * m.dx)

    @property
    def boundary_form(self):
        """The boundary terms' residual (bedding, friction, axle loads), compiled when first
        asked for: the linear kinds' residual needs it, the nonlinear kind's condensed solver
        does not (its residual is the model's own), and it is a law's costliest compile."""
        if self._boundary_form is None:
            with profiling.timer("jit"):
                self._boundary_form = compat.create_form(self._boundary_terms)
        return self._boundary_form

    def coefficients(self) -> tuple[float, float]:
        """(a_M, a_K) of the bulk tangent a_M M + a_K K at the integrator's current values."""
        return time_integration.tangent_coefficients(
            self.problem.integrator.values(), float(self.problem.params.retardation_time.value))

    def rotation(self) -> np.ndarray:
        """The frame's rotation of the current unknown at the force level, applied to every node:
        D(alpha) in 2D, the polar factor R in 3D (identity in the global frame)."""
        p = self.problem
        if not self.frame.corotational:
            return np.eye(p.gdim)
        alpha_f = float(p.integrator.alpha_f.value)
        d = (1.0 - alpha_f) * owned_rows(p.u, p.gdim) + alpha_f * owned_rows(p.u_n, p.gdim)
        return self.frame.rotation_at(d)


def owned_rows(f, gdim: int) -> np.ndarray:
    """The owned dofs of a vector function as rows (n, gdim)."""
    return compat.petsc_vector(f).array_r.reshape(-1, gdim)


class LinearModel:
    """Eq. (8): M and K once, the boundary terms per iteration, in the kind's frame."""

    def __init__(self, problem, frame):
        self.problem, self.frame = problem, frame
        self.kind = "linear-corotational" if frame.corotational else "linear"
        self.tangent = StoredTangent(problem, frame)
        self.K = self.tangent.K
        self._state = self.K.createVecRight()
        self._force = self.K.createVecRight()
        self._work2 = self.K.createVecRight()

    def bulk_force(self, d: np.ndarray, v: np.ndarray, out: PETSc.Vec) -> None:
        """Elastic plus Kelvin–Voigt force at (d, v) (owned rows) into ``out``."""
        u_el, u_rate, turned = self.frame.state(d, v)
        tau = float(self.problem.params.retardation_time.value)
        self._state.array[:] = (u_el + tau * u_rate).ravel()
        self.K.mult(self._state, out)
        if turned is None:
            return
        D = turned[0]
        arr = out.array.reshape(-1, self.problem.gdim)
        arr[:] = arr @ D.T                          # rows: D K (u~ + tau u~')
        self.frame.remove_moment(turned, out)       # P^T: no moment (about z in 2D)

    def assemble_residual(self, b: PETSc.Vec) -> None:
        """Residual of Eq. (8) at the generalised-alpha levels, as in the nonlinear kind."""
        p = self.problem
        it = p.integrator.values()
        u, u_n, v_n, a_n = (owned_rows(f, p.gdim) for f in (p.u, p.u_n, p.v_n, p.a_n))
        a_m, d_f, v_f = time_integration.levels(u, u_n, v_n, a_n, it)
        compat.assemble_vector_into(b, self.tangent.boundary_form)
        self.bulk_force(d_f, v_f, self._force)
        b.axpy(1.0, self._force)
        self._state.array[:] = (it.inertia * a_m + it.settle_damping * v_f).ravel()
        p.mass_matrix.mult(self._state, self._force)
        b.axpy(1.0, self._force)
        b.axpy(float(p.loads.gravity.value), p.body.vectors["gravity"])

    # -- diagnostics ----------------------------------------------------------------------------
    def energy_form(self, x: np.ndarray) -> float:
        """x^T K x for owned rows x."""
        self._state.array[:] = x.ravel()
        self.K.mult(self._state, self._force)
        return self._force.dot(self._state)

    def scalar(self, name: str):
        """The strain energy 1/2 u~^T K u~ at the stored state and the Kelvin–Voigt work of the
        last step, f_visc(u_force, v_force) . du; None for the problem's other diagnostics."""
        p = self.problem
        if name == "strain_energy":
            u_el, _, _ = self.frame.state(owned_rows(p.u_n, p.gdim), owned_rows(p.v_n, p.gdim))
            return 0.5 * self.energy_form(u_el)
        if name != "viscous_work":
            return None
        d, v = owned_rows(p.u_force, p.gdim), owned_rows(p.v_force, p.gdim)
        self.bulk_force(d, v, self._force)
        self.bulk_force(d, np.zeros_like(v), self._work2)
        self._force.axpy(-1.0, self._work2)             # the viscous part, linear in u~'
        return self._force.dot(compat.petsc_vector(p.du))

    def turned_energy(self, alpha: float) -> float:
        """Strain energy of the stored state turned rigidly by alpha about its mass centre.

        Invariant for the corotational kind; for "linear" it grows with alpha (see
        ``spurious_rotation_stiffness``).
        """
        p = self.problem
        d = owned_rows(p.u_n, p.gdim)
        X = p.V.tabulate_dof_coordinates()[:len(d), :p.gdim]
        z = p.body.mass_centre + np.array([p.body.vectors[a].dot(compat.petsc_vector(p.u_n))
                                           for a in "xyz"[:p.gdim]]) / p.body.mass
        turned = (X + d - z) @ rotation(alpha, p.gdim).T + z - X
        u_el, _, _ = self.frame.state(turned, np.zeros_like(turned))
        return 0.5 * self.energy_form(u_el)

    def spurious_rotation_stiffness(self, step: float = 1e-4) -> float:
        """d^2 U / d alpha^2 of the stored state turned rigidly (N m/m per rad), by a central
        difference: the torsional spring that the "linear" kind's stress, left unturned, puts on
        a prestressed wheel. It is about R F_N (-int tr(sigma) dA, the virial of the contact
        force), plus the settled ring's local rotations read as volumetric strain (~0.5 R F_N
        more on the soft default tyre; it scales as 1/E). The step is small enough that the
        spurious strain's own alpha^4 energy adds only (lambda + mu) A step^2."""
        energies = [self.turned_energy(a) for a in (-step, 0.0, step)]
        return (energies[0] - 2.0 * energies[1] + energies[2]) / step**2
