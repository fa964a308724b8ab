"""One PETSc SNES per scene, options prefix ``rolling_``, MUMPS LU by default.

The scene's solver type, tolerances and iteration limit are set on the SNES itself, and the
scene-independent defaults (LU with MUMPS, the line search) go into the PETSc options database
under the prefix where the user has not set them; then ``setFromOptions`` reads the user's
options over both, so ``-rolling_snes_monitor``,
``-rolling_snes_type newtonls -rolling_snes_linesearch_type bt`` and the like work from the
command line (or ``PETSC_OPTIONS``). The solver never writes UFL.
"""

from __future__ import annotations

import dataclasses

from petsc4py import PETSc

from fenics_rolling import compat, profiling

PREFIX = "rolling_"


@dataclasses.dataclass
class SolveResult:
    converged: bool
    iterations: int
    reason: int
    residual: float


class NewtonSolver:
    """Newton on R(u) = 0 with the compiled residual and Jacobian of a ``RollingProblem``."""

    def __init__(self, comm, residual_form, jacobian_form, u, *, snes_type: str,
                 max_iterations: int, atol: float, rtol: float = 1e-10):
        self.u = u
        self.residual_form = residual_form
        self.jacobian_form = jacobian_form
        self.b = compat.assemble_vector_new(residual_form)
        # SNES iterates on its own vector: trial points (line search, trust region) are copied
        # into u for assembly and must not overwrite the iterate.
        self.x = compat.petsc_vector(u).copy()
        self.A = compat.create_matrix(jacobian_form)
        self.factorisations = 0
        self.reasons: dict[int, int] = {}   # SNES converged/diverged reason -> count
        opts = PETSc.Options()
        # The same for every scene: written into the options database where not set there.
        constant = {
            "snes_stol": 0.0,
            "snes_linesearch_type": "bt",
            "snes_divergence_tolerance": -1,
            "ksp_type": "preonly",
            "pc_type": "lu",
            "pc_factor_mat_solver_type": "mumps",
        }
        for key, value in constant.items():
            if not opts.hasName(PREFIX + key):
                opts[PREFIX + key] = value
        snes = PETSc.SNES().create(comm)
        snes.setOptionsPrefix(PREFIX)
        # The scene's own values are set on this SNES, not in the (process-wide) database: a
        # command-line option still overrides them in setFromOptions, an earlier scene does not.
        snes.setType(snes_type)
        snes.setTolerances(rtol=rtol, atol=atol, max_it=max_iterations)
        snes.setFunction(self._residual, self.b)
        snes.setJacobian(self._jacobian, self.A)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        self.snes = snes

    def _set_state(self, x: PETSc.Vec) -> None:
        target = compat.petsc_vector(self.u)
        x.copy(target)
        target.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _residual(self, snes, x, b) -> None:
        with profiling.timer("residual assembly"):
            self._set_state(x)
            compat.assemble_vector_into(b, self.residual_form)

    def _jacobian(self, snes, x, A, P) -> None:
        with profiling.timer("jacobian assembly"):
            self._set_state(x)
            compat.assemble_matrix_into(A, self.jacobian_form)
        # Factorise here, so that the profile tells the factorisation from the solves; the
        # KSP's own set-up then finds the operator unchanged and keeps the factor.
        with profiling.timer("factorisation"):
            ksp = snes.getKSP()
            ksp.setOperators(A, P)
            ksp.setUp()
        self.factorisations += 1

    def solve(self) -> SolveResult:
        """Solve from the current content of ``u`` (the predictor); ``u`` holds the result.

        The profile's "solve" section is the SNES time less the assemblies and factorisations
        it called (``Simulation`` books the difference).
        """
        compat.petsc_vector(self.u).copy(self.x)
        self.snes.solve(None, self.x)
        self._set_state(self.x)
        reason = self.snes.getConvergedReason()
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        norm = self.snes.getFunctionNorm()
        return SolveResult(reason > 0 and norm == norm, self.snes.getIterationNumber(), reason,
                           norm)

    @property
    def type(self) -> str:
        return self.snes.getType()

    def destroy(self) -> None:
        self.snes.destroy()
        self.A.destroy()
        self.b.destroy()
        self.x.destroy()
