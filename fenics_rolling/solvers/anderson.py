"""Anderson acceleration of a fixed-point iteration (the condensed Newton's, ``condensed.py``)."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI


class AndersonMixing:
    """Anderson acceleration (type II, window ``depth``) of the condensed Newton iteration.

    The iteration is the fixed point of g(x) = x - T(x)^-1 r(x), with the correction f = -y =
    g(x) - x. From the last iterates x_i and corrections f_i, with the differences dX, dF of
    successive ones, the next iterate is
        x+ = x_k + f_k - (dX + dF) gamma,  gamma = argmin |f_k - dF gamma|_2,
    which on a linear problem is GMRES with T as the preconditioner, over the corrections
    seen: the part of the tangent's error that the stored factor misses (the geometric
    stiffness of the prestress near the patch, the frame's rotation with u) is learnt from the
    corrections themselves, at the cost of a few dot products.
    """

    def __init__(self, depth: int):
        self.depth = depth
        self.xs: list[np.ndarray] = []
        self.fs: list[np.ndarray] = []

    def push(self, x: np.ndarray, y: np.ndarray) -> None:
        """Add the iterate x and its correction -y (owned entries)."""
        self.xs.append(x.copy())
        self.fs.append(-y)
        del self.xs[:-(self.depth + 1)], self.fs[:-(self.depth + 1)]

    def restart(self) -> None:
        """Keep only the newest iterate."""
        del self.xs[:-1], self.fs[:-1]

    def candidate(self, comm: MPI.Comm) -> np.ndarray | None:
        """The accelerated iterate (owned entries), or None while there is no history."""
        if self.depth < 1 or len(self.xs) < 2:
            return None
        dX = np.diff(np.array(self.xs), axis=0).T
        dF = np.diff(np.array(self.fs), axis=0).T
        f = self.fs[-1]
        both = comm.allreduce(dF.T @ np.column_stack((dF, f)), op=MPI.SUM)
        gram, rhs = both[:, :-1], both[:, -1]
        gram[np.diag_indices_from(gram)] += 1e-14 * np.trace(gram)
        gamma = np.linalg.lstsq(gram, rhs, rcond=None)[0]
        return self.xs[-1] + f - (dX + dF) @ gamma
