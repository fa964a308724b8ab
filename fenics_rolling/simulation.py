"""The time loop: settle phase, drive phase; adaptive steps; energy audit.

Phases (paper, Sec. 4):
1. *settle*: from the undeformed wheel just touching the bedding at rest, gravity and the axle
   load F_G are ramped in smoothly over ``loads.ramp_time`` while mass-proportional damping
   (``time.settle_damping``; "auto" adapts it to the measured sink, see
   ``_adapt_settle_damping``) removes the drop's vibration. The phase lasts ``time.settle_time``
   and is extended until the wheel is at rest (F_N = W to 1e-3, kinetic energy negligible), up
   to four times as long. There is no reset of the velocities: under the regularised friction
   law a loaded patch carries its tangential tractions by creeping at |s| << nu, and setting
   v = 0 would release them at once (a snap of the tread at the drive's start). At rest means
   this creeping state, with every velocity far below nu.
2. *drive*: the axle moment M, braking moment B and axle force F_Z are ramped in over
   ``loads.ramp_time``; the slip is an output.

Steps that do not converge are retried with half the step; after a run of easy steps (at most
``EASY_ITERATIONS`` Newton iterations) the step doubles again up to ``time.dt``. A step that
still fails at ``time.dt_min`` or after ``solver.max_retries`` halvings stops the run
(``RunDiverged``).

Energy audit (per unit width, J/m), cumulative from t = 0, time integrals by the trapezoidal rule:
    residual = (K + U + B + V_g)(t) - (K + U + B + V_g)(0) - W_ext + D_visc + D_fric + D_settle,
with K kinetic, U strain, B bedding and V_g gravity energy, W_ext the work of the axle loads (and
of ramping gravity in, and of a push), D_visc the Kelvin–Voigt and D_fric the friction
dissipation, D_settle what the settle damping removed. It is zero for the exact solution;
what remains is time-discretisation error and the numerical dissipation of generalised-alpha.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import resource

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import compat, profiling
from fenics_rolling.linearised import create_problem
from fenics_rolling.scene import Scene

logger = logging.getLogger(__name__)

EASY_ITERATIONS = 4
EASY_STEPS_TO_GROW = 5
#: The wheel is at rest when |F_N - W| <= this times W (the patch keeps creeping at |s| << nu
#: under the regularised law, and the settle damping's drag on that creep is ~1e-4 W) ...
SETTLE_FORCE_TOLERANCE = 1e-3
#: ... and its kinetic energy is below this times W times its sink.
SETTLE_ENERGY_TOLERANCE = 1e-6
#: The settle phase lasts at most this many times time.settle_time.
SETTLE_EXTENSION = 4.0
#: The "linear" kind warns when its spurious moment exceeds this fraction of the axle's moment
#: (``Simulation._set_validity_angle``). The stability study (demos/stability_map.py) measured
#: its speed error, against linear-corotational, passing 5 % at 0.4 times the angle of a 5 %
#: moment, at M = 1450 and 500 N m/m alike: the net moment that turns the wheel, M - F_T R, is
#: a small part of M. 2 % puts the warning where the speed is 5 % off.
LINEAR_MOMENT_TOLERANCE = 0.02


class RunDiverged(RuntimeError):
    """A step failed to converge even at the smallest allowed time step."""


class RunInterrupted(RuntimeError):
    """The run was asked to stop (Ctrl-C or SIGTERM on any rank)."""


def smooth_ramp(t: float, duration: float) -> float:
    """C1 ramp from 0 at t <= 0 to 1 at t >= duration: sin^2(pi t / (2 duration))."""
    if duration <= 0.0:
        return 1.0 if t >= 0.0 else 0.0
    s = min(max(t / duration, 0.0), 1.0)
    return math.sin(0.5 * math.pi * s) ** 2


def rigid_winkler_half_width(load: float, radius: float, modulus: float) -> float:
    """Contact half-width of a rigid cylinder on a Winkler bedding, a = (3 W R / (2 k))^(1/3)."""
    return (3.0 * load * radius / (2.0 * modulus)) ** (1.0 / 3.0)


@dataclasses.dataclass
class Audit:
    """Running sums of the energy audit and the powers at the last accepted step."""

    energy0: float = 0.0
    external_work: float = 0.0
    viscous: float = 0.0
    friction: float = 0.0
    settle: float = 0.0
    last: dict = dataclasses.field(default_factory=dict)


class Simulation:
    """Runs one scene. ``output`` may be None (tests), ``stop_requested`` a callable -> bool."""

    def __init__(self, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD, output=None,
                 probes=None, progress: bool = False, stop_requested=None):
        self.profile = profiling.Profile(comm)
        self.scene = scene
        self.comm = comm
        self.output = output
        self.probes = probes
        self.progress = progress and comm.rank == 0
        self.stop_requested = stop_requested or (lambda: False)
        self.problem = create_problem(scene, comm)
        p, sc = self.problem, scene
        loads = sc.loads
        self.width = sc.width        # 1 in 2D (per metre of width), the tyre's in 3D
        self.weight = (p.wheel_mass + loads.axle_mass) * loads.gravity + loads.axle_load
        self.force_scale = max(self.weight, abs(loads.moment) / sc.wheel.outer_radius,
                               loads.braking_moment / sc.wheel.outer_radius,
                               abs(loads.axle_force), abs(loads.lateral_force),
                               1e-6 * sc.material.young_modulus * sc.wheel.outer_radius
                               * self.width)
        self.solver = p.make_solver(sc.solver.force_tolerance * self.force_scale)
        self.settle_damping = self._settle_damping()
        self.scheme = sc.time.genalpha_parameters()
        p.integrator.set_scheme(*self.scheme)
        p.integrator.inertia.value = 1.0
        self.t = 0.0
        self.dt = sc.time.dt
        self.alpha_unwrapped = 0.0
        self._alpha_wrapped = 0.0
        self.audit = Audit()
        self.stats = {"steps": 0, "newton_iterations": 0, "max_newton_iterations": 0,
                      "retries": 0, "failed_solves": 0}
        self.rows: list[dict] = []
        self.phase = "settle"
        self.settle_imbalance = float("nan")
        self.status = "running"
        self.message = ""
        self._steps_since_output = 0
        self._easy = 0
        self._next_progress = 0.0
        self._mass_solver = None
        self._last_field_time = None
        self.settle_end_actual = scene.time.settle_time
        self._step_omega = 0.0
        self.warnings: list[str] = []
        self.validity_angle: float | None = None
        self.validity: dict[str, float] = {}
        self.spurious_stiffness: float | None = None

    # -- loads and parameters -----------------------------------------------------------------
    def _settle_damping(self) -> float:
        """Initial settle damping: the scene's number, or for "auto" twice the estimated bounce
        frequency of the wheel on the bedding (rigid-cylinder Winkler stiffness 2 k a in series
        with a crude tyre stiffness E' 2a / (R - r_h)). In "auto" mode it is then updated every
        step after the load ramp from the measured sink delta (``_adapt_settle_damping``).
        """
        value = self.scene.time.settle_damping
        if value != "auto":
            return float(value)
        sc = self.scene
        if self.weight <= 0.0:
            return 0.0
        R, rh = sc.wheel.outer_radius, sc.wheel.hub_radius
        # per unit width: the frequency of the 3D tyre is that of its section
        a = rigid_winkler_half_width(self.weight / self.width, R, sc.bedding.modulus)
        k_bedding = 2.0 * sc.bedding.modulus * a
        e_plane = sc.material.young_modulus / (1.0 - sc.material.poisson_ratio**2)
        k_tyre = e_plane * 2.0 * a / (R - rh)
        k = 1.0 / (1.0 / k_bedding + 1.0 / k_tyre)
        return 2.0 * math.sqrt(k * self.width / (self.problem.wheel_mass + sc.loads.axle_mass))

    def _adapt_settle_damping(self, sink: float) -> None:
        """c = 1.6 sqrt(W / (m delta)), from the static-deflection frequency sqrt(W / (m delta)).

        The true bounce frequency lies within about -15 % (soft tyre, measured) and +22 % (rigid
        cylinder on Winkler, W ~ delta^1.5) of it, so the damping ratio stays in 0.65-0.95:
        under-damped rather than creeping, which is the slow way to settle.
        """
        if (self.scene.time.settle_damping != "auto" or self.phase != "settle" or sink <= 0.0
                or self.t < self.scene.loads.ramp_time or self.weight <= 0.0):
            return
        mass = self.problem.wheel_mass + self.scene.loads.axle_mass
        self.settle_damping = 1.6 * math.sqrt(self.weight / (mass * sink))
        self.problem.integrator.settle_damping.value = self.settle_damping

    @property
    def settle_end(self) -> float:
        """Start of the drive phase: time.settle_time, or later if the settle was extended."""
        return self.settle_end_actual

    @property
    def end_time(self) -> float:
        return self.settle_end + self.scene.time.drive_time

    def _omega(self) -> float:
        return -self.problem.rigid_body().omega_z

    def load_levels(self, t: float, omega: float) -> tuple[float, float, float, float, float]:
        """(F_G, F_Z, net moment, gravity, lateral force) at time t; the braking moment uses
        ``omega``.

        B opposes the rotation: -B (2/pi) arctan(omega / omega_reg), evaluated with the rotation
        rate at the start of the step (explicit). Linearised about omega = 0 that is
        J omega' = -(2 B / (pi omega_reg)) omega, stable for dt < pi J omega_reg / B; omega_reg =
        2 dt B / (pi J) keeps a factor 2 of margin (and at least nu / R), and under-brakes a
        wheel turning at omega by (2/pi) omega_reg / omega (0.4 % at 1.6 rad/s, B = 100 N m/m).
        """
        loads, sc = self.scene.loads, self.scene
        weight_ramp = smooth_ramp(t, loads.ramp_time)
        drive_ramp = smooth_ramp(t - self.settle_end, loads.ramp_time) \
            if self.phase == "drive" else 0.0
        moment = loads.moment * drive_ramp
        if loads.braking_moment > 0.0:
            polar = 0.5 * self.problem.wheel_mass * (sc.wheel.outer_radius**2
                                                     + sc.wheel.hub_radius**2)
            omega_reg = max(sc.friction.regularisation_velocity / sc.wheel.outer_radius,
                            2.0 * sc.time.dt * loads.braking_moment / (math.pi * polar))
            moment -= drive_ramp * loads.braking_moment * (2.0 / math.pi) * math.atan(
                omega / omega_reg)
        return (loads.axle_load * weight_ramp, loads.axle_force * drive_ramp, moment,
                loads.gravity * weight_ramp, loads.lateral_force * drive_ramp)

    # -- one step -----------------------------------------------------------------------------
    def _try_step(self, dt: float, omega: float):
        p = self.problem
        alpha_m, alpha_f, beta, gamma = self.scheme
        p.integrator.dt.value = dt
        p.loads.set(*self.load_levels(self.t + (1.0 - alpha_f) * dt, omega))
        u, u_n, v_n, a_n = p.u.x.array, p.u_n.x.array, p.v_n.x.array, p.a_n.x.array
        # Predictor: constant velocity, v_{n+1} = v_n, i.e. a_{n+1} = -(1 - gamma)/gamma a_n. It
        # mispredicts the slip of sticking tread points far less than a_{n+1} = a_n does
        # (median initial drive residual 23 N instead of 95 N; benchmarks/README.md).
        a_pred = -(1.0 - gamma) / gamma * a_n
        u[:] = u_n + dt * v_n + dt * dt * ((0.5 - beta) * a_n + beta * a_pred)
        with self.profile.remainder("solve"):
            result = self.solver.solve()
        self.stats["newton_iterations"] += result.iterations
        if not result.converged:
            self.stats["failed_solves"] += 1
            u[:] = u_n
            return result
        a_new = (u - u_n - dt * v_n) / (beta * dt * dt) - (1.0 - 2.0 * beta) / (2.0 * beta) * a_n
        v_n[:] = v_n + dt * ((1.0 - gamma) * a_n + gamma * a_new)
        a_n[:] = a_new
        u_n[:] = u
        return result

    def _step(self, t_target: float) -> None:
        """Advance to at most ``t_target`` with one accepted step (retrying smaller steps)."""
        omega = self._omega() if self.scene.loads.braking_moment > 0 else 0.0
        self._step_omega = omega
        retries = 0
        while True:
            dt = min(self.dt, t_target - self.t)
            result = self._try_step(dt, omega)
            if result.converged:
                break
            retries += 1
            self.stats["retries"] += 1
            self.dt = 0.5 * dt
            self._easy = 0
            logger.info("step at t=%.6g s failed (reason %d); retrying with dt=%.3g s",
                        self.t, result.reason, self.dt)
            if self.dt < self.scene.time.dt_min or retries > self.scene.solver.max_retries:
                raise RunDiverged(
                    f"Newton did not converge at t = {self.t:.6g} s in phase {self.phase} even "
                    f"with dt = {dt:.3g} s (PETSc reason {result.reason}, residual "
                    f"{result.residual:.3g}); try a smaller time.dt, a larger "
                    f"friction.regularisation_velocity or solver.max_iterations")
        self.t += dt
        self.stats["steps"] += 1
        self.stats["max_newton_iterations"] = max(self.stats["max_newton_iterations"],
                                                  result.iterations)
        if result.iterations <= EASY_ITERATIONS:
            self._easy += 1
            if self._easy >= EASY_STEPS_TO_GROW and self.dt < self.scene.time.dt:
                self.dt = min(2.0 * self.dt, self.scene.time.dt)
                self._easy = 0
        else:
            self._easy = 0
        self._record(dt, result.iterations, retries)

    def consistent_acceleration(self) -> None:
        """Set a_n from the equation of motion at the stored (u_n, v_n): M a = f(u_n, v_n, t).

        With inertia off and alpha_f = 1 the residual evaluates every force at exactly
        u_f = u_n and v_f = v_n (whatever the Newmark velocity of the unknown is), so at
        u = u_n it is -f(u_n, v_n, t); one solve with the mass matrix gives the acceleration.
        """
        p, it = self.problem, self.problem.integrator
        saved = (float(it.inertia.value), self.scheme)
        _, _, beta, gamma = self.scheme
        it.inertia.value = 0.0
        it.set_scheme(0.0, 1.0, beta, gamma)
        it.dt.value = self.scene.time.dt
        p.loads.set(*self.load_levels(self.t, self._omega()))
        p.a_n.x.array[:] = 0.0
        p.u.x.array[:] = p.u_n.x.array
        b = self.solver.b
        p.assemble_residual(b)
        b.scale(-1.0)
        if self._mass_solver is None:
            ksp = PETSc.KSP().create(self.comm)
            ksp.setOperators(p.mass_matrix)
            ksp.setType("preonly")
            ksp.getPC().setType("lu")
            ksp.getPC().setFactorSolverType("mumps")
            self._mass_solver = ksp
        a = compat.petsc_vector(p.a_n)
        self._mass_solver.solve(b, a)
        p.a_n.x.scatter_forward()
        it.inertia.value = saved[0]
        it.set_scheme(*saved[1])

    # -- diagnostics ----------------------------------------------------------------------------
    def _energies(self) -> dict:
        p = self.problem
        ramp = smooth_ramp(self.t, self.scene.loads.ramp_time)
        e = {"kinetic_energy": p.kinetic_energy(), "strain_energy": p.scalar("strain_energy"),
             "bedding_energy": p.scalar("bedding_energy"),
             "gravity_potential": p.gravity_potential()}
        e["gravity_energy"] = ramp * e["gravity_potential"]
        e["total"] = (e["kinetic_energy"] + e["strain_energy"] + e["bedding_energy"]
                      + e["gravity_energy"])
        return e

    def _powers(self, omega: float, kinetic_energy: float) -> dict:
        """Powers at the stored state (W/m); the braking moment is the one of rate ``omega``.

        Also sets ``loads_now`` to the load levels at the stored time.
        """
        p = self.problem
        p.loads_now.set(*self.load_levels(self.t, omega))
        powers = {name: p.scalar(name) for name in
                  ("external_power", "viscous_power", "friction_power")}
        powers["settle_power"] = 2.0 * float(p.integrator.settle_damping.value) * kinetic_energy
        return powers

    def _record(self, dt: float, iterations: int, retries: int) -> None:
        with profiling.timer("rigid-body integrals"):
            row = self._diagnostics(dt, iterations, retries)
        self.rows.append(row)
        self._check_validity(row["alpha"])
        self._adapt_settle_damping(self.scene.reference_centre[1] - row["z2"])
        if self.output is not None:
            with profiling.timer("output"):
                self.output.write_row(row)
                self.output.write_patch(self.t, self.problem.patch_rows(row["z1"]))
                if self.probes is not None:
                    self.output.write_probes(self.t, self.probes.evaluate(self.problem.u_n,
                                                                          self.problem.v_n))
            self._steps_since_output += 1
            if self._steps_since_output >= self.scene.output.every or dt == 0.0:
                self.write_fields()
        if self.progress and self.t >= self._next_progress:
            self._next_progress = self.t + 0.02 * max(self.end_time, 1e-12)
            print(f"  t = {self.t:8.4f} s  {self.phase:6s}  dt = {dt:.2e}  newton = {iterations:2d}"
                  f"  v = {row['v1']:+.4f} m/s  slip = {row['slip_velocity']:+.3e} m/s  "
                  f"F_T/F_N = {row['friction_ratio']:+.3f}", flush=True)

    def _diagnostics(self, dt: float, iterations: int, retries: int) -> dict:
        """The time-series row of the stored state; advances the energy audit by one step."""
        p, sc, audit = self.problem, self.scene, self.audit
        body = p.rigid_body()
        e = self._energies()
        # the braking moment at t_n+1 is the one the step applied (explicit in omega)
        powers = self._powers(self._step_omega, e["kinetic_energy"])
        moment = float(p.loads_now.moment.value)
        ramp = smooth_ramp(self.t, sc.loads.ramp_time)
        if not audit.last:
            audit.energy0 = e["total"]
        else:
            last = audit.last
            half = 0.5 * dt
            audit.external_work += half * (last["external_power"] + powers["external_power"])
            audit.external_work += (ramp - last["ramp"]) * 0.5 * (
                last["gravity_potential"] + e["gravity_potential"])
            audit.viscous += half * (last["viscous_power"] + powers["viscous_power"])
            audit.friction += half * (last["friction_power"] + powers["friction_power"])
            audit.settle += half * (last["settle_power"] + powers["settle_power"])
        audit.last = dict(powers, gravity_potential=e["gravity_potential"], ramp=ramp)

        # unwrap the best-fit angle; alpha and omega are positive for forward (clockwise) rolling
        jump = body.angle_wrapped - self._alpha_wrapped
        jump -= 2.0 * math.pi * round(jump / (2.0 * math.pi))
        self.alpha_unwrapped += jump
        self._alpha_wrapped = body.angle_wrapped
        omega = -body.omega_z
        height = body.centre[1] - sc.bedding.level
        slip = body.velocity[0] - omega * height
        reference = max(abs(body.velocity[0]), abs(omega * height))
        F_N = p.scalar("normal_force")
        F_T = p.scalar("tangential_force")
        contact = p.scalar("contact_length")
        row = {
            "t": self.t, "phase": self.phase, "z1": body.centre[0], "z2": body.centre[1],
            "alpha": -self.alpha_unwrapped, "v1": body.velocity[0], "v2": body.velocity[1],
            "omega": omega, "slip_velocity": slip,
            "slip_ratio": slip / reference if reference > 1e-9 else 0.0,
            "normal_force": F_N, "tangential_force": F_T,
            "friction_ratio": F_T / F_N if F_N > 1e-12 * self.force_scale else float("nan"),
            "contact_length": contact,
            "stick_fraction": p.scalar("stick_length") / contact if contact > 0 else float("nan"),
            "moment": moment,
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "bedding_energy": e["bedding_energy"], "gravity_energy": e["gravity_energy"],
            "external_work": audit.external_work, "viscous_dissipation": audit.viscous,
            "friction_dissipation": audit.friction, "settle_dissipation": audit.settle,
            "energy_residual": (e["total"] - audit.energy0 - audit.external_work
                                + audit.viscous + audit.friction + audit.settle),
            "newton_iterations": iterations, "dt": dt, "retries": retries,
        }
        if len(body.centre) == 3:
            # lateral slip: the rigid motion's velocity along z at the contact point
            # (z1, level, z3): v3 + (omega x r)_z with r = (0, -h, 0)
            row.update({"z3": body.centre[2], "v3": body.velocity[2],
                        "lateral_force": p.scalar("lateral_force"),
                        "lateral_slip": body.velocity[2] - body.omega_x * height,
                        "camber": body.camber, "yaw": body.yaw})
        return row

    def write_fields(self) -> None:
        """Write u, v and the contact pressure at the current time (once per time value)."""
        if self.output is None or self.t == self._last_field_time:
            return
        self._last_field_time = self.t
        self._steps_since_output = 0
        with profiling.timer("output"):
            self.problem.update_pressure()
            self.output.write_fields(self.t, (self.problem.u_n, self.problem.v_n,
                                              self.problem.pressure))

    # -- the run ------------------------------------------------------------------------------
    def set_rigid_velocity(self, velocity: tuple[float, float], omega: float) -> None:
        """Give the body the velocity field of a rigid motion about its mass centre.

        v(X) = velocity + omega_z e_z x (x - z) with omega_z = -omega (omega positive forward,
        clockwise); in 3D v_z = 0. The acceleration is left as is; the change of kinetic energy
        is booked as external work (the push).
        """
        p = self.problem
        gdim = p.gdim
        kinetic_before = p.kinetic_energy()
        centre = p.rigid_body().centre
        coords = p.V.tabulate_dof_coordinates()[:, :2]
        u = p.u_n.x.array.reshape(-1, gdim)
        r = coords + u[:, :2] - np.asarray(centre[:2])
        v = p.v_n.x.array.reshape(-1, gdim)
        v[:, 0] = velocity[0] + omega * r[:, 1]
        v[:, 1] = velocity[1] - omega * r[:, 0]
        v[:, 2:] = 0.0
        self.audit.external_work += p.kinetic_energy() - kinetic_before

    def _set_validity_angle(self) -> None:
        """For the "linear" kind, the rotation beyond which its results are not physical: the
        smaller of two angles (``validity`` in run.json).

        - *strain*: its spurious strain 1 - cos(alpha) (a rigid rotation read with F ~ I, see
          ``linearised.spurious_rotation_strain``) equals the elastic strain of the settled
          wheel, taken as its energy-equivalent uniform strain sqrt(U / (2 (lambda + mu) A)).
        - *moment*: the settled wheel turned by alpha keeps its stress unturned, a spurious
          torsional spring k = d^2 U / d alpha^2 (``spurious_rotation_stiffness``, ~R F_N).
          Its moment k alpha exceeds ``LINEAR_MOMENT_TOLERANCE`` of the axle's moment scale
          max(|M|, B, |F_Z| R) at alpha = LINEAR_MOMENT_TOLERANCE max(...) / k. This
          first-order error comes first on a driven wheel; with no axle moment at all (a
          free-rolling wheel, whose rolling resistance the spring swamps) the angle is 0.
        """
        if self.scene.model.kind != "linear":
            return
        mat, loads = self.scene.material, self.scene.loads
        energy = max(self.rows[-1]["strain_energy"], 0.0)
        strain = math.sqrt(energy / (2.0 * (mat.lame_lambda + mat.lame_mu) * self.problem.area))
        self.spurious_stiffness = self.problem.spurious_rotation_stiffness()
        moment = max(abs(loads.moment), loads.braking_moment,
                     abs(loads.axle_force) * self.scene.wheel.outer_radius)
        self.validity = {"strain": math.acos(max(1.0 - strain, -1.0))}
        if self.spurious_stiffness > 0.0:
            self.validity["moment"] = LINEAR_MOMENT_TOLERANCE * moment / self.spurious_stiffness
        self.validity_angle = min(self.validity.values())

    def _check_validity(self, alpha: float) -> None:
        """Warn once (rank 0) when the "linear" kind turns past its validity angle."""
        if self.validity_angle is None or abs(alpha) <= self.validity_angle or self.warnings:
            return
        reason = min(self.validity, key=self.validity.get)
        why = ("the spurious strain of a rigid rotation, 1 - cos(alpha), exceeds the elastic "
               "strain of the settled wheel" if reason == "strain" else
               f"the spurious moment of its unturned stress, {self.spurious_stiffness:.3g} "
               f"N m/m per rad, exceeds {LINEAR_MOMENT_TOLERANCE:.0%} of the axle's moment "
               f"max(|M|, B, |F_Z| R)")
        message = (f"model.kind = 'linear': at t = {self.t:.4g} s the wheel has turned "
                   f"{abs(alpha):.3g} rad, past {self.validity_angle:.3g} rad where {why}; its "
                   f"results are not physical from here on (use 'linear-corotational' or "
                   f"'nonlinear')")
        self.warnings.append(message)
        if self.comm.rank == 0:
            logger.warning(message)

    def at_rest(self) -> bool:
        """Settled: F_N balances the weight to ``SETTLE_FORCE_TOLERANCE`` and the kinetic
        energy is below ``SETTLE_ENERGY_TOLERANCE`` of W times the sink."""
        row = self.rows[-1]
        sink = max(self.scene.reference_centre[1] - row["z2"], 1e-12)
        return (abs(row["normal_force"] - self.weight) <= SETTLE_FORCE_TOLERANCE * self.weight
                and row["kinetic_energy"] <= SETTLE_ENERGY_TOLERANCE * self.weight * sink)

    def settle(self) -> None:
        """Settle phase, then the optional push of ``time.initial_speed``.

        The settle runs for ``time.settle_time`` and then on, in steps, until the wheel is at
        rest (``at_rest``), for at most ``SETTLE_EXTENSION`` times ``time.settle_time``. A wheel
        that is still not at rest is reported (``settle_force_imbalance`` in run.json, a warning
        in the log), not stopped.
        """
        p = self.problem
        if not self.rows:
            p.integrator.settle_damping.value = self.settle_damping
            self._record(0.0, 0, 0)
        self._advance(self.settle_end)
        if self.weight > 0.0:
            limit = SETTLE_EXTENSION * self.scene.time.settle_time
            while not self.at_rest() and self.t < limit - 1e-12:
                self._advance(min(self.t + 0.1 * self.scene.time.settle_time, limit))
            self.settle_end_actual = self.t
            row = self.rows[-1]
            self.settle_imbalance = (row["normal_force"] - self.weight) / self.weight
            if not self.at_rest():
                self.message = (f"the wheel was not at rest after {self.t:.4g} s of settling "
                                f"(F_N/W - 1 = {self.settle_imbalance:.2e}); increase "
                                f"time.settle_time")
                logger.warning(self.message)
        # The settle damping's force -c M v ends here: the acceleration jumps by +c v (exactly,
        # the damping being mass-proportional). Left stale, generalised-alpha carries the jump
        # into the drive and drops to order 1.5 there; recomputing the whole acceleration from
        # the equation of motion instead would also pick up the step-to-step flip of the
        # sticking tread points' velocities, which at large dt blows the energy up.
        p.a_n.x.array[:] += float(p.integrator.settle_damping.value) * p.v_n.x.array
        p.integrator.settle_damping.value = 0.0
        self.phase = "drive"
        self._set_validity_angle()
        self.dt = self.scene.time.dt
        speed = self.scene.time.initial_speed
        if speed != 0.0:
            height = p.rigid_body().centre[1] - self.scene.bedding.level
            self.set_rigid_velocity((speed, 0.0), speed / height)
            self.consistent_acceleration()
            self.audit.last.update(self._powers(self._omega(), p.kinetic_energy()))

    def drive(self, t_end: float | None = None) -> None:
        """Drive phase up to ``t_end`` (default: the scene's end)."""
        self.phase = "drive"
        self._advance(self.end_time if t_end is None else t_end)

    def run(self) -> None:
        """Run settle and drive; sets ``status``; raises RunDiverged / RunInterrupted."""
        try:
            self.settle()
            self.drive()
            self.status = "completed"
        except RunDiverged as err:
            self.status, self.message = "diverged", str(err)
            raise
        except RunInterrupted as err:
            self.status, self.message = "interrupted", str(err)
            raise
        finally:
            if self.output is not None and self._steps_since_output > 0:
                self.write_fields()

    def _advance(self, t_target: float) -> None:
        eps = 1e-9 * max(self.scene.time.dt, 1e-12)
        while self.t < t_target - eps:
            stop = self.comm.allreduce(1 if self.stop_requested() else 0, op=MPI.MAX)
            if stop:
                raise RunInterrupted(f"interrupted at t = {self.t:.6g} s")
            self._step(t_target)

    # -- summary --------------------------------------------------------------------------------
    def summary(self) -> dict:
        """Numbers for run.json: dofs, Newton statistics, timings, key results."""
        st = self.stats
        steps = max(st["steps"], 1)
        drive = [r for r in self.rows if r["phase"] == "drive"]
        last = self.rows[-1] if self.rows else {}
        profile = self.profile.report(st["steps"])
        seconds = {name: entry["seconds"] for name, entry in profile.items()}
        assembly = seconds["residual assembly"] + seconds["jacobian assembly"]
        solver = assembly + seconds["factorisation"] + seconds["solve"]
        return {
            "status": self.status,
            "message": self.message,
            "processes": self.comm.size,
            "dofs": self.problem.num_dofs,
            "wheel_mass": self.problem.wheel_mass,
            "total_weight": self.weight,
            "settle_damping": self.settle_damping,
            "settle_force_imbalance": self.settle_imbalance,
            "model": self.scene.model.kind,
            "warnings": list(self.warnings),
            "validity_angle": self.validity_angle,
            "validity": dict(self.validity),
            "spurious_rotation_stiffness": self.spurious_stiffness,
            "matrix_assemblies": self.problem.matrix_assemblies,
            "factorisations": getattr(self.solver, "factorisations", None),
            "newton_fallbacks": getattr(self.solver, "fallbacks", None),
            "snes_type": self.solver.type,
            "newton": {
                "steps": st["steps"],
                "iterations": st["newton_iterations"],
                "mean_iterations_per_step": st["newton_iterations"] / steps,
                "max_iterations": st["max_newton_iterations"],
                "retried_steps": st["retries"],
                "failed_solves": st["failed_solves"],
                "snes_reasons": {str(k): v for k, v in sorted(self.solver.reasons.items())},
            },
            # the sections of the profile (s, largest rank) and the solver's cost per step
            "timings": {
                "mesh": seconds["mesh"],
                "jit_and_setup": seconds["jit"],
                "assembly": assembly,
                "factorisation": seconds["factorisation"],
                "solve": seconds["solve"],
                "output": seconds["output"],
                "total": seconds["total"],
                "per_step": solver / steps,
                "wall_per_step": seconds["total"] / steps,
            },
            "profile": profile,
            # peak resident memory of the largest rank (MB; Linux reports ru_maxrss in kB)
            "max_rss_mb_per_rank": self.comm.allreduce(
                resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX),
            "final": {
                "t": last.get("t"), "speed": last.get("v1"), "omega": last.get("omega"),
                "slip_velocity": last.get("slip_velocity"),
                "slip_ratio": last.get("slip_ratio"),
                "energy_residual": last.get("energy_residual"),
                "drive_work": (last.get("external_work", 0.0) - drive[0]["external_work"])
                if drive else 0.0,
            },
        }
