"""Winkler bedding and regularised Coulomb friction (paper, Sec. 2 and 4; Eq. (2)-(4), (9)).

The support S is a plane Winkler bedding at height ``level``: elastic vertically, rigid
tangentially. A tread point at height y penetrates by g = max(level - y, 0) and is pushed up by the
normal pressure p_n = k g; the bedding modulus k is the contact penalty, so the complementarity
(2) holds in the limit k -> inf, and for finite k it is the physical model. Winkler's springs
stand on the support: k g is the pressure per unit length (in 3D area) of support, and a tread
element of reference length dS covers the support length |n_y| ds = |(J F^-T N)_y| dS (Nanson's
formula; ``support_measure``), so the force on it is k g |(J F^-T N)_y| dS (``bedding.counted_per
= "support"``, the default). Counted per unit reference length of tread instead (one spring per
material point, ``"reference"``) the pressure lacks the tread's stretch times cos(angle),
1 + O(strain) + O((a/R)^2): 1-2 % in the soft default patch.

Because the support is rigid tangentially, the slip velocity of a tread point is its own
velocity in the support plane: s = v_x in 2D, s = (v_x, v_z) in 3D (the support point y has
y' = 0). Friction follows Eq. (9): in 2D (scalar s) p_t = -(2 kappa / pi) p_n arctan(s / nu), the
odd, smooth form of -(2 kappa/pi) s/|s| |p_n| arctan(|s|/nu); in 3D the vector form
p_t = -(2 kappa / pi) p_n arctan(|s| / nu) s / |s|, with |s| floored smoothly at
``SLIP_FLOOR`` nu so that it stays differentiable at s = 0 (``arctan_friction_vector``).

The laws take UFL expressions or numpy arrays alike (the patch output evaluates them at the
tread nodes): a numpy slip is a scalar per point in 2D, rows (n, 2) of (v_x, v_z) in 3D.
"""

from __future__ import annotations

import math

import numpy as np
import ufl

#: A tread point counts as sticking while its friction is below this fraction of kappa p_n,
#: i.e. while |s| < nu tan(STICK_SATURATION pi / 2) = 6.3 nu.
STICK_SATURATION = 0.9
#: |s| is evaluated as sqrt(s.s + (SLIP_FLOOR nu)^2) in the vector law: it changes the traction
#: by a relative (SLIP_FLOOR nu / |s|)^2 / 2 at most (1e-12 at |s| = nu), and keeps its
#: derivative at s = 0 the 2D law's, 2 kappa p_n / (pi nu).
SLIP_FLOOR = 1e-6


def _numeric(x) -> bool:
    return isinstance(x, (np.ndarray, np.floating, float))


def penetration(y, level):
    """g = max(level - y, 0) (m): how far a tread point at height y is below the support line."""
    return ufl.max_value(level - y, 0.0)


def support_measure(F, N, normal=None):
    """|(J F^-T N) . n|: the support length (3D: area) that a reference tread element of unit
    length (area) with outward normal N covers in the deformed configuration, on a support of
    normal n (default e_y; a tilted one in ``steady.ground``)."""
    cofactor = ufl.det(F) * ufl.inv(F).T
    n = ufl.unit_vector(1, len(N)) if normal is None else normal
    return abs(ufl.dot(cofactor * N, n))


def bedding_pressure(y, level, modulus):
    """Winkler normal pressure p_n = k g (N/m^2 of reference tread per unit width), upwards."""
    return modulus * penetration(y, level)


def bedding_energy_density(y, level, modulus):
    """Stored bedding energy per reference tread length, k g^2 / 2 (J/m^2)."""
    return 0.5 * modulus * penetration(y, level) ** 2


def arctan_friction(p_n, slip, coefficient, regularisation_velocity):
    """Tangential traction of the support on the wheel, Eq. (9) (N/m^2), along +x.

    p_t = -(2 kappa / pi) p_n arctan(s / nu); |p_t| < kappa p_n, -> -kappa p_n sign(s) as nu -> 0.
    """
    atan = np.arctan if _numeric(slip) else ufl.atan
    return -(2.0 * coefficient / math.pi) * p_n * atan(slip / regularisation_velocity)


def arctan_friction_vector(p_n, slip, coefficient, regularisation_velocity):
    """Tangential traction of Eq. (9) with s a vector in the support plane (N/m^2).

    p_t = -(2 kappa / pi) p_n arctan(|s| / nu) s / |s|: opposite to the slip, of magnitude
    below kappa p_n; for a slip along x it is the 2D law's.
    """
    nu = regularisation_velocity
    if _numeric(slip):
        speed = np.sqrt(np.sum(slip**2, axis=-1) + (SLIP_FLOOR * nu) ** 2)
        return (-(2.0 * coefficient / math.pi) * p_n * np.arctan(speed / nu) / speed)[
            ..., None] * slip
    speed = ufl.sqrt(ufl.dot(slip, slip) + (SLIP_FLOOR * nu) ** 2)
    return -(2.0 * coefficient / math.pi) * p_n * ufl.atan(speed / nu) / speed * slip


def stick_velocity(regularisation_velocity: float) -> float:
    """Slip speed below which a point counts as sticking (its friction unsaturated)."""
    return regularisation_velocity * math.tan(0.5 * math.pi * STICK_SATURATION)


def in_contact(y, level):
    """1 where the tread point is below the support line, else 0."""
    return ufl.conditional(ufl.lt(y, level), 1.0, 0.0)


def rigid_winkler_half_width(load: float, radius: float, modulus: float) -> float:
    """Contact half-width of a rigid cylinder on a Winkler bedding, a = (3 W R / (2 k))^(1/3)
    (W per unit width)."""
    return (3.0 * load * radius / (2.0 * modulus)) ** (1.0 / 3.0)
