"""The linearised models of Eq. (8): bulk matrices computed once, in the global or the rigid frame.

Two kinds share the mesh, loads, bedding, friction, integrators and diagnostics of the nonlinear
``RollingProblem``; only the bulk (elastic, viscous, inertial) forces differ.

``"linear"`` is Eq. (8) literally: F ~ I in the global frame, so the elastic and Kelvin–Voigt
forces are K u and C v with the small-strain stiffness K and C = tau K. A rigid rotation by alpha
then strains the body by (cos alpha - 1) I: that spurious strain is what makes the kind fail on a
rolling wheel (see ``spurious_rotation_strain``).

In 3D the frame turns about the axle (z) only: D(alpha) is the rotation of the plane fit of
``RollingProblem.rigid_body``, and a tilt of the axle (camber, yaw; small on a rolling wheel)
is read as strain, of its angle squared.

``"linear-corotational"`` is the paper's split chi = eta + u of Eq. (6): with the rigid motion
eta(X) = D(alpha) (X - X_c) + z fitted to the current positions x (z the mass centre, alpha the
least-squares angle), the elastic displacement in the frame of eta is
    u~ = D(alpha)^T (x - z) - (X - X_c),
its rate u~' = D^T (v - z' - alpha' e_z x (x - z)), and the stress sigma(eta X, u~) of Eq. (7)
acts through the precomputed K:
    U = 1/2 u~^T K u~,  Psi = 1/2 u~'^T C u~',  f = P^T D K (u~ + tau u~'),
with P^T = I - grad(alpha) w^T, w = e_z x (x - z). f is exactly dU/du + dPsi/dv: the extra term
removes the moment that D K u~ has at finite deformation (w^T f = 0): a rigidly moving body
feels no force at any angle, the internal forces keep the angular momentum, and the energy
audit's strain energy and viscous power are those of the forces (it closes as in the nonlinear
kind, to the time-discretisation error).

Both kinds assemble M and K once per scene (``matrix_assemblies`` counts them), and a step only
assembles the boundary terms that are nonlinear by nature: bedding, friction and the axle loads
(the follower moment keeps the full F on the hub). ``CondensedNewton`` solves a step without
refactorising anything.
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import compat, profiling
from fenics_rolling.problem import RollingProblem
from fenics_rolling.scene import Scene, linear_solver, nonlinear_solver
from fenics_rolling.solver import NewtonSolver, SolveResult


def create_problem(scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD) -> RollingProblem:
    """The problem of the scene's ``model.kind`` (and, for "nonlinear", its solver)."""
    if scene.model.kind != "nonlinear":
        return LinearisedProblem(scene, comm)
    if scene.solver.snes_type in ("condensed", "auto"):      # "auto" decides on the mesh
        return StoredTangentProblem(scene, comm)
    return RollingProblem(scene, comm)


def rotation(alpha: float, gdim: int = 2) -> np.ndarray:
    """D(alpha), counter-clockwise about z (in 3D the axle: z is left as it is)."""
    c, s = math.cos(alpha), math.sin(alpha)
    D = np.eye(gdim)
    D[:2, :2] = [[c, -s], [s, c]]
    return D


def perp(x: np.ndarray) -> np.ndarray:
    """e_z x x for rows x of an (n, 2) or (n, 3) array."""
    out = np.zeros_like(x)
    out[:, 0], out[:, 1] = -x[:, 1], x[:, 0]
    return out


def spurious_rotation_strain(alpha: float) -> float:
    """Size of the small strain of a rigid rotation by alpha: sym(D - I) = (cos a - 1) I."""
    return 1.0 - math.cos(alpha)


def spurious_rotation_energy(alpha: float, lame_lambda: float, lame_mu: float,
                             area: float) -> float:
    """Strain energy of a rigid rotation under the ``"linear"`` kind (J/m, plane strain).

    With eps = -(1 - cos alpha) I: 1/2 (lambda tr(eps)^2 + 2 mu eps:eps) = 2 (lambda + mu)
    (1 - cos alpha)^2 per unit area.
    """
    return 2.0 * (lame_lambda + lame_mu) * spurious_rotation_strain(alpha) ** 2 * area


