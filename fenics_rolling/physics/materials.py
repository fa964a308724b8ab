"""Constitutive laws: the Lamé constants, St. Venant–Kirchhoff, Hooke and Kelvin–Voigt.

The paper approximates the second Piola–Kirchhoff stress by the linear law
sigma(u) = lambda tr(eps) I + 2 mu eps (Sec. 3, before Eq. (6)). Its frame-indifferent
finite-strain form is St. Venant–Kirchhoff, S = lambda tr(E) I + 2 mu E with the Green strain E,
and the first Piola–Kirchhoff stress P = F S enters the weak form (5) pulled back to Omega.
The inner damping f_d = c div L(x') of Sec. 2 is Kelvin–Voigt on the Green strain rate:
S_v = tau (lambda tr(E') I + 2 mu E'), with the retardation time tau = c.
Plane strain: the 3D Lamé constants act on the in-plane tensors.

Every law takes a UFL tensor or a numpy array of tensors (shape (..., d, d)) alike: the forms
and the post-processing (``post.fields``) evaluate the same function.
"""

from __future__ import annotations

import numpy as np
import ufl


def lame_constants(young_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """3D Lamé constants (lambda, mu) = (E nu / ((1 + nu)(1 - 2 nu)), E / (2 (1 + nu))) (Pa)."""
    e, nu = young_modulus, poisson_ratio
    return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), e / (2.0 * (1.0 + nu))


def _trace_identity(E):
    """(tr E, I) of a UFL tensor, or of numpy tensors (..., d, d), broadcastable against E."""
    if isinstance(E, np.ndarray):
        return np.trace(E, axis1=-2, axis2=-1)[..., None, None], np.eye(E.shape[-1])
    return ufl.tr(E), ufl.Identity(E.ufl_shape[0])


def svk_stress(E, lmbda, mu):
    """Second Piola–Kirchhoff stress S = lambda tr(E) I + 2 mu E (Pa)."""
    trace, identity = _trace_identity(E)
    return lmbda * trace * identity + 2.0 * mu * E


def hooke_stress(eps, lmbda, mu):
    """Small-strain stress sigma(u) = lambda tr(eps) I + 2 mu eps of Eq. (8) (Pa): the same
    law as ``svk_stress``, on the small strain eps = sym Grad u."""
    return svk_stress(eps, lmbda, mu)


def svk_energy_density(E, lmbda, mu):
    """Strain-energy density psi(E) = lambda/2 tr(E)^2 + mu E:E (J/m^3), with S = dpsi/dE."""
    return 0.5 * lmbda * ufl.tr(E) ** 2 + mu * ufl.inner(E, E)


def kelvin_voigt_stress(E_rate, lmbda, mu, retardation_time):
    """Viscous second Piola–Kirchhoff stress S_v = tau C : E' (Pa)."""
    return retardation_time * svk_stress(E_rate, lmbda, mu)


def cauchy_stress(F: np.ndarray, lmbda: float, mu: float) -> np.ndarray:
    """St. Venant–Kirchhoff Cauchy stress of deformation gradients F (..., d, d) (Pa).

    E = (F^T F - I)/2, S = ``svk_stress(E)``, sigma = F S F^T / det F (the 3D model's own law;
    in 2D ``plane_strain_cauchy_stress`` adds sigma_zz).
    """
    E = 0.5 * (np.swapaxes(F, -1, -2) @ F - np.eye(F.shape[-1]))
    S = svk_stress(E, lmbda, mu)
    return F @ S @ np.swapaxes(F, -1, -2) / np.linalg.det(F)[..., None, None]


def plane_strain_cauchy_stress(F: np.ndarray, lmbda: float, mu: float):
    """St. Venant–Kirchhoff Cauchy stress of in-plane deformation gradients F (m, 2, 2) in
    plane strain: in-plane sigma (m, 2, 2) and sigma_zz (m,).

    E = (F^T F - I)/2, S = ``svk_stress(E)``, sigma = F S F^T / det F; E_zz = 0, F_zz = 1, so
    S_zz = lambda tr(E) and sigma_zz = S_zz / det F.
    """
    E = 0.5 * (np.swapaxes(F, -1, -2) @ F - np.eye(2))
    S = svk_stress(E, lmbda, mu)
    det = np.linalg.det(F)
    sigma = F @ S @ np.swapaxes(F, -1, -2) / det[..., None, None]
    return sigma, lmbda * np.trace(E, axis1=-2, axis2=-1) / det
