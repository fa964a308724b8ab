"""Steady rolling: the state with u_t = 0 in the frame of the axle (``steady.forms``).

Unknowns: the mixed field (u, Z) and the two axle loads that hold the wheel in the frame, the
longitudinal force F_Z and the moment M. The steady problem is invariant under two motions that
change nothing physical: a horizontal shift of the wheel (the bedding is the same everywhere) and
a rotation of the labels of the material (the annulus is homogeneous: the null vector F w). Two
gauge conditions fix them: the horizontal displacement of the topmost and the bottommost hub
node is zero (the axle stays at the frame's origin, and the hub's mean rotation is zero); F_Z
and M are their multipliers. So with the slip as input (v and Omega given) F_Z and M are
outputs: F_Z = -F_T is the axle force a steady state needs, M the moment that drives it. With
the moment or the slip ratio as input, Omega is found by a bracketed search on M(Omega) or on
the ratio (``search``). A slip ratio always has a state, into full sliding; a moment above
what the law's largest coefficient can transmit (``max_coefficient``) has none.

In 3D the tyre is also held sideways, in yaw and in camber: five multipliers and gauges
(``steady.gauges``), the slip angle and the camber inputs (``steady.forms``, ``steady.ground``);
with ``model.sides = "plane-strain"`` u_z = 0 on the sides and the 2D pair.

The tolerance is ``TOLERANCE_FACTOR`` times a time step's: in the stick zone p_t follows
s / nu with s ~ 1e-4 of the speed, so a residual at the transient's tolerance left F_T uncertain
by 1e-4 (partitions disagreed by that much). The gauge nodes are chosen alike on every
partition (a tie of two nodes at the same height broken by x): on the mesh the relabelling is
not exactly free, and another gauge node moved F_T by 1e-4 too.

Newton on the bordered system [[J, B], [C^T, 0]] (B = dR/d(F_Z, M), C the two gauge rows): J is
singular (at Omega = 0 the horizontal shift is free), so the gauge rows are added to it as a
penalty, J + p C C^T (the augmented Lagrangian: it leaves the solution unchanged, since C^T dx
is prescribed), which is factorised (MUMPS) and solved for the residual and the two columns of
B; a 2 x 2 Schur system gives the loads' updates. The factor is kept while it contracts the
residual (chord steps, ``newton``): on the default scene a steady state took 15 factorisations
and 24 chord steps in 4.0 s, against 36 factorisations in 6.5 s with a fresh Jacobian at every
iteration and the static load in steps (``benchmarks/bench_steady_vs_transient.py``).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import compat, geometry
from fenics_rolling.physics.contact import rigid_winkler_half_width
from fenics_rolling.physics.friction import EXACT
from fenics_rolling.scalar_set import ScalarSet
from fenics_rolling.steady import measures, search
from fenics_rolling.steady.forms import SteadyForms
from fenics_rolling.steady.gauges import Gauges

#: Load factors of the static solve that starts every continuation (Omega = v = 0), where the
#: full load from a rigid cylinder's sink fails (5 Newton iterations on the default wheel).
LOAD_STEPS = (0.25, 0.5, 1.0)
#: Newton's residual tolerance is this times solver.force_tolerance times the weight.
TOLERANCE_FACTOR = 1e-3
#: A chord step (the last factor reused) is kept when it cuts |R| at least this much (0: a
#: fresh Jacobian at every iteration).
REUSE_CONTRACTION = 0.25
#: With progress on, a line at most this often (s of wall time) during the Newton iterations.
PROGRESS_INTERVAL = 3.0


class SteadyDiverged(RuntimeError):
    """Newton did not converge at a continuation point."""


class SteadySolver:
    """Steady rolling states of one scene (2D), reached by continuation from the static one."""

    def __init__(self, scene, comm: MPI.Comm = MPI.COMM_WORLD, progress: bool = False,
                 consistent: bool = False):
        """``consistent``: the upwinding of ``forms.SteadyForms``."""
        from fenics_rolling.models import create_problem

        #: progress lines on rank 0 (stage, Omega, v, Newton iteration, |R|) every few seconds
        self.progress = progress and comm.rank == 0
        self.stage = "static"
        self.search = ""       # what the search for Omega looks for, in the progress lines
        self._said = time.perf_counter()

        if scene.friction.law in EXACT:
            raise ValueError(f"friction.law = {scene.friction.law!r}: the steady solver needs a "
                             "law of the slip velocity alone")
        # the gap is a transient's initial condition; a steady wheel rests on the bedding
        self.scene = dataclasses.replace(scene, wheel=dataclasses.replace(scene.wheel,
                                                                          initial_gap=0.0))
        self.comm = comm
        self.problem = p = create_problem(self.scene, comm)
        self.forms = f = SteadyForms(p, consistent)
        self._residual = compat.create_form(f.residual)
        self.jacobian_form = compat.create_form(f.jacobian)
        #: the residual's derivatives with respect to the multipliers (``steady.gauges``)
        self._load_forms = [compat.create_form(d) for d in f.load_derivatives]
        self.A = compat.create_matrix(self.jacobian_form)
        self.b = compat.assemble_vector_new(self._residual)
        self._load_columns = [self.b.duplicate() for _ in self._load_forms]
        self._sides_bcs()
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix("rolling_steady_")
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        self.ksp.setFromOptions()
        self._velocity = compat.expression(f.velocity, p.V)
        self._powers = ScalarSet(p.msh, f.power_forms(), comm)    # one JIT module
        #: the multipliers' values (``steady.gauges.LOADS_2D`` or ``LOADS_3D``)
        self.loads = np.zeros(len(self._load_forms))
        #: Newton steps of the converged solves (``newton_iterations`` in the summary): the
        #: accepted ones, fresh or chord; a rejected chord step, retaken with a fresh Jacobian,
        #: counts once, and a solve that failed (a continuation step halved) not at all
        self.iterations = 0
        #: Jacobians factorised (the failed solves' included), and steps taken with a reused
        #: factor (``newton``)
        self.factorisations = self.chord_steps = 0
        self._columns = None     # (responses to the loads, Schur complement) of the factor
        self._patch = None
        #: (K, C, M) compiled forms of ``stability.matrices``, made on first use
        self.linearised_forms = None
        self.gauges = Gauges(f, p, comm)
        if f.sideways:
            # the hub's mean rotations: minus the dead moments' columns (constant)
            rows = []
            for column, form in zip(self._load_columns[3:], self._load_forms[3:]):
                compat.assemble_vector_into(column, form)
                rows.append(column.copy())
                rows[-1].scale(-1.0)
            self.gauges.set_vectors(rows)
        R = self.scene.wheel.outer_radius
        self.penalty = self.scene.material.young_modulus * R
        # tighter than a time step's: the stick zone's stiff friction makes F_T sensitive to it
        self.tolerance = TOLERANCE_FACTOR * self.scene.solver.force_tolerance * p.force_scale

    # -- multipliers and constraints -------------------------------------------------------------
    axle_force = property(lambda self: self.loads[0],
                          lambda self, value: self.loads.__setitem__(0, value))
    moment = property(lambda self: self.loads[1],
                      lambda self, value: self.loads.__setitem__(1, value))

    def _sides_bcs(self) -> None:
        """``model.sides = "plane-strain"`` (3D): u_z = 0 on both sides, as the transient
        model's (``problem``): unit rows and columns in J, zero residual and load entries."""
        self.bcs, self.constrained = [], np.zeros(0, dtype=np.int32)
        p = self.problem
        if p.gdim != 3 or self.scene.model.sides != "plane-strain":
            return
        sub = self.forms.W.sub(0).sub(2)
        Vz, _ = sub.collapse()
        facets = p.wheel.facet_tags.find(geometry.SIDES)
        dofs = compat.locate_dofs_sub(sub, Vz, p.msh.topology.dim - 1, facets)
        self.bcs = [fem.dirichletbc(fem.Function(Vz), dofs, sub)]
        owned = self.forms.W.dofmap.index_map.size_local * self.forms.W.dofmap.index_map_bs
        self.constrained = dofs[0][dofs[0] < owned]

    # -- one state -------------------------------------------------------------------------------
    def _set_loads(self, factor: float = 1.0) -> None:
        ld = self.scene.loads
        lateral = self.loads[2] if len(self.loads) > 2 else 0.0
        self.problem.loads.set(factor * ld.axle_load, self.loads[0], self.loads[1],
                               factor * ld.gravity, lateral)
        for constant, value in zip(self.forms.hub_moments, self.loads[3:]):
            constant.value = value

    def _assemble_residual(self) -> float:
        """R + p C C^T x into b; returns |R| (with the gauge's violation)."""
        self._set_loads(self._factor)
        compat.assemble_vector_into(self.b, self._residual)
        self.b.array[self.constrained] = 0.0
        x = compat.petsc_vector(self.forms.x)
        gauge = self.gauges.point_values(x)
        norm = math.sqrt(self.b.norm() ** 2 + (self.penalty * np.linalg.norm(gauge)) ** 2)
        self.gauges.add(self.b, self.penalty * gauge)
        return norm

    def newton(self, factor: float = 1.0) -> int:
        """Newton on (u, Z) and the multipliers at the current Omega, v; returns the
        iterations.

        The factor of the Jacobian is kept between iterations and between calls (a chord step,
        ~1/15 of a fresh one: assembly and factorisation are ~94 % of an iteration) while
        it contracts |R| by at least ``REUSE_CONTRACTION``; a chord step that does worse is
        taken again with a fresh Jacobian, and only a fresh step backtracks. The converged
        state is the same: the test is on the true residual."""
        self._factor = factor
        x = compat.petsc_vector(self.forms.x)
        norm = self._assemble_residual()
        maxit = self.scene.solver.max_iterations
        y, dx, x0 = self.b.duplicate(), self.b.duplicate(), self.b.duplicate()
        for it in range(maxit + 1):
            self._say_progress(it, norm)
            if norm <= self.tolerance:
                self.iterations += it
                return it
            if it == maxit:
                break
            x.copy(x0)
            loads0 = self.loads.copy()
            chord = self._columns is not None and REUSE_CONTRACTION > 0.0
            if chord:
                trial = self._update(x, x0, loads0, y, dx, norm, backtrack=False)
                if trial > REUSE_CONTRACTION * norm and trial > self.tolerance:
                    # the stale factor did not contract enough: back, and a fresh Jacobian
                    self._restore(x, x0, loads0)
                    chord = False
            if not chord:
                self._factorise()
                trial = self._update(x, x0, loads0, y, dx, norm, backtrack=True)
            self.chord_steps += chord
            norm = trial
        raise SteadyDiverged(f"steady: Newton did not converge in {maxit} iterations at "
                             f"Omega = {float(self.forms.omega.value):.6g} rad/s, "
                             f"v = {float(self.forms.speed.value):.6g} m/s (|R| = {norm:.3g}, "
                             f"tolerance {self.tolerance:.3g})")

    def _update(self, x, x0, loads0, y, dx, norm: float, backtrack: bool) -> float:
        """x = x0 + dx, and the loads likewise, dx the step of the current factor for the
        residual at x0 (in b); with ``backtrack`` the step is halved (up to 8 times: the
        bedding's kink can overshoot) until |R| falls. Returns |R|, its residual in b."""
        d_load = self._direction(x0, y, dx)
        step = 1.0
        for _ in range(8):
            x.array[:] = x0.array + step * dx.array
            x.ghostUpdate(PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
            self.loads[:] = loads0 + step * d_load
            trial = self._assemble_residual()
            if (not backtrack or trial < (1.0 - 1e-4 * step) * norm
                    or norm <= 10.0 * self.tolerance):
                break
            step *= 0.5
        return trial

    def _restore(self, x, x0, loads0) -> None:
        """Back to the state x0 and its loads, with its residual in b."""
        x0.copy(x)
        x.ghostUpdate(PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
        self.loads[:] = loads0
        self._assemble_residual()

    def _factorise(self) -> None:
        """The Jacobian at the current state, factorised; the responses to the axle loads
        (the columns B) with it and their gauge values (the bordered system's Schur
        complement)."""
        compat.assemble_matrix_into(self.A, self.jacobian_form, self.bcs)
        self.gauges.add_diagonal(self.A, self.penalty)
        self.A.assemble()
        self.ksp.setOperators(self.A)
        responses = []
        for column, form in zip(self._load_columns, self._load_forms):
            compat.assemble_vector_into(column, form)
            column.array[self.constrained] = 0.0
            responses.append(column.duplicate())
            self.ksp.solve(column, responses[-1])
        schur = np.column_stack([self.gauges.values(y) for y in responses])
        self._columns = (responses, schur)
        self.factorisations += 1

    def _direction(self, x, y, dx) -> np.ndarray:
        """The Newton (or chord) step for the residual in b: dx and the axle loads' steps,
        which restore the gauge C^T (x + dx) = 0 exactly."""
        responses, schur = self._columns
        self.b.scale(-1.0)
        self.ksp.solve(self.b, y)
        self.b.scale(-1.0)
        d_load = np.linalg.solve(schur, self.gauges.values(y) + self.gauges.values(x))
        dx.array[:] = y.array
        for d, response in zip(d_load, responses):
            dx.array[:] -= d * response.array
        return d_load

    def _say_progress(self, iteration: int, norm: float) -> None:
        now = time.perf_counter()
        if not self.progress or now - self._said < PROGRESS_INTERVAL:
            return
        self._said = now
        omega, speed = -float(self.forms.omega.value) + 0.0, float(self.forms.speed.value)
        print(f"fenics-rolling: steady: {self.stage}: omega = {omega:.6g} rad/s, v = {speed:.4g}"
              f" m/s, Newton iteration {iteration} ({self.iterations} so far), |R| = {norm:.3g}"
              f" (tolerance {self.tolerance:.3g})", file=sys.stdout, flush=True)

    # -- continuation ----------------------------------------------------------------------------
    def static(self) -> None:
        """The wheel at rest on the bedding under its weight and F_G (Omega = v = 0), from a
        rigid cylinder's sink: at the full load, or in ``LOAD_STEPS`` where that fails."""
        try:
            self._static((1.0,))
        except SteadyDiverged:
            self._static(LOAD_STEPS)

    def _static(self, factors) -> None:
        sc, p = self.scene, self.problem
        self.forms.omega.value, self.forms.speed.value = 0.0, 0.0
        self.loads[:] = 0.0
        u = self.forms.x.x.array
        u[:] = 0.0
        V0, dofs = self.forms.W.sub(0).sub(1).collapse()
        for factor in factors:
            self.stage = f"static, load factor {factor:g}"
            if self.forms.x.x.array.any():
                self.newton(factor)
                continue
            a = rigid_winkler_half_width(factor * p.weight, sc.wheel.outer_radius,
                                         sc.bedding.modulus)
            u[np.asarray(dofs)] = -0.5 * a * a / sc.wheel.outer_radius
            self.newton(factor)

    def go_to(self, omega: float, speed: float, steps: int) -> None:
        """Continue from the current state to (Omega, v) in ``steps`` equal steps."""
        om0, v0 = float(self.forms.omega.value), float(self.forms.speed.value)
        for k in range(1, steps + 1):
            s = k / steps
            self.forms.omega.value = om0 + s * (omega - om0)
            self.forms.speed.value = v0 + s * (speed - v0)
            self.newton()

    def at(self, omega: float, speed: float, steps: int = 1,
           slip_angle: float | None = None, camber: float | None = None) -> None:
        """The steady state at (Omega, v) (and the slip angle and camber, 3D) from the
        current one: a continuation in ``steps`` equal steps, each halved where Newton fails
        (down to 1/64 of the first)."""
        f = self.forms
        om0, v0 = float(f.omega.value), float(f.speed.value)
        a0, g0 = float(f.slip_angle.value), float(f.camber.value)
        a1 = a0 if slip_angle is None else slip_angle
        g1 = g0 if camber is None else camber
        saved = (self.forms.x.x.array.copy(), self.loads.copy())
        s, step = 0.0, 1.0 / steps
        while s < 1.0 - 1e-12:
            t = min(1.0, s + step)
            angle = (f", slip angle {a1:.4g} rad" if a1 != a0 else "") + (
                f", camber {g1:.4g} rad" if g1 != g0 else "")
            self.stage = (f"{self.search}continuation to omega = {-omega:.6g} rad/s, "
                          f"v = {speed:.4g} m/s{angle}, {t:.0%} of the way")
            self.forms.omega.value = om0 + t * (omega - om0)
            self.forms.speed.value = v0 + t * (speed - v0)
            self.forms.slip_angle.value = a0 + t * (a1 - a0)
            self.forms.camber.value = g0 + t * (g1 - g0)
            try:
                self.newton()
            except SteadyDiverged:
                if step < 1.0 / (64 * steps):
                    raise
                self.forms.x.x.array[:], self.loads[:] = saved
                step *= 0.5
                continue
            saved = (self.forms.x.x.array.copy(), self.loads.copy())
            s = t

    def solve(self, steady) -> dict:
        """The state that the scene's ``[steady]`` section asks for, from the static one:
        Omega given (``angular_velocity``), or found by a secant on the slip ratio
        (``slip_ratio``) or on the moment (``moment``); returns ``summary()``. In 3D the slip
        angle and then the camber are continued last, from the straight rolling state (at
        v = 0 the angle has no meaning), and the search for Omega keeps them."""
        self.search = ""
        self.static()
        v, steps = steady.speed, steady.continuation_steps
        alpha = steady.slip_angle
        height = self.summary()["centre_height"]
        if steady.mode == "angular_velocity":
            self.at(-steady.value, v, steps)
            self._turn(-steady.value, v, steady)
            return self.summary()
        ratio = steady.value if steady.mode == "slip_ratio" else 0.0
        # omega h from the ratio's definition (s = v_1 - omega h over max(|v_1|, |omega h|),
        # v_1 = v cos alpha the centre's velocity along the heading)
        v1 = v * math.cos(alpha)
        omega = (v1 / (1.0 + ratio) if ratio < 0.0 else v1 * (1.0 - ratio)) / height
        self.at(-omega, v, steps)
        self._turn(-omega, v, steady)
        if steady.mode == "slip_ratio":
            return self.find_slip_ratio(ratio)
        return self.find_moment(steady.value)

    def _turn(self, omega: float, speed: float, steady) -> None:
        """The slip angle, then the camber, continued from the current state (3D)."""
        steps = steady.continuation_steps
        if steady.slip_angle != 0.0:
            self.at(omega, speed, steps, slip_angle=steady.slip_angle)
        if steady.camber != 0.0:
            self.at(omega, speed, steps, camber=steady.camber)

    def find_slip_ratio(self, ratio: float) -> dict:
        """The state of the given slip ratio at the current v (``search.for_slip_ratio``)."""
        return search.for_slip_ratio(self, ratio)

    def find_moment(self, moment: float) -> dict:
        """The state of the given axle moment at the current v (``search.for_moment``)."""
        return search.for_moment(self, moment)

    def max_coefficient(self) -> float:
        """The law's largest friction coefficient (``search.max_coefficient``)."""
        return search.max_coefficient(self.scene.friction)

    # -- measures --------------------------------------------------------------------------------
    def contact_rows(self) -> np.ndarray | None:
        """The tread facets in contact by their means, on rank 0 (``measures.contact_rows``)."""
        return measures.contact_rows(self)

    def update_fields(self) -> None:
        """The displacement and the particle velocity (ground frame) into the problem's
        u_force, v_force, where its diagnostics (forces, patch rows, rigid body) read them."""
        p = self.problem
        f = self.forms
        u0 = fem.Function(f.displacement_space)
        u0.x.array[:] = f.x.x.array[f.displacement_dofs]
        p.u_force.interpolate(u0)
        p.v_force.interpolate(self._velocity)
        p.u_n.x.array[:] = p.u_force.x.array
        p.v_n.x.array[:] = p.v_force.x.array
        p.du.x.array[:] = 0.0
        self._set_loads()

    def summary(self) -> dict:
        """The steady state's measures (the time series' definitions; SI units, per metre)."""
        p, sc = self.problem, self.scene
        self.update_fields()
        m = self._powers.evaluate()
        # the rigid body of Eq. (6) as the time series has it, with the exact velocity V (a
        # nodal interpolation of V = v e_1 + Omega F w would depend on the partition)
        body = p.body.motion(p.u_force, p.v_force)
        mass = p.wheel_mass
        velocity = (m["momentum_x"] / mass, m["momentum_y"] / mass)
        z = body.centre
        spin = m["angular_momentum"] - mass * (z[0] * velocity[1] - z[1] * velocity[0])
        omega = -spin / body.polar_inertia
        height = z[1] - sc.bedding.level
        speed = float(self.forms.speed.value)
        slip = velocity[0] - omega * height
        reference = max(abs(velocity[0]), abs(omega * height))
        F_N, F_T, contact = m["normal_force"], m["tangential_force"], m["contact_length"]
        Om = float(self.forms.omega.value)
        values = {
            "speed": speed, "angular_velocity": -Om, "rigid_body_angular_velocity": omega,
            "centre_height": height, "slip_velocity": slip,
            "slip_ratio": slip / reference if reference > 1e-12 else 0.0,
            "patch_slip_velocity": m["pressure_slip"] / F_N if F_N > 0 else float("nan"),
            "moment": self.moment, "normal_force": F_N, "tangential_force": F_T,
            "friction_ratio": F_T / F_N if F_N > 0 else float("nan"),
            "axle_force": self.axle_force, "contact_length": contact,
            "stick_fraction": m["stick_length"] / contact if contact > 0 else 0.0,
            "axle_power": m["axle_power"],
            **{k: m[k] for k in ("viscous_power", "elastic_power", "friction_power",
                                 "upwind_power", "bedding_power")},
            "newton_iterations": self.iterations,
        }
        if "lateral_force" in m:
            values.update(measures.lateral(self, m, F_N, F_T))
        # Python numbers: they go into --set values and JSON (numpy 2's repr names its type)
        return {k: v if isinstance(v, int) else float(v) for k, v in values.items()}
