"""The condensed Newton (``solvers/condensed.py``) and its Anderson acceleration: the correction
solves the tangent system, and the solution is Newton's."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from conftest import OTHER_PARTITION, SOLVER_COUNTS, assert_runs_agree, simulation
from fenics_rolling import compat
from fenics_rolling.models.linear import owned_rows
from fenics_rolling.solvers.anderson import AndersonMixing


@pytest.mark.mpi
@pytest.mark.parametrize("backend", ("redundant", "mumps"))
def test_condensed_newton_step_solves_the_tangent_system(backend):
    """On a driven wheel with a patch in contact, the condensed correction y solves
    (a_M M + a_K D K D^T + Kc) y = b to round-off (1e-9), with either bulk factor; serially and
    on 2 ranks (the redundant copy of A and the gathered contact block)."""
    options = PETSc.Options()
    options["rolling_bulk_factor"] = backend
    try:
        sim = simulation("model.kind=linear-corotational", "time.settle_time=0.1",
                         "time.drive_time=0.04")
    finally:
        options.delValue("rolling_bulk_factor")
    sim.run()
    p, solver = sim.problem, sim.solver
    assert solver.backend == backend
    d0 = owned_rows(p.u_n, 2)
    compat.petsc_vector(p.u).array[:] = (d0 + 1e-5).ravel()
    p.u.x.scatter_forward()
    entry = solver._factor()
    p.assemble_residual(solver.b)
    D = solver.tangent.rotation()
    solver._step(entry, D)
    active, _ = solver._contact_block()
    assert len(active) > 10
    y = solver._y
    a_mass, a_stiff = solver.tangent.coefficients()
    Ty, work = y.duplicate(), y.duplicate()
    p.mass_matrix.mult(y, Ty)
    Ty.scale(a_mass)
    work.array[:] = (y.array_r.reshape(-1, 2) @ D).ravel()          # D^T y
    out = work.duplicate()
    solver.tangent.K.mult(work, out)
    out.array[:] = (out.array_r.reshape(-1, 2) @ D.T).ravel()
    Ty.axpy(a_stiff, out)
    solver.Kc.mult(y, work)
    Ty.axpy(1.0, work)
    Ty.axpy(-1.0, solver.b)
    assert Ty.norm() <= 1e-9 * solver.b.norm()


@pytest.mark.slow
@pytest.mark.mpi
def test_condensed_solver_reproduces_newton_on_the_nonlinear_kind():
    """solver.snes_type = "condensed" solves the nonlinear kind's own residual with the stored
    corotational tangent: the same solution as SNES Newton, to the solver tolerance (here
    1e-9 of the weight on the residual, so the series agree to ~1e-7 of their scale over
    settle and a stick/slip drive; asserted 1e-5), in few factorisations (one per step size and
    settle damping level, not one per iteration).
    A step the condensed iteration does not solve is solved by Newton (the fallback), to the
    same solution."""
    scene = ["time.settle_time=0.1", "loads.ramp_time=0.04", "time.drive_time=0.1",
             "solver.force_tolerance=1e-9"]
    runs = {}
    for solver in ("newtontr", "condensed", "fallback"):
        sim = simulation("model.kind=nonlinear",
                         f"solver.snes_type={'newtontr' if solver == 'newtontr' else 'condensed'}",
                         *scene)
        if solver == "fallback":    # two condensed iterations never reach 1e-9: Newton takes over
            sim.solver.primary.max_iterations = 2
        sim.run()
        runs[solver] = sim
    newton, condensed, fallback = runs["newtontr"], runs["condensed"], runs["fallback"]
    assert condensed.solver.type == "condensed-newton"
    assert 2 <= condensed.solver.factorisations <= 10   # settle (damping drifts), drive
    assert condensed.solver.fallbacks == 0
    assert fallback.solver.fallbacks >= 0.9 * fallback.stats["steps"]
    for other in (condensed, fallback):
        assert len(newton.rows) == len(other.rows)
        assert_runs_agree(newton.scene, newton.rows, other.rows, OTHER_PARTITION,
                          skip=SOLVER_COUNTS)


def test_anderson_mixing_is_gmres_on_a_linear_problem():
    """On A x = b with a stored "tangent" T that misses part of A (as the condensed solver's
    misses the geometric stiffness), the plain iteration x += T^-1 (b - A x) contracts by the
    spectral radius of I - T^-1 A (0.65 here). Anderson over the last m corrections is GMRES
    over them: with the error of T of rank 2 and m = 3 it solves the system in 4 corrections
    (measured 1e-13; asserted 1e-8), where the plain iteration is still at 1e-2."""
    rng = np.random.default_rng(0)
    n = 40
    T = np.diag(rng.uniform(1.0, 2.0, n))
    U = rng.normal(size=(n, 2))
    A = T + U @ np.diag([0.5, 0.8]) @ U.T / n        # T misses a rank-2 part
    x_exact = rng.normal(size=n)
    b = A @ x_exact
    mixing = AndersonMixing(3)
    x = np.zeros(n)
    plain = np.zeros(n)
    for _ in range(4):
        y = -np.linalg.solve(T, b - A @ x)            # the solver's y: x_next = x - y
        mixing.push(x, y)
        candidate = mixing.candidate(MPI.COMM_SELF)
        x = x - y if candidate is None else candidate
        plain = plain + np.linalg.solve(T, b - A @ plain)
    error = np.linalg.norm(x - x_exact) / np.linalg.norm(x_exact)
    plain_error = np.linalg.norm(plain - x_exact) / np.linalg.norm(x_exact)
    assert error < 1e-8 < plain_error
    assert AndersonMixing(0).candidate(MPI.COMM_SELF) is None
