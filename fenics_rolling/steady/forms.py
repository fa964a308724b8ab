"""The weak form (5) in the frame of the axle: material flowing through a mesh that does not turn.

The frame translates with the axle at the speed v e_1 and does not rotate; the mesh is the
reference annulus, centred at c, fixed in it. A material point that sits at Y = X - c at t = 0
is at R(Omega t) Y later, so the motion is x = v t e_1 + c + Y + u(Y, t) with u the displacement
of whichever particle is at Y (an Eulerian description of the rotation, Lagrangian of the
deformation). With w = (-Y_2, Y_1) and the derivative along the rotation D f = (Grad f) w
(div w = 0 and w . n = 0 on both circles, so D moves between factors by parts):

- particle velocity  V = v e_1 + u_t + Omega F w,   F w = w + D u;
- acceleration       a = u_tt + 2 Omega D u_t + Omega^2 D(D u) - Omega^2 Y;
- inertia, weakly (the gyroscopic term in its skew form, skew on any mesh; DD u by parts):
  int rho u_tt . du + Omega int rho [(D u_t) . du - u_t . D du] - Omega^2 int rho D u . D du
  - Omega^2 int rho Y . du  (and the same on the hub for the axle mass);
- Kelvin-Voigt on the Green strain rate, E' = sym(F^T Grad(u_t + Omega F w)); Grad(D u) holds
  second derivatives of u, so the derivative along the rotation is carried as a second field
  Z = D u (an L2 projection, int E (Z - D u) . dz = 0, E Young's modulus for the scale) and
  E' = sym(F^T (Grad u_t + Omega (A + Grad Z))), A = Grad w;
- the bedding and the arctan friction of Eq. (9) with the slip s = e_1 . V of the tread point
  against the support (the transient model's ``contact_traction``, given the velocity V), the
  axle loads on the hub (``loads.hub_traction``), gravity: the transient model's own terms.

- streamline upwinding along the tread: in the stick zone the friction is a dashpot
  2 kappa p_n / (pi nu) on s, a first-order transport along the tread ~1e4 times stiffer than
  the tyre, and Galerkin's stick zone oscillates from mesh to mesh. The friction's test
  function is shifted upstream, du + tau Omega D du with tau = ``UPWIND`` h_t / (2 |Omega| R)
  (h_t = mesh.tread_size, or mesh.patch_size where the mesh is refined at the patch), an O(h)
  inconsistency: F_T at 1.5 % overspin on the default wheel
  spreads by 4.2 % and 1.5 % of F_N over UPWIND 0.5 ... 2 at h_t = 1 cm and 5 mm
  (``studies/upwind_convergence.py``). Its power on the particle velocity is a measure of its
  own (``upwind_power``). ``consistent=True`` upwinds the tread's whole boundary equation
  P N = t instead (P N the bulk's first Piola traction, elastic and viscous), which vanishes at
  the exact solution: the spread falls to 2.3 % and 0.40 %. It is not the default: its
  linearisation is not conservative (the undamped frictionless rolling wheel's 474 rad/s pair
  grew at Re lambda = +0.036 1/s, the spinning annulus' Bryan factor moved by 1 %), and the
  stability verdict would inherit that.

Steady rolling is u_t = u_tt = 0: then only the centrifugal term and D are new. The time
derivatives are kept (as Functions that are zero in the steady state) so that the same residual
differentiates into the matrices of the linearised motion: K = dR/du, C = dR/du_t, M = dR/du_tt
(``stability``). The unknown is the mixed function (u, Z) of ``space``.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem

from fenics_rolling import compat
from fenics_rolling.physics import contact, forms, kinematics, loads, materials


#: Factor on the streamline upwinding along the tread (0: Galerkin).
UPWIND = 1.0


def tread_element(mesh) -> float:
    """The tread's element size where the contact is (m): ``mesh.patch_size`` on a mesh refined
    at the patch (exact while the contact stays inside its reach, which the steady summary
    checks), else ``mesh.tread_size``."""
    return mesh.patch_size if mesh.patch else mesh.tread_size


def mixed_space(msh, degree: int) -> fem.FunctionSpace:
    """(u, Z): two vector Lagrange fields of the mesh's degree."""
    return compat.mixed_vector_space(msh, degree, 2)


