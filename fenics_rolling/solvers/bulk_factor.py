"""A factorised bulk matrix, its solves and its tread compliance (for ``condensed.py``)."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc


class BulkFactor:
    """A factorised bulk matrix A (distributed), its solves and its tread compliance.

    Backends (PETSc option ``-rolling_bulk_factor``):
    - ``"redundant"`` (default): every rank holds a sequential copy of A factorised by PETSc's
      LU with AMD ordering; a solve gathers the right-hand side, solves locally and keeps the
      owned part. At the sizes of a 2D wheel this solve is 4-5x faster than a distributed MUMPS
      solve (0.65 against 3.1 ms serially and 3.9 ms on 2 ranks, 9.4k dofs; benchmarks/README.md),
      and the factorisation is done a handful of times per run.
    - ``"mumps"``: the distributed MUMPS factorisation, for meshes too large to copy.
    """

    BLOCK = 256

    def __init__(self, A: PETSc.Mat, comm: MPI.Comm, backend: str):
        self.comm = comm
        self.backend = backend
        self.range = A.getOwnershipRange()
        if backend == "redundant":
            self._counts = np.array(comm.allgather(self.range[1] - self.range[0]))
            self.matrix = self._sequential_copy(A) if comm.size > 1 else A
            self._x_seq = self.matrix.createVecRight()
            self._b_seq = self.matrix.createVecLeft()
            kcomm = MPI.COMM_SELF
        elif backend == "mumps":
            self.matrix = A
            kcomm = comm
        else:
            raise ValueError(f"-rolling_bulk_factor {backend}: must be 'redundant' or 'mumps'")
        ksp = PETSc.KSP().create(kcomm)
        ksp.setOperators(self.matrix)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        if backend == "redundant":
            pc.setFactorSolverType("petsc")
            pc.setFactorOrdering("amd")
        else:
            pc.setFactorSolverType("mumps")
        ksp.setUp()
        self.ksp = ksp

    def _sequential_copy(self, A: PETSc.Mat) -> PETSc.Mat:
        indptr, cols, vals = A.getValuesCSR()
        parts = self.comm.allgather((indptr, cols, vals))
        offsets = np.cumsum([0] + [p[0][-1] for p in parts])
        indptr = np.concatenate([parts[0][0][:1]] + [p[0][1:] + o
                                                      for p, o in zip(parts, offsets)])
        cols = np.concatenate([p[1] for p in parts])
        vals = np.concatenate([p[2] for p in parts])
        n = A.getSize()[0]
        return PETSc.Mat().createAIJ([n, n], csr=(indptr.astype(PETSc.IntType),
                                                  cols.astype(PETSc.IntType), vals),
                                     comm=MPI.COMM_SELF)

    def solve(self, b: PETSc.Vec, x: PETSc.Vec) -> None:
        """x = A^-1 b (distributed vectors)."""
        if self.backend != "redundant" or self.comm.size == 1:
            self.ksp.solve(b, x)
            return
        self.comm.Allgatherv(b.array_r, (self._b_seq.array, self._counts))
        self.ksp.solve(self._b_seq, self._x_seq)
        x.array[:] = self._x_seq.array_r[self.range[0]:self.range[1]]

    def compliance(self, dofs: np.ndarray, columns: np.ndarray,
                   owned: np.ndarray | None = None) -> np.ndarray:
        """Columns ``columns`` of G = P A^-1 P^T for the global dofs ``dofs``, on every rank.

        If ``owned`` (an array of len(columns) by this rank's rows) is given, the same columns
        of A^-1 P^T, owned rows only, are stored in its rows as well.
        """
        n, m = len(dofs), len(columns)
        factor = self.ksp.getPC().getFactorMatrix()
        sequential = self.backend == "redundant" or self.comm.size == 1
        kcomm = MPI.COMM_SELF if sequential else self.comm
        rstart, rend = (0, factor.getSize()[0]) if sequential else self.range
        mine = np.flatnonzero((dofs >= rstart) & (dofs < rend))
        rows = np.empty((len(mine), m))
        for start in range(0, m, self.BLOCK):
            block = columns[start:start + self.BLOCK]
            B = PETSc.Mat().createDense([[rend - rstart, PETSc.DECIDE],
                                         [PETSc.DECIDE, len(block)]], comm=kcomm)
            B.setUp()
            for j, col in enumerate(block):
                if rstart <= dofs[col] < rend:
                    B.setValue(dofs[col], j, 1.0)
            B.assemble()
            X = B.duplicate()
            factor.matSolve(B, X)
            values = X.getDenseArray()
            rows[:, start:start + len(block)] = values[dofs[mine] - rstart]
            if owned is not None:
                lo = self.range[0] - rstart
                owned[start:start + len(block)] = values[lo:lo + self.range[1]
                                                         - self.range[0]].T
            B.destroy()
            X.destroy()
        if sequential:
            return rows
        G = np.empty((n, m))
        for where, values in self.comm.allgather((mine, rows)):
            G[where] = values
        return G

    def destroy(self) -> None:
        self.ksp.destroy()
        if self.backend == "redundant" and self.comm.size > 1:
            self.matrix.destroy()
