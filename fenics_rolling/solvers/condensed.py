"""Condensed Newton: a stored factorisation of the bulk tangent and the exact contact block.

Used by the linearised kinds always, and by the nonlinear kind by default (its residual, the
corotational linear tangent: ``models.linear.StoredTangent``). See ``CondensedNewton``.
"""

from __future__ import annotations

import math

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import braking, compat, profiling
from fenics_rolling.solvers.anderson import AndersonMixing
from fenics_rolling.solvers.bulk_factor import BulkFactor
from fenics_rolling.solvers.snes import SolveResult


def node_dofs(nodes: np.ndarray, gdim: int) -> np.ndarray:
    """The gdim dofs (components in order) of each node, node by node."""
    return (gdim * np.asarray(nodes)[:, None] + np.arange(gdim)).ravel()


def tread_dofs(problem, comm: MPI.Comm) -> np.ndarray:
    """Global dof numbers (every component of each node, sorted) of every node on the tread,
    from the tread nodes of every rank (ghosts included: a node owned by one rank may lie on
    tread facets of another's cells only)."""
    nodes = np.unique(np.concatenate(comm.allgather(problem.tread_nodes()[1])))
    return node_dofs(nodes, problem.gdim)


class CondensedNewton:
    """Newton for the linearised kinds with a stored factorisation and exact contact condensation.

    The tangent of a step is T = D A D^T + Kc with the bulk part A = a_M M + a_K K (D the rotation
    of the frame, nodewise: in 3D the best-fit rotation R; M is invariant under it) and the
    contact Jacobian Kc, which lives on the few tread dofs in contact. A is factorised once per
    (dt, integrator) and its tread compliance G = P A^-1 P^T (P: all tread dofs) filled in
    column by column as tread nodes first come into contact (``_complete``); each iteration
    then solves T dx = r exactly
    (Woodbury) with one solve with the stored factor and one small dense system:
        r_b = D^T r,  y = A^-1 r_b,  (I + Kc_b G_cc) l = Kc_b y_c,  dx = D (y - Z_c l),
    Kc_b = D^T Kc D on the contact dofs c, Z = A^-1 P^T the tread's columns of A^-1, kept
    with G (a second solve, dx = D A^-1 (r_b - P_c^T l), where they would take more than
    ``MAX_COLUMN_BYTES``). The contact (the stiff part: sticking friction is
    ~1e3 times stiffer than the wheel) converges quadratically; what is left out of T (the
    rotation's dependence on u, the follower moment's load stiffness) is of the order of the
    strain, so the rate is
    linear with a small factor. An armed brake (``braking.ImplicitBrake``) adds its rank-1
    term a g^T to T, solved exactly by Sherman-Morrison with one more solve. Each correction
    is backtracked until the residual norm falls.
    A is factorised once per time step size (a few are cached for the adaptive steps).
    """

    CACHE = 4
    #: The PETSc options (after the prefix ``rolling_``) this solver reads: SNES's tolerances,
    #: iteration limit and monitor, which mean the same here, and its own.
    OWN_OPTIONS = ("bulk_factor", "anderson_depth")
    OPTIONS = ("snes_max_it", "snes_rtol", "snes_atol", "snes_monitor") + OWN_OPTIONS
    #: A factor is reused while its tangent coefficients are this close (relative) to the
    #: step's: the end of a phase cuts dt by round-off, and the settle damping ("auto") drifts
    #: from step to step. The mismatch adds about as much to the contraction per iteration.
    TANGENT_TOLERANCE = 0.02
    MAX_BACKTRACKS = 6
    #: The computed tread columns of A^-1 (owned rows) are kept while they take at most this
    #: many bytes on a rank (8 bytes x owned dofs x columns computed: all of the default 2D
    #: wheel's tread, 63 MB serially); they save the second solve of each iteration.
    MAX_COLUMN_BYTES = 256 * 2**20
    #: Corrections kept for the Anderson acceleration while the settle damping is on (PETSc
    #: option -rolling_anderson_depth; 0 turns it off). The stored tangent leaves that damping
    #: out, a linear error (contraction ~0.1) that the mixing removes: the settle takes 2.5
    #: instead of 3.2 iterations a step. Without it (the drive) the tangent misses only terms
    #: of the order of the strain, whose error points a new way each iteration, and the mixing
    #: costs iterations: with it over the whole run against the settle alone, the default
    #: scene took 4.16 against 4.06 a step (the time per step within this host's noise), the
    #: wheel pushed to 1 m/s 6.56 against 5.85, the corotational kind 3.70 against 3.21
    #: (2026-12-25, this session's machine, serially). So the drive uses
    #: ``DRIVE_ANDERSON_DEPTH`` unless the option is given, which then holds in both.
    ANDERSON_DEPTH = 3
    DRIVE_ANDERSON_DEPTH = 0

    def __init__(self, problem, tangent, *, atol: float, max_iterations: int,
                 rtol: float = 1e-10):
        """``tangent``: the model's ``models.linear.StoredTangent`` (K, the boundary forms, the
        frame)."""
        self.problem = problem
        self.tangent = tangent
        self.comm = problem.comm
        self.atol, self.rtol, self.max_iterations = atol, rtol, max_iterations
        # a ghosted vector of the residual's layout (the nonlinear kind's own residual form:
        # the stored tangent's boundary form is then never compiled)
        residual_form = getattr(problem.model, "residual_form", None)
        self.b = compat.assemble_vector_new(tangent.boundary_form if residual_form is None
                                            else residual_form)
        self._rb = tangent.K.createVecLeft()
        self._y = tangent.K.createVecLeft()
        self._u_start = tangent.K.createVecLeft()
        self.Kc = compat.create_matrix(tangent.contact_jacobian_form)
        self._factors: list[dict] = []
        self.tread = tread_dofs(problem, self.comm)
        local, glob, _, X = problem.tread_nodes()
        owned = local < problem.V.dofmap.index_map.size_local
        self._tread_local, self._tread_owned = local[owned], glob[owned]
        self._tread_y = X[owned, 1]
        self._near = 2.0 * problem.scene.mesh.tread_size
        self.gdim = problem.gdim
        rstart = tangent.K.getOwnershipRange()[0]
        self._constrained = (rstart + problem.constrained).astype(PETSc.IntType)
        options = PETSc.Options()
        # the SNES options that mean the same here (PETSc's names, the solver's prefix)
        self.max_iterations = options.getInt("rolling_snes_max_it", self.max_iterations)
        self.rtol = options.getReal("rolling_snes_rtol", self.rtol)
        self.atol = options.getReal("rolling_snes_atol", self.atol)
        # a sequential copy of a 3D wheel's matrix on every rank would not scale
        self.backend = options.getString("rolling_bulk_factor",
                                         "redundant" if self.gdim == 2 else "mumps")
        self.reasons: dict[int, int] = {}
        self.factorisations = 0
        self.monitor = options.hasName("rolling_snes_monitor")
        self.anderson_depth = options.getInt("rolling_anderson_depth", self.ANDERSON_DEPTH)
        self.drive_anderson_depth = (self.anderson_depth
                                     if options.hasName("rolling_anderson_depth")
                                     else self.DRIVE_ANDERSON_DEPTH)

    @property
    def type(self) -> str:
        return "condensed-newton"

    # -- factorisations -------------------------------------------------------------------------
    def _factor(self) -> dict:
        a_mass, a_stiff = self.tangent.coefficients()
        if a_mass <= 0.0:
            raise ValueError("the condensed Newton solves dynamic steps only: with no inertia "
                             "the bulk matrix has the rigid-body modes in its null space")
        for entry in self._factors:
            if (math.isclose(entry["a_mass"], a_mass, rel_tol=self.TANGENT_TOLERANCE)
                    and math.isclose(entry["a_stiff"], a_stiff, rel_tol=self.TANGENT_TOLERANCE)):
                return entry
        return self._new_factor(a_mass, a_stiff)

    def cached_coefficients(self) -> list[tuple[float, float]]:
        """The (a_M, a_K) of the cached factors, newest first (for a checkpoint)."""
        return [(entry["a_mass"], entry["a_stiff"]) for entry in self._factors]

    def warm(self, coefficients) -> None:
        """Factorise the tangents of ``cached_coefficients`` (a resumed run: the cache the
        uninterrupted run had, so that it reuses the same factors)."""
        for a_mass, a_stiff in reversed(coefficients):
            self._new_factor(a_mass, a_stiff)

    def _new_factor(self, a_mass: float, a_stiff: float) -> dict:
        clock = profiling.timer("factorisation")
        p = self.problem
        A = self.tangent.K.duplicate(copy=True)
        A.scale(a_stiff)
        A.axpy(a_mass, p.mass_matrix, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        if len(self._constrained):      # u_z = 0 on the sides
            A.zeroRowsColumns(self._constrained, 1.0)
        factor = BulkFactor(A, self.comm, self.backend)
        n = len(self.tread)
        owned = A.getOwnershipRange()[1] - A.getOwnershipRange()[0]
        # G's and Z's columns are computed as tread dofs first come near the support line and
        # stored in the order computed ("slot" maps a tread position to its column): a 3D
        # tread has far more dofs than ever touch the bedding in a run.
        entry = {"a_mass": a_mass, "a_stiff": a_stiff, "factor": factor, "A": A,
                 "G": np.empty((n, 0)), "slot": np.full(n, -1), "count": 0,
                 "owned_bytes": self.comm.allreduce(8 * owned, op=MPI.MAX),
                 "Z": np.empty((0, owned))}      # rows: columns of A^-1 P^T, owned entries
        self._factors.insert(0, entry)
        for old in self._factors[self.CACHE:]:
            self._release(old)
        del self._factors[self.CACHE:]
        self.factorisations += 1
        clock.stop()
        return entry

    @staticmethod
    def _release(entry: dict) -> None:
        entry["factor"].destroy()
        entry["A"].destroy()

    # -- the contact block ----------------------------------------------------------------------
    def _contact_block(self):
        """Kc on the tread dofs in contact, gathered on every rank: (global dofs, dense).

        Only the rows of the owned tread nodes near the support line are read: a facet in
        contact has a quadrature point below the line, so its nodes lie less than a facet
        length above it (``_near``: two tread element sizes).
        """
        gdim = self.gdim
        compat.assemble_matrix_into(self.Kc, self.tangent.contact_jacobian_form)
        y = self._tread_y + self.problem.u.x.array.reshape(-1, gdim)[self._tread_local, 1]
        level = float(self.problem.params.level.value)
        mine = np.sort(self._tread_owned[y < level + self._near])
        nodes = np.unique(np.concatenate(self.comm.allgather(mine)))
        dofs = node_dofs(nodes, gdim).astype(PETSc.IntType)
        rows = node_dofs(mine, gdim).astype(PETSc.IntType)
        block = (self.Kc.getValues(rows, dofs).reshape(len(rows), len(dofs)) if len(rows)
                 else np.zeros((0, len(dofs))))
        dense = np.zeros((len(dofs), len(dofs)))
        for where, values in self.comm.allgather((rows, block)):
            dense[np.searchsorted(dofs, where)] = values
        if len(self._constrained):      # u_z = 0 on the sides: no contact stiffness there
            fixed = np.isin(dofs, np.concatenate(self.comm.allgather(self._constrained)))
            dense[fixed, :] = 0.0
            dense[:, fixed] = 0.0
        # the nodes with an entry: the patch
        used = (np.abs(dense) > 0.0).reshape(len(nodes), gdim, len(nodes), gdim).any(axis=(1, 3))
        keep = np.repeat(used.any(axis=1) | used.any(axis=0), gdim)
        return dofs[keep], dense[np.ix_(keep, keep)]

    def _gather(self, vec: PETSc.Vec, dofs: np.ndarray) -> np.ndarray:
        """Values of a distributed vector at global dofs, on every rank."""
        rstart, rend = vec.getOwnershipRange()
        mine = (dofs >= rstart) & (dofs < rend)
        values = np.zeros(len(dofs))
        values[mine] = vec.array_r[dofs[mine] - rstart]
        return self.comm.allreduce(values, op=MPI.SUM)

    # -- the iteration --------------------------------------------------------------------------
    def _rotate(self, vec: PETSc.Vec, D: np.ndarray) -> None:
        arr = vec.array.reshape(-1, self.gdim)
        arr[:] = arr @ D.T

    def _complete(self, entry: dict, positions: np.ndarray) -> None:
        """Compute the columns of G (and Z) that the contact set needs and were not computed
        yet; Z is dropped (the second solve used instead) once it would pass
        ``MAX_COLUMN_BYTES``."""
        missing = positions[entry["slot"][positions] < 0]
        if len(missing) == 0:
            return
        count = entry["count"] + len(missing)
        if entry["Z"] is not None and count * entry["owned_bytes"] > self.MAX_COLUMN_BYTES:
            entry["Z"] = None
        owned = None if entry["Z"] is None else np.empty((len(missing), entry["Z"].shape[1]))
        with profiling.timer("factorisation"):
            columns = entry["factor"].compliance(self.tread, missing, owned)
        entry["G"] = np.hstack((entry["G"], columns))
        if owned is not None:
            entry["Z"] = np.vstack((entry["Z"], owned))
        entry["slot"][missing] = np.arange(entry["count"], count)
        entry["count"] = count

    def _step(self, entry: dict, D: np.ndarray) -> None:
        """Solve T dx = b for the Newton correction, into ``self._y`` (global frame); with an
        armed brake T + a g^T (``braking``: Sherman-Morrison, one more solve with T)."""
        with profiling.timer("jacobian assembly"):
            active, Kc = self._contact_block()
            rank_one = self.problem.brake.rank_one()
        braking.sherman_morrison(lambda rhs, out: self._solve(entry, D, active, Kc, rhs, out),
                                 self.b, self._y, rank_one)

    def _solve(self, entry: dict, D: np.ndarray, active, Kc, rhs: PETSc.Vec,
               out: PETSc.Vec) -> None:
        """out = T^-1 rhs (global frame) with the contact block (active, Kc)."""
        factor = entry["factor"]
        rhs.copy(self._rb)
        self._rotate(self._rb, D.T)
        factor.solve(self._rb, out)
        if len(active):
            turn = np.kron(np.eye(len(active) // self.gdim), D)   # D on every node
            Kc_b = turn.T @ Kc @ turn                      # D^T (node block) D
            pos = np.searchsorted(self.tread, active)
            self._complete(entry, pos)
            slots = entry["slot"][pos]
            y_c = self._gather(out, active)
            lam = np.linalg.solve(np.eye(len(active)) + Kc_b @ entry["G"][np.ix_(pos, slots)],
                                  Kc_b @ y_c)
            if entry["Z"] is not None:      # A^-1 (r_b - P_c^T l) = y - (A^-1 P_c^T) l
                out.array[:] -= lam @ entry["Z"][slots]
            else:
                rstart, rend = self._rb.getOwnershipRange()
                mine = (active >= rstart) & (active < rend)
                self._rb.array[active[mine] - rstart] -= lam[mine]
                factor.solve(self._rb, out)
        self._rotate(out, D)
        if len(self._constrained):
            # u_z = 0 on the sides: the 3D frame's R mixes z with x and y where the fit has a
            # (small) tilt, so D y has z entries there; the constrained correction is zero
            out.array[self.problem.constrained] = 0.0

    def _residual(self) -> float:
        with profiling.timer("residual assembly"):
            self.problem.assemble_residual(self.b)
        return self.b.norm()

    def solve(self) -> SolveResult:
        """Solve from the current content of ``u`` (the predictor); ``u`` holds the result.

        Each correction is backtracked (halved up to ``MAX_BACKTRACKS`` times) until the
        residual norm decreases: the arctan friction is flat at large slip, and a full step can
        throw a tread point across the stick region and back (PETSc's SNES does the same with
        its line search or trust region in the nonlinear kind).
        """
        p = self.problem
        u = compat.petsc_vector(p.u)
        entry = self._factor()
        norm = norm0 = self._residual()
        iterations, converged = 0, False
        settling = float(p.integrator.settle_damping.value) > 0.0
        mixing = AndersonMixing(self.anderson_depth if settling else self.drive_anderson_depth)
        while True:
            if self.monitor and self.comm.rank == 0:
                print(f"    {iterations:2d} condensed Newton residual norm {norm:.6e}")
            if norm <= self.atol or norm <= self.rtol * norm0:
                converged = True
                break
            if iterations >= self.max_iterations or not math.isfinite(norm):
                break
            self._step(entry, self.tangent.rotation())
            u.copy(self._u_start)
            step, decreased = 1.0, False
            mixing.push(u.array, self._y.array)
            candidate = mixing.candidate(self.comm)
            if candidate is not None:
                u.array[:] = candidate
                u.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                trial = self._residual()
                decreased = trial < (1.0 - 1e-4) * norm
                if not decreased:       # the history misleads: a plain step from here
                    mixing.restart()
            for _ in range(0 if decreased else self.MAX_BACKTRACKS + 1):
                self._u_start.copy(u)
                u.axpy(-step, self._y)
                u.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
                trial = self._residual()
                if trial < (1.0 - 1e-4 * step) * norm:
                    decreased = True
                    break
                step *= 0.5
            norm = trial
            iterations += 1
            if not decreased:      # as SNES's DIVERGED_LINE_SEARCH: the step is retried
                break
        reason = (2 if norm <= self.atol else 3) if converged else (
            -5 if iterations >= self.max_iterations else -6)
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        return SolveResult(converged, iterations, reason, norm)

    def destroy(self) -> None:
        for entry in self._factors:
            self._release(entry)
        self.Kc.destroy()