class SteadyForms:
    """The residual of the axle-frame motion and its derivatives, on a ``RollingProblem``'s mesh
    (its parameters, measures, loads and boundary terms); Omega and v are fem.Constants."""

    def __init__(self, problem, consistent: bool = False):
        """``consistent``: upwind the tread's whole boundary equation P N = t rather than the
        friction's test function alone (module docstring: a study's option, not the
        default)."""
        self.problem = problem
        msh, c, m = problem.msh, problem.params, problem.measures
        gdim = self.gdim = problem.gdim
        self.W = mixed_space(msh, problem.scene.mesh.degree)
        self.x = fem.Function(self.W, name="steady_state")
        #: the displacement's sub-space, collapsed, and its dofs in W's array
        self.displacement_space, dofs = self.W.sub(0).collapse()
        self.displacement_dofs = np.asarray(dofs)
        self.x_t = fem.Function(self.W)      # (u_t, -): zero at a steady state
        self.x_tt = fem.Function(self.W)     # (u_tt, -)
        self.omega = fem.Constant(msh, np.float64(0.0))   # counter-clockwise (y up)
        self.speed = fem.Constant(msh, np.float64(0.0))
        u, z = ufl.split(self.x)
        ut, _ = ufl.split(self.x_t)
        utt, _ = ufl.split(self.x_tt)
        du, dz = ufl.TestFunctions(self.W)
        X = ufl.SpatialCoordinate(msh)
        Y = X - c.centre
        w = ufl.as_vector((-Y[1], Y[0]) + (0.0,) * (gdim - 2))
        A = ufl.grad(w)
        D = lambda f: ufl.grad(f) * w  # noqa: E731
        Om, rho = self.omega, c.density
        e1 = ufl.unit_vector(0, gdim)
        self.u, self.velocity = u, self.speed * e1 + ut + Om * (w + D(u))
        #: the generator of the relabelling F w = w + D u (the wheel turning in place, its
        #: deformation fixed in the frame: a symmetry of the steady problem at any Omega, 0
        #: included) and the velocity it carries at Omega
        self.relabelling = w + D(u)
        self.rotation_velocity = Om * self.relabelling
        dx, ds_hub = m.dx, m.ds_hub

        def inertia(density, measure):
            return density * (ufl.inner(utt, du)
                              + Om * (ufl.inner(D(ut), du) - ufl.inner(ut, D(du)))
                              - Om**2 * ufl.inner(D(u), D(du)) - Om**2 * ufl.inner(Y, du)) * measure

        F = kinematics.deformation_gradient(u)
        E_rate = ufl.sym(F.T * (ufl.grad(ut) + Om * (A + ufl.grad(z))))
        self.viscous_stress = materials.kelvin_voigt_stress(E_rate, c.lame_lambda, c.lame_mu,
                                                            c.retardation_time)
        self.strain_rate = E_rate
        young = fem.Constant(msh, np.float64(problem.scene.material.young_modulus))
        _, hub = problem.boundary_terms(u, self.velocity, du)
        self.traction = traction = forms.contact_traction(
            X, u, self.velocity, c.level, c.modulus, problem.law, problem.support_factor(u))
        # streamline upwinding along the tread: the test function shifted upstream by half an
        # element's transit time, tau = h / (2 |Omega| R)
        self.upwind = fem.Constant(msh, np.float64(UPWIND))
        # h_t and R as Constants: one compile serves every mesh and wheel of a law and degree
        h = fem.Constant(msh, np.float64(tread_element(problem.scene.mesh)))
        radius = fem.Constant(msh, np.float64(problem.scene.wheel.outer_radius))
        tau = self.upwind * h / (2.0 * (abs(Om) * radius + 1e-12))
        N = ufl.FacetNormal(msh)
        S = materials.svk_stress(kinematics.green_strain(u), c.lame_lambda, c.lame_mu)
        # the tread's boundary equation P N - t = 0 (P N: the bulk's traction per reference
        # length, elastic and viscous), or the friction's part -t_x alone
        boundary = (F * (S + self.viscous_stress) * N - traction if consistent
                    else -ufl.as_vector((traction[0],) + (0.0,) * (gdim - 1)))
        bedding = (-ufl.inner(traction, du) + tau * Om * ufl.inner(boundary, D(du))) * m.ds_tread
        # its power on the particle velocity V (D V from Z: D V = Omega (D w + D Z))
        self.upwind_power = tau * Om * Om * ufl.inner(boundary, -Y + D(z)) * m.ds_tread
        self.residual = (inertia(rho, dx) + inertia(c.line_mass, ds_hub)
                         + forms.delta_W_int(u, du, c.lame_lambda, c.lame_mu, dx)
                         + ufl.inner(F * self.viscous_stress, ufl.grad(du)) * dx
                         + forms.delta_W_grav(rho, problem.loads.gravity, du, dx, c.line_mass,
                                              ds_hub)
                         + bedding + hub
                         + young * ufl.inner(z - D(u), dz) * dx)
        trial = ufl.TrialFunction(self.W)
        self.jacobian = ufl.derivative(self.residual, self.x, trial)
        # the residual's derivatives with respect to the two axle unknowns F_Z and M
        self.d_axle_force = -ufl.inner(e1, du) / c.hub_length * ds_hub
        self.d_moment = -ufl.inner(loads.moment_traction(N, u, c.hub_area), du) * ds_hub

    def patch_form(self, Q):
        """Per tread facet (a cell-wise constant test function of the 6-vector space Q): its
        length and the integrals of p_n, p_t, the slip s and the position (x, y) over it, with
        the residual's quadrature, for the facet means of the contact patch."""
        p, m = self.problem, self.problem.measures
        X = ufl.SpatialCoordinate(p.msh)
        traction = self.traction
        x = X + self.u
        values = ufl.as_vector((1.0, traction[1], traction[0], self.velocity[0], x[0], x[1]))
        return ufl.inner(values, ufl.TestFunction(Q)) * m.ds_tread

    def damping_form(self):
        """C = dR/du_t (Kelvin-Voigt, the friction dashpot, the gyroscopic G)."""
        return ufl.derivative(self.residual, self.x_t, ufl.TrialFunction(self.W))

    def mass_form(self):
        """M = dR/du_tt."""
        return ufl.derivative(self.residual, self.x_tt, ufl.TrialFunction(self.W))

    def power_forms(self) -> dict:
        """The scalar measures of a steady state: the powers (W/m) of the viscous dissipation
        int S_v : E', of the elastic stress int S : E' (zero in the continuum, a steady state
        stores no energy: the discretisation's error), of friction int -p_t s and of the
        bedding on the wheel int p_n V_y (zero for a conservative bedding); the contact forces
        F_N, F_T and the patch's measures (the transient model's definitions, ``problem``),
        with the exact particle velocity V."""
        p, m, c = self.problem, self.problem.measures, self.problem.params
        X = ufl.SpatialCoordinate(p.msh)
        traction = self.traction
        S = materials.svk_stress(kinematics.green_strain(self.u), c.lame_lambda, c.lame_mu)
        y = X[1] + self.u[1]
        slip = self.velocity[0]
        hub = loads.hub_traction(ufl.FacetNormal(p.msh), self.u, c.hub_length, c.hub_area,
                                 p.loads)
        x = X + self.u
        rho = c.density
        return {"momentum_x": rho * self.velocity[0] * m.dx,
                "momentum_y": rho * self.velocity[1] * m.dx,
                "angular_momentum": rho * kinematics.cross_2d(x, self.velocity) * m.dx,
                "upwind_power": self.upwind_power,
                "axle_power": ufl.inner(hub, self.velocity) * m.ds_hub,
                "viscous_power": ufl.inner(self.viscous_stress, self.strain_rate) * m.dx,
                "elastic_power": ufl.inner(S, self.strain_rate) * m.dx,
                "friction_power": forms.friction_power(traction, self.velocity) * m.ds_tread,
                "bedding_power": traction[1] * self.velocity[1] * m.ds_tread,
                "normal_force": traction[1] * m.ds_tread,
                "tangential_force": traction[0] * m.ds_tread,
                "pressure_slip": traction[1] * slip * m.ds_tread,
                "contact_length": contact.in_contact(y, c.level) * m.ds_tread,
                "stick_length": p.law.sticking(contact.bedding_pressure(y, c.level, c.modulus),
                                               slip, stick_velocity=c.stick_velocity)
                * m.ds_tread}
