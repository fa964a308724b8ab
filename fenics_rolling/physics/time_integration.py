"""Time integration of Eq. (5): generalised-alpha and Newmark, parameters and updates.

Generalised-alpha (Chung & Hulbert 1993) with the unknown u = u_{n+1}:
    a_{n+1} = (u - u_n - dt v_n) / (beta dt^2) - (1 - 2 beta) / (2 beta) a_n,
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}),
inertia at a_{n+1-alpha_m} = (1 - alpha_m) a_{n+1} + alpha_m a_n and every other force at the
state u, v and time of level n+1-alpha_f. Newmark is alpha_m = alpha_f = 0.

The updates are plain arithmetic, so the same function builds the UFL expression of the
residual (with ``fem.Constant`` parameters) and updates numpy arrays of dofs in the time loop
and in the linearised models' residual: the scheme is written once. The parameters live in
``Integrator``, fem.Constants, so a scene JIT-compiles its forms once whatever the integrator
and the step size do later.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from dolfinx import fem


def genalpha_parameters(integrator: str, rho_inf: float) -> tuple[float, float, float, float]:
    """``(alpha_m, alpha_f, beta, gamma)`` of ``integrator`` for the spectral radius ``rho_inf``.

    ``"generalized-alpha"``: the Chung–Hulbert values alpha_m = (2 rho - 1)/(rho + 1),
    alpha_f = rho/(rho + 1), gamma = 1/2 - alpha_m + alpha_f, beta = (1 - alpha_m + alpha_f)^2/4
    (second order, the balance at t_{n+1-alpha}). ``"newmark"``: alpha_m = alpha_f = 0,
    gamma = (3 - rho)/(2 (1 + rho)), beta = 1/(1 + rho)^2, the dissipative Newmark family that
    reduces to the average-acceleration rule (1/4, 1/2) at rho_inf = 1 (first order below).
    """
    rho = rho_inf
    if integrator == "generalized-alpha":
        alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
        alpha_f = rho / (rho + 1.0)
        gamma = 0.5 - alpha_m + alpha_f
        beta = 0.25 * (1.0 - alpha_m + alpha_f) ** 2
        return alpha_m, alpha_f, beta, gamma
    gamma = (3.0 - rho) / (2.0 * (1.0 + rho))
    beta = 1.0 / (1.0 + rho) ** 2
    return 0.0, 0.0, beta, gamma


def _constant(msh, value=0.0):
    return fem.Constant(msh, np.float64(value))


@dataclasses.dataclass
class Integrator:
    """Time-step controls (fem.Constants): dt and the generalised-alpha parameters.

    ``inertia`` is 1 in dynamics and 0 where the residual serves as the force balance (the
    consistent acceleration after a push); ``settle_damping`` (1/s) is mass-proportional damping
    used in the settle phase only.
    """

    dt: fem.Constant
    alpha_m: fem.Constant
    alpha_f: fem.Constant
    beta: fem.Constant
    gamma: fem.Constant
    inertia: fem.Constant
    settle_damping: fem.Constant

    @classmethod
    def create(cls, msh) -> "Integrator":
        return cls(*(_constant(msh) for _ in range(7)))

    def set_scheme(self, alpha_m: float, alpha_f: float, beta: float, gamma: float) -> None:
        self.alpha_m.value, self.alpha_f.value = alpha_m, alpha_f
        self.beta.value, self.gamma.value = beta, gamma

    def values(self) -> "Integrator":
        """The same controls as plain floats (for numpy arithmetic)."""
        return Integrator(*(float(getattr(self, f.name).value) for f in dataclasses.fields(self)))


def newmark_acceleration(u, u_n, v_n, a_n, dt, beta):
    """a_{n+1} from the Newmark displacement update."""
    return (u - u_n - dt * v_n) / (beta * dt * dt) - (1.0 - 2.0 * beta) / (2.0 * beta) * a_n


def newmark_velocity(v_n, a_n, a, dt, gamma):
    """v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})."""
    return v_n + dt * ((1.0 - gamma) * a_n + gamma * a)


def levels(u, u_n, v_n, a_n, it):
    """(a_{n+1-alpha_m}, u_{n+1-alpha_f}, v_{n+1-alpha_f}) of the unknown u = u_{n+1}: UFL
    expressions with ``it`` an ``Integrator`` of Constants, arrays with ``it.values()``."""
    a = newmark_acceleration(u, u_n, v_n, a_n, it.dt, it.beta)
    v = newmark_velocity(v_n, a_n, a, it.dt, it.gamma)
    a_m = (1.0 - it.alpha_m) * a + it.alpha_m * a_n
    u_f = (1.0 - it.alpha_f) * u + it.alpha_f * u_n
    v_f = (1.0 - it.alpha_f) * v + it.alpha_f * v_n
    return a_m, u_f, v_f


def predictor(u_n, v_n, a_n, dt, beta, gamma):
    """u_{n+1} of the constant-velocity predictor v_{n+1} = v_n, i.e. a_{n+1} =
    -(1 - gamma)/gamma a_n. It mispredicts the slip of sticking tread points far less than
    a_{n+1} = a_n does (median initial drive residual 23 N instead of 95 N)."""
    a_pred = -(1.0 - gamma) / gamma * a_n
    return u_n + dt * v_n + dt * dt * ((0.5 - beta) * a_n + beta * a_pred)


def advance(u, u_n, v_n, a_n, dt, beta, gamma) -> None:
    """Accept the step: (u_n, v_n, a_n) <- (u, v_{n+1}, a_{n+1}), numpy arrays in place."""
    a_new = newmark_acceleration(u, u_n, v_n, a_n, dt, beta)
    v_n[:] = newmark_velocity(v_n, a_n, a_new, dt, gamma)
    a_n[:] = a_new
    u_n[:] = u


def tangent_coefficients(it: "Integrator", retardation_time: float) -> tuple[float, float]:
    """(a_M, a_K) of the bulk tangent a_M M + a_K K of a linear(ised) elastic body at the
    integrator's values ``it`` (floats).

    a_M holds the inertia and the mass-proportional settle damping c:
    (1 - alpha_m) / (beta dt^2) + c (1 - alpha_f) gamma / (beta dt); a_K = (1 - alpha_f)
    (1 + gamma tau / (beta dt)) holds the stiffness and Kelvin–Voigt's C = tau K. The damping's
    share grows with dt (0.2 at 2e-3 s, 0.8 at 8e-3 s on the default wheel).
    """
    dt, beta, gamma = it.dt, it.beta, it.gamma
    a_mass = (it.inertia * (1.0 - it.alpha_m) / (beta * dt * dt)
              + it.settle_damping * (1.0 - it.alpha_f) * gamma / (beta * dt))
    return a_mass, (1.0 - it.alpha_f) * (1.0 + gamma * retardation_time / (beta * dt))
