"""Many scalar functionals in one compiled form.

A run's diagnostics (energies, contact forces, the patch's measures, the works of a step) and a
steady state's powers are a dozen scalar functionals each, J_i(u) = int f_i dX + int g_i dS.
Compiled one by one, each is a JIT module of its own, with its own C compile on an empty cache.
``ScalarSet`` tests their sum with the cell-wise constant vector q of a DG0 space with one
component per functional,

    L(q) = sum_i (int f_i q_i dX + int g_i q_i dS),

so that the i-th component of the assembled vector, summed over the cells, is J_i: one module
and one assembly for all of them (every integral's measure and metadata kept as it was).
"""

from __future__ import annotations

import ufl
from mpi4py import MPI

from fenics_rolling import compat


class ScalarSet:
    """Named scalar forms (``{name: ufl.Form}``) compiled and assembled together."""

    def __init__(self, msh, forms: dict, comm: MPI.Comm):
        self.comm = comm
        self.names = tuple(forms)
        count = max(len(self.names), 2)     # a vector of at least two components
        self.space = compat.vector_space(msh, 0, family="DG", dim=count)
        q = ufl.TestFunction(self.space)
        integrals = [integral.reconstruct(integrand=integral.integrand() * q[i])
                     for i, name in enumerate(self.names) for integral in forms[name].integrals()]
        self.form = compat.create_form(ufl.Form(integrals))
        self._values = compat.assemble_vector_new(self.form)
        self._count = count

    def evaluate(self) -> dict[str, float]:
        """{name: value} at the current coefficients (collective)."""
        compat.assemble_vector_into(self._values, self.form)
        local = self._values.array_r.reshape(-1, self._count).sum(axis=0)
        total = self.comm.allreduce(local, op=MPI.SUM)
        return {name: float(total[i]) for i, name in enumerate(self.names)}
