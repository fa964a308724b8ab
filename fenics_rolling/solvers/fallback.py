"""A primary nonlinear solver with exact Newton behind it for the steps it does not solve."""

from __future__ import annotations

from fenics_rolling.solvers.snes import NewtonSolver, SolveResult


class FallbackSolver:
    """The condensed Newton first; a step it does not solve is solved again from the same
    predictor by exact Newton (PETSc SNES ``newtontr``, Jacobian assembled and factorised every
    iteration) before the time loop halves the step.

    The condensed iteration converges linearly and can stall where the stored tangent is far
    from the true one (large strain, a stiff bedding, a patch changing fast); Newton converges
    there at its own, higher, cost. ``fallbacks`` counts the steps Newton solved or tried.
    """

    def __init__(self, problem, primary, make_backup):
        self.problem = problem
        self.primary = primary
        self._make_backup = make_backup
        self.backup: NewtonSolver | None = None
        self.fallbacks = 0
        self.b = primary.b

    @property
    def type(self) -> str:
        return self.primary.type

    @property
    def factorisations(self) -> int:
        return self.primary.factorisations + (self.backup.factorisations if self.backup else 0)

    @property
    def reasons(self) -> dict[int, int]:
        reasons = dict(self.primary.reasons)
        for reason, count in (self.backup.reasons if self.backup else {}).items():
            reasons[reason] = reasons.get(reason, 0) + count
        return reasons

    def solve(self) -> SolveResult:
        u = self.problem.u.x.array
        predictor = u.copy()
        first = self.primary.solve()
        if first.converged:
            return first
        self.fallbacks += 1
        u[:] = predictor
        if self.backup is None:
            self.backup = self._make_backup()
        second = self.backup.solve()
        return SolveResult(second.converged, first.iterations + second.iterations,
                           second.reason, second.residual)

    def destroy(self) -> None:
        self.primary.destroy()
        if self.backup is not None:
            self.backup.destroy()
