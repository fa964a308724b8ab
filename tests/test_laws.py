"""Unit tests of the pointwise laws on constants: friction Eq. (9), bedding, materials."""

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI

from fenics_rolling import compat
from fenics_rolling.physics import contact, kinematics, materials

MSH = mesh.create_unit_square(MPI.COMM_SELF, 1, 1)


def value(expr) -> float:
    """Evaluate a spatially constant UFL expression (integral over the unit square)."""
    return fem.assemble_scalar(fem.form(expr * ufl.dx(domain=MSH, metadata={"quadrature_degree": 1})))


@pytest.mark.parametrize("s", [-1e-2, -1e-4, -1e-6, 0.0, 1e-6, 1e-4, 1e-2, 1.0])
def test_arctan_friction_matches_eq9(s):
    p_n, kappa, nu = 2.0e5, 0.8, 1e-4
    expected = -(2 * kappa / math.pi) * p_n * math.atan(s / nu)
    assert value(contact.arctan_friction(p_n, s, kappa, nu)) == pytest.approx(expected, rel=1e-12,
                                                                              abs=1e-9)


def test_friction_bounded_by_coulomb_and_saturates():
    p_n, kappa, nu = 1.0e5, 1.0, 1e-4
    for s in (1e-3, 1e-1, 10.0):
        p_t = value(contact.arctan_friction(p_n, s, kappa, nu))
        assert -kappa * p_n < p_t < 0.0
        # saturation: kappa p_n - |p_t| = (2/pi) kappa p_n (pi/2 - atan(s/nu)) ~ 2 kappa p_n nu/(pi s)
        assert kappa * p_n + p_t == pytest.approx(2 * kappa * p_n * nu / (math.pi * s), rel=1e-2)


def test_stick_threshold_is_ninety_percent_saturation():
    nu = 1e-4
    s = contact.stick_velocity(nu)
    assert (2 / math.pi) * math.atan(s / nu) == pytest.approx(contact.STICK_SATURATION)


def test_bedding_pressure_only_below_level():
    assert value(contact.bedding_pressure(0.01, 0.0, 1e8)) == 0.0
    assert value(contact.bedding_pressure(-0.002, 0.0, 1e8)) == pytest.approx(2e5)
    assert value(contact.bedding_energy_density(-0.002, 0.0, 1e8)) == pytest.approx(200.0)


def test_green_strain_and_rate_vanish_for_rigid_rotation():
    V = compat.vector_space(MSH, 1)
    theta, rate = 0.7, 3.0
    c, s = math.cos(theta), math.sin(theta)
    u, v = fem.Function(V), fem.Function(V)
    u.interpolate(lambda x: np.vstack(((c - 1) * x[0] - s * x[1], s * x[0] + (c - 1) * x[1])))
    # v = Q' X with Q' = rate * [[-s, -c], [c, -s]]
    v.interpolate(lambda x: np.vstack((rate * (-s * x[0] - c * x[1]),
                                       rate * (c * x[0] - s * x[1]))))
    E = kinematics.green_strain(u)
    E_rate = kinematics.green_strain_rate(u, v)
    assert abs(value(ufl.inner(E, E))) < 1e-28
    assert abs(value(ufl.inner(E_rate, E_rate))) < 1e-24
    # whereas the small-strain measure of the same rotation is not zero
    eps = ufl.sym(ufl.grad(u))
    assert value(ufl.inner(eps, eps)) > 0.1


def test_svk_stress_is_derivative_of_energy():
    E_val = np.array([[1e-3, 2e-4], [2e-4, -5e-4]])
    lmbda, mu = 3e6, 2e6
    E = ufl.as_matrix(E_val.tolist())
    S = materials.svk_stress(E, lmbda, mu)
    S_expected = lmbda * np.trace(E_val) * np.eye(2) + 2 * mu * E_val
    for i in range(2):
        for j in range(2):
            assert value(S[i, j]) == pytest.approx(S_expected[i, j], rel=1e-12)
    psi = value(materials.svk_energy_density(E, lmbda, mu))
    assert psi == pytest.approx(0.5 * np.tensordot(S_expected, E_val), rel=1e-12)
