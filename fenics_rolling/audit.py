"""The energy audit and the time-series row of each step.

Energy audit (per unit width, J/m; J in 3D), cumulative from t = 0:
    residual = (K + U + V_g)(t) - (K + U + V_g)(0) - W_ext - W_bed + D_visc + D_fric + D_settle,
with K kinetic, U strain and V_g gravity energy at the end of each step, W_ext the work of the
axle loads (and of ramping gravity in, and of a push), W_bed the work of the bedding's normal
pressure on the wheel, D_visc the Kelvin–Voigt and D_fric the friction dissipation, D_settle
what the settle damping removed. The bedding is booked by its work: counted per length of
support (Winkler's springs standing on it, the default) its vertical springs are not the
gradient of their stored energy B = int k g^2 / 2 dx as the tread stretches across them (the
tangentially rigid support takes the difference), so -W_bed differs from the change of B, which
the time series reports beside it (``bedding_energy``).

The works are booked step by step at the level where the residual applies the forces: each
step adds f(u_{n+1-alpha_f}, v_{n+1-alpha_f}, t_{n+1-alpha_f}) . (u_{n+1} - u_n) of the axle
loads, the Kelvin–Voigt stress, the friction and the settle damping (``RollingProblem``'s
"*_work" diagnostics). These are the forces of the discrete momentum balance, so what the
residual leaves is the integrator's own error: the difference of the stored energies' change to
the work of the conservative forces (inertia, elasticity, bedding) over the step, which is the
time-discretisation error and the numerical dissipation of generalised-alpha. (A trapezoid of
end-of-step powers, as before, mixed time levels and could not see a load applied at the
wrong level.)

``TimeSeries.row`` evaluates the rigid-body motion of Eq. (6) and the energies at the stored
state, and the contact forces F_N, F_T, mu = F_T / F_N, the patch's length and stick fraction at
the step's force level: their sum over the steps, F dt, is the impulse the steps applied. The
columns and their units are ``output.TIMESERIES_COLUMNS`` (docs/guide.md, "Outputs").
"""

from __future__ import annotations

import dataclasses
import math

from fenics_rolling.physics.loads import smooth_ramp


@dataclasses.dataclass
class EnergyAudit:
    """Running sums of the energy audit."""

    energy0: float = 0.0
    external_work: float = 0.0
    viscous: float = 0.0
    friction: float = 0.0
    settle: float = 0.0
    bedding: float = 0.0
    ramp: float | None = None           # gravity's ramp at the last booked step
    gravity_potential: float = 0.0      # ... and the gravity potential there

    def book(self, energies: dict, works: dict, ramp: float) -> None:
        """Add one step: the works of its forces (``works``: "external", "bedding", "viscous",
        "friction", "settle", J/m), and the work of gravity's ramp (from ``ramp`` at the last
        step to this one's) on the mean gravity potential."""
        if self.ramp is None:
            self.energy0 = energies["total"]
        else:
            self.external_work += works["external"] + (ramp - self.ramp) * 0.5 * (
                self.gravity_potential + energies["gravity_potential"])
            self.bedding += works["bedding"]
            self.viscous += works["viscous"]
            self.friction += works["friction"]
            self.settle += works["settle"]
        self.ramp, self.gravity_potential = ramp, energies["gravity_potential"]

    def residual(self, energies: dict) -> float:
        """Delta E - W + D (J/m)."""
        return (energies["total"] - self.energy0 - self.external_work - self.bedding
                + self.viscous + self.friction + self.settle)


