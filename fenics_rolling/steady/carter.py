"""Carter's creep curve (1926) and the steady solver's, for one elastic cylinder on a rigid flat.

With nu near 0.5 the normal and the tangential problems decouple, and for a << R the
tangential traction of a body on a rigid flat is Carter's: a stick zone of half-width c at the
leading edge and slip behind it, with

    F_T / (kappa F_N) = 1 - (1 - |xi| / xi_s)^2,   c / a = 1 - |xi| / xi_s,   xi_s = kappa a / R,

a the Hertz half-width of one elastic body on a rigid flat (plane strain),
a = sqrt(4 F_N R (1 - nu^2) / (pi E)), and xi the creepage measured from the free-rolling state
at the same load: xi = omega / omega_0 - 1, omega_0 the angular velocity at F_T = 0 (an
elastic cylinder rolls freely a little below v / h).

``curve(scene, points)`` finds free rolling by a secant in omega and then the states at
xi / xi_s = ``points``, each by continuation from the one before (``SteadySolver.at``). The
test (``tests/test_carter.py``) and the refinement study (``studies/patch_refinement.py``)
share it.
"""

from __future__ import annotations

import dataclasses
import math
import time

from mpi4py import MPI

from fenics_rolling import compat
from fenics_rolling.steady.solver import SteadySolver


def hertz_half_width(load: float, radius: float, young: float, poisson: float) -> float:
    """a = sqrt(4 F R (1 - nu^2) / (pi E)): one elastic cylinder on a rigid flat (m)."""
    return math.sqrt(4.0 * load * radius * (1.0 - poisson**2) / (math.pi * young))


def carter(r: float) -> float:
    """F_T / (kappa F_N) at xi / xi_s = r (0 <= r <= 1)."""
    return 1.0 - (1.0 - r) ** 2


@dataclasses.dataclass
class Curve:
    """The free-rolling state, omega_0 (rad/s), a (m), xi_s, and per point of xi / xi_s: the
    ratio r, the steady summary and the contact rows (``SteadySolver.contact_rows``); the
    solver's dofs, the wall time of the whole curve (s, setup included) and kappa."""

    free: dict
    omega_0: float
    a: float
    xi_s: float
    points: list
    dofs: int
    seconds: float
    kappa: float = 1.0

    def table(self) -> list[dict]:
        """A row per point: r, F_T/(kappa F_N) and Carter's, c/a and Carter's."""
        rows = []
        kappa = self.kappa
        for r, state, _ in self.points:
            ratio = state["tangential_force"] / (kappa * state["normal_force"])
            c = 0.5 * state["stick_fraction"] * state["contact_length"]
            rows.append({"r": r, "friction_ratio": ratio, "carter_ratio": carter(r),
                         "c_over_a": c / self.a, "carter_c_over_a": 1.0 - r})
        return rows


def curve(scene, points, comm: MPI.Comm = MPI.COMM_WORLD, progress: bool = False) -> Curve:
    """Carter's test on ``scene`` (an arctan law, ``steady.speed`` the speed v): free rolling,
    then xi / xi_s = each of ``points`` (increasing)."""
    start = time.perf_counter()
    speed = scene.steady.speed
    solver = SteadySolver(scene, comm, progress=progress)
    solver.static()
    h = solver.summary()["centre_height"]

    def state(omega):
        solver.at(-omega, speed)
        return solver.summary()

    # free rolling: F_T(omega) is linear near it (the whole patch sticks), a secant
    load = scene.loads.axle_load
    o0, o1 = speed / h, 0.999 * speed / h
    f0, f1 = state(o0)["tangential_force"], state(o1)["tangential_force"]
    free = None
    for _ in range(8):
        o0, f0, o1 = o1, f1, o1 - f1 * (o1 - o0) / (f1 - f0)
        free = state(o1)
        f1 = free["tangential_force"]
        if abs(f1) < 1e-6 * abs(load):
            break
    omega_0 = o1
    w, ma, kappa = scene.wheel, scene.material, scene.friction.coefficient
    a = hertz_half_width(free["normal_force"], w.outer_radius, ma.young_modulus,
                         ma.poisson_ratio)
    xi_s = kappa * a / w.outer_radius
    states = [(r, state(omega_0 * (1.0 + r * xi_s)), solver.contact_rows()) for r in points]
    return Curve(free, omega_0, a, xi_s, states, compat.global_dofs(solver.forms.W),
                 time.perf_counter() - start, kappa)
