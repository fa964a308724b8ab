"""The weak form (5) in the reference configuration, as named virtual-work terms.

Residual R(u; phi) = dW_kin + dW_int + dW_visc + dW_settle + dW_grav + dW_contact + dW_ext,
each term a UFL form written on Omega (total Lagrangian, full deformation gradient F, Eq. (7)).
Sign convention: R = (inertia + internal - external) virtual work, so R = 0 is Eq. (5).

The terms take the state at the time levels of the integrator (``time_integration.levels``:
inertia at n+1-alpha_m, every other force at n+1-alpha_f); the axle tractions come from
``loads.hub_traction``. The scene's parameters are fem.Constants (``SceneParameters``), so a
scene JIT-compiles its forms once, whatever the integrator and the step size do later.

Where each equation of the paper lives:
- Eq. (5), inertia: ``delta_W_kin``; internal forces with the full F of Eq. (7):
  ``delta_W_int`` (St. Venant–Kirchhoff) and ``delta_W_visc`` (Kelvin–Voigt, Sec. 2);
- gravity: ``delta_W_grav``; the axle loads on the hub: ``delta_W_ext``;
- Eq. (2)-(4), (9), bedding and friction: ``contact_traction`` (the law: ``physics.friction``)
  and ``delta_W_contact``;
- the settle phase's mass-proportional damping (numerical, not in the paper): ``delta_W_settle``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import ufl
from dolfinx import fem

from fenics_rolling import compat, geometry
from fenics_rolling.physics import contact, friction, kinematics, materials


def _constant(msh, value=0.0):
    return fem.Constant(msh, np.float64(value))


def padded(point, gdim: int) -> np.ndarray:
    """A point (x, y) or (x, y, z) as a gdim-vector (z = 0: the wheel's mid-plane)."""
    out = np.zeros(gdim)
    out[:len(point)] = point
    return out


@dataclasses.dataclass
class SceneParameters:
    """The scene's physical parameters as fem.Constants.

    Being Constants rather than numbers baked into the generated code, they let every scene of
    the same mesh degree and friction law share one set of compiled forms (JIT cache hit).
    """

    lame_lambda: fem.Constant
    lame_mu: fem.Constant
    density: fem.Constant
    retardation_time: fem.Constant
    modulus: fem.Constant
    level: fem.Constant
    friction_coefficient: fem.Constant
    regularisation_velocity: fem.Constant
    stick_velocity: fem.Constant
    static_coefficient: fem.Constant
    stribeck_velocity: fem.Constant
    stick_stiffness: fem.Constant
    line_mass: fem.Constant
    hub_length: fem.Constant
    hub_area: fem.Constant
    centre: fem.Constant
    mass_centre: fem.Constant

    def friction_law(self, name: str, numbers: bool = False) -> friction.FrictionLaw:
        """The friction law ``name`` with these Constants (UFL), or with their current values
        (``numbers``: for numpy evaluation)."""
        values = (self.friction_coefficient, self.static_coefficient, self.stribeck_velocity,
                  self.regularisation_velocity, self.stick_stiffness)
        if numbers:
            values = tuple(float(c.value) for c in values)
        return friction.FrictionLaw(name, *values)

    @classmethod
    def create(cls, msh, scene, centre) -> "SceneParameters":
        mat, fr = scene.material, scene.friction
        hub = scene.wheel.hub_radius
        gdim, width = msh.geometry.dim, scene.width
        # (hub_length, hub_area): the hub boundary's measure and what it encloses, in 3D its
        # area and volume; measured on the mesh by ``RollingProblem`` (its hub measure).
        values = (mat.lame_lambda, mat.lame_mu, mat.density, mat.retardation_time,
                  scene.bedding.modulus, scene.bedding.level, fr.coefficient,
                  fr.regularisation_velocity, contact.stick_velocity(fr.regularisation_velocity),
                  fr.static_coefficient, fr.stribeck_velocity, fr.stick_stiffness,
                  scene.loads.axle_mass / (2.0 * math.pi * hub * width),
                  2.0 * math.pi * hub * width, math.pi * hub**2 * width)
        return cls(*(_constant(msh, v) for v in values),
                   fem.Constant(msh, padded(centre, gdim)),
                   fem.Constant(msh, np.zeros(gdim)))


def _mass_weighted(rho, w, phi, dx, line_mass=None, ds_hub=None):
    r"""\int_\Omega \rho w \cdot \varphi dX, plus the axle mass (``line_mass``, kg/m per m of
    hub) carried on the hub boundary where ``ds_hub`` is given."""
    form = rho * ufl.inner(w, phi) * dx
    if ds_hub is not None:
        form += line_mass * ufl.inner(w, phi) * ds_hub
    return form


def delta_W_kin(rho, a, phi, dx, line_mass=None, ds_hub=None):
    r"""Virtual work of inertia, Eq. (5) left side: \int_\Omega \rho \ddot u \cdot \varphi dX
    (and the axle mass on the hub)."""
    return _mass_weighted(rho, a, phi, dx, line_mass, ds_hub)


def delta_W_int(u, phi, lmbda, mu, dx):
    r"""Elastic virtual work \int_\Omega F S(E) : Grad \varphi dX (Eq. (5) with (7), F kept)."""
    F = kinematics.deformation_gradient(u)
    S = materials.svk_stress(kinematics.green_strain(u), lmbda, mu)
    return ufl.inner(F * S, ufl.grad(phi)) * dx


def delta_W_visc(u, v, phi, lmbda, mu, retardation_time, dx):
    r"""Kelvin–Voigt virtual work \int_\Omega F S_v(\dot E) : Grad \varphi dX (Sec. 2, f_d)."""
    F = kinematics.deformation_gradient(u)
    S_v = materials.kelvin_voigt_stress(kinematics.green_strain_rate(u, v), lmbda, mu,
                                        retardation_time)
    return ufl.inner(F * S_v, ufl.grad(phi)) * dx


def delta_W_settle(rho, v, phi, damping, dx, line_mass=None, ds_hub=None):
    r"""Mass-proportional damping of the settle phase, \int c \rho v \cdot \varphi dX.

    It brings the dropped wheel to rest quickly; it is switched off (c = 0) for the drive phase.
    """
    return damping * _mass_weighted(rho, v, phi, dx, line_mass, ds_hub)


def gravity_vector(gravity, gdim: int = 2):
    """Gravity acceleration (0, -g) or (0, -g, 0) (y up)."""
    return ufl.as_vector((0.0, -gravity) + (0.0,) * (gdim - 2))


def delta_W_grav(rho, gravity, phi, dx, line_mass=None, ds_hub=None):
    r"""Minus the virtual work of gravity, -\int \rho g \cdot \varphi dX (inner force f)."""
    return -_mass_weighted(rho, gravity_vector(gravity, len(phi)), phi, dx, line_mass, ds_hub)


def slip_velocity(v):
    """Slip of a tread point against the rigid support, its velocity in the support plane
    (m/s): v_x in 2D, the vector (v_x, v_z) in 3D."""
    return v[0] if len(v) == 2 else ufl.as_vector((v[0], v[2]))


def support_factor(u, N, counted_per: str, normal=None):
    """Support length per reference tread length: ``contact.support_measure`` of the state u
    ("support", Winkler's springs on the support), or 1 ("reference": one per material point)."""
    if counted_per == "reference":
        return 1.0
    return contact.support_measure(kinematics.deformation_gradient(u), N, normal)


def contact_state(X, u, v, level, modulus, law, anchor=None):
    """(p_n, s, p*) of a tread point: the bedding pressure k g per support length, the slip
    s (``slip_velocity``) and, for an exact law (``physics.friction``), the stick spring's trial
    traction -k_t (x - a) at the tangential position x of X + u and the anchor a (None else)."""
    p_n = contact.bedding_pressure(X[1] + u[1], level, modulus)
    trial = (law.trial_traction(slip_velocity(X + u), slip_velocity(anchor)) if law.exact
             else None)
    return p_n, slip_velocity(v), trial


def contact_traction(X, u, v, level, modulus, law, factor=1.0, anchor=None):
    """Traction of the bedding on the tread per reference area (N/m^2 of reference tread):
    (p_t, p_n) in 2D, (p_tx, p_n, p_tz) in 3D; ``law``: a ``friction.FrictionLaw``, whose
    exact kinds read the stick ``anchor``; ``factor``: the support length per reference length
    (``support_factor``), by which the pressure k g and the friction per support length are
    counted."""
    p_n, s, trial = contact_state(X, u, v, level, modulus, law, anchor)
    p_t = law.traction(p_n, s, trial)
    if len(v) == 2:
        return factor * ufl.as_vector((p_t, p_n))
    return factor * ufl.as_vector((p_t[0], p_n, p_t[1]))


def friction_power(traction, v):
    """Power dissipated by friction per reference tread area, -p_t . s (W/m^2), >= 0."""
    if len(v) == 2:
        return -traction[0] * v[0]
    return -(traction[0] * v[0] + traction[2] * v[2])


def delta_W_contact(traction, phi, ds_tread):
    r"""Minus the virtual work of bedding and friction, -\int_{tread} (p_t + p_n e_y)\cdot\varphi.

    Eq. (2) regularised by the Winkler penalty and Eq. (9) for the friction.
    """
    return -ufl.inner(traction, phi) * ds_tread


def delta_W_ext(traction, phi, ds_hub):
    r"""Minus the virtual work of the axle loads, -\int_{hub} (p_g + m) \cdot \varphi dS."""
    return -ufl.inner(traction, phi) * ds_hub


@dataclasses.dataclass
class Measures:
    """Integration measures with explicit quadrature degrees.

    The degree is fixed on every measure: UFL's estimate for the non-polynomial contact and
    friction terms differs between residual and Jacobian, which costs Newton its quadratic rate.
    """

    dx: ufl.Measure
    ds_hub: ufl.Measure
    ds_tread: ufl.Measure

    @classmethod
    def create(cls, msh, facet_tags, degree: int, contact_degree: int,
               contact_rule: str = "gauss") -> "Measures":
        """``contact_rule``: "gauss" (of ``contact_degree``) or "nodal" (at the tread's nodes,
        ``compat.nodal_facet_metadata``) on the tread."""
        dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": degree})
        ds = ufl.Measure("ds", domain=msh, subdomain_data=facet_tags)
        tread = ({"quadrature_degree": contact_degree} if contact_rule == "gauss" else
                 compat.nodal_facet_metadata(msh.geometry.dim, msh.geometry.cmap.degree))
        return cls(dx, ds(geometry.HUB, metadata={"quadrature_degree": degree}),
                   ds(geometry.TREAD, metadata=tread))
