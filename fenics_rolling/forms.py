"""The weak form (5) in the reference configuration, as named virtual-work terms.

Residual R(u; phi) = dW_kin + dW_int + dW_visc + dW_settle + dW_grav + dW_contact + dW_ext,
each term a UFL form written on Omega (total Lagrangian, full deformation gradient F, Eq. (7)).
Sign convention: R = (inertia + internal - external) virtual work, so R = 0 is Eq. (5).

Time discretisation is built into the terms through the generalised-alpha levels
(Chung & Hulbert 1993): with the unknown u = u_{n+1},
    a_{n+1} = (u - u_n - dt v_n) / (beta dt^2) - (1 - 2 beta) / (2 beta) a_n,
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}),
inertia at a_{n+1-alpha_m} and all other forces at the state and time n+1-alpha_f. Newmark is
alpha_m = alpha_f = 0. All these parameters, dt, the load levels and switches are fem.Constants,
so a scene JIT-compiles its forms once, whatever the integrator and the step size do later.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import ufl
from dolfinx import fem

from fenics_rolling import contact, geometry, kinematics, materials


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
    line_mass: fem.Constant
    hub_length: fem.Constant
    hub_area: fem.Constant
    centre: fem.Constant
    mass_centre: fem.Constant

    @classmethod
    def create(cls, msh, scene, centre) -> "SceneParameters":
        mat, fr = scene.material, scene.friction
        hub = scene.wheel.hub_radius
        gdim, width = msh.geometry.dim, scene.width
        # (hub_length, hub_area): the hub boundary's measure and what it encloses, in 3D its
        # area and volume; measured on the mesh by RollingProblem._measure_hub.
        values = (mat.lame_lambda, mat.lame_mu, mat.density, mat.retardation_time,
                  scene.bedding.modulus, scene.bedding.level, fr.coefficient,
                  fr.regularisation_velocity, contact.stick_velocity(fr.regularisation_velocity),
                  scene.loads.axle_mass / (2.0 * math.pi * hub * width),
                  2.0 * math.pi * hub * width, math.pi * hub**2 * width)
        return cls(*(_constant(msh, v) for v in values),
                   fem.Constant(msh, padded(centre, gdim)),
                   fem.Constant(msh, np.zeros(gdim)))


@dataclasses.dataclass
class AxleLoads:
    """Load levels on the hub at one instant (fem.Constants).

    axle_load: F_G (N/m, downwards); axle_force: F_Z (N/m, +x); moment: net axle moment (N m/m,
    positive drives forward, i.e. clockwise with y up); gravity: current gravity (m/s^2);
    lateral_force: along +z (N, 3D only). Totals (N, N m) in 3D.
    """

    axle_load: fem.Constant
    axle_force: fem.Constant
    moment: fem.Constant
    gravity: fem.Constant
    lateral_force: fem.Constant

    @classmethod
    def create(cls, msh) -> "AxleLoads":
        return cls(*(_constant(msh) for _ in range(5)))

    def set(self, axle_load: float, axle_force: float, moment: float, gravity: float,
            lateral_force: float = 0.0) -> None:
        self.axle_load.value = axle_load
        self.axle_force.value = axle_force
        self.moment.value = moment
        self.gravity.value = gravity
        self.lateral_force.value = lateral_force


@dataclasses.dataclass
class Integrator:
    """Time-step controls (fem.Constants): dt and the generalised-alpha parameters.

    ``inertia`` is 1 in dynamics and 0 where the residual serves as the force balance (the
    consistent acceleration after a push);
    ``settle_damping`` (1/s) is mass-proportional damping used in the settle phase only.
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


def newmark_acceleration(u, u_n, v_n, a_n, dt, beta):
    """a_{n+1} from the Newmark displacement update, as a UFL expression of the unknown u."""
    return (u - u_n - dt * v_n) / (beta * dt**2) - (1.0 - 2.0 * beta) / (2.0 * beta) * a_n


def newmark_velocity(v_n, a_n, a, dt, gamma):
    """v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})."""
    return v_n + dt * ((1.0 - gamma) * a_n + gamma * a)


def delta_W_kin(rho, a, phi, dx, line_mass=None, ds_hub=None):
    r"""Virtual work of inertia, Eq. (5) left side: \int_\Omega \rho \ddot u \cdot \varphi dX.

    ``line_mass`` (kg/m per m of hub) adds the axle mass carried on the hub boundary.
    """
    form = rho * ufl.inner(a, phi) * dx
    if ds_hub is not None:
        form += line_mass * ufl.inner(a, phi) * ds_hub
    return form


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
    form = damping * rho * ufl.inner(v, phi) * dx
    if ds_hub is not None:
        form += damping * line_mass * ufl.inner(v, phi) * ds_hub
    return form


