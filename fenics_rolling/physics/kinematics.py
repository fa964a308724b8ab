"""Kinematics of the total-Lagrangian formulation (paper, Sec. 3).

The motion is chi(X, t) = X + u(X, t) on the reference configuration Omega. The deformation
gradient F = I + Grad u is used in full (Eq. (7) with F kept, not F ~ I), so that a rigid rotation
produces neither strain nor strain rate.
"""

from __future__ import annotations

import ufl


def deformation_gradient(u):
    """F = I + Grad u (the paper's F(X) = Grad chi)."""
    return ufl.Identity(len(u)) + ufl.grad(u)


def green_strain(u):
    """Green–Lagrange strain E = (F^T F - I) / 2; reduces to sym Grad u at small strain."""
    F = deformation_gradient(u)
    return 0.5 * (F.T * F - ufl.Identity(len(u)))


def green_strain_rate(u, v):
    """Material rate of the Green strain, dE/dt = sym(F^T Grad v).

    It vanishes for any rigid motion (F = Q(t), v = Q' X + c with Q^T Q' skew), which is why
    Kelvin–Voigt damping built on it never brakes a rigidly rotating wheel.
    """
    F = deformation_gradient(u)
    return ufl.sym(F.T * ufl.grad(v))


def cross_2d(a, b):
    """z-component of the cross product of two plane vectors."""
    return a[0] * b[1] - a[1] * b[0]
