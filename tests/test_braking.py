"""The braking moment: implicit in the step's rotation rate, its regularisation free of dt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import annulus_mass, column, simulation, slope

KAPPA = 0.3
KINDS = ("nonlinear", "linear-corotational")


def locked_skid(dt: float, kind: str, *overrides: str):
    """A wheel pushed to 1 m/s and braked by B = 2000 N m/m, 11 kappa m g R: (sim, t, v1,
    omega) over the skid, from 0.04 s after the drive starts (the brake ramped in over 0.02 s)."""
    sim = simulation(f"model.kind={kind}", f"friction.coefficient={KAPPA}", "loads.axle_load=0.0",
                     "loads.moment=0.0", "loads.axle_force=0.0", "loads.braking_moment=2000.0",
                     "time.initial_speed=1.0", f"time.dt={dt}", "time.settle_time=0.1",
                     "loads.ramp_time=0.02", "time.drive_time=0.2", *overrides)
    sim.run()
    t, v = column(sim, "v1", "drive", t_from=sim.settle_end + 0.04)
    _, omega = column(sim, "omega", "drive", t_from=sim.settle_end + 0.04)
    return sim, t, v, omega


@pytest.mark.parametrize("kind", KINDS)
def test_a_wheel_braked_beyond_kappa_N_R_locks_and_skids_at_kappa_g_for_any_dt(kind):
    """B far above kappa F_N R locks the wheel: omega -> 0, and the centre decelerates at
    kappa F_N / m = kappa g (no axle load: F_N = m g on average), at dt and dt/2 alike.

    Momentum balance makes m a = -F_T exactly; the tread slides at ~v against the bed, so the
    arctan friction is saturated to nu / v ~ 1e-4: a = -kappa g to the average of N over the
    window (the wheel's bounce on the bed), 1 % (measured 0.03 %). Locked: the brake holds the
    friction's moment F_T R at omega = omega_reg tan(pi F_T R / (2 B)) = 4.6e-5 rad/s (omega_reg
    = nu / R), omega R = 3e-5 v: below 1e-3 v, and within 10 % of that rate (the moment arm is
    R less the deflection, N bounces). The explicit law of commit 0db0a93 (omega_reg = 2 dt B /
    (pi J)) let it turn at 0.029 rad/s at dt = 2 ms and 0.0146 at 1 ms (omega R = 0.020 v and
    0.010 v): it failed here. The skid at dt and dt/2 decelerates alike to 1e-4 (measured
    3e-6, 7e-6 for linear-corotational) and turns alike to 1 % (measured: omega within
    4.46e-5..4.68e-5 rad/s at both, law 4.63e-5).
    """
    results, rates = {}, {}
    for dt in (2e-3, 1e-3):
        sim, t, v, omega = locked_skid(dt, kind)
        R = sim.scene.wheel.outer_radius
        g = sim.scene.loads.gravity
        m = annulus_mass(sim)
        B = sim.scene.loads.braking_moment
        assert B > 10.0 * KAPPA * m * g * R
        assert np.all(v > 0.2)          # still skidding over the fit window
        results[dt] = -slope(t, v)
        rates[dt] = np.mean(omega)
        omega_reg = sim.scene.friction.regularisation_velocity / R
        held = omega_reg * math.tan(0.5 * math.pi * KAPPA * m * g * R / B)
        print(f"{kind} dt={dt}: deceleration {results[dt]:.6g} m/s^2 (kappa g = "
              f"{KAPPA * g:.6g}), omega {omega.min():.3g}..{omega.max():.3g} rad/s "
              f"(law: {held:.3g}), max |omega| R / v = {np.max(np.abs(omega) * R / v):.3g}")
        assert results[dt] == pytest.approx(KAPPA * g, rel=1e-2)
        assert np.max(np.abs(omega) * R / v) < 1e-3
        assert np.all(np.abs(omega / held - 1.0) < 0.1)
    assert results[2e-3] == pytest.approx(results[1e-3], rel=1e-4)
    assert rates[2e-3] == pytest.approx(rates[1e-3], rel=1e-2)


@pytest.mark.slow
def test_petsc_newton_locks_the_braked_wheel_with_the_brakes_rank_one_jacobian():
    """PETSc's Newton (newtontr) with the brake's rank-1 Jacobian term (a shell Jacobian,
    GMRES preconditioned by the LU of the assembled part) solves the locked skid as the
    condensed solver does: deceleration kappa g to 1 % (measured 0.02 %), omega at the law's
    rate to 10 %. With the term lagged (left out of the Jacobian) it stopped at t = 0.21 s
    (dt_min reached): the lagged iteration diverges where dM_B/domega dt / J >> 1.
    """
    sim, t, v, omega = locked_skid(2e-3, "nonlinear", "solver.snes_type=newtontr")
    R = sim.scene.wheel.outer_radius
    g = sim.scene.loads.gravity
    m = annulus_mass(sim)
    omega_reg = sim.scene.friction.regularisation_velocity / R
    held = omega_reg * math.tan(0.5 * math.pi * KAPPA * m * g * R / sim.scene.loads.braking_moment)
    assert -slope(t, v) == pytest.approx(KAPPA * g, rel=1e-2)
    assert np.all(np.abs(omega / held - 1.0) < 0.1)
