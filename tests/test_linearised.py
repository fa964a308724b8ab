"""The three model kinds against each other and against closed forms (Eq. (6)-(8))."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import COARSE, column, simulation
from fenics_rolling import compat
from fenics_rolling.linearised import (create_problem, rotation, spurious_rotation_energy)
from fenics_rolling.scene import MODEL_KINDS, load_scene

ANGLES = (0.1, 0.5, 1.0, 2.0, math.pi)


def _rigidly_turned(kind: str):
    """A problem of the kind, in free space (no bedding, loads or gravity), with a residual that
    is the elastic plus viscous force at (u_n, v_n): inertia off, alpha_f = 1."""
    p = create_problem(load_scene(None, COARSE + [f"model.kind={kind}"]), MPI.COMM_WORLD)
    p.params.level.value = -100.0          # the bedding far below the wheel
    p.loads.set(0.0, 0.0, 0.0, 0.0)
    it = p.integrator
    it.inertia.value, it.settle_damping.value, it.dt.value = 0.0, 0.0, 1e-3
    it.set_scheme(0.0, 1.0, 0.25, 0.5)
    return p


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
    b = compat.assemble_vector_new(p.residual_form if kind == "nonlinear" else p.boundary_form)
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
    addition its first-order error (``Simulation._set_validity_angle``): the settled stress
    unturned, a spurious moment alpha R F_N against the drive M, which shows in F_T.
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
    spurious = alpha * sims["linear"].scene.wheel.outer_radius * ref_d["normal_force"] \
        / sims["linear"].scene.loads.moment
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
    assert len(linear.summary()["warnings"]) == 1
    assert corotational.summary()["warnings"] == reference.summary()["warnings"] == []


@pytest.mark.parametrize("kind", ("linear", "linear-corotational"))
def test_bulk_matrices_are_assembled_once(kind):
    """Over a run (settle and drive, two step sizes), the bulk matrices are assembled once,
    when the problem is built, and factorised once per step size: only the boundary terms are
    assembled per iteration."""
    sim = simulation(f"model.kind={kind}", "time.settle_time=0.1", "time.drive_time=0.02")
    built = sim.problem.matrix_assemblies
    assert built == 4                      # K; M of the body and with the axle; the cross form
    sim.settle()
    assert sim.solver.factorisations == 1
    sim.dt = 0.5 * sim.scene.time.dt       # as a retry would
    sim.drive()
    assert sim.problem.matrix_assemblies == built
    assert sim.solver.factorisations == 2
    assert sim.stats["steps"] > 60
