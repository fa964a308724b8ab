"""The time loop: settle phase, drive phase, adaptive steps.

Phases (paper, Sec. 4):
1. *settle*: from the undeformed wheel just touching the bedding at rest, gravity and the axle
   load F_G are ramped in smoothly over ``loads.ramp_time`` while mass-proportional damping
   (``settle.SettleDamping``) removes the drop's vibration. The phase lasts ``time.settle_time``
   and is extended until the wheel is at rest (``settle.at_rest``), up to four times as long.
   There is no reset of the velocities: under the regularised friction law a loaded patch
   carries its tangential tractions by creeping at |s| << nu, and setting v = 0 would release
   them at once (a snap of the tread at the drive's start). At rest means this creeping state.
2. *drive*: the axle moment M, braking moment B and axle force F_Z are ramped in over
   ``loads.ramp_time`` (``physics.loads.LoadSchedule``); the slip is an output.

Steps that do not converge are retried with half the step; after a run of easy steps (at most
``EASY_ITERATIONS`` Newton iterations) the step doubles again up to ``time.dt``. A step that
still fails at ``time.dt_min`` or after ``solver.max_retries`` halvings stops the run
(``RunDiverged``).

Besides convergence, the physics limits the step (``step_control.StepLimit``: the tread's travel
and its nodes' passing frequency).

``Simulation`` receives its problem, solver and recorder (``Simulation.from_scene`` builds them
for a scene); each step's row comes from ``audit.TimeSeries``.
"""

from __future__ import annotations

import logging

import numpy as np
from mpi4py import MPI

from fenics_rolling import models, profiling, settle
from fenics_rolling.audit import TimeSeries
from fenics_rolling.models.validity import LinearValidity
from fenics_rolling.output import Recorder
from fenics_rolling.physics import time_integration
from fenics_rolling.physics.loads import LoadSchedule
from fenics_rolling.scene import Scene
from fenics_rolling.solvers import select
from fenics_rolling.solvers.mass import ConsistentAcceleration
from fenics_rolling.step_control import StepLimit

logger = logging.getLogger(__name__)

EASY_ITERATIONS = 4
EASY_STEPS_TO_GROW = 5
class RunDiverged(RuntimeError):
    """A step failed to converge even at the smallest allowed time step."""


class RunInterrupted(RuntimeError):
    """The run was asked to stop (Ctrl-C or SIGTERM on any rank)."""


