"""The search for Omega where the input is the slip ratio or the axle moment (``solver``).

The steady solver takes Omega and v as given; with the slip ratio or the moment as input, Omega
is found by a bracketed search on the ratio or on M(Omega): steps of at most ``MAX_RATE_STEP``
of the rolling rate until the target is bracketed, then false position (Illinois). A slip ratio
always has a state, through saturation into full sliding (F_T = kappa(s) F_N, the moment
follows); a moment above what the law's largest coefficient can transmit (``max_coefficient``)
has none (``NoSteadyState``).
"""

from __future__ import annotations

import math

from fenics_rolling.physics.friction import VELOCITY_DEPENDENT

#: The search for Omega changes it by at most this fraction of |Omega| + v/R per step.
MAX_RATE_STEP = 0.02
#: |F_T/F_N| above this times kappa: the friction is saturated (the creep curve is flat).
SATURATED = 0.995


class NoSteadyState(RuntimeError):
    """No state with the requested slip ratio or moment was found."""


def for_slip_ratio(solver, ratio: float) -> dict:
    """The state of the given slip ratio at the current v, Omega found from the solver's
    current state; returns ``summary()``. A prescribed slip always has a steady state, through
    saturation into full sliding (F_T = kappa(s) F_N, the moment follows): no saturation
    test here."""
    return secant(solver, lambda m: m["slip_ratio"], ratio, 1e-6 + 1e-4 * abs(ratio),
                  saturates=False, name="slip ratio")


def for_moment(solver, moment: float) -> dict:
    """The state of the given axle moment at the current v, Omega found from the solver's
    current state; returns ``summary()``, or NoSteadyState where the friction saturates short of
    it (``max_coefficient``)."""
    scale = solver.problem.weight * solver.scene.wheel.outer_radius
    return secant(solver, lambda m: m["moment"], moment, 1e-6 * scale, name="moment")


def max_coefficient(f) -> float:
    """The largest friction coefficient of the law: kappa, or max(kappa_k, kappa_s) for the
    Stribeck laws (on the rising branch, kappa_s > kappa_k, a moment above kappa_k F_N h
    but below kappa_s F_N h has a state); 0 without friction."""
    if f.law == "none":
        return 0.0
    if f.law in VELOCITY_DEPENDENT:
        return max(f.coefficient, f.static_coefficient)
    return f.coefficient


def secant(solver, measure, target: float, tolerance: float, max_steps: int = 40,
           saturates: bool = True, name: str = "target") -> dict:
    """Omega such that ``measure(summary())`` = target, from the current state: steps of
    at most ``MAX_RATE_STEP`` (|Omega| + v/R) (a secant, or doubling probes while the
    measure is flat) until the target is bracketed, then false position with the
    Illinois rule inside the bracket, which converges however steep or flat the curve."""
    R = solver.scene.wheel.outer_radius
    v = float(solver.forms.speed.value)
    # standing (v = Omega = 0) the friction's own rate nu / R sets the scale of Omega
    nu = solver.scene.friction.regularisation_velocity
    limit = MAX_RATE_STEP * (abs(float(solver.forms.omega.value)) + abs(v) / R) + nu / R
    m = solver.summary()
    om, f = float(solver.forms.omega.value), measure(m) - target
    prev = None                      # (Omega, f) of the last state
    bracket = None                   # [(Omega, f), (Omega, f)] with f of both signs
    probe = 1e-3 * limit
    for step in range(max_steps):
        solver.search = (f"search for the {name} {target:.6g} (step {step + 1}, now "
                       f"{f + target:.6g}): ")
        if abs(f) <= tolerance:
            solver.search = ""
            return m
        if bracket is not None:
            (a, fa), (b, fb) = bracket
            new = b - fb * (b - a) / (fb - fa)
        elif prev is None or f == prev[1]:
            new = om + probe
        else:
            slope = (f - prev[1]) / (om - prev[0])
            new = om - f / slope if slope != 0.0 else om + probe
            if (new - om) * slope * f > 0.0:     # walking uphill: probe the other way
                new = om - math.copysign(abs(probe), f * slope)
            new = om + max(-limit, min(limit, new - om))
            probe = 2.0 * (new - om)
        prev = (om, f)
        om = new
        solver.at(om, v)
        m = solver.summary()
        f = measure(m) - target
        kappa = max_coefficient(solver.scene.friction)
        if saturates and bracket is None and abs(m["friction_ratio"]) > SATURATED * kappa \
                and f * prev[1] > 0.0 and abs(f) >= abs(prev[1]) * (1.0 - 1e-3):
            raise NoSteadyState(
                f"steady: no steady state: the friction is saturated (F_T/F_N = "
                f"{m['friction_ratio']:.4f}, kappa = {kappa:g}) at {f + target:.6g}, short of"
                f" the target {target:.6g}: a moment above what friction can transmit, "
                f"about kappa F_N h = {kappa * m['normal_force'] * m['centre_height']:.6g}, "
                "has no steady state (the wheel spins up)")
        if bracket is not None:
            (a, fa), (b, fb) = bracket
            if f * fb < 0.0:
                bracket = [(b, fb), (om, f)]
            else:
                bracket = [(a, 0.5 * fa), (om, f)]     # Illinois: halve the stale end
        elif f * prev[1] < 0.0:
            bracket = [prev, (om, f)]
    raise NoSteadyState(
        f"steady: no steady state found for this target ({target:.6g}): after {max_steps} "
        f"steps it is {f + target:.6g} at angular_velocity {-om:.6g} rad/s "
        f"(friction ratio {m['friction_ratio']:.4g}; a moment above what friction can "
        f"transmit, kappa F_N h, has no steady state)")
