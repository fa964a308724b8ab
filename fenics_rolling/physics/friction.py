"""Friction laws of the tread on the support: one interface for the forms, the patch output and
the figures.

The support is rigid tangentially (paper, Sec. 2), so the slip of a tread point is its velocity
in the support plane, s = v_x in 2D and s = (v_x, v_z) in 3D. Every law gives the tangential
traction p_t per unit support length from the normal pressure p_n = k g of the same length
(Winkler's springs); the forms then count both per reference tread length by the same factor
(``forms.support_factor``), so that |p_t| <= kappa p_n holds in either measure.

The laws (``friction.law``):

- ``"arctan"``: Eq. (9), p_t = -(2 kappa / pi) p_n arctan(s / nu) (regularised Coulomb; in 3D
  along -s / |s| with |s| floored smoothly, ``contact.arctan_friction_vector``).
- ``"coulomb"``: exact Coulomb. A return mapping, as in elasto-plasticity: a tangential stick
  spring of stiffness k_t (``friction.stick_stiffness``, N/m^3) anchored at the support point
  a where the tread point last stuck gives the trial traction p* = -k_t (x - a) (x the point's
  position in the support plane); the traction is its projection onto the disc
  |p_t| <= kappa p_n: p_t = p* where |p*| < kappa p_n (stick), kappa p_n p* / |p*| elsewhere
  (slip). The anchor is the history variable: after each converged step a = x + p_t / k_t
  (``FrictionLaw.anchor``), so that a sticking point stays held and a slipping one drags its
  anchor along at the distance kappa p_n / k_t. While a point sticks it moves by
  |Delta p_t| / k_t per step (at most 2 kappa p_n / k_t): the stick spring's elastic slip.
- ``"stribeck"``: exact, with the velocity-dependent coefficient
  kappa(s) = kappa_k + (kappa_s - kappa_k) exp(-|s| / v_s) (kappa_k = ``coefficient``,
  kappa_s = ``static_coefficient``, v_s = ``stribeck_velocity``) in the bound kappa(s) p_n.
- ``"stribeck-arctan"``: Eq. (9) with kappa(s) in place of kappa.
- ``"none"``: frictionless.

The exact laws evaluate at the tread's nodes (``solver.contact_quadrature = "nodal"``: a nodal
rule on the tread facets, ``compat.nodal_facet_metadata``): there a quadrature point is a node,
so the anchor is a nodal field in V (``stick_anchor``) and the bound holds at every quadrature
point exactly. The same functions take UFL expressions or numpy arrays (rows of points; in 3D the
last axis holds the two in-plane components).
"""

from __future__ import annotations

import numpy as np
import ufl

from fenics_rolling.physics import contact

LAWS = ("arctan", "coulomb", "stribeck", "stribeck-arctan", "none")
#: The laws with a history variable (the stick anchor), evaluated at the tread's nodes.
EXACT = ("coulomb", "stribeck")
#: A point of an exact law sticks where |p_t| < (1 - STICK_TOLERANCE) kappa p_n.
STICK_TOLERANCE = 1e-9
#: The laws whose coefficient depends on the slip speed.
VELOCITY_DEPENDENT = ("stribeck", "stribeck-arctan")
#: friction.stick_stiffness = "auto" is this multiple of bedding.modulus: a sticking point's
#: elastic slip kappa p_n / k_t = kappa g / 100 is then a hundredth of its penetration. On the
#: default scene (coarse mesh, 0.3 s drive) the final speed moved by 0.06 % from 1e10 to 1e11
#: Pa/m (0.4 % from 1e9), while Newton took 3.9 iterations a step at 1e10 and 7.2 with 11
#: failed steps at 1e11 (the arctan law: 3.1).
STICK_STIFFNESS_FACTOR = 100.0


def _numeric(x) -> bool:
    return isinstance(x, (np.ndarray, np.floating, float))


def _vector(x) -> bool:
    """Whether x is an in-plane vector (3D: a UFL vector, or numpy rows (n, 2)), not a scalar."""
    return np.ndim(x) > 1 if _numeric(x) else bool(x.ufl_shape)


def _dot(a, b):
    """a.b of in-plane vectors (UFL vectors, or numpy rows (n, 2)); a * b of scalars."""
    if not _vector(a):
        return a * b
    return np.sum(a * b, axis=-1) if _numeric(a) else ufl.dot(a, b)


def _norm(a):
    """|a| of an in-plane vector or a scalar."""
    if _vector(a):
        return (np.sqrt if _numeric(a) else ufl.sqrt)(_dot(a, a))
    return np.abs(a) if _numeric(a) else abs(a)


def _scale(factor, a):
    """factor * a, a factor per row for numpy rows."""
    if _numeric(a) and np.ndim(a) > 1:
        return np.asarray(factor)[..., None] * a
    return factor * a


