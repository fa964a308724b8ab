"""The settle phase's mass-proportional damping, and when the settled wheel is at rest.

The wheel starts undeformed and at rest, just touching the bedding; gravity and F_G are ramped
in while a mass-proportional damping c removes the drop's vibration (a numerical device, not in
the paper: it is switched off for the drive). In "auto" mode c adapts each step to the measured
sink delta (``SettleDamping.adapt``). The settle ends at rest (``at_rest``): F_N = W to
``SETTLE_FORCE_TOLERANCE`` and the kinetic energy below ``SETTLE_ENERGY_TOLERANCE`` W delta.
"""

from __future__ import annotations

import math

from fenics_rolling.physics.contact import rigid_winkler_half_width

#: The wheel is at rest when |F_N - W| <= this times W (the patch keeps creeping at |s| << nu
#: under the regularised law, and the settle damping's drag on that creep is ~1e-4 W) ...
SETTLE_FORCE_TOLERANCE = 1e-3
#: ... and its kinetic energy is below this times W times its sink.
SETTLE_ENERGY_TOLERANCE = 1e-6
#: The settle phase lasts at most this many times time.settle_time.
SETTLE_EXTENSION = 4.0


class SettleDamping:
    """The settle damping c (1/s): the scene's number, or "auto" (estimated, then adapted)."""

    def __init__(self, scene, problem):
        self.scene, self.problem = scene, problem
        self.value = self._initial()

    def _initial(self) -> float:
        """The scene's number, or for "auto" twice the estimated bounce frequency of the wheel
        on the bedding (rigid-cylinder Winkler stiffness 2 k a in series with a crude tyre
        stiffness E' 2a / (R - r_h))."""
        value = self.scene.time.settle_damping
        if value != "auto":
            return float(value)
        sc, weight = self.scene, self.problem.weight
        if weight <= 0.0:
            return 0.0
        R, rh = sc.wheel.outer_radius, sc.wheel.hub_radius
        # per unit width: the frequency of the 3D tyre is that of its section
        a = rigid_winkler_half_width(weight / sc.width, R, sc.bedding.modulus)
        k_bedding = 2.0 * sc.bedding.modulus * a
        e_plane = sc.material.young_modulus / (1.0 - sc.material.poisson_ratio**2)
        k_tyre = e_plane * 2.0 * a / (R - rh)
        k = 1.0 / (1.0 / k_bedding + 1.0 / k_tyre)
        return 2.0 * math.sqrt(k * sc.width / (self.problem.wheel_mass + sc.loads.axle_mass))

    def adapt(self, t: float, sink: float) -> None:
        """c = 1.6 sqrt(W / (m delta)), from the static-deflection frequency sqrt(W / (m delta)),
        after the load ramp, in "auto" mode; set into the problem's integrator.

        The true bounce frequency lies within about -15 % (soft tyre, measured) and +22 % (rigid
        cylinder on Winkler, W ~ delta^1.5) of it, so the damping ratio stays in 0.65-0.95:
        under-damped rather than creeping, which is the slow way to settle.
        """
        weight = self.problem.weight
        if (self.scene.time.settle_damping != "auto" or sink <= 0.0
                or t < self.scene.loads.ramp_time or weight <= 0.0):
            return
        mass = self.problem.wheel_mass + self.scene.loads.axle_mass
        self.value = 1.6 * math.sqrt(weight / (mass * sink))
        self.problem.integrator.settle_damping.value = self.value


def at_rest(row: dict, weight: float, reference_height: float) -> bool:
    """Settled: F_N balances the weight to ``SETTLE_FORCE_TOLERANCE`` and the kinetic energy is
    below ``SETTLE_ENERGY_TOLERANCE`` of W times the sink (from ``reference_height``)."""
    sink = max(reference_height - row["z2"], 1e-12)
    return (abs(row["normal_force"] - weight) <= SETTLE_FORCE_TOLERANCE * weight
            and row["kinetic_energy"] <= SETTLE_ENERGY_TOLERANCE * weight * sink)