class TimeSeries:
    """The rows of timeseries.csv of one run, with its energy audit and the unwrapped angle."""

    def __init__(self, problem):
        self.problem = problem
        self.scene = problem.scene
        self.audit = EnergyAudit()
        self.alpha_unwrapped = 0.0
        self._alpha_wrapped = 0.0

    def energies(self, t: float, s: dict) -> dict:
        """Kinetic, strain, bedding and (ramped) gravity energy at the stored state (``s``: the
        problem's ``scalars()``)."""
        p = self.problem
        e = {"kinetic_energy": p.kinetic_energy(), "strain_energy": s["strain_energy"],
             "bedding_energy": s["bedding_energy"],
             "gravity_potential": p.gravity_potential()}
        e["gravity_energy"] = smooth_ramp(t, self.scene.loads.ramp_time) * e["gravity_potential"]
        e["total"] = e["kinetic_energy"] + e["strain_energy"] + e["gravity_energy"]
        return e

    def works(self, s: dict) -> dict:
        """The works of the last step's forces over its increment (J/m; see module doc; ``s``:
        the problem's ``scalars()``)."""
        p = self.problem
        return {"external": s["external_work"], "bedding": s["bedding_work"],
                "viscous": s["viscous_work"],
                "friction": s["friction_work"], "settle": p.settle_work()}

    def row(self, t: float, phase: str, dt: float, iterations: int, retries: int) -> dict:
        """The time-series row of the stored state at t after a step of length dt (the forces
        and works at the step's force level, ``RollingProblem.set_force_level``); books the
        audit. The moment is the one the step applied (at t_{n+1-alpha_f})."""
        p, sc, audit = self.problem, self.scene, self.audit
        body = p.rigid_body()
        s = p.scalars()
        e = self.energies(t, s)
        audit.book(e, self.works(s), smooth_ramp(t, sc.loads.ramp_time))
        # unwrap the best-fit angle; alpha and omega are positive for forward (clockwise) rolling
        jump = body.angle_wrapped - self._alpha_wrapped
        jump -= 2.0 * math.pi * round(jump / (2.0 * math.pi))
        self.alpha_unwrapped += jump
        self._alpha_wrapped = body.angle_wrapped
        omega = -body.omega_z
        height = body.centre[1] - sc.bedding.level
        slip = body.velocity[0] - omega * height
        reference = max(abs(body.velocity[0]), abs(omega * height))
        F_N, F_T, contact = s["normal_force"], s["tangential_force"], s["contact_length"]
        row = {
            "t": t, "phase": phase, "z1": body.centre[0], "z2": body.centre[1],
            "alpha": -self.alpha_unwrapped, "v1": body.velocity[0], "v2": body.velocity[1],
            "omega": omega, "slip_velocity": slip,
            "slip_ratio": slip / reference if reference > 1e-9 else 0.0,
            "patch_slip_velocity": (s["pressure_slip"] / F_N
                                    if F_N > 1e-12 * p.force_scale else float("nan")),
            # the forces' level n+1-alpha_f: t_n + (1 - alpha_f) dt
            "force_time": t - float(p.integrator.alpha_f.value) * dt,
            "normal_force": F_N, "tangential_force": F_T,
            "friction_ratio": F_T / F_N if F_N > 1e-12 * p.force_scale else float("nan"),
            "contact_length": contact,
            "stick_fraction": s["stick_length"] / contact if contact > 0 else float("nan"),
            "moment": float(p.loads.moment.value),
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "bedding_energy": e["bedding_energy"], "gravity_energy": e["gravity_energy"],
            "external_work": audit.external_work, "bedding_work": audit.bedding,
            "viscous_dissipation": audit.viscous,
            "friction_dissipation": audit.friction, "settle_dissipation": audit.settle,
            "energy_residual": audit.residual(e),
            "newton_iterations": iterations, "dt": dt, "retries": retries,
        }
        if len(body.centre) == 3:
            # lateral slip: the rigid motion's velocity along z at the contact point
            # (z1, level, z3): v3 + (omega x r)_z with r = (0, -h, 0)
            row.update({"z3": body.centre[2], "v3": body.velocity[2],
                        "lateral_force": s["lateral_force"],
                        "lateral_slip": body.velocity[2] - body.omega_x * height,
                        "camber": body.camber, "yaw": body.yaw})
        return row
