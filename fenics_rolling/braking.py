"""The braking moment, implicit in the step's rotation rate.

The brake's law M_B = -B (2/pi) arctan(omega / omega_reg) (``physics.loads.braking_law``,
omega_reg = nu / R) is stiff: dM_B/domega = 2 B / (pi omega_reg) is ~50 times the wheel's
J / dt at B = 150 N m/m, dt = 2 ms on the default wheel, so an explicit evaluation (omega of the step's start) is unstable
unless omega_reg grows with dt, and a wheel braked beyond kappa F_N R then never locks (it
turns at omega_reg tan(pi kappa F_N R / (2 B)), a rate proportional to dt). Here the moment of
a step is that of the rotation rate of the unknown end-of-step state,

    omega(u) = -L(u, v_{n+1}(u)) / I(u),  v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}),

the rigid-body rate of ``rigid_body`` (omega positive forward): ``ImplicitBrake.update`` sets
the moment Constant from the current iterate before every residual assembly
(``RollingProblem.assemble_residual`` and PETSc's residual callback), so that the converged
residual is exactly the implicit one. Its Jacobian is the model's plus the rank-1 term
a g^T: a = (dM_B/domega) m with m = dR/dM, the follower moment's nodal vector at the iterate
(a vector form, ``physics.loads.moment_traction``), and g = domega/du with I held at the
iterate's value (I changes with the strain only). ``CondensedNewton`` adds it to its tangent
(Sherman-Morrison: one more solve with its stored tangent); PETSc's Newton (``snes``) through
a shell Jacobian preconditioned by the assembled one (``NewtonSolver(rank_one=...)``).

The rate is that of the end-of-step state, omega_{n+1}, not of the force level n+1-alpha_f
where the moment acts: holding omega_{n+1-alpha_f} at ~0 leaves omega_{n+1} = -alpha_f /
(1 - alpha_f) omega_n, an alternation decaying by only 0.8 a step at rho_inf = 0.8 (measured
on the locked skid of tests/test_braking.py: omega 0.043, -0.034, 0.027, ... rad/s).
"""

from __future__ import annotations

import ufl
from dolfinx import fem

from fenics_rolling import compat
from fenics_rolling.physics import forms, loads, time_integration


class ImplicitBrake:
    """The braking moment of a step at the rate of the unknown state (module doc).

    ``arm(B, M, omega_reg)`` before a step's solve (B the ramped braking moment, M the rest of
    the net axle moment), ``disarm()`` after it; while armed (and B > 0) ``update`` sets
    ``problem.loads.moment`` to M + M_B(omega_f(u)).
    """

    def __init__(self, problem):
        self.problem = problem
        self.braking = 0.0
        self.drive = 0.0
        self.omega_reg = 0.0
        self._unit_form = None
        self._uf = fem.Function(problem.V)
        self._vf = fem.Function(problem.V)

    @property
    def active(self) -> bool:
        return self.braking > 0.0

    def arm(self, braking: float, drive: float, omega_reg: float) -> None:
        self.braking, self.drive, self.omega_reg = braking, drive, omega_reg

    def disarm(self) -> None:
        self.braking = 0.0

    # -- the rate of the iterate -----------------------------------------------------------------
    def _end_state(self):
        """(u_{n+1}, v_{n+1}) of the current iterate into work Functions (ghosts included)."""
        p = self.problem
        it = p.integrator.values()
        a = time_integration.newmark_acceleration(p.u.x.array, p.u_n.x.array, p.v_n.x.array,
                                                  p.a_n.x.array, it.dt, it.beta)
        self._uf.x.array[:] = p.u.x.array
        self._vf.x.array[:] = time_integration.newmark_velocity(p.v_n.x.array, p.a_n.x.array,
                                                                a, it.dt, it.gamma)
        return it

    def rate(self) -> float:
        """omega_{n+1} of the current iterate (rad/s, positive forward)."""
        self._end_state()
        return -self.problem.body.motion(self._uf, self._vf).omega_z

    def update(self) -> None:
        """The moment Constant from the current iterate (nothing while disarmed)."""
        if not self.active:
            return
        moment, _ = loads.braking_law(self.braking, self.rate(), self.omega_reg)
        self.problem.loads.moment.value = self.drive + moment

    # -- the rank-1 Jacobian term ----------------------------------------------------------------
    def _unit(self):
        """The compiled vector form dR/dM (the hub's follower traction per unit moment)."""
        if self._unit_form is None:
            p = self.problem
            _, u_f, _ = p.time_levels()
            traction = loads.moment_traction(ufl.FacetNormal(p.msh), u_f, p.params.hub_area)
            self._unit_form = compat.create_form(
                forms.delta_W_ext(traction, ufl.TestFunction(p.V), p.measures.ds_hub))
        return self._unit_form

    def rank_one(self):
        """(a, g), PETSc vectors with dR/du = (model's Jacobian) + a g^T at the current iterate,
        constrained dofs zeroed; None while disarmed."""
        if not self.active:
            return None
        p = self.problem
        body = p.body
        it = self._end_state()
        motion = body.motion(self._uf, self._vf)
        omega = -motion.omega_z
        _, slope = loads.braking_law(self.braking, omega, self.omega_reg)
        a = compat.assemble_vector_new(self._unit())
        a.scale(slope)
        p.constrain(a)
        # L = sin.v + (C u).v - m (ubar_x vbar_y - ubar_y vbar_x), u = u_{n+1}, v = v_{n+1}
        uf, vf = compat.petsc_vector(self._uf), compat.petsc_vector(self._vf)
        ubar = [body.dot(axis, self._uf) / body.mass for axis in "xy"]
        vbar = [body.dot(axis, self._vf) / body.mass for axis in "xy"]
        ex, ey = body.vectors["x"], body.vectors["y"]
        dL_dv = body.vectors["sin"].copy()
        work = dL_dv.duplicate()
        body.C_cross.mult(uf, work)
        dL_dv.axpy(1.0, work)
        dL_dv.axpy(-ubar[0], ey)
        dL_dv.axpy(ubar[1], ex)
        dL_du = work
        body.C_cross.multTranspose(vf, dL_du)
        dL_du.axpy(-vbar[1], ex)
        dL_du.axpy(vbar[0], ey)
        # dv_{n+1}/du = gamma / (beta dt)
        g = dL_du
        g.axpy(it.gamma / (it.beta * it.dt), dL_dv)
        g.scale(-1.0 / motion.polar_inertia)
        p.constrain(g)
        dL_dv.destroy()
        return a, g


def sherman_morrison(solve, rhs, out, rank_one) -> None:
    """out = (T + a g^T)^-1 rhs, given ``solve(rhs, out)`` for T and ``rank_one`` = (a, g):
    y = T^-1 rhs, z = T^-1 a, out = y - z (g.y) / (1 + g.z)."""
    solve(rhs, out)
    if rank_one is None:
        return
    a, g = rank_one
    z = out.duplicate()
    solve(a, z)
    out.axpy(-g.dot(out) / (1.0 + g.dot(z)), z)
    z.destroy()
    a.destroy()
    g.destroy()
