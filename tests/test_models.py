"""The three model kinds (``models/``) against each other and against closed forms
(Eq. (6)-(8))."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import COARSE, column, free_problem, simulation
from fenics_rolling import compat
from fenics_rolling.models.frames import rotation
from fenics_rolling.models.linear import spurious_rotation_energy
from fenics_rolling.scene import MODEL_KINDS
from fenics_rolling.summary import summarise

ANGLES = (0.1, 0.5, 1.0, 2.0, math.pi)


def _rigidly_turned(kind: str):
    """A problem of the kind, in free space (no bedding, loads or gravity), with a residual that
    is the elastic plus viscous force at (u_n, v_n): inertia off, alpha_f = 1."""
    return free_problem(COARSE + [f"model.kind={kind}"])


def _turn(p, alpha: float) -> None:
    """u_n = u = (D(alpha) - I)(X - X_c): a rigid rotation about the mass centre; v_n = 0."""
    X = p.V.tabulate_dof_coordinates()[:, :2]
    r = X - np.asarray(p.mass_centre)
    d = r @ rotation(alpha).T - r
    for f in (p.u_n, p.u):
        f.x.array[:] = d.ravel()
    p.v_n.x.array[:] = 0.0
    p.a_n.x.array[:] = 0.0


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_rigid_rotation_strain_energy_and_force(kind):
    """A wheel turned rigidly in free space: no strain energy and no elastic force for the
    nonlinear and the corotational kind, at any angle; for "linear", the spurious energy
    2 (lambda + mu) (1 - cos alpha)^2 A of the strain (cos alpha - 1) I, growing with alpha.

    The P2 space holds the rotated field exactly and its gradient D - I is uniform, so the
    closed form holds to round-off (1e-9); the zero force is checked against the force of the
    linear kind's spurious strain at that angle, E A (1 - cos alpha) / R.
    """
    p = _rigidly_turned(kind)
    mat = p.scene.material
    b = compat.assemble_vector_new(p.model.residual_form if kind == "nonlinear"
                                   else p.model.tangent.boundary_form)
    energies = []
    for alpha in ANGLES:
        _turn(p, alpha)
        energy = p.scalar("strain_energy")
        energies.append(energy)
        if kind == "linear":
            expected = spurious_rotation_energy(alpha, mat.lame_lambda, mat.lame_mu, p.area)
            assert energy == pytest.approx(expected, rel=1e-9)
        else:
            scale = mat.young_modulus * p.area * (1.0 - math.cos(alpha))
            assert abs(energy) <= 1e-12 * scale
            p.assemble_residual(b)
            force_scale = mat.young_modulus * p.area * (1.0 - math.cos(alpha)) \
                / p.scene.wheel.outer_radius
            assert b.norm() <= 1e-9 * force_scale
    if kind == "linear":
        assert all(np.diff(energies) > 0)


#: A stiff wheel (strain ~3e-4, ten times below the default's) driven gently from rest
#: (M R = 300 N m/m, well inside the friction's capacity kappa R F_N ~ 1450 N m/m).
SMALL_STRAIN = ["material.young_modulus=5e7", "loads.moment=300", "loads.axle_force=0"]


def _energy_equivalent_strain(sim, energy: float) -> float:
    mat = sim.scene.material
    return math.sqrt(energy / (2.0 * (mat.lame_lambda + mat.lame_mu) * sim.problem.area))


@pytest.mark.mpi
def test_kinds_agree_at_small_strain_and_rotation():
    """A pressed wheel, then driven through a few milliradians: the kinds agree.

    The three differ in the constitutive law (SVK on Green against Hooke on small strain) by
    relative O(strain) in the stress, so the sink, strain energy and forces agree to a few times
    the peak strain. The peak lies in the patch, about ten times the energy-equivalent strain
    eps of the wheel (here 2.8e-4); the tolerance is 50 eps = 1.4 %. "linear" carries in
    addition its first-order error (``models.validity.LinearValidity``): the settled stress
    unturned, a spurious moment k alpha against the drive M, which shows in F_T; k is the
    measured d^2 U / d alpha^2 of the settled wheel turned rigidly, close to the virial R F_N.
    """
    settled, driven, sims = {}, {}, {}
    for kind in MODEL_KINDS:
        sim = simulation(f"model.kind={kind}", "time.drive_time=0.06", *SMALL_STRAIN)
        sim.settle()
        settled[kind] = dict(sim.rows[-1])
        sim.drive()
        driven[kind] = dict(sim.rows[-1])
        sims[kind] = sim
    ref_s, ref_d = settled["nonlinear"], driven["nonlinear"]
    eps = _energy_equivalent_strain(sims["nonlinear"], ref_s["strain_energy"])
    tol = 50.0 * eps
    assert 1e-4 < eps < 1e-3
    sink = {k: sims[k].scene.reference_centre[1] - settled[k]["z2"] for k in MODEL_KINDS}
    alpha = ref_d["alpha"]
    assert 1e-3 < alpha < 0.02                           # a fraction of a radian
    for kind in ("linear-corotational", "linear"):
        s, d = settled[kind], driven[kind]
        assert sink[kind] == pytest.approx(sink["nonlinear"], rel=tol)
        assert s["strain_energy"] == pytest.approx(ref_s["strain_energy"], rel=tol)
        assert s["contact_length"] == pytest.approx(ref_s["contact_length"], rel=tol)
        assert d["alpha"] == pytest.approx(alpha, rel=tol)
        assert d["v1"] == pytest.approx(ref_d["v1"], rel=tol)
    linear = sims["linear"]
    k = linear.validity.spurious_stiffness
    R_FN = linear.scene.wheel.outer_radius * ref_s["normal_force"]
    assert k == pytest.approx(R_FN, rel=0.2)
    spurious = k * alpha / linear.scene.loads.moment
    assert driven["linear-corotational"]["tangential_force"] == pytest.approx(
        ref_d["tangential_force"], rel=tol)
    assert driven["linear"]["tangential_force"] == pytest.approx(
        ref_d["tangential_force"], rel=tol + 1.5 * spurious)
    assert abs(driven["linear"]["tangential_force"] / ref_d["tangential_force"] - 1.0) \
        > 0.3 * spurious                                  # ... and it is there


def _rms_relative(sim, reference, name: str) -> float:
    """RMS of the difference of a drive-phase column to the reference's over the reference's
    times (up to the end of the shorter run), relative to the reference's RMS."""
    t_ref, y_ref = column(reference, name, "drive")
    t, y = column(sim, name, "drive")
    keep = t_ref <= t[-1]
    diff = np.interp(t_ref[keep], t, y) - y_ref[keep]
    return float(np.sqrt(np.mean(diff**2) / np.mean(y_ref[keep] ** 2)))


