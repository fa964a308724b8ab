"""The steady rolling state in the frame of the axle and its stability (``fenics_rolling.steady``).

One coarse mesh (``STEADY``: the suite's ``COARSE`` with a 1 cm tread) for the steady tests; the
axle-frame forms compile once for all of them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from conftest import COARSE, OTHER_PARTITION, ROOT, SUBPROCESS_ENV, assert_runs_agree, simulation
from fenics_rolling.scene import load_scene
from fenics_rolling.steady import stability
from fenics_rolling.steady.solver import SteadySolver

#: The driven state of the energy and balance tests: v = 1 m/s, rolling 0.5 % faster than the
#: free-rolling rate v / h (a slip ratio near -1 %, F_T ~ 0.6 kappa F_N).
SPEED, OVERSPIN = 1.0, 1.005


#: The steady tests' mesh: the suite's coarse one with the tread at 1 cm (the upwinded friction's
#: energy balance closes to 0.9 % there, to 13 % on 2 cm).
STEADY = COARSE + ["mesh.tread_size=0.01"]


def driven_state(*overrides):
    solver = SteadySolver(load_scene(None, STEADY + list(overrides)), MPI.COMM_WORLD)
    solver.static()
    height = solver.summary()["centre_height"]
    solver.at(-OVERSPIN * SPEED / height, SPEED, 4)
    return solver


#: The ``driven`` state's slip ratio input (``steady.slip_ratio``: the search for Omega).
SLIP_RATIO = -0.01


@pytest.fixture(scope="module")
def driven():
    scene = load_scene(None, STEADY + [f"steady.slip_ratio={SLIP_RATIO}",
                                       f"steady.speed={SPEED}", "steady.continuation_steps=2"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    state = solver.solve(scene.steady)
    solver.first_counts = (solver.factorisations, solver.chord_steps)   # before other tests
    return solver, state


def test_static_state_is_the_settled_wheel():
    """Omega = v = 0 gives the transient model's settled wheel: F_N = W to round-off and the
    displacement, up to a shift along x, to 0.5 % of its largest value (measured 0.05 %: the
    settle stops at F_N = W to 1e-3 with the bounce's last wiggle). Frictionless: with friction the settled
    patch is history-dependent (its points stick as they land, and the wheel sinks 1.8 % less
    than the steady limit, where s = 0 leaves no friction at all)."""
    sim = simulation("time.drive_time=0", "friction.law=none")
    sim.run()
    solver = SteadySolver(load_scene(None, COARSE + ["friction.law=none"]), MPI.COMM_WORLD)
    solver.static()
    state = solver.summary()
    assert state["normal_force"] == pytest.approx(solver.problem.weight, rel=1e-6)
    assert abs(state["moment"]) < 1e-3 * solver.problem.weight * 0.3
    assert abs(state["axle_force"]) < 1e-6 * solver.problem.weight

    def nodal(problem):
        X = problem.V.tabulate_dof_coordinates()[:, :2]
        u = problem.u_n.x.array.reshape(-1, 2)
        return X, u

    X_t, u_t = nodal(sim.problem)
    X_s, u_s = nodal(solver.problem)
    order_t, order_s = np.lexsort(X_t.T), np.lexsort(X_s.T)
    np.testing.assert_allclose(X_t[order_t], X_s[order_s], atol=1e-12)
    difference = u_t[order_t] - u_s[order_s]
    # frictionless, the settled wheel is free to drift along x and to turn: the steady gauge
    # holds the axle and the hub's rotation; remove the best-fit shift and rotation
    Y = X_t[order_t] - np.asarray(solver.problem.wheel.centre[:2])
    modes = np.stack([np.column_stack([np.ones(len(Y)), np.zeros(len(Y))]),
                      np.column_stack([-Y[:, 1], Y[:, 0]])])
    A = modes.reshape(2, -1).T
    difference -= (A @ np.linalg.lstsq(A, difference.ravel(), rcond=None)[0]).reshape(-1, 2)
    assert np.abs(difference).max() < 5e-3 * np.abs(u_t).max()


def test_a_reused_factor_and_the_load_steps_reach_the_same_state(driven, monkeypatch):
    """Newton's chord steps (the factor kept while each step cuts |R| to a quarter,
    ``REUSE_CONTRACTION``) and the static solve's full load at once converge to the state that
    a fresh Jacobian at every iteration and the static solve in ``LOAD_STEPS`` give: the same
    equations, to the same residual tolerance (1e-9 of the weight). The two searches for Omega
    stop within their own tolerance of the slip ratio, 1e-6 + 1e-4 |s| = 2e-6, where the creep
    slope dF_T/ds is ~60 kappa F_N: the forces may differ by ~2.4e-4 of the weight, so 1e-3 of
    it (and 1e-4 of v in the slip, 2e-6 v apart at most). The reused factor is what makes it
    cheaper: fewer factorisations (the fixture's counts, taken right after its solve)."""
    from fenics_rolling.steady import solver as steady_solver

    solver, state = driven
    scene = solver.scene
    monkeypatch.setattr(steady_solver, "REUSE_CONTRACTION", 0.0)      # refactor every step
    fresh = SteadySolver(scene, MPI.COMM_WORLD)
    fresh._static(steady_solver.LOAD_STEPS)
    monkeypatch.setattr(fresh, "static", lambda: None)                # keep the stepped one
    other = fresh.solve(scene.steady)
    factorisations, chord_steps = solver.first_counts
    assert fresh.chord_steps == 0 and chord_steps > 0
    assert factorisations < fresh.factorisations
    weight = solver.problem.force_scale
    for key in ("tangential_force", "normal_force", "axle_force"):
        assert abs(other[key] - state[key]) < 1e-3 * weight, key
    assert abs(other["moment"] - state["moment"]) < 1e-3 * weight * scene.wheel.outer_radius
    assert abs(other["slip_velocity"] - state["slip_velocity"]) < 1e-4 * SPEED


def test_axle_loads_balance_friction(driven):
    """A steady state needs F_Z = -F_T (the mean acceleration is zero: int rho D(.) = 0, and
    the mesh's centroid is the centre), to Newton's tolerance; the moment is F_T times the
    loaded height, within the tyre's deformation F_T (R - h) (rolling resistance and the
    patch's lever arm)."""
    solver, s = driven
    assert s["axle_force"] == pytest.approx(-s["tangential_force"], rel=1e-5)
    R = solver.scene.wheel.outer_radius
    h = s["centre_height"]
    assert abs(s["moment"] - s["tangential_force"] * h) <= s["tangential_force"] * (R - h)
    assert 0.3 < s["friction_ratio"] < 0.9          # driven, not saturated
    assert s["angular_velocity"] > 0.0
    # the search met the slip ratio asked for (its tolerance: 1e-4 of it)
    assert s["slip_ratio"] == pytest.approx(SLIP_RATIO, rel=2e-4)


def test_adhesion_zone_at_the_leading_edge(driven):
    """Carter: a driven wheel's points stick where they enter the patch and slip towards its
    trailing edge. Facet means (``contact_rows``): the trailing facets saturate (|p_t| >
    0.9 kappa p_n; measured 0.998 and 0.94), the sticking ones lie ahead of the patch's centre, and the stick fraction
    is between a fifth and nine tenths (the arctan law's 6.3 nu threshold)."""
    solver, s = driven
    rows = solver.contact_rows()
    if MPI.COMM_WORLD.rank != 0:
        return
    x, p_n, p_t, stick = rows[:, 0], rows[:, 2], rows[:, 3], rows[:, 5] > 0
    kappa = solver.scene.friction.coefficient
    assert stick.any() and not stick.all()
    assert np.all(np.abs(p_t[:2]) > 0.9 * kappa * p_n[:2])
    assert x[stick].mean() > 0.5 * (x.min() + x.max())
    assert 0.2 < s["stick_fraction"] < 0.9


def test_energy_balance(driven):
    """The axle's power equals the dissipation: viscous + friction + the upwinding's own
    (numerical, O(h): 15 W of 47 here, half that at h/2) - the bedding's work, and the elastic
    stress's (zero in the continuum). Measured mismatch 0.9 % on this mesh, 0.1 % at h/2;
    without the upwinding 3.6 % and 14 % (the Galerkin stick zone oscillates); 2 %."""
    _, s = driven
    dissipated = (s["viscous_power"] + s["friction_power"] + s["upwind_power"]
                  + s["elastic_power"] - s["bedding_power"])
    assert s["axle_power"] > 0.0
    assert dissipated == pytest.approx(s["axle_power"], rel=0.02)


@pytest.mark.slow
def test_creep_curve_linear_then_saturated():
    """A stiff wheel rolling slowly: F_T grows linearly with a small slip input (doubling the
    slip doubles F_T to 3 %, the arctan's curvature at |s| << nu and the patch's change) and
    saturates at kappa F_N for a large one (arctan(s / nu) 2/pi > 0.99 once s > 64 nu)."""
    scene = load_scene(None, STEADY + ["material.young_modulus=5e8",
                                       "material.retardation_time=0", "steady.speed=0.1",
                                       "steady.moment=0"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    free = solver.solve(scene.steady)            # free rolling: M = 0, F_T ~ 0
    v, omega = 0.1, free["angular_velocity"]
    forces = []
    for creep in (1e-4, 2e-4, 0.3):              # spin faster than free rolling by this much
        solver.at(-omega * (1.0 + creep), v, 2)
        forces.append(solver.summary())
    f1, f2, big = (f["tangential_force"] - free["tangential_force"] for f in forces)
    assert f1 > 0.0 and f2 / f1 == pytest.approx(2.0, rel=0.03)
    assert big / forces[2]["normal_force"] > 0.99 * scene.friction.coefficient


@pytest.fixture(scope="module")
def undamped():
    """Undamped, frictionless, on a Winkler bedding counted per reference length (a
    conservative spring), driven as ``driven``."""
    return driven_state("material.retardation_time=0", "friction.law=none",
                        "bedding.counted_per=reference")


def test_gyroscopic_matrix_is_skew(undamped):
    """Without damping and friction C is the gyroscopic G = Omega int rho [(D phi) . du -
    phi . D du]: skew to round-off on the curved mesh (the naive form is skew to ~1e-2)."""
    _, C, _ = stability.matrices(undamped)
    skew = C.duplicate(copy=True)
    skew.transpose()
    skew.axpy(1.0, C)
    assert skew.norm() <= 1e-12 * C.norm()


def test_undamped_frictionless_rolling_is_conservative(undamped):
    """The linearised motion of the ``undamped`` wheel is Hamiltonian but for the follower
    moment's tangent (M, the rolling resistance's remainder, is small, not zero), and its slow
    modes are oscillations without growth or decay, |Re lambda| <= 1e-6 |lambda| (measured
    3e-8 to 1e-7; with Kelvin-Voigt damping the slowest decays at 1.5e-2)."""
    modal, shares, _ = stability.spectrum(undamped, 8)
    elastic = [e for e, share in zip(modal, shares) if share < stability.NEUTRAL_SHARE]
    assert len(elastic) >= 3
    for e in elastic:
        assert abs(e.value.real) <= 1e-6 * abs(e.value)


def test_the_damped_driven_wheel_is_stable(driven):
    """The default wheel (Kelvin-Voigt, arctan friction) driven at 1 % slip: every elastic mode
    decays beyond its error bar (the slowest, the bounce, at -0.85 + 55i 1/s on the 1 cm tread,
    against a bar of 6e-4), so the verdict is "stable"; the neutral modes are reported."""
    solver, _ = driven
    modal, shares, _ = stability.spectrum(solver, 6)
    result = stability.verdict(modal, shares)
    assert result["verdict"] == "stable" and result["stable"]
    elastic = [e for e in modal if not e.neutral]
    assert len(elastic) >= 6        # every converged mode is kept
    for e in elastic:
        assert e.status == "decaying" and e.value.real < -10.0 * e.tolerance, e.value
    nearest = sorted(elastic, key=lambda e: abs(e.value - e.target))[:6]
    assert result["band"]["max_frequency_hz"] >= max(e.frequency_hz for e in nearest)


def test_a_neutral_mode_growing_beyond_its_bar_is_unstable(driven):
    """A mode in the span of the neutral motions (rigid share >= 0.99) is judged like any
    other: the slip mode (translation and spin) under a falling friction law grows at
    -(dF_T/ds)(1/m + h^2/I), physical (spin-up or lock-up), and once was left out of the
    verdict whatever its Re lambda. Here the driven state's own modes with one neutral mode
    given a growth of 10 times its bar."""
    import dataclasses

    solver, _ = driven
    modal, shares, _ = stability.spectrum(solver, 2)
    neutral = next(e for e in modal if e.neutral)
    grown = dataclasses.replace(neutral,
                                value=complex(10.0 * neutral.tolerance, neutral.value.imag))
    others = [e for e in modal if e is not neutral]
    result = stability.verdict([grown, *others], [grown.share, *(e.share for e in others)])
    assert result["verdict"] == "unstable" and not result["stable"]
    assert result["leading_eigenvalue"]["rigid_share"] >= stability.NEUTRAL_SHARE
    assert result["leading_eigenvalue"]["status"] == "growing"
    assert stability.verdict(modal, shares)["verdict"] == "stable"


@pytest.mark.slow
def test_stability_under_mpi_matches_serial(driven, tmp_path):
    """``fenics-rolling stability`` on 2 ranks gives the serial steady state and leading
    eigenvalue (to Newton's and the eigen-solver's tolerances: 1e-6 of the forces' and slips'
    physical scales, of the eigenvalue's modulus), and writes its files. The CLI covers the
    band up to steady.max_frequency (100 Hz): so does the serial solve."""
    solver, s = driven
    modal, shares, _ = stability.spectrum(solver, 4,
                                          max_frequency=solver.scene.steady.max_frequency)
    serial = stability.verdict(modal, shares)["leading_eigenvalue"]
    out = tmp_path / "stab"
    sets = [f"--set={o}" for o in STEADY + [f"steady.angular_velocity={s['angular_velocity']}",
                                             f"steady.speed={SPEED}", "steady.modes=4"]]
    subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable, "-m", "fenics_rolling", "stability",
                    "--out", str(out), *sets], check=True, env=SUBPROCESS_ENV, cwd=ROOT,
                   capture_output=True, timeout=300)
    for name in ("steady.json", "contact.csv", "steady.xdmf", "eigenvalues.csv",
                 "stability.json", "modes.xdmf"):
        assert (out / name).exists(), name
    result = json.loads((out / "stability.json").read_text())
    # serial against 2 ranks (conftest.OTHER_PARTITION) on the physical scales, the summaries
    # as one-row time series (v1 the speed, omega the rigid body's, z2 the centre's height)
    keys = ("tangential_force", "moment", "normal_force", "slip_ratio")

    def row(state):
        return {"v1": np.array([state["speed"]]),
                "omega": np.array([state["rigid_body_angular_velocity"]]),
                "z2": np.array([state["centre_height"] + solver.scene.bedding.level]),
                **{key: np.array([state[key]]) for key in keys}}
    assert_runs_agree(solver.scene, row(s), row(result["steady"]), OTHER_PARTITION, keys)
    lead = result["leading_eigenvalue"]
    assert complex(lead["real"], lead["imag"]) == pytest.approx(
        complex(serial["real"], serial["imag"]), rel=1e-6)


def test_spinning_annulus_is_the_corotating_spectrum_shifted():
    """A free, undamped annulus spinning at Omega (no bedding, loads or friction; linearised
    about u = 0, axisymmetric): in the frame of the axle a mode phi with L phi = i n phi
    (L = D - A, the generator of rotations of a vector field; n its circumferential wave
    number) has the eigenvalue lambda = mu - i n Omega, mu of the same mode in the co-rotating
    frame (Coriolis 2 Omega A u_t, centrifugal -Omega^2 u). The gmsh annulus is not exactly
    rotationally invariant, so n is an integer and the shift exact only to the mesh's error:
    measured 1.8e-6 of |mu| over 6 modes (tolerance 1e-5), n within 0.02 of an integer."""
    import ufl

    from fenics_rolling.physics import materials
    from fenics_rolling.steady.eigen import quadratic_eigenpairs

    omega = 40.0
    scene = load_scene(None, STEADY + ["material.retardation_time=0", "friction.law=none",
                                       "loads.axle_load=0", "loads.gravity=0"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    p = solver.problem
    p.params.level.value = -100.0                    # the bedding far below
    solver.forms.omega.value = omega
    K, C, M = stability.matrices(solver)             # about u = 0
    target = 300.0
    axle = quadratic_eigenpairs(K, C, M, nev=12, target=target, comm=MPI.COMM_WORLD)
    # the co-rotating frame on the plain vector space
    c = p.params
    phi, du = ufl.TrialFunction(p.V), ufl.TestFunction(p.V)
    A = ufl.as_matrix(((0.0, -1.0), (1.0, 0.0)))
    rho, dx = c.density, p.measures.dx
    eps = lambda f: ufl.sym(ufl.grad(f))  # noqa: E731
    forms = (ufl.inner(materials.hooke_stress(eps(phi), c.lame_lambda, c.lame_mu), eps(du)) * dx
             - omega**2 * rho * ufl.inner(phi, du) * dx,
             2.0 * omega * rho * ufl.inner(A * phi, du) * dx,
             rho * ufl.inner(phi, du) * dx)
    corot = quadratic_eigenpairs(*(p.matrix(f) for f in forms), nev=40, target=target,
                                 comm=MPI.COMM_WORLD)
    mu = np.array([e.value for e in corot])
    # n of each axle-frame mode (the rotation generator's quotient, stability.wave_numbers)
    checked, worst = 0, 0.0
    moving = [e for e in axle if abs(e.value) >= 2.0 * omega]   # not the rigid motions,
    for e, n in zip(moving, stability.wave_numbers(solver, moving)):  # turned by -Omega^2 M
        assert abs(n - round(n)) < 0.02, n
        shifted = e.value + 1j * round(n) * omega
        worst = max(worst, np.min(np.abs(mu - shifted)) / abs(shifted))
        checked += 1
    print(f"spinning annulus: {checked} modes, worst relative mismatch {worst:.2e}")
    assert checked >= 6 and worst <= 1e-5


@pytest.mark.slow
def test_a_moment_friction_cannot_transmit_has_no_steady_state(tmp_path, capsys):
    """M above kappa F_N h (1450 N m/m here): the search saturates the friction and says so;
    exit status 3, steady.json records converged = false."""
    from fenics_rolling.steady import commands

    scene = load_scene(None, STEADY + ["steady.moment=2000"])
    code = commands.steady(scene, str(tmp_path / "out"), progress=False)
    assert code == 3
    assert "no steady state" in capsys.readouterr().err
    if MPI.COMM_WORLD.rank == 0:
        assert json.loads((tmp_path / "out" / "steady.json").read_text())["converged"] is False


@pytest.mark.parametrize("law", ["coulomb", "stribeck"])
def test_an_exact_friction_law_is_refused_with_one_line(tmp_path, capsys, law):
    """A steady state has no stick history: steady and stability refuse the exact laws (one
    line, exit status 2) before building anything, and name the laws they take."""
    from fenics_rolling.steady import commands

    scene = load_scene(None, STEADY + [f"friction.law={law}"])
    code = commands.stability(scene, str(tmp_path / "out"), progress=False)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    if MPI.COMM_WORLD.rank == 0:
        assert err == [f"fenics-rolling: scene error: friction.law = '{law}': stability needs a "
                       "friction law of the slip velocity alone (the exact laws carry a stick "
                       "history that a steady state has no time for); use 'arctan' or "
                       "'stribeck-arctan'"]


def test_the_slip_mode_under_a_falling_law_grows_at_the_creep_slope():
    """A stiff wheel sliding (no facet sticks) under a falling Stribeck law: the slip mode, the
    wheel's translation and spin (rigid share 1), obeys m dv/dt = -dF_T, I dOmega/dt = h dF_T
    with dF_T = (dF_T/ds) ds, so it grows at lambda = (dF_T/ds)(1/m + h^2/I), with dF_T/ds the
    creep curve's slope from two steady states about it (central difference: F_T here is the
    force on the wheel, s = v - Omega h; a falling law makes the slope positive). Measured
    29.62 1/s from the eigen-solve against 29.18 (1.5 %); within 3 % (the tread's compliance
    in series, the patch's slip not quite the rigid one, the slope's O(ds^2)). It is judged, growing
    beyond its bar: the verdict is "unstable", led by a neutral motion."""
    overrides = STEADY[:1] + ["mesh.tread_size=0.02", "output.probes=[]", "output.fields=false",
                              "wheel.outer_radius=0.25", "wheel.hub_radius=0.16",
                              "material.young_modulus=6e7", "friction.coefficient=0.6",
                              "friction.law=stribeck-arctan", "friction.static_coefficient=0.7",
                              "friction.stribeck_velocity=0.2", "steady.speed=1",
                              "steady.slip_ratio=-0.0475"]
    scene = load_scene(None, overrides)
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    low = solver.solve(scene.steady)
    high = solver.find_slip_ratio(-0.0525)
    state = solver.find_slip_ratio(-0.05)
    assert state["stick_fraction"] == 0.0
    slope = ((high["tangential_force"] - low["tangential_force"])
             / (high["slip_velocity"] - low["slip_velocity"]))
    w = scene.wheel
    mass = solver.problem.wheel_mass
    inertia = 0.5 * mass * (w.outer_radius**2 + w.hub_radius**2)
    h = state["centre_height"]
    expected = slope * (1.0 / mass + h * h / inertia)
    assert expected > 10.0
    modal, shares, _ = stability.spectrum(solver, 4)
    slip = max((e for e in modal if e.neutral), key=lambda e: e.value.real)
    print(f"slip mode {slip.value:.4g} (bar {slip.tolerance:.2g}) against {expected:.4g} 1/s")
    assert slip.value.imag == 0.0 and slip.value.real == pytest.approx(expected, rel=0.03)
    assert slip.status == "growing"
    result = stability.verdict(modal, shares)
    assert result["verdict"] == "unstable"
    assert result["leading_eigenvalue"]["real"] == pytest.approx(slip.value.real)
