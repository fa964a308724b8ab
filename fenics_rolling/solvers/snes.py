"""One PETSc SNES per scene, options prefix ``rolling_``, MUMPS LU by default.

The scene's solver type, tolerances and iteration limit are set on the SNES itself, and the
scene-independent defaults (the linear solver, the line search) go into the PETSc options
database under the prefix where the user has not set them; then ``setFromOptions`` reads the
user's options over both, so ``-rolling_snes_monitor``,
``-rolling_snes_type newtonls -rolling_snes_linesearch_type bt``, ``-rolling_ksp_rtol 1e-10``
and the like work from the command line (or ``PETSC_OPTIONS``). The solver never writes UFL.

The linear solver of each Newton step (``NewtonSolver(linear_solver=...)``, see
``LINEAR_SOLVERS``):

- ``"lu"``: ``ksp preonly`` + MUMPS LU (the default), one factorisation per Jacobian;
- ``"gamg"``: right-preconditioned GMRES (the Jacobian with friction is non-symmetric; the right
  side makes ``ksp_rtol`` a bound on the true residual of the Newton equation) with aggregation
  algebraic multigrid, which needs the rigid-body modes as the Jacobian's near-nullspace
  (``rigid_body_modes``). Its set-up is redone for every Jacobian, like LU's factorisation.

A linear solve that does not converge makes SNES stop with DIVERGED_LINEAR_SOLVE (a negative
reason), which the caller treats as a failed step like any other divergence.
"""

from __future__ import annotations

import atexit
import dataclasses

import numpy as np
from dolfinx import fem
from petsc4py import PETSc

from fenics_rolling import compat, profiling

PREFIX = "rolling_"

#: The defaults of the Newton steps' linear solvers, written under ``PREFIX`` where not set.
#: GAMG, measured on a M + K of the 3D P2 wheel (a = 1/(beta dt^2), dt = 2e-3 s; 32k and 106k
#: dofs, serial and 2 ranks): the Krylov tolerance 1e-8 of the true residual is Newton's forcing
#: term (the nonlinear iterations stay those of LU); plain aggregation (``agg_nsmooths 0``) needs
#: ~25 iterations against ~22 smoothed, but sets up 5-10x faster (P2 rows are dense, so the
#: prolongator smoothing is the dearest part), and the set-up is paid every Newton iteration;
#: it stays ahead up to dt = 0.2 s (82 against 40 iterations). The threshold (0 to 0.05) hardly
#: matters. BoomerAMG (hypre, nodal coarsening) took 2-3x GAMG's time and is not offered.
LINEAR_SOLVER_OPTIONS = {
    "lu": {
        "ksp_type": "preonly",
        "pc_type": "lu",
        "pc_factor_mat_solver_type": "mumps",
    },
    "gamg": {
        "ksp_type": "gmres",
        "ksp_pc_side": "right",
        "ksp_gmres_restart": 100,
        "ksp_rtol": 1e-8,
        "ksp_max_it": 500,
        "pc_type": "gamg",
        "pc_gamg_type": "agg",
        "pc_gamg_agg_nsmooths": 0,
        "pc_gamg_threshold": 0.01,
        "mg_levels_ksp_type": "chebyshev",
        "mg_levels_pc_type": "jacobi",
    },
}
#: The allowed values of ``linear_solver``.
LINEAR_SOLVERS = tuple(LINEAR_SOLVER_OPTIONS)
#: The linear solvers that need the rigid-body modes as the Jacobian's near-nullspace.
NEEDS_NEAR_NULLSPACE = ("gamg",)

# The defaults this module wrote into the (process-wide) options database, by key: a later
# solver may overwrite its own module's default (a "gamg" scene after an "lu" one), never a
# value the user set.
_written: dict[str, str] = {}


def written_defaults() -> set[str]:
    """The options (full names) that hold this module's defaults, not the user's values."""
    opts = PETSc.Options()
    return {name for name, value in _written.items()
            if opts.hasName(name) and opts.getString(name) == value}


def _write_defaults(opts: PETSc.Options, defaults: dict) -> None:
    """Write ``defaults`` under ``PREFIX`` where the user has not set the option."""
    for key, value in defaults.items():
        name = PREFIX + key
        if opts.hasName(name) and _written.get(name) != opts.getString(name):
            continue                    # the user's
        opts[name] = value
        _written[name] = opts.getString(name)


