"""The friction laws (``physics.friction``): exact Coulomb's return mapping and its history, the
Stribeck laws, and runs against closed forms: rolling without slip, sliding at kappa N / m, a
locked wheel pushed until it slides, the arctan law's convergence to exact Coulomb (pointwise,
in sliding, and the analysis of ``studies/regularisation.py``). Serial = 2 ranks with the stick anchors:
tests/test_cli.py and tests/test_checkpoint.py; 3D: tests/test_wheel_3d.py."""

import math
import subprocess
import sys

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI

from conftest import (ROOT, SUBPROCESS_ENV, annulus_mass, annulus_polar_inertia, column,
                      simulation, slope)
from fenics_rolling.physics.friction import FrictionLaw

MSH = mesh.create_unit_square(MPI.COMM_SELF, 1, 1)


def value(expr) -> float:
    """A spatially constant UFL expression's value (its integral over the unit square)."""
    return fem.assemble_scalar(fem.form(expr * ufl.dx(domain=MSH,
                                                      metadata={"quadrature_degree": 1})))


def law(name, kappa=0.4, static=0.4, v_s=0.01, nu=1e-4, k_t=1e10):
    return FrictionLaw(name, kappa, static, v_s, nu, k_t)


@pytest.mark.parametrize("name", ["coulomb", "stribeck"])
def test_return_mapping_projects_onto_the_coulomb_disc(name):
    """Stick: the trial traction; slip: kappa(s) p_n along the trial; UFL = numpy; 3D keeps the
    trial's direction; the anchor update holds p_t = -k_t (x - a) for the next step."""
    f = law(name, static=0.6)
    p_n = 2.0e5
    for dx in (-1e-4, -1e-5, -1e-6, 0.0, 1e-6, 1e-5, 1e-4):
        for s in (0.0, 3e-3, -0.2):
            trial = f.trial_traction(0.1 + dx, 0.1)
            p_t = f.traction(p_n, np.float64(s), np.float64(trial))
            bound = f.bound(p_n, np.float64(s))
            expected = trial if abs(trial) < bound else math.copysign(bound, trial)
            assert p_t == pytest.approx(expected, rel=1e-14, abs=0.0)
            assert value(f.traction(p_n, s + 0.0 * ufl.SpatialCoordinate(MSH)[0], trial)) \
                == pytest.approx(expected, rel=1e-12, abs=1e-9)
            anchor = f.anchor(0.1 + dx, p_t)
            assert f.trial_traction(0.1 + dx, anchor) == pytest.approx(p_t, rel=1e-6, abs=1e-6)
    trial = np.array([[3e6, -4e6]])
    p_t = f.traction(np.array([p_n]), np.array([[0.0, 0.0]]), trial)
    assert np.linalg.norm(p_t) == pytest.approx((0.6 if name == "stribeck" else 0.4) * p_n,
                                                rel=1e-8)   # |s| floored at 1e-10 m/s
    np.testing.assert_allclose(p_t / np.linalg.norm(p_t), trial / 5e6, rtol=1e-14)
    assert f.traction(np.array([0.0]), np.array([[0.0, 0.0]]), np.zeros((1, 2))).tolist() \
        == [[0.0, 0.0]]                    # out of contact: nothing, also for a zero trial


