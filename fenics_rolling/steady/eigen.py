"""The modes of the linearised rolling state: the quadratic eigenvalue problem
(lambda^2 M + lambda C + K) x = 0.

Linearised about the steady state in the frame of the axle, the wheel's perturbation obeys
M x'' + C x' + K x = 0 with x(t) = x e^(lambda t): C holds the visco-elastic damping and the
gyroscopic (Coriolis) coupling of the transport, K the stiffness, the convective terms and the
tangent of the friction law, so that neither K nor C is symmetric and a mode can grow
(Re lambda > 0, flutter of the contact). The few modes near a real target sigma come from
SLEPc's TOAR, a Krylov method on the companion linearisation that stores only n-vectors, with
shift-and-invert: one LU (MUMPS) of P(sigma) = sigma^2 M + sigma C + K.

Scaling: the coefficients differ by orders of magnitude (|K|/|M| ~ omega^2 ~ 1e8 1/s^2,
|C|/|M| ~ 1e5 1/s), and the Krylov basis of the unscaled companion form loses the small
ones. The parameter scaling lambda = alpha mu, alpha = sqrt(|K|/|M|) (Fan, Lin & Van Dooren
2004), makes the scaled K and M of equal norm; it is cheap and, for the damping ratios of a
wheel (|C| / sqrt(|K| |M|) up to ~1e2), enough: ``PEP.Scale.SCALAR`` (backward errors 1e-11
where the unscaled solve leaves 3e-9). Diagonal scaling (``-rolling_pep_pep_scale both``)
gained nothing on the tests' systems and rescales the unit rows of ``dirichlet_rows``: their
x_i came out at 5e-8 |x| instead of 2e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc
from slepc4py import SLEPc

#: The prefix of the PETSc options that reach the solver, e.g. ``-rolling_pep_pep_ncv 40``.
OPTIONS_PREFIX = "rolling_pep_"


@dataclass(frozen=True)
class EigenPair:
    """One mode x(t) = Re[(real + i imag) e^(value t)] of the linearised rolling state."""

    value: complex
    """The eigenvalue lambda (1/s)."""
    error: float
    """The relative backward error |P(lambda) x| / ((|K| + |lambda| |C| + |lambda|^2 |M|) |x|)."""
    real: PETSc.Vec
    """The real part of the eigenvector (a copy)."""
    imag: PETSc.Vec
    """The imaginary part of the eigenvector (a copy; zero for a real lambda)."""

    @property
    def growth_rate(self) -> float:
        """Re lambda (1/s): positive for a growing mode."""
        return self.value.real

    @property
    def frequency_hz(self) -> float:
        """|Im lambda| / (2 pi) (Hz)."""
        return abs(self.value.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """-Re lambda / |lambda|: the fraction of critical damping (negative when growing);
        nan for lambda = 0."""
        modulus = abs(self.value)
        return -self.value.real / modulus if modulus > 0.0 else math.nan


def dirichlet_rows(K: PETSc.Mat, C: PETSc.Mat, M: PETSc.Mat, rows, *,
                   diagonal: float = 1.0) -> None:
    """Constrain the dofs ``rows`` (global indices; a rank may list any, typically its owned
    ones) to x = 0: zero their rows and columns in all three matrices, with ``diagonal`` on
    K's diagonal and 0 on C's and M's.

    The constrained rows then read 1 x_i = 0 whatever lambda, which adds only infinite
    eigenvalues (invisible to shift-and-invert at a finite target), and the columns decouple
    x_i from the free dofs, so that the finite spectrum is the reduced system's. A 1 on M's
    diagonal too (as for a linear solve) would add the spurious pair lambda^2 + 1 = 0, i.e.
    lambda = +-i. A ``diagonal`` of the order of K's keeps the LU's pivots balanced.
    """
    rows = np.asarray(rows, dtype=PETSc.IntType)
    for A, value in ((K, diagonal), (C, 0.0), (M, 0.0)):
        A.zeroRowsColumns(rows, value)


def _solver(K, C, M, nev, target, comm, tol, max_it) -> SLEPc.PEP:
    pep = SLEPc.PEP().create(comm)
    pep.setOperators([K, C, M])
    pep.setProblemType(SLEPc.PEP.ProblemType.GENERAL)
    pep.setType(SLEPc.PEP.Type.TOAR)
    pep.setDimensions(nev=nev)
    pep.setTolerances(tol=tol, max_it=max_it)
    pep.setWhichEigenpairs(SLEPc.PEP.Which.TARGET_MAGNITUDE)
    pep.setTarget(target)
    st = pep.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    ksp = st.getKSP()
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType("mumps")
    pep.setOptionsPrefix(OPTIONS_PREFIX)
    pep.setFromOptions()
    if not PETSc.Options().hasName(f"-{OPTIONS_PREFIX}pep_scale"):
        # after setFromOptions: SLEPc 3.18 re-applies a set scale with the factor 0 (an error)
        pep.setScale(SLEPc.PEP.Scale.SCALAR)
    return pep


def quadratic_eigenpairs(K: PETSc.Mat, C: PETSc.Mat, M: PETSc.Mat, *, nev: int,
                         target: float, comm, tol: float = 1e-10,
                         max_it: int = 1000) -> list[EigenPair]:
    """The converged eigenpairs of (lambda^2 M + lambda C + K) x = 0 nearest the real
    ``target`` (1/s): all that converged, at least ``nev`` (else a RuntimeError: a missing
    mode could be the unstable one), sorted by decreasing Re lambda (the most unstable first).

    A complex lambda comes with its conjugate (both are returned; filter Im >= 0 for one per
    mode). ``tol`` is SLEPc's convergence tolerance on the (scaled) residual; ``error`` reports
    each pair's backward error of the unscaled problem.
    """
    pep = _solver(K, C, M, nev, float(target), comm, tol, max_it)
    try:
        pep.solve()
        if pep.getConverged() < nev:
            raise RuntimeError(
                f"quadratic_eigenpairs: {pep.getConverged()} of {nev} eigenpairs converged near "
                f"{target} in {pep.getIterationNumber()} restarts; a target nearer the wanted "
                f"modes, a larger max_it or -{OPTIONS_PREFIX}pep_ncv may help")
        real, imag = K.createVecRight(), K.createVecRight()
        pairs = []
        for i in range(pep.getConverged()):
            value = complex(pep.getEigenpair(i, real, imag))
            error = pep.computeError(i, SLEPc.PEP.ErrorType.BACKWARD)
            pairs.append(EigenPair(value, float(error), real.copy(), imag.copy()))
        real.destroy()
        imag.destroy()
    finally:
        pep.destroy()
    return sorted(pairs, key=lambda p: (-p.value.real, -p.value.imag))