@pytest.mark.slow
def test_corotational_follows_nonlinear_over_a_revolution_and_linear_departs():
    """A driven wheel (pushed to 4 m/s, M = 300 N m/m) over more than one revolution.

    At small strain (eps ~ 3e-4) the corotational kind reproduces the nonlinear s, F_T and mu
    to a few per cent RMS (measured: 0.5, 0.9, 0.9 %; asserted 3 %), at any angle. "linear"
    departs: the spurious torsional spring R F_N stops the wheel's rotation near 1.3 rad and
    throws it back, so its F_T and mu differ by more than their own RMS; it says so once.
    The friction is regularised at nu = 1e-3 m/s, which keeps the nonlinear run short.
    """
    scene = ["time.drive_time=0.45", "time.initial_speed=4",
             "friction.regularisation_velocity=1e-3"] + SMALL_STRAIN
    sims = {}
    for kind in MODEL_KINDS:
        sims[kind] = simulation(f"model.kind={kind}", *scene)
        sims[kind].run()
    reference = sims["nonlinear"]
    assert reference.rows[-1]["alpha"] > 2.0 * math.pi
    corotational, linear = sims["linear-corotational"], sims["linear"]
    for name in ("slip_velocity", "tangential_force", "friction_ratio"):
        assert _rms_relative(corotational, reference, name) < 0.03, name
    for name in ("tangential_force", "friction_ratio"):
        assert _rms_relative(linear, reference, name) > 1.0, name
    assert linear.rows[-1]["alpha"] < math.pi
    # it says so once (its validity; at 0.5 ms steps, which the passing limit takes here, its
    # spring-back also outruns the travel limit for a step: a second, step-control warning)
    assert len([w for w in summarise(linear)["warnings"]
                if w.startswith("model.kind = 'linear'")]) == 1
    assert summarise(corotational)["warnings"] == summarise(reference)["warnings"] == []


@pytest.mark.parametrize("kind", ("linear", "linear-corotational"))
def test_bulk_matrices_are_assembled_once(kind, monkeypatch):
    """Over a run (settle and drive, two step sizes), the bulk matrices are assembled once,
    when the problem is built, and factorised once per step size in the drive (in the settle,
    also whenever the "auto" settle damping has drifted by 2 % of the tangent): every matrix
    assembly during the run is of the contact Jacobian (a tread-only form)."""
    sim = simulation(f"model.kind={kind}", "time.settle_time=0.1", "time.drive_time=0.02")
    assert sim.problem.matrix_assemblies == 4   # K; M of the body, with the axle; cross form
    assembled = []
    original = compat.assemble_matrix_into
    monkeypatch.setattr(compat, "assemble_matrix_into",
                        lambda A, form: (assembled.append(form), original(A, form)))
    sim.settle()
    settle = sim.solver.factorisations
    assert 1 <= settle <= 10               # measured 5 over the 50 settle steps
    sim.dt = 0.5 * sim.scene.time.dt       # as a retry would
    sim.drive()
    step_sizes = {round(r["dt"], 12) for r in sim.rows if r["phase"] == "drive"}
    assert len(step_sizes) == 2            # dt/2, then dt again after the easy steps
    assert sim.solver.factorisations == settle + len(step_sizes)
    assert sim.stats["steps"] > 60
    assert len(assembled) >= sim.stats["newton_iterations"] > 0
    assert all(form is sim.solver.tangent.contact_jacobian_form for form in assembled)