class Simulation:
    """Runs one scene's problem with its solver; ``stop_requested`` is a callable -> bool."""

    def __init__(self, scene: Scene, problem, solver, recorder: Recorder | None = None,
                 stop_requested=None, profile: profiling.Profile | None = None,
                 checkpointer=None):
        """``profile``: started before the mesh and the problem were built, so that it holds
        them (a new one otherwise); ``checkpointer``: a ``checkpoint.Checkpointer`` or None."""
        self.profile = profile or profiling.Profile(problem.comm)
        self.scene, self.problem, self.solver = scene, problem, solver
        self.comm = problem.comm
        self.recorder = recorder or Recorder(comm=self.comm)
        self.stop_requested = stop_requested or (lambda: False)
        self.schedule = LoadSchedule(scene.loads, scene.wheel, scene.friction)
        self.damping = settle.SettleDamping(scene, problem)
        self.series = TimeSeries(problem)
        self.validity = LinearValidity(scene, self.comm)
        self.step_limit = StepLimit(scene, self.comm)
        self.option_warnings: list[str] = []
        self.checkpointer = checkpointer
        #: where the run was resumed from checkpoints ({"t", "step"} each)
        self.resumes: list[dict] = []
        self.accelerate = ConsistentAcceleration(problem, solver.b)
        self.scheme = time_integration.genalpha_parameters(scene.time.integrator,
                                                           scene.time.rho_inf)
        problem.integrator.set_scheme(*self.scheme)
        problem.integrator.inertia.value = 1.0
        self.t = 0.0
        self.dt = scene.time.dt
        self.stats = {"steps": 0, "newton_iterations": 0, "max_newton_iterations": 0,
                      "retries": 0, "failed_solves": 0}
        self.rows: list[dict] = []
        self.phase = "settle"
        self.settle_imbalance = float("nan")
        self.status = "running"
        self.message = ""
        self._easy = 0
        self.settle_end = scene.time.settle_time

    @classmethod
    def from_scene(cls, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD,
                   recorder: Recorder | None = None, stop_requested=None) -> "Simulation":
        """Mesh, problem, model and solver of a scene (``models``, ``solvers.select``)."""
        profile = profiling.Profile(comm)
        problem = models.create_problem(scene, comm)
        return cls(scene, problem, select.create_solver(problem), recorder, stop_requested,
                   profile)

    @property
    def weight(self) -> float:
        return self.problem.weight

    @property
    def warnings(self) -> list[str]:
        """The run's warnings: the linear kind's validity, the step limit, PETSc options that
        had no effect (known at the end of the run)."""
        return self.validity.warnings + self.step_limit.warnings() + self.option_warnings

    @property
    def end_time(self) -> float:
        """End of the run: the drive's start (``settle_end``) plus time.drive_time."""
        return self.settle_end + self.scene.time.drive_time

    @property
    def drive_start(self) -> float | None:
        return self.settle_end if self.phase == "drive" else None

    def _omega(self) -> float:
        return -self.problem.rigid_body().omega_z

    def load_levels(self, t: float, omega: float = 0.0) -> tuple:
        """(F_G, F_Z, net moment, gravity, lateral force) at time t in the current phase, the
        braking moment at the rotation rate ``omega`` (none at 0)."""
        return self.schedule.levels(t, self.drive_start, omega)

    # -- one step -----------------------------------------------------------------------------
    def _try_step(self, dt: float):
        """One solve from the predictor; the braking moment at the unknown's rotation rate
        (``braking.ImplicitBrake``, armed for the solve only)."""
        p = self.problem
        _, alpha_f, beta, gamma = self.scheme
        p.integrator.dt.value = dt
        t_force = self.t + (1.0 - alpha_f) * dt
        levels = self.load_levels(t_force)
        p.loads.set(*levels)
        p.brake.arm(self.schedule.braking(t_force, self.drive_start), levels[2],
                    self.schedule.omega_reg)
        u, u_n, v_n, a_n = p.u.x.array, p.u_n.x.array, p.v_n.x.array, p.a_n.x.array
        u[:] = time_integration.predictor(u_n, v_n, a_n, dt, beta, gamma)
        try:
            with profiling.timer("solve"):
                result = self.solver.solve()
        finally:
            p.brake.disarm()
        self.stats["newton_iterations"] += result.iterations
        if not result.converged:
            self.stats["failed_solves"] += 1
            u[:] = u_n
            return result
        old = (u_n.copy(), v_n.copy())
        time_integration.advance(u, u_n, v_n, a_n, dt, beta, gamma)
        p.set_force_level(old, alpha_f)
        p.update_stick_anchor()
        return result

    def _step(self, t_target: float) -> None:
        """Advance to at most ``t_target`` with one accepted step (retrying smaller steps)."""
        omega = self._omega()
        limit = self.step_limit(omega, self.rows[-1]["contact_length"] / self.scene.width,
                                self.t)
        retries = 0
        while True:
            dt = min(self.dt, limit, t_target - self.t)
            result = self._try_step(dt)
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
        """Set a_n from the equation of motion at the stored (u_n, v_n) (``solvers.mass``)."""
        self.accelerate(self.load_levels(self.t, self._omega()), self.scheme,
                        self.scene.time.dt)

    def _record(self, dt: float, iterations: int, retries: int) -> None:
        with profiling.timer("rigid-body integrals"):
            row = self.series.row(self.t, self.phase, dt, iterations, retries)
        self.rows.append(row)
        self.validity.check(row["alpha"], self.t)
        if self.phase == "settle":
            self.damping.adapt(self.t, self.scene.reference_centre[1] - row["z2"])
        self.recorder.record(self.problem, row, self.end_time)
        if self.checkpointer is not None and dt > 0.0:
            self.checkpointer.step(self)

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
        self.series.audit.external_work += p.kinetic_energy() - kinetic_before

    def at_rest(self) -> bool:
        """The last row is at rest (``settle.at_rest``)."""
        return settle.at_rest(self.rows[-1], self.weight, self.scene.reference_centre[1])

    def settle(self) -> None:
        """Settle phase, then the optional push of ``time.initial_speed``.

        The settle runs for ``time.settle_time`` and then on, in steps, until the wheel is at
        rest (``at_rest``), for at most ``settle.SETTLE_EXTENSION`` times ``time.settle_time``.
        A wheel that is still not at rest is reported (``settle_force_imbalance`` in run.json,
        a warning in the log), not stopped.
        """
        p = self.problem
        if not self.rows:
            p.integrator.settle_damping.value = self.damping.value
            p.set_force_level()
            self._record(0.0, 0, 0)
        self._advance(self.settle_end)
        if self.weight > 0.0:
            limit = settle.SETTLE_EXTENSION * self.scene.time.settle_time
            while not self.at_rest() and self.t < limit - 1e-12:
                self._advance(min(self.t + 0.1 * self.scene.time.settle_time, limit))
            self.settle_end = self.t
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
        self.validity.set_angle(p, self.rows[-1]["strain_energy"])
        self.dt = self.scene.time.dt
        speed = self.scene.time.initial_speed
        if speed != 0.0:
            height = p.rigid_body().centre[1] - self.scene.bedding.level
            self.set_rigid_velocity((speed, 0.0), speed / height)
            self.consistent_acceleration()
            p.set_force_level()

    def start_drive_from(self, u: np.ndarray, v: np.ndarray) -> None:
        """Start the drive of a fresh simulation at t = 0 from the state (u, v) (dof arrays of
        the problem's space), without a settle: a steady state's displacement and ground-frame
        velocity (``steady.solver.SteadySolver.update_fields``, the same mesh), so that the
        transient model starts on it and its departure can be measured against the steady
        state's eigenvalues. The loads, the weight's included, ramp from t = 0, so the scene
        needs ``loads.ramp_time = 0`` for them to be on at once; the acceleration follows from
        the equation of motion, the validity angle from this state's strain energy, and the
        exact laws' anchors are set from it."""
        if self.rows or self.t != 0.0:
            raise ValueError("start_drive_from: a fresh simulation only (it has steps already)")
        if self.scene.loads.ramp_time != 0.0:
            raise ValueError(f"start_drive_from: loads.ramp_time = "
                             f"{self.scene.loads.ramp_time}: must be 0 (the weight would ramp "
                             "up from zero, off the state)")
        p = self.problem
        p.u_n.x.array[:] = u
        p.v_n.x.array[:] = v
        p.u.x.array[:] = u
        p.integrator.settle_damping.value = 0.0
        self.settle_end, self.phase, self.dt = self.t, "drive", self.scene.time.dt
        p.set_force_level()
        p.update_stick_anchor()
        self.consistent_acceleration()
        self._record(0.0, 0, 0)
        self.validity.set_angle(p, self.rows[-1]["strain_energy"])

    def drive(self, t_end: float | None = None) -> None:
        """Drive phase up to ``t_end`` (default: the scene's end)."""
        self.phase = "drive"
        self._advance(self.end_time if t_end is None else t_end)

    def run(self) -> None:
        """Run settle and drive (from where a restored checkpoint left off); sets ``status``;
        raises RunDiverged / RunInterrupted. The checkpoint is written where the run stops (all
        ranks agree there; not on a second Ctrl-C, which stops a rank anywhere)."""
        stopped = False
        try:
            if self.phase == "settle":
                self.settle()
            self.drive()
            self.status, stopped = "completed", True
        except RunDiverged as err:
            self.status, self.message, stopped = "diverged", str(err), True
            raise
        except RunInterrupted as err:
            self.status, self.message, stopped = "interrupted", str(err), True
            raise
        finally:
            self.recorder.finish(self.problem, self.t)
            if stopped and self.checkpointer is not None and self.rows:
                self.checkpointer.write(self)
            self.option_warnings = select.unused_options(self.solver)
            if self.comm.rank == 0:
                for line in self.option_warnings:
                    logger.warning(line)

    def _advance(self, t_target: float) -> None:
        eps = 1e-9 * max(self.scene.time.dt, 1e-12)
        while self.t < t_target - eps:
            stop = self.comm.allreduce(1 if self.stop_requested() else 0, op=MPI.MAX)
            if stop:
                raise RunInterrupted(f"interrupted at t = {self.t:.6g} s")
            self._step(t_target)