def rigid_body_modes(V: fem.FunctionSpace) -> PETSc.NullSpace:
    """The rigid-body modes of a vector Lagrange space, orthonormal, as a PETSc near-nullspace.

    Translations along the axes and rotations about the axes through the mean dof point (3 in
    2D, 6 in 3D), at the dof points: the kernel of the small-strain stiffness without Dirichlet
    conditions where the space holds the affine fields (degree >= the mesh's geometric degree;
    P1 on the quadratic wheel holds only the translations exactly, which is still the
    near-nullspace GAMG needs). The vectors have the layout of ``compat.create_matrix``'s rows
    (the owned nodes x block size). Collective.
    """
    comm = V.mesh.comm
    gdim = V.mesh.geometry.dim
    index_map, bs = V.dofmap.index_map, V.dofmap.index_map_bs
    if bs != gdim or gdim not in (2, 3):
        raise ValueError(f"rigid_body_modes: needs a vector space of block size = gdim in 2D or "
                         f"3D, got block size {bs}, gdim {gdim}")
    n = index_map.size_local
    x = V.tabulate_dof_coordinates()[:n, :gdim]
    n_global = comm.allreduce(n)
    centre = comm.allreduce(x.sum(axis=0)) / n_global
    x = x - centre
    # (mode, node, component): translations, then rotations about the axes (in 2D about z)
    modes = np.zeros((3 if gdim == 2 else 6, n, gdim))
    for c in range(gdim):
        modes[c, :, c] = 1.0
    if gdim == 2:
        modes[2, :, 0], modes[2, :, 1] = -x[:, 1], x[:, 0]
    else:
        for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):   # about x, y, z
            modes[3 + k, :, i], modes[3 + k, :, j] = -x[:, j], x[:, i]
    vectors = []
    for mode in modes:
        vec = PETSc.Vec().createMPI((n * bs, PETSc.DECIDE), bsize=bs, comm=comm)
        vec.setArray(mode.reshape(-1))
        vectors.append(vec)
    # Gram-Schmidt twice: orthonormal to rounding also where the mesh is far from the origin
    for _ in range(2):
        for i, vec in enumerate(vectors):
            for prior in vectors[:i]:
                vec.axpy(-vec.dot(prior), prior)
            vec.normalize()
    return PETSc.NullSpace().create(vectors=vectors, comm=comm)


@dataclasses.dataclass
class SolveResult:
    converged: bool
    iterations: int
    reason: int
    residual: float


