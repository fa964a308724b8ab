"""Dynamics against closed forms: rolling and sliding accelerations, a free spin, rolling to rest,
and the energy audit."""

import math

import numpy as np
import pytest

from conftest import annulus_mass, annulus_polar_inertia, column, simulation, slope
from fenics_rolling import compat

#: The kinds these closed forms hold for: "linear" turns its stress with the body only to first
#: order (tests/test_models.py shows where it departs). The corotational kind's projection
#: keeps the moment of its internal forces zero, so the free spin checks it too.
KINDS = ("nonlinear", "linear-corotational")


@pytest.mark.parametrize("kind", KINDS)
def test_small_moment_rolls_without_slip(kind):
    """Stiff wheel, high friction, small moment: a = M R / (J + m R^2).

    Tolerance 1 % (measured: 0.07 %): the loaded radius is R - delta with delta / R = 0.1 %; the
    Winkler patch's rolling resistance (see the towed/braked test) is ~1 N/m on this stiff bed,
    0.3 % of M / R; the acceleration is the slope of a least-squares line through v1(t), which
    averages the contact vibrations.
    """
    M = 150.0
    sim = simulation(f"model.kind={kind}",
                     "material.young_modulus=1e9", "material.retardation_time=0.0",
                     "bedding.modulus=1e9", "friction.coefficient=1.0", f"loads.moment={M}",
                     "loads.axle_force=0.0",
                     "time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.25")
    sim.run()
    t, v = column(sim, "v1", "drive", t_from=sim.settle_end + 0.06)
    m, J = annulus_mass(sim), annulus_polar_inertia(sim)
    R = sim.scene.wheel.outer_radius
    expected = M * R / (J + m * R * R)
    assert slope(t, v) == pytest.approx(expected, rel=1e-2)
    # and it rolls: the distance travelled equals the loaded radius times the angle turned to
    # 1 % (the contact vibrations make the instantaneous rigid-body slip oscillate about zero)
    _, z1 = column(sim, "z1", "drive")
    _, alpha = column(sim, "alpha", "drive")
    _, z2 = column(sim, "z2", "drive")
    rolled = compat.trapezoid(z2 - sim.scene.bedding.level, alpha)
    assert z1[-1] - z1[0] == pytest.approx(rolled, rel=1e-2)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case", ["towed", "braked"])
def test_towed_and_braked_wheels_roll_at_the_analytic_acceleration(case, kind):
    """Rolling without slip (stiff wheel, high friction):
    towed by F_Z: m a = F_Z + F_T, J a / R = -F_T R  =>  a = F_Z / (m + J / R^2);
    pushed to V and braked by B: a = -B R / (J + m R^2) while it turns.

    The closed forms neglect rolling resistance. On a tangentially rigid Winkler bed the patch
    cannot stick everywhere under rigid rolling (points at depths 0..delta below the support
    line move at omega delta relative to each other), so it slides and dissipates about
    kappa F_N delta / (4 R) per unit distance: 16 N/m at kappa = 3 on k = 1e8 Pa/m, measured
    here as 3 % of the towing force. A stiffer bed (k = 1e9, delta = 0.3 mm) and kappa = 1 bring
    it to ~1 N/m, 0.3 % of the loads below. Tolerance 1 % (measured: towed 0.1 %, braked 0.28 %
    over, both kinds: the rolling resistance), as for the driven case; the implicit braking law
    (omega_reg = nu / R, ``braking``) under-brakes by (2/pi) omega_reg / omega ~ 1e-4 (the
    explicit law of commit 0db0a93, omega_reg = 2 dt B / (pi J), by ~0.7 %: 0.48 % under).
    """
    load = ["loads.axle_force=400.0"] if case == "towed" else \
        ["loads.braking_moment=150.0", "time.initial_speed=0.6"]
    sim = simulation(f"model.kind={kind}",
                     "material.young_modulus=1e9", "material.retardation_time=0.0",
                     "bedding.modulus=1e9", "friction.coefficient=1.0", "loads.moment=0.0",
                     "loads.axle_force=0.0",
                     "time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.25",
                     *load)
    sim.run()
    t, v = column(sim, "v1", "drive", t_from=sim.settle_end + 0.06)
    m, J = annulus_mass(sim), annulus_polar_inertia(sim)
    R = sim.scene.wheel.outer_radius
    if case == "towed":
        expected = sim.scene.loads.axle_force / (m + J / R**2)
    else:
        expected = -sim.scene.loads.braking_moment * R / (J + m * R * R)
        assert np.all(v > 0.1)   # still rolling forward over the fit window
    assert slope(t, v) == pytest.approx(expected, rel=1e-2)