class LinearisedProblem(RollingProblem):
    """Eq. (8): mass and stiffness matrices once, boundary terms per Newton iteration."""

    def __init__(self, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
        self.corotational = scene.model.kind == "linear-corotational"
        super().__init__(scene, comm)
        n = self.V.dofmap.index_map.size_local
        self._X = self.V.tabulate_dof_coordinates()[:n, :self.gdim]   # owned nodes, reference
        self._r0 = self._X - np.asarray(self.mass_centre)
        if self.K is None:          # StoredTangentProblem solved by Newton: no bulk matrices
            return
        self._work2 = self.K.createVecRight()
        self._force = self.K.createVecRight()
        self._moment_arm = self.K.createVecRight()

    # -- forms and matrices -------------------------------------------------------------------
    def _build_residual(self) -> None:
        c, m = self.params, self.measures
        phi, trial = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        _, u_f, v_f = self._time_levels()
        contact_terms, hub_terms = self._boundary_terms(u_f, v_f, phi)
        self.boundary_form = compat.create_form(contact_terms + hub_terms)
        self.contact_jacobian_form = compat.create_form(
            ufl.derivative(contact_terms, self.u, trial))
        eps_u, eps_phi = ufl.sym(ufl.grad(trial)), ufl.sym(ufl.grad(phi))
        sigma = (c.lame_lambda * ufl.tr(eps_u) * ufl.Identity(len(phi))
                 + 2.0 * c.lame_mu * eps_u)
        self.K = self._matrix(ufl.inner(sigma, eps_phi) * m.dx)
        self._state = self.K.createVecRight()

    def make_solver(self, atol: float):
        sc = self.scene.solver
        return CondensedNewton(self, atol=atol, max_iterations=sc.max_iterations)

    # -- the bulk forces ------------------------------------------------------------------------
    def _owned(self, f: fem.Function) -> np.ndarray:
        return compat.petsc_vector(f).array_r.reshape(-1, self.gdim)

    def _mean(self, vec: PETSc.Vec) -> np.ndarray:
        """Mass-weighted mean of a field (gdim components)."""
        return np.array([self._vectors[a].dot(vec) for a in "xyz"[:self.gdim]]) / self._mass

    def _fit(self, d: np.ndarray):
        """Rigid motion fitted to the owned displacement rows d: (z, alpha, (c, s)), with c and s
        the weighted sums whose atan2 is alpha (``_grad_alpha`` takes them)."""
        vec = self._state
        vec.array[:] = d.ravel()
        z = np.array(self.mass_centre) + self._mean(vec)
        c = self._inertia0 + self._vectors["cos"].dot(vec)
        s = self._vectors["sin"].dot(vec)
        return z, math.atan2(s, c), (c, s)

    def _grad_alpha(self, cs, out: PETSc.Vec) -> None:
        """grad alpha = (c grad s - s grad c) / (c^2 + s^2) into ``out``."""
        c, s = cs
        norm = c * c + s * s
        out.array[:] = (c * self._vectors["sin"].array_r - s * self._vectors["cos"].array_r) / norm

    def frame_state(self, d: np.ndarray, v: np.ndarray):
        """Elastic displacement and rate in the frame of the model, owned rows (n, 2).

        "linear": (d, v). "linear-corotational": (u~, u~') of the module docstring, with the
        rotation D(alpha), the moment arms w = e_z x (x - z) and the fit (c, s) for grad alpha.
        """
        if not self.corotational:
            return d, v, None
        z, alpha, cs = self._fit(d)
        D = rotation(alpha, self.gdim)
        y = self._X + d - z
        w = perp(y)
        self._state.array[:] = v.ravel()
        zdot = self._mean(self._state)
        c, s = cs
        sdot, cdot = self._vectors["sin"].dot(self._state), self._vectors["cos"].dot(self._state)
        alpha_dot = (c * sdot - s * cdot) / (c * c + s * s)
        u_el = y @ D - self._r0                    # rows: D^T (x - z) - (X - X_c)
        u_rate = (v - zdot - alpha_dot * w) @ D
        return u_el, u_rate, (D, w, cs)

    def bulk_force(self, d: np.ndarray, v: np.ndarray, out: PETSc.Vec) -> None:
        """Elastic plus Kelvin–Voigt force at (d, v) (owned rows) into ``out``."""
        u_el, u_rate, frame = self.frame_state(d, v)
        tau = float(self.params.retardation_time.value)
        self._state.array[:] = (u_el + tau * u_rate).ravel()
        self.K.mult(self._state, out)
        if frame is None:
            return
        D, w, cs = frame
        arr = out.array.reshape(-1, self.gdim)
        arr[:] = arr @ D.T                          # rows: D K (u~ + tau u~')
        self._moment_arm.array[:] = w.ravel()
        moment = self._moment_arm.dot(out)
        self._grad_alpha(cs, self._work2)
        out.axpy(-moment, self._work2)              # P^T: no moment about z

    def assemble_residual(self, b: PETSc.Vec) -> None:
        """Residual of Eq. (8) with the generalised-alpha levels of ``forms``, as nonlinear."""
        it = self.integrator
        dt, beta, gamma = (float(x.value) for x in (it.dt, it.beta, it.gamma))
        alpha_m, alpha_f = float(it.alpha_m.value), float(it.alpha_f.value)
        u, u_n, v_n, a_n = (self._owned(f) for f in (self.u, self.u_n, self.v_n, self.a_n))
        a = (u - u_n - dt * v_n) / (beta * dt * dt) - (1.0 - 2.0 * beta) / (2.0 * beta) * a_n
        v = v_n + dt * ((1.0 - gamma) * a_n + gamma * a)
        a_m = (1.0 - alpha_m) * a + alpha_m * a_n
        d_f = (1.0 - alpha_f) * u + alpha_f * u_n
        v_f = (1.0 - alpha_f) * v + alpha_f * v_n
        compat.assemble_vector_into(b, self.boundary_form)
        self.bulk_force(d_f, v_f, self._force)
        b.axpy(1.0, self._force)
        settle = float(it.settle_damping.value)
        self._state.array[:] = (float(it.inertia.value) * a_m + settle * v_f).ravel()
        self._M_total.mult(self._state, self._force)
        b.axpy(1.0, self._force)
        b.axpy(float(self.loads.gravity.value), self._vectors["gravity"])
        self.constrain(b)

    def tangent_coefficients(self) -> tuple[float, float]:
        """(a_M, a_K) of the bulk tangent a_M M + a_K K at the integrator's current values.

        a_M holds the inertia and the settle damping c (mass-proportional):
        (1 - alpha_m) / (beta dt^2) + c (1 - alpha_f) gamma / (beta dt). The damping's share
        grows with dt (0.2 at 2e-3 s, 0.8 at 8e-3 s on the default wheel); left out, the settle
        converged at that rate. "auto" changes c every settle step; the condensed solver reuses
        a factor within ``CondensedNewton.TANGENT_TOLERANCE`` of the coefficients.
        """
        it = self.integrator
        dt, beta, gamma = (float(x.value) for x in (it.dt, it.beta, it.gamma))
        alpha_m, alpha_f = float(it.alpha_m.value), float(it.alpha_f.value)
        tau = float(self.params.retardation_time.value)
        damping = float(it.settle_damping.value)
        a_mass = (float(it.inertia.value) * (1.0 - alpha_m) / (beta * dt * dt)
                  + damping * (1.0 - alpha_f) * gamma / (beta * dt))
        return a_mass, (1.0 - alpha_f) * (1.0 + gamma * tau / (beta * dt))

    def frame_rotation(self) -> np.ndarray:
        """D(alpha) of the current unknown at the force level (identity for "linear")."""
        if not self.corotational:
            return np.eye(self.gdim)
        alpha_f = float(self.integrator.alpha_f.value)
        d = (1.0 - alpha_f) * self._owned(self.u) + alpha_f * self._owned(self.u_n)
        return rotation(self._fit(d)[1], self.gdim)

    # -- diagnostics ----------------------------------------------------------------------------
    def _energy_form(self, x: np.ndarray) -> float:
        """x^T K x for owned rows x."""
        self._state.array[:] = x.ravel()
        self.K.mult(self._state, self._force)
        return self._force.dot(self._state)

    def turned_energy(self, alpha: float) -> float:
        """Strain energy of the stored state turned rigidly by alpha about its mass centre.

        Invariant for the corotational kind; for "linear" it grows with alpha (see
        ``spurious_rotation_stiffness``).
        """
        d = self._owned(self.u_n)
        z = self._fit(d)[0]
        turned = (self._X + d - z) @ rotation(alpha, self.gdim).T + z - self._X
        u_el, _, _ = self.frame_state(turned, np.zeros_like(turned))
        return 0.5 * self._energy_form(u_el)

    def spurious_rotation_stiffness(self, step: float = 1e-4) -> float:
        """d^2 U / d alpha^2 of the stored state turned rigidly (N m/m per rad), by a central
        difference: the torsional spring that the "linear" kind's stress, left unturned, puts on
        a prestressed wheel. It is about R F_N (-int tr(sigma) dA, the virial of the contact
        force), plus the settled ring's local rotations read as volumetric strain (~0.5 R F_N
        more on the soft default tyre; it scales as 1/E). The step is small enough that the
        spurious strain's own alpha^4 energy adds only (lambda + mu) A step^2."""
        energies = [self.turned_energy(a) for a in (-step, 0.0, step)]
        return (energies[0] - 2.0 * energies[1] + energies[2]) / step**2

    def scalar(self, name: str) -> float:
        """As ``RollingProblem.scalar``; the strain energy and the viscous power are the ones of
        the linearised model: 1/2 u~^T K u~ and tau u~'^T K u~' at the stored state."""
        if name not in ("strain_energy", "viscous_power"):
            return super().scalar(name)
        u_el, u_rate, _ = self.frame_state(self._owned(self.u_n), self._owned(self.v_n))
        if name == "strain_energy":
            return 0.5 * self._energy_form(u_el)
        return float(self.params.retardation_time.value) * self._energy_form(u_rate)


class StoredTangentProblem(LinearisedProblem):
    """The nonlinear model (its residual, Eq. (5) with the full F, and its diagnostics), solved
    by ``CondensedNewton``: the corotational linear tangent, factorised once per step size,
    with the exact contact block; a step it cannot solve goes to exact Newton
    (``FallbackSolver``).

    The residual, the tolerance and hence the solution are the nonlinear kind's; only the
    iteration differs. The tangent misses the geometric stiffness of the prestress near the
    patch and the difference between SVK at finite strain and the corotated Hooke tangent, so
    convergence is linear with a factor of about 0.1. On the default scene that costs 4.2
    iterations per step instead of Newton's 3.3, at an eighth of the cost per iteration
    (README, "Performance and accuracy").
    """

    def __init__(self, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD):
        super().__init__(scene, comm)
        self.corotational = True            # the tangent's frame follows the rigid rotation
        self._jacobian_form = None

    def _build_residual(self) -> None:
        #: False where solver.snes_type = "auto" chose Newton for this mesh (large 3D): then
        #: only the residual is compiled (its Jacobian when Newton first asks) and no K
        self.condensed = nonlinear_solver(self.scene, self.num_dofs) == "condensed"
        if self.condensed:
            LinearisedProblem._build_residual(self)     # boundary forms, contact block, K
        else:
            self.K = None
        self._R = self._residual()
        self.residual_form = compat.create_form(self._R)

    @property
    def jacobian_form(self):
        """The exact Jacobian of the residual, compiled when the fallback first needs it."""
        if self._jacobian_form is None:
            with profiling.timer("jit"):
                self._jacobian_form = compat.create_form(
                    ufl.derivative(self._R, self.u, ufl.TrialFunction(self.V)))
        return self._jacobian_form

    def make_solver(self, atol: float):
        if not self.condensed:
            return self.newton_solver(nonlinear_solver(self.scene, self.num_dofs), atol)
        sc = self.scene.solver
        condensed = CondensedNewton(self, atol=atol, max_iterations=sc.max_iterations)
        # newtontr with an exact (LU) solve; with GAMG the line search (see
        # scene.nonlinear_solver)
        krylov = linear_solver(self.scene, self.num_dofs) != "lu"
        return FallbackSolver(self, condensed, lambda: self.newton_solver(
            "newtonls" if krylov else "newtontr", atol))

    def assemble_residual(self, b: PETSc.Vec) -> None:
        RollingProblem.assemble_residual(self, b)

    def scalar(self, name: str) -> float:
        return RollingProblem.scalar(self, name)


class FallbackSolver:
    """The condensed Newton first; a step it does not solve is solved again from the same
    predictor by exact Newton (PETSc SNES ``newtontr``, Jacobian assembled and factorised every
    iteration) before the time loop halves the step.

    The condensed iteration converges linearly and can stall where the stored tangent is far
    from the true one (large strain, a stiff bedding, a patch changing fast); Newton converges
    there at its own, higher, cost. ``fallbacks`` counts the steps Newton solved or tried.
    """

    def __init__(self, problem: RollingProblem, primary: "CondensedNewton", make_backup):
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


def node_dofs(nodes: np.ndarray, gdim: int) -> np.ndarray:
    """The gdim dofs (components in order) of each node, node by node."""
    return (gdim * np.asarray(nodes)[:, None] + np.arange(gdim)).ravel()


def tread_dofs(problem: LinearisedProblem, comm: MPI.Comm) -> np.ndarray:
    """Global dof numbers (every component of each node, sorted) of every node on the tread,
    from the tread nodes of every rank (ghosts included: a node owned by one rank may lie on
    tread facets of another's cells only)."""
    nodes = np.unique(np.concatenate(comm.allgather(problem.tread_nodes()[1])))
    return node_dofs(nodes, problem.gdim)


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


class CondensedNewton:
    """Newton for the linearised kinds with a stored factorisation and exact contact condensation.

    The tangent of a step is T = D A D^T + Kc with the bulk part A = a_M M + a_K K (D the rotation
    of the frame, nodewise; M is invariant under it) and the contact Jacobian Kc, which lives on
    the few tread dofs in contact. A is factorised once per (dt, integrator) and its tread
    compliance G = P A^-1 P^T (P: all tread dofs) filled in column by column as tread nodes
    first come into contact (``_complete``); each iteration then solves T dx = r exactly
    (Woodbury) with one solve with the stored factor and one small dense system:
        r_b = D^T r,  y = A^-1 r_b,  (I + Kc_b G_cc) l = Kc_b y_c,  dx = D (y - Z_c l),
    Kc_b = D^T Kc D on the contact dofs c, Z = A^-1 P^T the tread's columns of A^-1, kept
    with G (a second solve, dx = D A^-1 (r_b - P_c^T l), where they would take more than
    ``MAX_COLUMN_BYTES``). The contact (the stiff part: sticking friction is
    ~1e3 times stiffer than the wheel) converges quadratically; what is left out of T (the
    rotation's dependence on u, the follower moment's load stiffness) is of the order of the
    strain, so the rate is
    linear with a small factor. Each correction is backtracked until the residual norm falls.
    A is factorised once per time step size (a few are cached for the adaptive steps).
    """

    CACHE = 4
    #: A factor is reused while its tangent coefficients are this close (relative) to the
    #: step's: the end of a phase cuts dt by round-off, and the settle damping ("auto") drifts
    #: from step to step. The mismatch adds about as much to the contraction per iteration.
    TANGENT_TOLERANCE = 0.02
    MAX_BACKTRACKS = 6
    #: The computed tread columns of A^-1 (owned rows) are kept while they take at most this
    #: many bytes on a rank (8 bytes x owned dofs x columns computed: all of the default 2D
    #: wheel's tread, 63 MB serially); they save the second solve of each iteration.
    MAX_COLUMN_BYTES = 256 * 2**20
    #: Corrections kept for the Anderson acceleration (PETSc option -rolling_anderson_depth; 0
    #: turns it off).
    ANDERSON_DEPTH = 3

    def __init__(self, problem: LinearisedProblem, *, atol: float, max_iterations: int,
                 rtol: float = 1e-10):
        self.problem = problem
        self.comm = problem.comm
        self.atol, self.rtol, self.max_iterations = atol, rtol, max_iterations
        self.b = compat.assemble_vector_new(problem.boundary_form)   # ghosted, for assembly
        self._rb = problem.K.createVecLeft()
        self._y = problem.K.createVecLeft()
        self._u_start = problem.K.createVecLeft()
        self.Kc = compat.create_matrix(problem.contact_jacobian_form)
        self._factors: list[dict] = []
        self.tread = tread_dofs(problem, self.comm)
        local, glob, _, X = problem.tread_nodes()
        owned = local < problem.V.dofmap.index_map.size_local
        self._tread_local, self._tread_owned = local[owned], glob[owned]
        self._tread_y = X[owned, 1]
        self._near = 2.0 * problem.scene.mesh.tread_size
        self.gdim = problem.gdim
        rstart = problem.K.getOwnershipRange()[0]
        self._constrained = (rstart + problem.constrained).astype(PETSc.IntType)
        options = PETSc.Options()
        # a sequential copy of a 3D wheel's matrix on every rank would not scale
        self.backend = options.getString("rolling_bulk_factor",
                                         "redundant" if self.gdim == 2 else "mumps")
        self.reasons: dict[int, int] = {}
        self.factorisations = 0
        self.monitor = options.hasName("rolling_snes_monitor")
        self.anderson_depth = options.getInt("rolling_anderson_depth", self.ANDERSON_DEPTH)

    @property
    def type(self) -> str:
        return "condensed-newton"

    # -- factorisations -------------------------------------------------------------------------
    def _factor(self) -> dict:
        a_mass, a_stiff = self.problem.tangent_coefficients()
        if a_mass <= 0.0:
            raise ValueError("the condensed Newton solves dynamic steps only: with no inertia "
                             "the bulk matrix has the rigid-body modes in its null space")
        for entry in self._factors:
            if (math.isclose(entry["a_mass"], a_mass, rel_tol=self.TANGENT_TOLERANCE)
                    and math.isclose(entry["a_stiff"], a_stiff, rel_tol=self.TANGENT_TOLERANCE)):
                return entry
        clock = profiling.timer("factorisation")
        p = self.problem
        A = p.K.duplicate(copy=True)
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
        compat.assemble_matrix_into(self.Kc, self.problem.contact_jacobian_form)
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
        """Solve T dx = b for the Newton correction, into ``self._y`` (global frame)."""
        factor = entry["factor"]
        self.b.copy(self._rb)
        self._rotate(self._rb, D.T)
        with profiling.timer("jacobian assembly"):
            active, Kc = self._contact_block()
        factor.solve(self._rb, self._y)
        if len(active):
            turn = np.kron(np.eye(len(active) // self.gdim), D)   # D on every node
            Kc_b = turn.T @ Kc @ turn                      # D^T (node block) D
            pos = np.searchsorted(self.tread, active)
            self._complete(entry, pos)
            slots = entry["slot"][pos]
            y_c = self._gather(self._y, active)
            lam = np.linalg.solve(np.eye(len(active)) + Kc_b @ entry["G"][np.ix_(pos, slots)],
                                  Kc_b @ y_c)
            if entry["Z"] is not None:      # A^-1 (r_b - P_c^T l) = y - (A^-1 P_c^T) l
                self._y.array[:] -= lam @ entry["Z"][slots]
            else:
                rstart, rend = self._rb.getOwnershipRange()
                mine = (active >= rstart) & (active < rend)
                self._rb.array[active[mine] - rstart] -= lam[mine]
                factor.solve(self._rb, self._y)
        self._rotate(self._y, D)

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
        mixing = AndersonMixing(self.anderson_depth)
        while True:
            if self.monitor and self.comm.rank == 0:
                print(f"    {iterations:2d} condensed Newton residual norm {norm:.6e}")
            if norm <= self.atol or norm <= self.rtol * norm0:
                converged = True
                break
            if iterations >= self.max_iterations or not math.isfinite(norm):
                break
            self._step(entry, p.frame_rotation())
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
