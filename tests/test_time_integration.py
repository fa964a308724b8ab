"""Generalised-alpha and Newmark (``physics/time_integration.py``): the parameters and the scheme
they define, and the updates the forms and the time loop share."""

import math

import numpy as np
import pytest

from fenics_rolling.physics.time_integration import (advance, genalpha_parameters, levels,
                                                     predictor, Integrator)


@pytest.mark.parametrize("integrator", ["generalized-alpha", "newmark"])
def test_parameters_at_rho_inf_one(integrator: str) -> None:
    alpha_m, alpha_f, beta, gamma = genalpha_parameters(integrator, 1.0)
    expected = 0.5 if integrator == "generalized-alpha" else 0.0
    assert alpha_m == pytest.approx(expected)
    assert alpha_f == pytest.approx(expected)
    assert beta == pytest.approx(0.25)
    assert gamma == pytest.approx(0.5)


@pytest.mark.parametrize("rho_inf", [0.0, 0.3, 0.8, 1.0])
def test_chung_hulbert_relations(rho_inf: float) -> None:
    alpha_m, alpha_f, beta, gamma = genalpha_parameters("generalized-alpha", rho_inf)
    assert alpha_m == pytest.approx((2.0 * rho_inf - 1.0) / (rho_inf + 1.0))
    assert alpha_f == pytest.approx(rho_inf / (rho_inf + 1.0))
    assert gamma == pytest.approx(0.5 - alpha_m + alpha_f)
    assert beta == pytest.approx(0.25 * (1.0 - alpha_m + alpha_f) ** 2)
    # Unconditional stability and second-order accuracy conditions of Chung & Hulbert (1993).
    assert alpha_m <= alpha_f <= 0.5
    assert beta >= 0.25 + 0.5 * (alpha_f - alpha_m)


@pytest.mark.parametrize("rho_inf", [0.0, 0.5, 1.0])
def test_newmark_family(rho_inf: float) -> None:
    alpha_m, alpha_f, beta, gamma = genalpha_parameters("newmark", rho_inf)
    assert (alpha_m, alpha_f) == (0.0, 0.0)
    assert gamma >= 0.5
    assert beta == pytest.approx(0.25 * (gamma + 0.5) ** 2)
    assert math.isclose(gamma, (3.0 - rho_inf) / (2.0 * (1.0 + rho_inf)))


def _amplification(parameters, omega_dt: float):
    """Amplification matrix of (u, dt v, dt^2 a) over one step of u'' + omega^2 u = 0 for the
    scheme (alpha_m, alpha_f, beta, gamma) as the forms implement it: inertia at n+1-alpha_m,
    stiffness at n+1-alpha_f, Newmark updates."""
    alpha_m, alpha_f, beta, gamma = parameters
    w2 = omega_dt**2
    # unknowns x_{n+1} = (u, V = dt v, A = dt^2 a); rows: equation of motion, u update, v update
    lhs = np.array([[w2 * (1 - alpha_f), 0.0, 1 - alpha_m],
                    [1.0, 0.0, -beta],
                    [0.0, 1.0, -gamma]])
    rhs = np.array([[-w2 * alpha_f, 0.0, -alpha_m],
                    [1.0, 1.0, 0.5 - beta],
                    [0.0, 1.0, 1.0 - gamma]])
    return np.linalg.solve(lhs, rhs)


@pytest.mark.parametrize("integrator", ["generalized-alpha", "newmark"])
@pytest.mark.parametrize("rho_inf", [0.0, 0.5, 0.8, 1.0])
def test_integrator_spectral_radius(integrator: str, rho_inf: float) -> None:
    """The scheme's spectral radius is rho_inf at omega dt -> infinity (the meaning of the
    key), stays <= 1 for every omega dt (unconditional stability), and -> 1 as omega dt -> 0
    (no dissipation of resolved motion). Checked on the amplification matrix, not on the
    parameter formulas."""
    parameters = genalpha_parameters(integrator, rho_inf)
    radius = lambda x: max(abs(np.linalg.eigvals(_amplification(parameters, x))))  # noqa: E731
    assert radius(1e6) == pytest.approx(rho_inf, abs=1e-3)   # O(1/(omega dt)) from the limit
    assert all(radius(x) <= 1.0 + 1e-12 for x in np.logspace(-3, 4, 60))
    assert radius(1e-3) == pytest.approx(1.0, abs=1e-6)


def test_updates_are_the_newmark_relations():
    """``advance`` (the time loop's update) and ``levels`` (the residual's) are the Newmark
    relations: u_{n+1} = u_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1}) and
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}) hold for the new state to round-off,
    and the predictor keeps the velocity (v_{n+1} = v_n)."""
    rng = np.random.default_rng(3)
    u_n, v_n, a_n = rng.normal(size=(3, 8))
    alpha_m, alpha_f, beta, gamma = genalpha_parameters("generalized-alpha", 0.8)
    dt = 2e-3
    u = predictor(u_n, v_n, a_n, dt, beta, gamma)
    it = Integrator(dt, alpha_m, alpha_f, beta, gamma, 1.0, 0.0)
    a_m, u_f, v_f = levels(u, u_n, v_n, a_n, it)
    state = [u_n.copy(), v_n.copy(), a_n.copy()]
    advance(u, *state, dt, beta, gamma)
    u1, v1, a1 = state
    assert np.allclose(v1, v_n, rtol=1e-12, atol=1e-12)           # the predictor's velocity
    assert np.allclose(u1, u_n + dt * v_n + dt**2 * ((0.5 - beta) * a_n + beta * a1),
                       rtol=1e-12, atol=1e-15)
    assert np.allclose(v1, v_n + dt * ((1 - gamma) * a_n + gamma * a1), rtol=1e-12,
                       atol=1e-12)
    assert np.allclose(a_m, (1 - alpha_m) * a1 + alpha_m * a_n, rtol=1e-10, atol=1e-10)
    assert np.allclose(u_f, (1 - alpha_f) * u1 + alpha_f * u_n, rtol=1e-12, atol=1e-15)
    assert np.allclose(v_f, (1 - alpha_f) * v1 + alpha_f * v_n, rtol=1e-12, atol=1e-12)
