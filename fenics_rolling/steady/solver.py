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
from fenics_rolling.physics.contact import rigid_winkler_half_width, stick_velocity
from fenics_rolling.physics.friction import EXACT
from fenics_rolling.scalar_set import ScalarSet
from fenics_rolling.steady import search
from fenics_rolling.steady.forms import SteadyForms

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

        if scene.mesh.dim != 2:
            raise ValueError("mesh.dim = 3: the steady solver is 2D only (plane strain)")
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
        self._d_moment = compat.create_form(f.d_moment)
        self.A = compat.create_matrix(self.jacobian_form)
        self.b = compat.assemble_vector_new(self._residual)
        self.B_force = compat.assemble_vector_new(compat.create_form(f.d_axle_force))
        self.B_moment = self.b.duplicate()
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix("rolling_steady_")
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType("mumps")
        self.ksp.setFromOptions()
        self._velocity = compat.expression(f.velocity, p.V)
        self._powers = ScalarSet(p.msh, f.power_forms(), comm)    # one JIT module
        self.axle_force = 0.0
        self.moment = 0.0
        #: Newton steps of the converged solves (``newton_iterations`` in the summary): the
        #: accepted ones, fresh or chord; a rejected chord step, retaken with a fresh Jacobian,
        #: counts once, and a solve that failed (a continuation step halved) not at all
        self.iterations = 0
        #: Jacobians factorised (the failed solves' included), and steps taken with a reused
        #: factor (``newton``)
        self.factorisations = self.chord_steps = 0
        self._columns = None     # (Y_f, Y_m, Schur complement) of the current factor
        self._patch = None
        #: (K, C, M) compiled forms of ``stability.matrices``, made on first use
        self.linearised_forms = None
        self._find_gauge_dofs()
        R = self.scene.wheel.outer_radius
        self.penalty = self.scene.material.young_modulus * R
        # tighter than a time step's: the stick zone's stiff friction makes F_T sensitive to it
        self.tolerance = TOLERANCE_FACTOR * self.scene.solver.force_tolerance * p.force_scale

    # -- gauge ---------------------------------------------------------------------------------
    def _find_gauge_dofs(self) -> None:
        """The x-dofs of the topmost and bottommost hub nodes: (owning rank, global index)."""
        W, msh = self.forms.W, self.problem.msh
        sub = W.sub(0).sub(0)
        Vx, _ = sub.collapse()
        facets = self.problem.wheel.facet_tags.find(geometry.HUB)
        dofs, dofs_x = compat.locate_dofs_sub(sub, Vx, msh.topology.dim - 1, facets)
        X = Vx.tabulate_dof_coordinates()[dofs_x]
        owned = W.dofmap.index_map.size_local
        start = W.dofmap.index_map.local_range[0]
        mask = dofs < owned
        self.gauge = []
        for sign in (1.0, -1.0):
            # highest (lowest) y, a tie (a mesh symmetric about x = 0) broken by the larger x,
            # so that every partition picks the same node
            keys = [(round(sign * y, 12), round(x, 12)) for x, y in X[mask, :2]]
            best = max(range(len(keys)), key=keys.__getitem__) if keys else None
            candidates = self.comm.allgather((keys[best], self.comm.rank) if keys else None)
            _, rank = max(c for c in candidates if c is not None)
            local = int(dofs[mask][best]) if rank == self.comm.rank else -1
            self.gauge.append((rank, start + local if local >= 0 else -1, local))

    def _gauge_values(self, vec: PETSc.Vec) -> np.ndarray:
        """C^T v: the two gauge entries of a vector, on every rank."""
        values = np.zeros(2)
        for i, (rank, _, local) in enumerate(self.gauge):
            if rank == self.comm.rank:
                values[i] = vec.array_r[local]
        return self.comm.allreduce(values, op=MPI.SUM)

    def _add_gauge(self, vec: PETSc.Vec, values) -> None:
        for (rank, _, local), value in zip(self.gauge, values):
            if rank == self.comm.rank:
                vec.array[local] += value

    # -- one state -------------------------------------------------------------------------------
    def _set_loads(self, factor: float = 1.0) -> None:
        ld = self.scene.loads
        self.problem.loads.set(factor * ld.axle_load, self.axle_force, self.moment,
                               factor * ld.gravity)

    def _assemble_residual(self) -> float:
        """R + p C C^T x into b; returns |R| (with the gauge's violation)."""
        self._set_loads(self._factor)
        compat.assemble_vector_into(self.b, self._residual)
        x = compat.petsc_vector(self.forms.x)
        gauge = self._gauge_values(x)
        norm = math.sqrt(self.b.norm() ** 2 + (self.penalty * np.linalg.norm(gauge)) ** 2)
        self._add_gauge(self.b, self.penalty * gauge)
        return norm

    def newton(self, factor: float = 1.0) -> int:
        """Newton on (u, Z, F_Z, M) at the current Omega, v; returns the iterations.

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
            loads0 = (self.axle_force, self.moment)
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
            self.axle_force = loads0[0] + step * d_load[0]
            self.moment = loads0[1] + step * d_load[1]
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
        self.axle_force, self.moment = loads0
        self._assemble_residual()

    def _factorise(self) -> None:
        """The Jacobian at the current state, factorised; the responses to the two axle loads
        (Y_f, Y_m) with it and their gauge values (the bordered system's Schur complement)."""
        compat.assemble_matrix_into(self.A, self.jacobian_form)
        for rank, glob, _ in self.gauge:
            if rank == self.comm.rank:
                self.A.setValue(glob, glob, self.penalty, addv=PETSc.InsertMode.ADD_VALUES)
        self.A.assemble()
        compat.assemble_vector_into(self.B_moment, self._d_moment)
        self.ksp.setOperators(self.A)
        Y_f, Y_m = self.B_force.duplicate(), self.B_moment.duplicate()
        self.ksp.solve(self.B_force, Y_f)
        self.ksp.solve(self.B_moment, Y_m)
        schur = np.column_stack([self._gauge_values(Y_f), self._gauge_values(Y_m)])
        self._columns = (Y_f, Y_m, schur)
        self.factorisations += 1

    def _direction(self, x, y, dx) -> np.ndarray:
        """The Newton (or chord) step for the residual in b: dx and the axle loads' (dF_Z, dM),
        which restore the gauge C^T (x + dx) = 0 exactly."""
        Y_f, Y_m, schur = self._columns
        self.b.scale(-1.0)
        self.ksp.solve(self.b, y)
        self.b.scale(-1.0)
        d_load = np.linalg.solve(schur, self._gauge_values(y) + self._gauge_values(x))
        dx.array[:] = y.array - d_load[0] * Y_f.array - d_load[1] * Y_m.array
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
        self.axle_force = self.moment = 0.0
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

    def at(self, omega: float, speed: float, steps: int = 1) -> None:
        """The steady state at (Omega, v) from the current one: a continuation in ``steps``
        equal steps, each halved where Newton fails (down to 1/64 of the first)."""
        om0, v0 = float(self.forms.omega.value), float(self.forms.speed.value)
        saved = (self.forms.x.x.array.copy(), self.axle_force, self.moment)
        s, step = 0.0, 1.0 / steps
        while s < 1.0 - 1e-12:
            t = min(1.0, s + step)
            self.stage = (f"{self.search}continuation to omega = {-omega:.6g} rad/s, "
                          f"v = {speed:.4g} m/s, {t:.0%} of the way")
            self.forms.omega.value = om0 + t * (omega - om0)
            self.forms.speed.value = v0 + t * (speed - v0)
            try:
                self.newton()
            except SteadyDiverged:
                if step < 1.0 / (64 * steps):
                    raise
                self.forms.x.x.array[:], self.axle_force, self.moment = saved
                step *= 0.5
                continue
            saved = (self.forms.x.x.array.copy(), self.axle_force, self.moment)
            s = t

    def solve(self, steady) -> dict:
        """The state that the scene's ``[steady]`` section asks for, from the static one:
        Omega given (``angular_velocity``), or found by a secant on the slip ratio
        (``slip_ratio``) or on the moment (``moment``); returns ``summary()``."""
        self.search = ""
        self.static()
        v, steps = steady.speed, steady.continuation_steps
        height = self.summary()["centre_height"]
        if steady.mode == "angular_velocity":
            self.at(-steady.value, v, steps)
            return self.summary()
        ratio = steady.value if steady.mode == "slip_ratio" else 0.0
        # omega h from the ratio's definition (s = v - omega h over max(|v|, |omega h|))
        omega = (v / (1.0 + ratio) if ratio < 0.0 else v * (1.0 - ratio)) / height
        self.at(-omega, v, steps)
        if steady.mode == "slip_ratio":
            return self.find_slip_ratio(ratio)
        return self.find_moment(steady.value)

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
        """The tread facets in contact, each by its means (the residual's quadrature): rows
        (x - z1, y, p_n, p_t, slip, stick), sorted by x - z1 (+ ahead), gathered on rank 0
        (None elsewhere). Facet means, not nodal values: the slip's derivative D u is
        two-valued at a vertex, and in the stick zone, where p_t/p_n follows s/nu ~ 1e-4 of
        the speed, nodal values alternate between vertex and mid-edge nodes."""
        if self._patch is None:
            Q = compat.vector_space(self.problem.msh, 0, family="DG", dim=6)
            self._patch = (Q, compat.create_form(self.forms.patch_form(Q)))
        Q, form = self._patch
        b = compat.assemble_vector_new(form)
        owned = Q.dofmap.index_map.size_local
        sums = b.array_r.reshape(-1, 6)[:owned]
        b.destroy()
        rows = sums[sums[:, 0] > 0.0]
        means = rows[:, 1:] / rows[:, :1]
        p_n, p_t, slip, x, y = means.T
        hit = p_n > 0.0
        body = self.problem.body.motion(self.problem.u_force, self.problem.v_force)
        nu = self.scene.friction.regularisation_velocity
        stick = np.abs(slip) < stick_velocity(nu)
        local = np.column_stack([x - body.centre[0], y, p_n, p_t, slip, stick])[hit]
        gathered = self.comm.gather(local, root=0)
        if self.comm.rank != 0:
            return None
        rows = np.vstack(gathered)
        return rows[np.argsort(rows[:, 0])]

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
        measures = {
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
        # Python numbers: they go into --set values and JSON (numpy 2's repr names its type)
        return {k: v if isinstance(v, int) else float(v) for k, v in measures.items()}