def test_stribeck_coefficient_and_its_coulomb_limit():
    """kappa(s) = kappa_k + (kappa_s - kappa_k) exp(-|s|/v_s): kappa_s at rest, kappa_k far
    out; kappa_s = kappa_k gives Coulomb's (and Eq. (9)'s) tractions to round-off."""
    f = law("stribeck", kappa=0.3, static=0.6, v_s=0.01)
    assert f.coefficient(0.0) == pytest.approx(0.6, rel=1e-15)
    assert f.coefficient(0.01) == pytest.approx(0.3 + 0.3 / math.e, rel=1e-14)
    assert f.coefficient(1.0) == pytest.approx(0.3, rel=1e-12)
    slip = np.linspace(-0.1, 0.1, 201)
    trial = 1e5 * np.linspace(-1.0, 1.0, 201)
    for exact, regularised in (("stribeck", "coulomb"), ("stribeck-arctan", "arctan")):
        a, b = law(exact, kappa=0.5, static=0.5), law(regularised, kappa=0.5)
        np.testing.assert_allclose(a.traction(1e5, slip, trial), b.traction(1e5, slip, trial),
                                   rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(law("arctan", kappa=0.5).traction(1e5, slip),
                               -(1e5 * 1.0 / math.pi) * np.arctan(slip / 1e-4), rtol=1e-14)


def test_arctan_curve_tends_to_coulomb_at_first_order_in_nu():
    """Pointwise, kappa - |p_t/p_n| = (2 kappa / pi) (pi/2 - atan(|s|/nu)) ~ (2 kappa/pi) nu/|s|:
    the error at a sliding speed falls with nu to the first power (observed order 1 to 1e-3)."""
    s = np.array([0.01, 0.1, 1.0])
    errors = [np.abs(law("arctan", nu=nu).curve(s) - law("coulomb").curve(s))
              for nu in (1e-4, 1e-5, 1e-6)]
    orders = np.log10(errors[0] / errors[1]), np.log10(errors[1] / errors[2])
    np.testing.assert_allclose(orders, 1.0, atol=1e-3)


def _tread(sim):
    """Local tread node numbers and their reference tangential positions."""
    local, _, _, X = sim.problem.tread_nodes()
    return local, X[:, 0]


@pytest.mark.slow
def test_locked_wheel_pushed_sticks_then_slides_at_coulomb():
    """A wheel locked by a brake (B = 3000 N m/m, four times the largest friction moment) under a
    horizontal axle force F_Z growing smoothly to 1.5 kappa W over 0.25 s, exact Coulomb.

    - Sticking: F_T = -F_Z + m a, where a is the hub's: the wheel's own elastic shear follows
      the ramp (the hub moves ~1 mm), m a at most 3 % of kappa F_N (measured 2.0 %, where the
      ramp starts).
    - Sliding: F_T = -kappa F_N to round-off (every node on the bound: 1e-9, measured 1e-12),
      and the centre accelerates at (F_Z - kappa F_N) / m (1 %, measured 0.1 %; F_N oscillates
      by 0.4 % about the weight).
    - At every step and node, |p_t| <= kappa p_n to round-off (1e-9 of kappa times the patch's
      peak pressure, not of the node's own p_n, near zero as it lands: the traction is read
      back from the anchor, k_t (a - x); measured 1.2e-12, against its own p_n 8e-11), and a
      node that sticks at two successive steps moved between them by |Delta p_t| / k_t <=
      2 kappa p_n / k_t, its elastic slip.
    - The settled patch carries friction pointing outwards, backwards behind the centre (the
      curved tread, flattened, would contract: friction holds it); the push needs backward
      friction, so the rear saturates first and the stick zone shrinks from the trailing edge:
      the last stick node lies ahead of the centre.
    """
    kappa, force = 0.5, 3700.0
    sim = simulation("friction.law=coulomb", f"friction.coefficient={kappa}", "loads.moment=0",
                     "loads.braking_moment=3000", f"loads.axle_force={force}",
                     "loads.ramp_time=0.25", "time.settle_time=0.25", "time.drive_time=0.35",
                     "mesh.tread_size=0.01")
    p = sim.problem
    sim.settle()
    rows = p.patch_rows()
    behind, ahead = rows[:, 2] < -0.005, rows[:, 2] > 0.005
    assert np.all(rows[behind, 6] <= 0.0) and np.all(rows[ahead, 6] >= 0.0)
    assert rows[behind, 6].min() < -0.05 * kappa * rows[:, 5].max()
    local, X0 = _tread(sim)
    k_t, gdim = sim.scene.friction.stick_stiffness, p.gdim
    before = None
    last_stick, worst_bound, worst_slip = [], 0.0, 0.0
    while sim.t < sim.end_time - 1e-9:
        sim.drive(min(sim.t + sim.scene.time.dt, sim.end_time))
        rows = p.patch_rows()
        nodes, p_n, p_t, stick = rows[:, 0], rows[:, 5], rows[:, 6], rows[:, 7] > 0
        # the bound's round-off on the patch's pressure scale, not on an edge node's own p_n
        # (near zero as the node lands)
        worst_bound = max(worst_bound, np.max((np.abs(p_t) - kappa * p_n) / (kappa * p_n.max())))
        x = dict(zip(p.tread_nodes()[1], X0 + p.u_force.x.array.reshape(-1, gdim)[local, 0]))
        now = {n: (x[n], pn, pt) for n, pn, pt, st in zip(nodes, p_n, p_t, stick) if st}
        if before is not None:
            for n in now.keys() & before.keys():
                moved = abs(now[n][0] - before[n][0])
                assert moved == pytest.approx(abs(now[n][2] - before[n][2]) / k_t, rel=1e-6,
                                              abs=1e-15)
                worst_slip = max(worst_slip, moved * k_t / (2 * kappa * max(now[n][1],
                                                                             before[n][1])))
        before = now
        if stick.any():
            last_stick = rows[stick, 2]
    assert worst_bound <= 1e-9
    assert worst_slip <= 1.0
    assert len(last_stick) and np.all(last_stick > 0.0)
    t, f_t = column(sim, "tangential_force", "drive")
    _, f_n = column(sim, "normal_force", "drive")
    _, t_force = column(sim, "force_time", "drive")
    f_z = np.array([sim.schedule.levels(tf, sim.drive_start)[1] for tf in t_force])
    sticking = f_z < 0.9 * kappa * f_n
    assert np.max(np.abs(f_t[sticking] + f_z[sticking])) < 0.03 * kappa * f_n.mean()
    sliding = t > sim.drive_start + 0.25
    np.testing.assert_allclose(f_t[sliding], -kappa * f_n[sliding], rtol=1e-9)
    t_s, v = column(sim, "v1", "drive", t_from=sim.drive_start + 0.25)
    mass = annulus_mass(sim)
    assert slope(t_s, v) == pytest.approx((force - kappa * f_n[sliding].mean()) / mass, rel=1e-2)


def test_small_moment_rolls_without_slip_under_exact_coulomb():
    """Stiff wheel, high friction, small moment, exact Coulomb: a = M R / (J + m R^2) (1 %, as
    for the arctan law in test_dynamics; measured 0.55 %), and the patch sticks (the median
    stick fraction over the drive: 1.0), on the corotational linear kind (whose condensed
    solver takes the exact law's contact block as it is; the nonlinear kind is the other
    tests')."""
    M = 150.0
    sim = simulation("friction.law=coulomb", "model.kind=linear-corotational",
                     "material.young_modulus=1e9",
                     "material.retardation_time=0.0", "bedding.modulus=1e9",
                     "friction.coefficient=1.0", f"loads.moment={M}", "loads.axle_force=0.0",
                     "time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.25")
    sim.run()
    t, v = column(sim, "v1", "drive", t_from=sim.settle_end + 0.06)
    m, J = annulus_mass(sim), annulus_polar_inertia(sim)
    R = sim.scene.wheel.outer_radius
    assert slope(t, v) == pytest.approx(M * R / (J + m * R * R), rel=1e-2)
    _, stick = column(sim, "stick_fraction", "drive", t_from=sim.settle_end + 0.06)
    assert np.median(stick) > 0.5


@pytest.mark.slow
def test_large_moment_slides_at_kappa_n_over_m_and_arctan_converges_at_first_order():
    """Moment far above kappa N R: exact Coulomb slides with F_T = kappa F_N to round-off (1e-9)
    (measured 4e-12) and a = kappa N / m (1 %; measured 0.26 %: N oscillates about the weight).
    The arctan law's mu-bar falls short of kappa by ~ (2 kappa / pi) nu / |s|: the deficit,
    averaged over the slide, falls tenfold from nu = 1e-2 to 1e-3 m/s (observed order 1 +- 0.15;
    measured 0.996, and 1.0007 from 1e-3 to 1e-4)."""
    kappa = 0.3
    common = (f"friction.coefficient={kappa}", "loads.moment=2000.0", "loads.axle_force=0.0",
              "time.settle_time=0.15", "loads.ramp_time=0.02", "time.drive_time=0.15")
    deficit = {}
    for name, nu in (("coulomb", 1e-4), ("arctan", 1e-2), ("arctan", 1e-3)):
        sim = simulation(f"friction.law={name}", f"friction.regularisation_velocity={nu}",
                         *common)
        sim.run()
        t_from = sim.settle_end + 0.04
        _, f_t = column(sim, "tangential_force", "drive", t_from=t_from)
        _, f_n = column(sim, "normal_force", "drive", t_from=t_from)
        if name == "coulomb":
            np.testing.assert_allclose(f_t, kappa * f_n, rtol=1e-9)
            t, v = column(sim, "v1", "drive", t_from=t_from)
            loads = sim.scene.loads
            weight = annulus_mass(sim) * loads.gravity + loads.axle_load
            assert slope(t, v) == pytest.approx(kappa * weight / annulus_mass(sim), rel=1e-2)
        else:
            deficit[nu] = np.mean(kappa - f_t / f_n)
    assert math.log10(deficit[1e-2] / deficit[1e-3]) == pytest.approx(1.0, abs=0.15)



def test_regularisation_study_analysis_and_bad_input(tmp_path):
    """``studies/regularisation.py``'s analysis on made-up means: an arctan error exactly
    proportional to nu gives the order 1 to round-off, exact Coulomb's errors against its
    stiffest case (s = s0 (1 + b / k_t)) the order log(99/9) / log(10) of
    (1/k_t - 1/k_max); a failed stiffest case makes the next one the reference. A bad --set
    ends the study with one line and exit status 2 before any case runs. (The study's runs
    themselves are measured by the study, docs/friction.md; the shared case runner has
    the other studies' smoke tests.)"""
    sys.path.insert(0, str(ROOT / "studies"))
    import regularisation as reg

    nus, stiffnesses, s0 = (1e-2, 1e-3, 1e-4), (1e10, 1e11, 1e12), 0.01

    def case(slip, status="completed"):
        return {"status": status, "slip_velocity": slip, "tangential_force": 100.0,
                "friction_ratio": 0.5, "stick_fraction": 0.5,
                "stick_fraction_saturation": 0.4, "stick_centre": 0.1}

    results = {f"coulomb_kt={k:g}": case(s0 * (1.0 + 1e9 / k)) for k in stiffnesses}
    ref = results["coulomb_kt=1e+12"]["slip_velocity"]
    results.update({f"arctan_nu={nu:g}": case(ref * (1.0 + 3.0 * nu)) for nu in nus})
    results["arctan_gauss"] = case(ref)
    rep = reg.analyse(results, nus, stiffnesses, 1e-4)
    assert rep["reference"] == "coulomb_kt=1e+12"
    assert rep["errors"]["arctan_nu=0.001"]["slip_velocity"] == pytest.approx(3e-3, rel=1e-9)
    assert rep["orders_nu"]["slip_velocity"] == pytest.approx(1.0, abs=1e-9)
    assert rep["orders_stiffness"]["slip_velocity"] == pytest.approx(
        math.log10(99.0 / 9.0), rel=1e-9)
    assert math.isnan(rep["orders_nu"]["friction_ratio"])         # no error: no order
    results["coulomb_kt=1e+12"] = {"status": "diverged"}
    assert reg.analyse(results, nus, stiffnesses, 1e-4)["reference"] == "coulomb_kt=1e+11"
    bad = subprocess.run([sys.executable, str(ROOT / "studies" / "regularisation.py"),
                          "--smoke", "--out", str(tmp_path / "bad"), "--set",
                          "friction.stick_stiffness=-1"], cwd=ROOT, env=SUBPROCESS_ENV,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        "studies/regularisation.py: scene error: friction.stick_stiffness = -1.0: must be > 0"]
    assert not (tmp_path / "bad").exists()