class FrictionLaw:
    """One scene's friction law (see the module docstring); parameters are numbers or
    fem.Constants.

    Args:
        name: one of ``LAWS``.
        coefficient: kappa (the kinetic coefficient kappa_k of the Stribeck laws).
        static_coefficient: kappa_s (Stribeck laws).
        stribeck_velocity: v_s (m/s, Stribeck laws).
        regularisation_velocity: nu (m/s, regularised laws).
        stick_stiffness: k_t (N/m^3, exact laws).
    """

    def __init__(self, name, coefficient, static_coefficient, stribeck_velocity,
                 regularisation_velocity, stick_stiffness):
        if name not in LAWS:
            raise ValueError(f"unknown friction law {name!r}")
        self.name = name
        self.kappa_k, self.kappa_s, self.v_s = coefficient, static_coefficient, stribeck_velocity
        self.nu, self.k_t = regularisation_velocity, stick_stiffness

    @classmethod
    def from_table(cls, table: dict) -> "FrictionLaw":
        """The law of a run.json's ``scene["friction"]`` table (keys it lacks: an older run's
        arctan law, ``coefficient`` for the static one)."""
        kappa = table.get("coefficient", 1.0)
        static = table.get("static_coefficient", kappa)
        stiffness = table.get("stick_stiffness", 1.0)
        return cls(table.get("law", "arctan"), kappa, kappa if static == "auto" else static,
                   table.get("stribeck_velocity", 0.01),
                   table.get("regularisation_velocity", 1e-4),
                   1.0 if stiffness == "auto" else stiffness)

    @property
    def exact(self) -> bool:
        """True for the laws with a stick anchor (``EXACT``)."""
        return self.name in EXACT

    def coefficient(self, speed):
        """kappa(|s|): kappa for Coulomb's laws; kappa_k + (kappa_s - kappa_k) exp(-|s|/v_s) for
        the Stribeck laws."""
        if self.name not in VELOCITY_DEPENDENT:
            return self.kappa_k
        exp = np.exp if _numeric(speed) else ufl.exp
        return self.kappa_k + (self.kappa_s - self.kappa_k) * exp(-speed / self.v_s)

    def _speed(self, slip):
        """|s|, floored smoothly in 3D as the arctan law's (``contact.SLIP_FLOOR``)."""
        if _vector(slip):
            floor = (contact.SLIP_FLOOR * self.nu) ** 2
            sqrt = np.sqrt if _numeric(slip) else ufl.sqrt
            return sqrt(_dot(slip, slip) + floor)
        return _norm(slip)

    def bound(self, p_n, slip):
        """The largest tangential traction, kappa(|s|) p_n."""
        return self.coefficient(self._speed(slip)) * p_n

    def traction(self, p_n, slip, trial=None):
        """p_t of the law at the normal pressure p_n and the slip s; for the exact laws also the
        trial traction ``trial`` = -k_t (x - a) (``trial_traction``)."""
        if self.name == "none":
            return 0.0 * slip
        if self.exact:
            return self._project(trial, self.bound(p_n, slip))
        kappa = self.coefficient(self._speed(slip))
        if _vector(slip):
            return contact.arctan_friction_vector(p_n, slip, kappa, self.nu)
        return contact.arctan_friction(p_n, slip, kappa, self.nu)

    def trial_traction(self, position, anchor):
        """p* = -k_t (x - a): the stick spring's traction at the position x of a point anchored
        at a."""
        return -self.k_t * (position - anchor)

    @staticmethod
    def _project(trial, bound):
        """The return mapping: trial where |trial| < bound, else bound trial / |trial| (0 where
        both are 0, out of contact)."""
        norm = _norm(trial)
        if _numeric(trial):
            ratio = np.where(norm < bound, 1.0, bound / np.where(norm > 0.0, norm, 1.0))
            return _scale(ratio, trial)
        safe = ufl.conditional(ufl.gt(norm, 0.0), norm, 1.0)
        return ufl.conditional(ufl.lt(norm, bound), 1.0, bound / safe) * trial

    def sticking(self, p_n, slip, trial=None, stick_velocity=None):
        """1 where a point in contact sticks, else 0: the exact laws' stick branch
        (|p*| < kappa p_n, by more than ``STICK_TOLERANCE``: after the step's anchor update p*
        is the traction itself, at the bound to round-off where the point slips); for the
        regularised laws |s| < ``stick_velocity`` (``contact.stick_velocity``, where the
        friction is below 0.9 of its bound)."""
        if self.exact:
            norm, limit = _norm(trial), (1.0 - STICK_TOLERANCE) * self.bound(p_n, slip)
        else:
            norm, limit = _norm(slip), stick_velocity
        if _numeric(norm):
            return (p_n > 0.0) & (norm < limit)
        return ufl.conditional(ufl.gt(p_n, 0.0), 1.0, 0.0) * ufl.conditional(
            ufl.lt(norm, limit), 1.0, 0.0)

    def curve(self, slip: np.ndarray) -> np.ndarray:
        """p_t / p_n of a point slipping at s (numpy, 2D): the regularised laws' traction at
        p_n = 1; for the exact laws the sliding branch -kappa(|s|) sign(s) (at s = 0 the stick
        range [-kappa_s, kappa_s] holds instead)."""
        if self.exact:
            return -self.coefficient(np.abs(slip)) * np.sign(slip)
        return self.traction(1.0, slip) + 0.0 * slip

    def anchor(self, position, p_t):
        """The anchor after a converged step, a = x + p_t / k_t (numpy)."""
        return position + p_t / self.k_t
