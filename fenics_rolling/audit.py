"""The energy audit and the time-series row of each step.

Energy audit (per unit width, J/m; J in 3D), cumulative from t = 0, time integrals by the
trapezoidal rule over the accepted steps:
    residual = (K + U + B + V_g)(t) - (K + U + B + V_g)(0) - W_ext + D_visc + D_fric + D_settle,
with K kinetic, U strain, B bedding and V_g gravity energy, W_ext the work of the axle loads (and
of ramping gravity in, and of a push), D_visc the Kelvin–Voigt and D_fric the friction
dissipation, D_settle what the settle damping removed. It is zero for the exact solution;
what remains is time-discretisation error and the numerical dissipation of generalised-alpha.

``TimeSeries.row`` evaluates the rigid-body motion of Eq. (6), the contact forces F_N, F_T and
mu = F_T / F_N, the patch's length and stick fraction, and books the audit, at the stored state.
The columns and their units are ``output.TIMESERIES_COLUMNS`` (README, "Outputs").
"""

from __future__ import annotations

import dataclasses
import math

from fenics_rolling.physics.loads import smooth_ramp


@dataclasses.dataclass
class EnergyAudit:
    """Running sums of the energy audit and the powers at the last accepted step."""

    energy0: float = 0.0
    external_work: float = 0.0
    viscous: float = 0.0
    friction: float = 0.0
    settle: float = 0.0
    last: dict = dataclasses.field(default_factory=dict)

    def book(self, energies: dict, powers: dict, dt: float, ramp: float) -> None:
        """Add one step of length dt: trapezoids of the powers, and the work of gravity's ramp
        (from ``ramp`` at the last step to this one's) on the mean gravity potential."""
        if not self.last:
            self.energy0 = energies["total"]
        else:
            last, half = self.last, 0.5 * dt
            self.external_work += half * (last["external_power"] + powers["external_power"])
            self.external_work += (ramp - last["ramp"]) * 0.5 * (
                last["gravity_potential"] + energies["gravity_potential"])
            self.viscous += half * (last["viscous_power"] + powers["viscous_power"])
            self.friction += half * (last["friction_power"] + powers["friction_power"])
            self.settle += half * (last["settle_power"] + powers["settle_power"])
        self.last = dict(powers, gravity_potential=energies["gravity_potential"], ramp=ramp)

    def residual(self, energies: dict) -> float:
        """Delta E - W + D (J/m)."""
        return (energies["total"] - self.energy0 - self.external_work + self.viscous
                + self.friction + self.settle)


class TimeSeries:
    """The rows of timeseries.csv of one run, with its energy audit and the unwrapped angle."""

    def __init__(self, problem):
        self.problem = problem
        self.scene = problem.scene
        self.audit = EnergyAudit()
        self.alpha_unwrapped = 0.0
        self._alpha_wrapped = 0.0

    def energies(self, t: float) -> dict:
        """Kinetic, strain, bedding and (ramped) gravity energy at the stored state."""
        p = self.problem
        e = {"kinetic_energy": p.kinetic_energy(), "strain_energy": p.scalar("strain_energy"),
             "bedding_energy": p.scalar("bedding_energy"),
             "gravity_potential": p.gravity_potential()}
        e["gravity_energy"] = smooth_ramp(t, self.scene.loads.ramp_time) * e["gravity_potential"]
        e["total"] = (e["kinetic_energy"] + e["strain_energy"] + e["bedding_energy"]
                      + e["gravity_energy"])
        return e

    def powers(self, levels: tuple, kinetic_energy: float) -> dict:
        """Powers at the stored state (W/m) under the load ``levels`` of its time (set into the
        problem's ``loads_now``)."""
        p = self.problem
        p.loads_now.set(*levels)
        powers = {name: p.scalar(name) for name in
                  ("external_power", "viscous_power", "friction_power")}
        powers["settle_power"] = 2.0 * float(p.integrator.settle_damping.value) * kinetic_energy
        return powers

    def restart_powers(self, levels: tuple) -> None:
        """After a push (the state changed without a step): the audit's last powers anew."""
        self.audit.last.update(self.powers(levels, self.problem.kinetic_energy()))

    def row(self, t: float, phase: str, levels: tuple, dt: float, iterations: int,
            retries: int) -> dict:
        """The time-series row of the stored state at t; books the audit's step of length dt.
        ``levels``: the loads at t (the braking moment of the step's rate, as it was applied)."""
        p, sc, audit = self.problem, self.scene, self.audit
        body = p.rigid_body()
        e = self.energies(t)
        powers = self.powers(levels, e["kinetic_energy"])
        audit.book(e, powers, dt, smooth_ramp(t, sc.loads.ramp_time))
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
            "t": t, "phase": phase, "z1": body.centre[0], "z2": body.centre[1],
            "alpha": -self.alpha_unwrapped, "v1": body.velocity[0], "v2": body.velocity[1],
            "omega": omega, "slip_velocity": slip,
            "slip_ratio": slip / reference if reference > 1e-9 else 0.0,
            "normal_force": F_N, "tangential_force": F_T,
            "friction_ratio": F_T / F_N if F_N > 1e-12 * p.force_scale else float("nan"),
            "contact_length": contact,
            "stick_fraction": p.scalar("stick_length") / contact if contact > 0 else float("nan"),
            "moment": float(p.loads_now.moment.value),
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "bedding_energy": e["bedding_energy"], "gravity_energy": e["gravity_energy"],
            "external_work": audit.external_work, "viscous_dissipation": audit.viscous,
            "friction_dissipation": audit.friction, "settle_dissipation": audit.settle,
            "energy_residual": audit.residual(e),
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