@pytest.mark.parametrize("kind", KINDS)
def test_large_moment_slides_at_coulomb_acceleration(kind):
    """Moment far above kappa N R: the wheel spins and the centre accelerates at a = kappa N / m.

    Momentum balance makes m a = F_T exactly; F_T = kappa N (2/pi) arctan(|s|/nu) with |s| of
    order 0.1-1 m/s, i.e. saturated to 1e-3; N averages the weight. Tolerance 1 % (measured
    0.26 %).
    """
    kappa = 0.3
    sim = simulation(f"model.kind={kind}", f"friction.coefficient={kappa}", "loads.moment=2000.0",
                     "loads.axle_force=0.0", "time.settle_time=0.15", "loads.ramp_time=0.02",
                     "time.drive_time=0.15")
    sim.run()
    t, v = column(sim, "v1", "drive", t_from=sim.settle_end + 0.04)
    loads = sim.scene.loads
    weight = annulus_mass(sim) * loads.gravity + loads.axle_load
    assert loads.moment > 4.0 * kappa * weight * sim.scene.wheel.outer_radius
    assert slope(t, v) == pytest.approx(kappa * weight / annulus_mass(sim), rel=1e-2)
    _, slip = column(sim, "slip_velocity", "drive", t_from=sim.settle_end + 0.04)
    assert np.all(slip < -0.05)   # spinning: negative slip, as in the paper


@pytest.mark.mpi
@pytest.mark.parametrize("kind", KINDS)
def test_free_spin_keeps_angular_momentum(kind):
    """A wheel spinning in free space with Kelvin-Voigt damping keeps its angular momentum.

    The spin starts from the unstretched wheel, so a centrifugal breathing mode is excited and
    damped (strain rate != 0): energy is lost, angular momentum L = I_c omega must not be. The
    damping acts on the Green-strain rate, which vanishes for the rigid rotation itself, so the
    wheel spins on at omega ~ L / I_c of the stretched wheel (stretch ~ rho omega^2 R^2 / E).
    Tolerance 1e-4 on L over one revolution: generalised-alpha is not exactly angular-momentum
    conserving; its error here is O(dt^2) on the breathing mode.
    """
    omega0 = 20.0
    sim = simulation(f"model.kind={kind}", "loads.gravity=0.0", "loads.axle_load=0.0",
                     "loads.moment=0.0",
                     "loads.axle_force=0.0", "wheel.initial_gap=1.0", "loads.ramp_time=0.0",
                     "time.settle_time=0.002", "material.retardation_time=5e-3",
                     "time.drive_time=0.32")
    sim.settle()
    sim.set_rigid_velocity((0.0, 0.0), omega0)
    sim.consistent_acceleration()
    body0 = sim.problem.rigid_body()
    L0 = body0.angular_momentum
    sim.drive()
    body = sim.problem.rigid_body()
    assert sim.rows[-1]["alpha"] > 2.0 * math.pi * 0.95   # one revolution
    assert body.angular_momentum == pytest.approx(L0, rel=1e-4)
    # energy went into damping the breathing mode ...
    assert sim.series.audit.viscous > 0.0
    # ... but the rotation spins on: the best-fit angle turns at the rate L / I_c (two
    # independent measures, the angle from positions, L / I_c from velocities), slowed only by
    # the centrifugal stretch of I_c
    t, alpha = column(sim, "alpha", "drive", t_from=sim.settle_end + 0.16)
    _, omega = column(sim, "omega", "drive", t_from=sim.settle_end + 0.16)
    assert slope(t, alpha) == pytest.approx(np.mean(omega), rel=2e-3)
    assert 0.95 * omega0 < np.mean(omega) < omega0
    assert body.polar_inertia / body0.polar_inertia - 1.0 < 0.05


def test_push_starts_with_the_consistent_acceleration():
    """After a push on the bedding the stored acceleration satisfies momentum balance:
    m a_x = F_T (F_Z = 0 at the drive's start), exactly up to the solve (tolerance 1e-3 of
    F_T / m, which is about kappa g here: the pushed patch slides)."""
    sim = simulation("time.initial_speed=0.5", "loads.moment=0.0", "loads.axle_force=0.0",
                     "time.drive_time=0.0")
    sim.settle()
    p = sim.problem
    mass = p.wheel_mass
    a_x = p.body.vectors["x"].dot(compat.petsc_vector(p.a_n)) / mass
    F_T = p.scalar("tangential_force")
    assert abs(F_T) > 0.5 * sim.weight          # the push makes the patch slide
    assert a_x == pytest.approx(F_T / mass, rel=1e-3)


