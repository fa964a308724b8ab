"""The consistent acceleration: a_n from the equation of motion at the stored state."""

from __future__ import annotations

from petsc4py import PETSc

from fenics_rolling import compat


class ConsistentAcceleration:
    """Sets a_n so that M a_n = f(u_n, v_n, t), one solve with the (factorised) mass matrix.

    With inertia off and alpha_f = 1 the residual evaluates every force at exactly u_f = u_n
    and v_f = v_n (whatever the Newmark velocity of the unknown is), so at u = u_n it is
    -f(u_n, v_n, t). Needed where the forces jump while the state does not: the end of the
    settle damping, a push (generalised-alpha would carry the stale acceleration and drop to
    order 1.5).
    """

    def __init__(self, problem, b: PETSc.Vec):
        """``b``: a residual-shaped work vector (the solver's)."""
        self.problem, self.b = problem, b
        self._ksp = None

    def _solver(self) -> PETSc.KSP:
        """LU of the mass matrix; with constrained dofs (u_z = 0 on the sides) their rows and
        columns are the identity's, so that their acceleration is 0 (the residual is 0 there)."""
        if self._ksp is None:
            M = self.problem.mass_matrix
            constrained = self.problem.constrained
            if len(constrained):
                M = M.duplicate(copy=True)
                rows = (M.getOwnershipRange()[0] + constrained).astype(PETSc.IntType)
                M.zeroRowsColumns(rows, 1.0)
            ksp = PETSc.KSP().create(self.problem.comm)
            ksp.setOperators(M)
            ksp.setType("preonly")
            ksp.getPC().setType("lu")
            ksp.getPC().setFactorSolverType("mumps")
            self._ksp = ksp
        return self._ksp

    def __call__(self, levels: tuple, scheme: tuple, dt: float) -> None:
        """a_n of the stored state under the load ``levels``; the integrator's ``scheme``
        (alpha_m, alpha_f, beta, gamma) and inertia are restored afterwards."""
        p, it = self.problem, self.problem.integrator
        inertia = float(it.inertia.value)
        _, _, beta, gamma = scheme
        it.inertia.value = 0.0
        it.set_scheme(0.0, 1.0, beta, gamma)
        it.dt.value = dt
        p.loads.set(*levels)
        p.a_n.x.array[:] = 0.0
        p.u.x.array[:] = p.u_n.x.array
        p.assemble_residual(self.b)
        self.b.scale(-1.0)
        self._solver().solve(self.b, compat.petsc_vector(p.a_n))
        p.a_n.x.scatter_forward()
        it.inertia.value = inertia
        it.set_scheme(*scheme)
