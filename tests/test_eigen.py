"""The quadratic eigensolver (``fenics_rolling.steady.eigen``) against a dense QZ of the
companion linearisation, on small random systems with a wheel's spread of scales: |M| ~ 1e-3,
|K| ~ 1e5 per dof (|K|/|M| ~ 1e9 1/s^2), |C|/|M| ~ 1e5 1/s. Matrices are distributed over
COMM_WORLD (``mpi``: also run on 2 ranks, where every rank checks the same reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling.steady.eigen import dirichlet_rows, quadratic_eigenpairs

COMM = MPI.COMM_WORLD

#: Eigenvalue agreement with the dense reference. Both solvers are backward stable (SLEPc's
#: backward error is measured below, ~1e-11; QZ's ~1e-16 on the scaled pencil); the random
#: systems' eigenvalue condition numbers are ~1e2, so the forward error is ~1e-9 (measured:
#: 4e-10): 1e-8 leaves a margin of 10 and still catches a pair off by one digit in 1e8.
REL = 1e-8


def _aij(A: np.ndarray) -> PETSc.Mat:
    """The dense A as a distributed AIJ matrix (each rank sets its owned rows' nonzeros)."""
    n = A.shape[0]
    B = PETSc.Mat().createAIJ([n, n], comm=COMM)
    B.setPreallocationNNZ(n)
    r0, r1 = B.getOwnershipRange()
    for i in range(r0, r1):
        cols = np.flatnonzero(A[i]).astype(PETSc.IntType)
        B.setValues([i], cols, A[i, cols])
    B.assemble()
    return B


def _gather(v: PETSc.Vec) -> np.ndarray:
    scatter, whole = PETSc.Scatter.toAll(v)
    scatter.scatter(v, whole)
    return whole.getArray().copy()


def _dense_eigenvalues(K, C, M) -> np.ndarray:
    """The 2n eigenvalues by QZ of the first companion pencil of the problem scaled by
    lambda = alpha mu, alpha = sqrt(|K|/|M|) (so that the reference is accurate too)."""
    n = K.shape[0]
    alpha = math.sqrt(np.linalg.norm(K, 2) / np.linalg.norm(M, 2))
    Z, eye = np.zeros((n, n)), np.eye(n)
    A = np.block([[Z, eye], [-K, -alpha * C]])
    B = np.block([[eye, Z], [Z, alpha**2 * M]])
    mu = scipy.linalg.eigvals(A, B)
    return alpha * mu[np.isfinite(mu)]


def _system(n: int, seed: int, damping: float = 1e5, friction: float = 0.3):
    """Random (K, C, M): K = 1e5 (S + friction F) with S SPD and sparse, F skew (the
    circulatory part of the friction tangent); M = 1e-3 SPD and dense (a consistent mass);
    C = 1e-3 damping (D + G), D symmetric semi-definite, G skew (the gyroscopic part)."""
    rng = np.random.default_rng(seed)
    mask = rng.random((n, n)) < 0.15
    R = rng.standard_normal((n, n)) * mask
    K = 1e5 * (R @ R.T + n * np.eye(n) + friction * (R - R.T))
    A = rng.standard_normal((n, n)) / math.sqrt(n)
    M = 1e-3 * (A @ A.T + np.eye(n))
    D = rng.standard_normal((n, n)) * mask
    C = 1e-3 * damping * (D @ D.T / n + 0.5 * (D - D.T))
    return K, C, M


def _check_against(pairs, reference, target, nev, K, C, M):
    """The nev reference eigenvalues nearest the target are among the computed ones, every
    computed one is a reference one, and each eigenvector solves P(lambda) x = 0."""
    values = np.array([p.value for p in pairs])
    nearest = reference[np.argsort(abs(reference - target))[:nev]]
    for lam in nearest:
        assert np.min(abs(values - lam)) <= REL * abs(lam), (lam, values)
    for p in pairs:
        assert np.min(abs(reference - p.value)) <= REL * abs(p.value), p.value
        # backward error: SLEPc converges to tol = 1e-10 on the scaled problem; the unscaled
        # backward error is within a factor of a few of it (measured 1e-11)
        assert p.error < 1e-9
        x = _gather(p.real) + 1j * _gather(p.imag)
        lam = p.value
        residual = (lam**2 * M + lam * C + K) @ x
        scale = (np.linalg.norm(K, 2) + abs(lam) * np.linalg.norm(C, 2)
                 + abs(lam)**2 * np.linalg.norm(M, 2)) * np.linalg.norm(x)
        assert np.linalg.norm(residual) <= 1e-9 * scale    # each pair its own vector
    assert [p.growth_rate for p in pairs] == sorted((p.growth_rate for p in pairs),
                                                    reverse=True)


@pytest.mark.mpi
def test_nearest_eigenvalues_match_the_dense_companion_solve():
    n, nev, target = 48, 8, -1e3
    K, C, M = _system(n, seed=1)
    ratio = np.linalg.norm(C, 2) / np.linalg.norm(M, 2)
    assert 3e4 < ratio < 3e5                       # the scaling this test is about
    pairs = quadratic_eigenpairs(_aij(K), _aij(C), _aij(M), nev=nev, target=target, comm=COMM)
    _check_against(pairs, _dense_eigenvalues(K, C, M), target, nev, K, C, M)
    p = pairs[0]
    assert p.frequency_hz == pytest.approx(abs(p.value.imag) / (2 * math.pi), rel=1e-15)
    assert p.damping_ratio == pytest.approx(-p.value.real / abs(p.value), rel=1e-15)
    assert any(q.value.imag < 0 for q in pairs)    # conjugates are kept


@pytest.mark.mpi
def test_dirichlet_rows_add_no_spurious_eigenvalue():
    """Constrained rows give the reduced system's spectrum. With |lambda| ~ 1e4 and the target
    0, a spurious pair at +-i (a 1 on M's diagonal) would be the nearest and fail this."""
    n, nev = 40, 6
    K, C, M = _system(n, seed=2)
    rows = np.array([0, 7, 13, 25, 39])
    mats = [_aij(A) for A in (K, C, M)]
    dirichlet_rows(*mats, rows)                    # every rank lists all rows
    pairs = quadratic_eigenpairs(*mats, nev=nev, target=0.0, comm=COMM)
    free = np.setdiff1d(np.arange(n), rows)
    reduced = [A[np.ix_(free, free)] for A in (K, C, M)]
    values = np.array([p.value for p in pairs])
    assert np.min(abs(values - 1j)) > 1.0 and np.min(abs(values + 1j)) > 1.0
    reference = _dense_eigenvalues(*reduced)
    nearest = reference[np.argsort(abs(reference))[:nev]]
    for lam in nearest:
        assert np.min(abs(values - lam)) <= REL * abs(lam)
    for p in pairs:
        assert np.min(abs(reference - p.value)) <= REL * abs(p.value)
        x = _gather(p.real) + 1j * _gather(p.imag)
        # x_i = 0 up to round-off of the Krylov basis (measured 2e-12 |x|; a free entry is
        # ~0.1 |x|): 1e-9 is the backward error's bound on the row's residual 1 x_i
        assert np.linalg.norm(x[rows]) <= 1e-9 * np.linalg.norm(x)


@pytest.mark.mpi
def test_undamped_gyroscopic_system_has_imaginary_eigenvalues():
    """K and M SPD, C = G skew (Coriolis, no damping): M x'' + G x' + K x = 0 conserves
    x'.M x' + x.K x, so every lambda is on the imaginary axis. The imaginary eigenvalues of
    a definite gyroscopic system are semi-simple and well conditioned: a backward error e
    moves them off the axis by ~e |lambda|, measured 4e-13 |lambda| with the scaling, 2e-10
    without it (and 2e-10 for the dense QZ of the scaled pencil): 1e-11 separates the two."""
    n, nev = 40, 10
    K, C, M = _system(n, seed=3, friction=0.0)
    G = C - C.T                                    # |G|/|M| ~ 1e5, as the test above
    pairs = quadratic_eigenpairs(_aij(K), _aij(G), _aij(M), nev=nev, target=0.0, comm=COMM)
    assert len(pairs) >= nev
    for p in pairs:
        assert abs(p.value.real) <= 1e-11 * abs(p.value), p.value
        assert abs(p.damping_ratio) <= 1e-11
    reference = _dense_eigenvalues(K, G, M)
    for p in pairs:
        assert np.min(abs(reference - p.value)) <= REL * abs(p.value)


def test_too_few_converged_raise():
    """A solver that stops before nev pairs converge says so (the missing one could be the
    unstable mode) rather than returning a short list."""
    K, C, M = _system(24, seed=4)
    with pytest.raises(RuntimeError, match="of 6 eigenpairs converged"):
        quadratic_eigenpairs(_aij(K), _aij(C), _aij(M), nev=6, target=-1e3, comm=COMM,
                             max_it=1)
