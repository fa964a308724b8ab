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

In 3D (x_1 the heading, x_2 up, x_3 the axle) the same with w = e_3 x Y = (-Y_2, Y_1, 0), the
centrifugal term on Y_perp = (Y_1, Y_2, 0) (Y_3 would be a spurious axial body force), the
slip the vector (V_1, V_3) and the axle moving at v (cos alpha e_1 + sin alpha e_3): the slip
angle alpha (> 0: the centre moves toward +x_3; the support passes at minus that), a
``fem.Constant`` like Omega and v. The hub is held in yaw and camber by two dead moments and
sideways by a lateral force, the multipliers of ``steady.gauges``.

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
from fenics_rolling.scalar_set import ScalarSet
from fenics_rolling.physics import contact, forms, kinematics, loads, materials
from fenics_rolling.steady import gauges
from fenics_rolling.steady.ground import GroundAxes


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
        self.slip_angle = fem.Constant(msh, np.float64(0.0))   # 3D
        self.camber = fem.Constant(msh, np.float64(0.0))       # 3D (``steady.ground``)
        #: the support's axes (3D), None in 2D (the wheel's own)
        self.axes = GroundAxes(self.camber) if gdim == 3 else None
        #: whether the wheel can move sideways (3D, free sides): five multipliers, else two
        self.sideways = gauges.free_sideways(gdim, problem.scene.model.sides)
        #: the dead hub moments about e_1 and e_2 (3D, free sides: ``steady.gauges``)
        self.hub_moments = [fem.Constant(msh, np.float64(0.0)) for _ in range(2)]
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
        heading = e1
        if gdim == 3:
            heading = ufl.cos(self.slip_angle) * e1 + ufl.sin(self.slip_angle) * \
                ufl.unit_vector(2, 3)
        self.u, self.velocity = u, self.speed * heading + ut + Om * (w + D(u))
        Y_perp = ufl.as_vector((Y[0], Y[1]) + (0.0,) * (gdim - 2))
        #: the generator of the relabelling F w = w + D u (the wheel turning in place, its
        #: deformation fixed in the frame: a symmetry of the steady problem at any Omega, 0
        #: included) and the velocity it carries at Omega
        self.relabelling = w + D(u)
        self.rotation_velocity = Om * self.relabelling
        dx, ds_hub = m.dx, m.ds_hub

        def inertia(density, measure):
            return density * (ufl.inner(utt, du)
                              + Om * (ufl.inner(D(ut), du) - ufl.inner(ut, D(du)))
                              - Om**2 * ufl.inner(D(u), D(du))
                              - Om**2 * ufl.inner(Y_perp, du)) * measure

        F = kinematics.deformation_gradient(u)
        E_rate = ufl.sym(F.T * (ufl.grad(ut) + Om * (A + ufl.grad(z))))
        self.viscous_stress = materials.kelvin_voigt_stress(E_rate, c.lame_lambda, c.lame_mu,
                                                            c.retardation_time)
        self.strain_rate = E_rate
        young = fem.Constant(msh, np.float64(problem.scene.material.young_modulus))
        _, hub = problem.boundary_terms(u, self.velocity, du)
        if self.axes is None:
            traction = forms.contact_traction(X, u, self.velocity, c.level, c.modulus,
                                              problem.law, problem.support_factor(u))
            #: the bedding's traction and the velocity in the support's axes (the measures')
            self.ground_traction, self.ground_velocity = traction, self.velocity
            friction = ufl.as_vector((traction[0], 0.0))
            tilt = 0
        else:
            self.ground_traction = self.axes.traction(problem, X, u, self.velocity)
            self.ground_velocity = self.axes.to_ground(self.velocity)
            traction = self.axes.to_wheel(self.ground_traction)
            g = self.ground_traction
            friction = self.axes.to_wheel(ufl.as_vector((g[0], 0.0, g[2])))
            tilt = self.axes.load_tilt(problem, du)
        #: the bedding's traction on the tread in the wheel's axes (the residual's)
        self.traction = traction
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
        # length, elastic and viscous), or the friction's part -t_x alone (in 3D the part in
        # the support's plane)
        boundary = (F * (S + self.viscous_stress) * N - traction if consistent
                    else -friction)
        bedding = (-ufl.inner(traction, du) + tau * Om * ufl.inner(boundary, D(du))) * m.ds_tread
        # its power on the particle velocity V (D V from Z: D V = Omega (D w + D Z))
        self.upwind_power = tau * Om * Om * ufl.inner(boundary, -Y_perp + D(z)) * m.ds_tread
        # the dead hub moments M_k (e_k x Y) / J_k about e_1 and e_2 (``steady.gauges``)
        self.hub_moment_tractions = []
        if gdim == 3:       # (zero with plane-strain sides: one compiled residual for both)
            arms = [ufl.cross(ufl.unit_vector(k, 3), Y) for k in range(2)]
            J = ScalarSet(msh, {k: ufl.inner(a, a) * ds_hub for k, a in enumerate(arms)},
                          msh.comm).evaluate()
            for k, (M, arm) in enumerate(zip(self.hub_moments, arms)):
                self.hub_moment_tractions.append(arm / J[k])
                hub = hub + M * ufl.inner(-arm / J[k], du) * ds_hub
        self.residual = (inertia(rho, dx) + inertia(c.line_mass, ds_hub)
                         + forms.delta_W_int(u, du, c.lame_lambda, c.lame_mu, dx)
                         + ufl.inner(F * self.viscous_stress, ufl.grad(du)) * dx
                         + forms.delta_W_grav(rho, problem.loads.gravity, du, dx, c.line_mass,
                                              ds_hub)
                         + bedding + hub + tilt
                         + young * ufl.inner(z - D(u), dz) * dx)
        trial = ufl.TrialFunction(self.W)
        self.jacobian = ufl.derivative(self.residual, self.x, trial)
        # the residual's derivatives with respect to the axle unknowns (``steady.gauges``)
        self.load_derivatives = [-ufl.inner(e1, du) / c.hub_length * ds_hub,
                                 -ufl.inner(loads.moment_traction(N, u, c.hub_area), du) * ds_hub]
        if self.sideways:
            self.load_derivatives += [-du[2] / c.hub_length * ds_hub] + [
                -ufl.inner(t, du) * ds_hub for t in self.hub_moment_tractions]

    def patch_form(self, Q):
        """Per tread facet (a cell-wise constant test function of the vector space Q, 6
        components in 2D, 9 in 3D): its length (area) and the integrals of p_n, p_t, the slip s
        and the position (x, y) over it, in 3D then p_tz, s_z and z, with the residual's
        quadrature, for the facet means of the contact patch."""
        p, m = self.problem, self.problem.measures
        X = ufl.SpatialCoordinate(p.msh)
        traction, velocity = self.ground_traction, self.ground_velocity
        x = X + self.u
        if self.gdim == 3:
            x = self.axes.to_ground(x)
        values = (1.0, traction[1], traction[0], velocity[0], x[0], x[1])
        if self.gdim == 3:
            values += (traction[2], velocity[2], x[2])
        values = ufl.as_vector(values)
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
        # the bedding's traction and the velocity in the support's axes (3D: e_1, n, t)
        traction, velocity = self.ground_traction, self.ground_velocity
        S = materials.svk_stress(kinematics.green_strain(self.u), c.lame_lambda, c.lame_mu)
        x = X + self.u
        y = x[1] if self.gdim == 2 else self.axes.height(x)
        slip = velocity[0]
        hub = loads.hub_traction(ufl.FacetNormal(p.msh), self.u, c.hub_length, c.hub_area,
                                 p.loads)
        rho = c.density
        lateral = {}
        if self.gdim == 3:
            # the lateral force (along t) and the moments about the contact centre C (the
            # wheel's mid-plane on the support below the centre) of the bedding's traction:
            # about e_1 (overturning) and n (self-aligning)
            a = self.axes
            centre = ufl.as_vector((c.centre[0], c.level / a.n[1], 0.0))
            M_C = ufl.cross(x - centre, self.traction)
            lateral = {"lateral_force": traction[2] * m.ds_tread,
                       "overturning_moment": M_C[0] * m.ds_tread,
                       "aligning_moment": ufl.dot(M_C, a.n) * m.ds_tread,
                       "momentum_z": rho * ufl.dot(self.velocity, a.t) * m.dx}
        return {**lateral, "momentum_x": rho * self.velocity[0] * m.dx,
                "momentum_y": rho * self.velocity[1] * m.dx,
                "angular_momentum": rho * kinematics.cross_2d(x, self.velocity) * m.dx,
                "upwind_power": self.upwind_power,
                "axle_power": ufl.inner(hub, self.velocity) * m.ds_hub,
                "viscous_power": ufl.inner(self.viscous_stress, self.strain_rate) * m.dx,
                "elastic_power": ufl.inner(S, self.strain_rate) * m.dx,
                "friction_power": forms.friction_power(traction, velocity) * m.ds_tread,
                "bedding_power": traction[1] * velocity[1] * m.ds_tread,
                "normal_force": traction[1] * m.ds_tread,
                "tangential_force": traction[0] * m.ds_tread,
                "pressure_slip": traction[1] * slip * m.ds_tread,
                "contact_length": contact.in_contact(y, c.level) * m.ds_tread,
                "stick_length": p.law.sticking(contact.bedding_pressure(y, c.level, c.modulus),
                                               forms.slip_velocity(velocity),
                                               stick_velocity=c.stick_velocity)
                * m.ds_tread}