def _strained_state(p, alpha: float, seed: int = 1):
    """Owned rows (d, v): a smooth strain and a rotation by alpha, and a velocity that both
    spins and deforms."""
    r = _owned_coordinates(p) - np.asarray(p.mass_centre)
    rng = np.random.default_rng(seed)
    a = rng.normal(size=4) * 1e-2
    strain = np.column_stack((a[0] * r[:, 0] + a[1] * r[:, 1] ** 2,
                              a[2] * r[:, 0] * r[:, 1] + a[3] * r[:, 1]))
    d = (r + strain) @ rotation(alpha).T - r
    v = 3.0 * np.column_stack((-r[:, 1], r[:, 0])) + 0.1 * strain[:, ::-1]
    return d, v


def _owned_coordinates(p) -> np.ndarray:
    """Reference coordinates of the owned nodes, rows (n, 2)."""
    return p.V.tabulate_dof_coordinates()[:p.V.dofmap.index_map.size_local, :2]


def _norm(x: np.ndarray) -> float:
    return math.sqrt(MPI.COMM_WORLD.allreduce(float(np.sum(x * x))))


def _energies(p, d, v):
    u_el, u_rate, _ = p.model.frame.state(d, v)
    tau = float(p.params.retardation_time.value)
    return 0.5 * p.model.energy_form(u_el), 0.5 * tau * p.model.energy_form(u_rate)


@pytest.mark.mpi
@pytest.mark.parametrize("kind", ("linear", "linear-corotational"))
def test_linearised_forces_are_gradients_of_energy_and_dissipation(kind):
    """f(d, v) = dU/dd + dPsi/dv for a strained, turned (1 rad) and spinning state, by central
    differences along random unit directions e: |e.f - dU/de| <= 1e-6 |f| (the differences'
    O(h^2) error at h = 1e-6 |d| and 1e-4 |v| is below 1e-8 |f|; Psi, a small remainder of the
    spin that K annihilates, carries round-off ~1e-8 |f|). For the corotational kind a rigid
    velocity (spin and translation) gives no viscous force, and the force has no moment
    about z."""
    p = _rigidly_turned(kind)
    d, v = _strained_state(p, 1.0)
    model = p.model
    force, zero = model.K.createVecLeft(), np.zeros_like(v)
    model.bulk_force(d, zero, force)
    elastic = force.array_r.copy()
    model.bulk_force(zero + d, v, force)
    viscous = force.array_r - elastic
    rng = np.random.default_rng(7)
    for _ in range(3):
        e = rng.normal(size=d.shape)
        e /= _norm(e)
        h = 1e-6 * _norm(d)
        dU = (_energies(p, d + h * e, v)[0] - _energies(p, d - h * e, v)[0]) / (2.0 * h)
        hv = 1e-4 * _norm(v)
        dPsi = (_energies(p, d, v + hv * e)[1] - _energies(p, d, v - hv * e)[1]) / (2.0 * hv)
        f_e = MPI.COMM_WORLD.allreduce(np.sum(elastic * e.ravel()))
        f_v = MPI.COMM_WORLD.allreduce(np.sum(viscous * e.ravel()))
        assert abs(f_e - dU) <= 1e-6 * _norm(elastic)
        assert abs(f_v - dPsi) <= 1e-6 * _norm(viscous)
    if kind == "linear-corotational":
        z = model.frame.fit(d)[0]
        arm = _owned_coordinates(p) + d - z
        rigid = 2.0 * np.column_stack((-arm[:, 1], arm[:, 0])) + np.array([0.5, -0.2])
        model.bulk_force(d, rigid, force)
        rigid_viscous = np.max(np.abs(force.array_r - elastic))
        assert MPI.COMM_WORLD.allreduce(rigid_viscous, op=MPI.MAX) \
            <= 1e-9 * MPI.COMM_WORLD.allreduce(np.max(np.abs(viscous)), op=MPI.MAX)
        moment = MPI.COMM_WORLD.allreduce(np.sum(arm[:, 0] * elastic.reshape(-1, 2)[:, 1]
                                                 - arm[:, 1] * elastic.reshape(-1, 2)[:, 0]))
        assert abs(moment) <= 1e-9 * p.scene.wheel.outer_radius * MPI.COMM_WORLD.allreduce(
            np.sum(np.abs(elastic)))
        # and the energy of the state turned rigidly does not change
        compat.petsc_vector(p.u_n).array[:] = d.ravel()
        p.u_n.x.scatter_forward()
        assert model.turned_energy(2.0) == pytest.approx(model.turned_energy(0.0), rel=1e-9)
