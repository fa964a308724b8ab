"""Where the plain ``"linear"`` kind stops being physical, and its one warning.

A rigid rotation read with F ~ I (``linear.spurious_rotation_strain``) strains the body, and the
settled wheel turned by alpha keeps its stress unturned: a spurious torsional spring
k = d^2 U / d alpha^2 (``LinearModel.spurious_rotation_stiffness``, ~R F_N). ``LinearValidity``
sets the angle past which the results are not physical when the drive starts, and warns once
(rank 0, and ``warnings`` in run.json) when the wheel turns past it.
"""

from __future__ import annotations

import logging
import math

logger = logging.getLogger("fenics_rolling.simulation")

#: The "linear" kind warns when its spurious moment exceeds this fraction of the axle's moment.
#: The stability study (studies/stability_map.py) measured its speed error, against
#: linear-corotational, passing 5 % at 0.4 times the angle of a 5 % moment, at M = 1450 and
#: 500 N m/m alike: the net moment that turns the wheel, M - F_T R, is a small part of M. 2 % puts
#: the warning where the speed is 5 % off.
LINEAR_MOMENT_TOLERANCE = 0.02


class LinearValidity:
    """The validity angle of the ``"linear"`` kind and its warning (inactive for other kinds)."""

    def __init__(self, scene, comm):
        self.scene, self.comm = scene, comm
        self.active = scene.model.kind == "linear"
        self.angle: float | None = None
        self.angles: dict[str, float] = {}
        self.spurious_stiffness: float | None = None
        self.warnings: list[str] = []

    def set_angle(self, problem, strain_energy: float) -> None:
        """The smaller of two angles (``validity`` in run.json), at the settled state:

        - *strain*: the spurious strain 1 - cos(alpha) equals the elastic strain of the settled
          wheel, taken as its energy-equivalent uniform strain sqrt(U / (2 (lambda + mu) A)).
        - *moment*: the spurious spring's moment k alpha exceeds ``LINEAR_MOMENT_TOLERANCE`` of
          the axle's moment scale max(|M|, B, |F_Z| R) at alpha = LINEAR_MOMENT_TOLERANCE
          max(...) / k. This first-order error comes first on a driven wheel; with no axle
          moment at all (a free-rolling wheel, whose rolling resistance the spring swamps) the
          angle is 0.
        """
        if not self.active:
            return
        mat, loads = self.scene.material, self.scene.loads
        energy = max(strain_energy, 0.0)
        strain = math.sqrt(energy / (2.0 * (mat.lame_lambda + mat.lame_mu) * problem.area))
        self.spurious_stiffness = problem.model.spurious_rotation_stiffness()
        moment = max(abs(loads.moment), loads.braking_moment,
                     abs(loads.axle_force) * self.scene.wheel.outer_radius)
        self.angles = {"strain": math.acos(max(1.0 - strain, -1.0))}
        if self.spurious_stiffness > 0.0:
            self.angles["moment"] = LINEAR_MOMENT_TOLERANCE * moment / self.spurious_stiffness
        self.angle = min(self.angles.values())

    def check(self, alpha: float, t: float) -> None:
        """Warn once (rank 0) when the wheel has turned past the validity angle."""
        if self.angle is None or abs(alpha) <= self.angle or self.warnings:
            return
        reason = min(self.angles, key=self.angles.get)
        why = ("the spurious strain of a rigid rotation, 1 - cos(alpha), exceeds the elastic "
               "strain of the settled wheel" if reason == "strain" else
               f"the spurious moment of its unturned stress, {self.spurious_stiffness:.3g} "
               f"N m/m per rad, exceeds {LINEAR_MOMENT_TOLERANCE:.0%} of the axle's moment "
               f"max(|M|, B, |F_Z| R)")
        message = (f"model.kind = 'linear': at t = {t:.4g} s the wheel has turned "
                   f"{abs(alpha):.3g} rad, past {self.angle:.3g} rad where {why}; its "
                   f"results are not physical from here on (use 'linear-corotational' or "
                   f"'nonlinear')")
        self.warnings.append(message)
        if self.comm.rank == 0:
            logger.warning(message)