@pytest.mark.slow
def test_free_rolling_wheel_comes_to_rest():
    """M = B = F_Z = 0 after a push: the visco-elastic wheel stops by itself (paper, end of Sec.
    4). Right after the push the patch adjusts the rolling radius (points below the support
    line slip backwards, friction pushes forward) and the speed rises for ~0.1 s; from then on
    the rolling resistance of the Kelvin-Voigt tyre must make it fall monotonically (means over
    0.1 s windows). That resistance is viscous-like (proportional to the speed), so the decay is
    exponential (time constant ~0.7 s measured here): after 2 s the speed must be below 10 % of
    its peak and the kinetic energy below 1 % of its peak."""
    push = 0.05
    sim = simulation("loads.moment=0.0", "loads.axle_force=0.0", f"time.initial_speed={push}",
                     "material.retardation_time=0.1", "time.drive_time=2.0", "time.dt=5e-3")
    sim.run()
    t, v = column(sim, "v1", "drive")
    windows = np.array([np.mean(v[(t >= t0) & (t < t0 + 0.1)])
                        for t0 in np.arange(t[0], t[-1] - 0.1, 0.1)])
    peak = int(np.argmax(windows))
    assert peak <= 2 and windows[peak] > 0.5 * push
    assert np.all(np.diff(windows[peak:]) < 0.0)
    assert abs(v[-1]) < 0.1 * windows[peak]
    _, kinetic = column(sim, "kinetic_energy", "drive")
    assert kinetic[-1] < 1e-2 * np.max(kinetic)


@pytest.mark.parametrize("kind", KINDS)
def test_energy_audit_balances_over_the_drive(kind):
    """Driven soft wheel with stick/slip: the energy residual over the drive phase stays within
    2 % of the kinetic energy gained plus the Kelvin–Voigt dissipation (measured 0.7 %: -0.040
    J/m against 5.45 + 0.36 J/m), not of the gross work (the moment's 130 J/m, most of which
    F_Z and friction take). The works are booked at the force level, so what remains is the
    integrator's error on the conservative forces and the numerical dissipation of
    generalised-alpha (rho_inf = 0.8) on the contact vibrations. A load 1 % off in magnitude
    would move the residual by 0.3 J/m, five times the bound."""
    sim = simulation(f"model.kind={kind}", "time.drive_time=0.3")
    sim.run()
    drive = [r for r in sim.rows if r["phase"] == "drive"]

    def gained(name):
        return drive[-1][name] - drive[0][name]

    scale = gained("kinetic_energy") + gained("viscous_dissipation")
    assert gained("kinetic_energy") > 1.0
    assert abs(gained("energy_residual")) < 2e-2 * scale
    # dissipation is real and positive, and friction takes most of the input (spinning wheel)
    assert gained("friction_dissipation") > 10.0 * gained("viscous_dissipation") > 0.0


def test_a_free_rolling_tyre_reads_rigid_body_slip_but_its_patch_sticks():
    """Pushed to 0.5 m/s with no moment and no axle force, the soft tyre rolls freely: its
    patch mostly sticks (stick fraction 0.86) and the p_n-weighted patch-mean slip velocity is
    ~0 (measured 1.8e-4 m/s), while the rigid-body slip s = v1 - omega h is positive (measured
    3.3e-3 m/s, 0.65 % of v): the tyre rolls at an effective radius above the centre's height h
    (docs/guide.md, slip_velocity). Asserted: s > 1e-3 m/s and |patch slip| < s / 5."""
    sim = simulation("loads.moment=0.0", "loads.axle_force=0.0", "time.initial_speed=0.5",
                     "time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.15")
    sim.run()
    after = sim.settle_end + 0.05
    _, rigid = column(sim, "slip_velocity", "drive", t_from=after)
    _, patch = column(sim, "patch_slip_velocity", "drive", t_from=after)
    _, stick = column(sim, "stick_fraction", "drive", t_from=after)
    assert np.mean(rigid) > 1e-3
    assert abs(np.mean(patch)) < 0.2 * np.mean(rigid)
    assert np.mean(stick) > 0.5


def test_energy_audit_of_an_impulsive_push_closes_at_the_force_level():
    """A settled wheel pushed to 0.5 m/s (no moment): the push makes the patch chatter
    (sticking points' end-of-step velocities flip from step to step at dt = 2 ms). The audit
    books each force's work f(n+1-alpha_f) . du, so it closes to 10 % of the push's kinetic
    energy over a 0.1 s drive (measured 4.5 %: -1.9 J/m against 43 J/m). Trapezoids of
    end-of-step powers, as before, booked the chatter as 18 J/m of viscous dissipation and
    missed by 54 %. (Booked by work, a dissipative force's share can dip below zero over a
    chattering step: measured -1.0 J/m friction and -0.6 J/m Kelvin-Voigt here.)"""
    sim = simulation("loads.moment=0.0", "loads.axle_force=0.0", "time.initial_speed=0.5",
                     "time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.1")
    sim.run()
    settled = [r for r in sim.rows if r["phase"] == "settle"][-1]
    pushed = sim.rows[-1]["external_work"] - settled["external_work"]
    assert pushed > 40.0
    drift = sim.rows[-1]["energy_residual"] - settled["energy_residual"]
    assert abs(drift) < 0.1 * pushed