def gravity_vector(gravity, gdim: int = 2):
    """Gravity acceleration (0, -g) or (0, -g, 0) (y up)."""
    return ufl.as_vector((0.0, -gravity) + (0.0,) * (gdim - 2))


def delta_W_grav(rho, gravity, phi, dx, line_mass=None, ds_hub=None):
    r"""Minus the virtual work of gravity, -\int \rho g \cdot \varphi dX (inner force f)."""
    g = gravity_vector(gravity, len(phi))
    form = -rho * ufl.inner(g, phi) * dx
    if ds_hub is not None:
        form -= line_mass * ufl.inner(g, phi) * ds_hub
    return form


def slip_velocity(v):
    """Slip of a tread point against the rigid support, its velocity in the support plane
    (m/s): v_x in 2D, the vector (v_x, v_z) in 3D."""
    return v[0] if len(v) == 2 else ufl.as_vector((v[0], v[2]))


def contact_traction(X, u, v, level, modulus, coefficient, regularisation_velocity, law):
    """Traction of the bedding on the tread per reference area (N/m^2 of reference tread):
    (p_t, p_n) in 2D, (p_tx, p_n, p_tz) in 3D."""
    y = X[1] + u[1]
    p_n = contact.bedding_pressure(y, level, modulus)
    s = slip_velocity(v)
    if len(v) == 2:
        p_t = 0.0 * p_n if law == "none" else contact.arctan_friction(
            p_n, s, coefficient, regularisation_velocity)
        return ufl.as_vector((p_t, p_n))
    p_t = 0.0 * s if law == "none" else contact.arctan_friction_vector(
        p_n, s, coefficient, regularisation_velocity)
    return ufl.as_vector((p_t[0], p_n, p_t[1]))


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


def hub_traction(N, u, hub_length, hub_area, loads: AxleLoads):
    """Traction of the axle on the hub boundary per reference length (N/m^2).

    F_G and F_Z are spread uniformly over the hub boundary of the mesh, of reference length
    L = ``hub_length`` (2 pi r_h on the circle; the polygon's, shorter, on a degree-1 mesh), so
    they sum exactly to (F_Z, -F_G). The moment is a follower traction along the current hub
    tangent, t_M = -M / (2 A_h) F T, with T = (N_y, -N_x) the counter-clockwise unit tangent of
    the reference boundary (N its outward normal, pointing into the hub) and A_h =
    ``hub_area`` the area it encloses: F T dS = dx along the boundary, so the resultant is
    exactly zero (a closed integral of dx) and the moment about any point is
    -M/(2 A_h) \oint x x dx = -M A / A_h, A the current hub area: -M while the hub keeps its
    area (clockwise, so that a positive M drives the wheel forward in +x).

    In 3D the hub is a cylinder about z: L is its area, A_h its volume, T = (N_y, -N_x, 0)
    runs round every cross-section z = const, and the same argument per section gives the
    moment -M about z and no resultant; the lateral force adds (0, 0, F_L) / L.
    """
    T = ufl.as_vector((N[1], -N[0]) + (0.0,) * (len(u) - 2))
    F = kinematics.deformation_gradient(u)
    forces = (loads.axle_force, -loads.axle_load) + ((loads.lateral_force,) if len(u) == 3
                                                      else ())
    dead = ufl.as_vector(forces) / hub_length
    follower = -loads.moment / (2.0 * hub_area) * (F * T)
    return dead + follower


def hub_geometry(X, N, centre, ds_hub):
    """UFL forms of the hub boundary's reference length and of the area it encloses,
    1/2 oint (X - c) x T dS = -1/2 int (X - c) . N dS (N points into the hub); in 3D the hub
    cylinder's area and volume (the in-plane components of X - c and N: N_z = 0 on it)."""
    r = X - centre
    return 1.0 * ds_hub, -0.5 * (r[0] * N[0] + r[1] * N[1]) * ds_hub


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
    def create(cls, msh, facet_tags, degree: int, contact_degree: int) -> "Measures":
        dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": degree})
        ds = ufl.Measure("ds", domain=msh, subdomain_data=facet_tags)
        return cls(dx, ds(geometry.HUB, metadata={"quadrature_degree": degree}),
                   ds(geometry.TREAD, metadata={"quadrature_degree": contact_degree}))
