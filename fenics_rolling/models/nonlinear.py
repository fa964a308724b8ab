"""The nonlinear model: the weak form (5) in the reference configuration with the full F (7).

Total Lagrangian, St. Venant–Kirchhoff on the Green strain and Kelvin–Voigt on its rate
(``physics.forms``), written at the generalised-alpha levels of the unknown. Its residual is one
compiled form; its exact Jacobian (for PETSc's Newton) is compiled only when a solver first
asks for it (the default condensed solver needs it only for a step it cannot solve).
"""

from __future__ import annotations

import ufl

from fenics_rolling import compat, profiling
from fenics_rolling.physics import forms


class NonlinearModel:
    """R(u; phi) = dW_kin + dW_int + dW_visc + dW_settle + dW_grav + dW_contact + dW_ext."""

    kind = "nonlinear"

    def __init__(self, problem):
        self.problem = problem
        p, m, it, c = problem, problem.measures, problem.integrator, problem.params
        lmbda, mu, rho = c.lame_lambda, c.lame_mu, c.density
        phi = ufl.TestFunction(p.V)
        a_m, u_f, v_f = p.time_levels()
        lm, ds_lm = c.line_mass, m.ds_hub
        self.residual = (it.inertia * forms.delta_W_kin(rho, a_m, phi, m.dx, lm, ds_lm)
                         + forms.delta_W_int(u_f, phi, lmbda, mu, m.dx)
                         + forms.delta_W_visc(u_f, v_f, phi, lmbda, mu, c.retardation_time, m.dx)
                         + forms.delta_W_settle(rho, v_f, phi, it.settle_damping, m.dx, lm, ds_lm)
                         + forms.delta_W_grav(rho, p.loads.gravity, phi, m.dx, lm, ds_lm)
                         + sum(p.boundary_terms(u_f, v_f, phi)))
        with profiling.timer("jit"):
            self.residual_form = compat.create_form(self.residual)
        self._jacobian_form = None

    @property
    def jacobian_form(self):
        """The exact Jacobian dR/du, compiled when first asked for."""
        if self._jacobian_form is None:
            with profiling.timer("jit"):
                self._jacobian_form = compat.create_form(ufl.derivative(
                    self.residual, self.problem.u, ufl.TrialFunction(self.problem.V)))
        return self._jacobian_form

    def assemble_residual(self, b) -> None:
        """R at the current unknown into the PETSc vector b (unconstrained)."""
        compat.assemble_vector_into(b, self.residual_form)

    def scalar(self, name: str):
        """None: every diagnostic is the problem's UFL form (the model's own energy)."""
        return None