class NewtonSolver:
    """Newton on R(u) = 0 with the compiled residual and Jacobian of a ``RollingProblem``."""

    def __init__(self, comm, residual_form, jacobian_form, u, *, snes_type: str,
                 max_iterations: int, atol: float, rtol: float = 1e-10,
                 linear_solver: str = "lu", near_nullspace: PETSc.NullSpace | None = None,
                 bcs=(), constrain=None, before_residual=None, rank_one=None):
        """``linear_solver``: one of ``LINEAR_SOLVERS``; ``near_nullspace``: set on the Jacobian
        (for "gamg" the rigid-body modes of ``u``'s space when not given)."""
        if linear_solver not in LINEAR_SOLVERS:
            raise ValueError(f"solver.linear_solver = {linear_solver!r} is not one of "
                             f"{', '.join(LINEAR_SOLVERS)}")
        self.linear_solver = linear_solver
        # homogeneous Dirichlet conditions: unit rows and columns in the Jacobian, and
        # ``constrain(b)`` zeroes the residual there (RollingProblem.constrain)
        self.bcs = list(bcs)
        self.constrain = constrain
        # ``before_residual()``: called before each residual assembly (the implicit braking
        # moment from the iterate, ``braking.ImplicitBrake.update``); ``rank_one()``: None or
        # (a, g), a rank-1 term a g^T of the Jacobian that the form does not have (the brake's,
        # ``ImplicitBrake.rank_one``). With it the Jacobian is a shell, the assembled one plus
        # a g^T, preconditioned by the assembled one: GMRES (for "lu" too: with the exact LU of
        # the assembled part it converges in 2 iterations, a rank-1 perturbation).
        self.before_residual = before_residual
        self._rank_one = rank_one
        self._shell = None
        self.u = u
        self.residual_form = residual_form
        self.jacobian_form = jacobian_form
        self.b = compat.assemble_vector_new(residual_form)
        # SNES iterates on its own vector: trial points (line search, trust region) are copied
        # into u for assembly and must not overwrite the iterate.
        self.x = compat.petsc_vector(u).copy()
        self.A = compat.create_matrix(jacobian_form)
        self._own_nullspace = near_nullspace is None and linear_solver in NEEDS_NEAR_NULLSPACE
        if self._own_nullspace:
            near_nullspace = rigid_body_modes(u.function_space)
        if near_nullspace is not None:
            self.A.setNearNullSpace(near_nullspace)
        self.near_nullspace = near_nullspace
        self.factorisations = 0         # Jacobian factorisations, or preconditioner set-ups
        self.linear_iterations = 0      # Krylov iterations over all solves (1 per LU solve)
        self.reasons: dict[int, int] = {}   # SNES converged/diverged reason -> count
        opts = PETSc.Options()
        # The same for every scene: written into the options database where not set there.
        _write_defaults(opts, {
            "snes_stol": 0.0,
            "snes_linesearch_type": "bt",
            "snes_divergence_tolerance": -1,
        })
        _write_defaults(opts, LINEAR_SOLVER_OPTIONS[linear_solver])
        snes = PETSc.SNES().create(comm)
        snes.setOptionsPrefix(PREFIX)
        # The scene's own values are set on this SNES, not in the (process-wide) database: a
        # command-line option still overrides them in setFromOptions, an earlier scene does not.
        snes.setType(snes_type)
        snes.setTolerances(rtol=rtol, atol=atol, max_it=max_iterations)
        snes.setFunction(self._residual, self.b)
        if rank_one is None:
            snes.setJacobian(self._jacobian, self.A)
        else:
            self._shell = _RankOneShell(self.A)
            self.J = PETSc.Mat().createPython(self.A.getSizes(), self._shell, comm=comm)
            self.J.setUp()
            _SHELLS.append(self)
            snes.setJacobian(self._jacobian, self.J, self.A)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        if rank_one is not None and linear_solver == "lu":
            snes.getKSP().setType("gmres")
            snes.getKSP().setTolerances(rtol=1e-12, max_it=50)
        self.snes = snes

    def _set_state(self, x: PETSc.Vec) -> None:
        target = compat.petsc_vector(self.u)
        x.copy(target)
        target.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _residual(self, snes, x, b) -> None:
        with profiling.timer("residual assembly"):
            self._set_state(x)
            if self.before_residual is not None:
                self.before_residual()
            compat.assemble_vector_into(b, self.residual_form)
            if self.constrain is not None:
                self.constrain(b)

    def _jacobian(self, snes, x, A, P) -> None:
        with profiling.timer("jacobian assembly"):
            self._set_state(x)
            # with a rank-1 term A is the shell and P the assembled part, its preconditioner
            compat.assemble_matrix_into(P, self.jacobian_form, self.bcs)
            if self._shell is not None:
                self._shell.set(self._rank_one())
        # Factorise here, so that the profile tells the factorisation from the solves; the
        # KSP's own set-up then finds the operator unchanged and keeps the factor. With an
        # iterative linear solver the "factorisation" is the preconditioner's set-up (the AMG
        # hierarchy of the new Jacobian).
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
        self.linear_iterations += self.snes.getLinearSolveIterations()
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
        if self._shell is not None:
            self._shell.set(None)
            self.J.destroy()
            self._shell = None
            if self in _SHELLS:
                _SHELLS.remove(self)
        if self._own_nullspace:
            self.near_nullspace.destroy()
        self.A.destroy()
        self.b.destroy()
        self.x.destroy()


#: The solvers with a python-context Jacobian not destroyed yet: destroyed at exit, before
#: PETSc finalises (a python matrix collected after that crashes the interpreter's exit).
_SHELLS: list = []


@atexit.register
def _destroy_shells() -> None:
    for solver in list(_SHELLS):
        solver.destroy()


class _RankOneShell:
    """The Jacobian A + a g^T as a PETSc python matrix (``NewtonSolver(rank_one=...)``)."""

    def __init__(self, A: PETSc.Mat):
        self.A = A
        self.pair = None

    def set(self, pair) -> None:
        if self.pair is not None:
            for vec in self.pair:
                vec.destroy()
        self.pair = pair

    def mult(self, mat, x: PETSc.Vec, y: PETSc.Vec) -> None:
        self.A.mult(x, y)
        if self.pair is not None:
            a, g = self.pair
            y.axpy(g.dot(x), a)

    def multTranspose(self, mat, x: PETSc.Vec, y: PETSc.Vec) -> None:
        """(A + a g^T)^T x = A^T x + g (a . x): PETSc 3.22's trust region (Cauchy point of
        its dogleg) multiplies by the transpose."""
        self.A.multTranspose(x, y)
        if self.pair is not None:
            a, g = self.pair
            y.axpy(a.dot(x), g)
