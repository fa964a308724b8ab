"""Every "auto" rule of the solvers, and the one place that builds a scene's solver.

``solver.snes_type`` (the nonlinear kind's iteration) and ``solver.linear_solver`` (Newton's
linear solves) are "auto" by default; ``nonlinear_solver`` and ``linear_solver`` resolve them for
a mesh, and ``create_solver`` builds what they name:

- the linearised kinds: ``condensed.CondensedNewton`` on the model's stored tangent;
- nonlinear, "condensed": the condensed Newton on the nonlinear residual with the corotational
  linear tangent, and PETSc's exact Newton for a step it does not solve
  (``fallback.FallbackSolver``: ``newtontr`` with LU, ``newtonls`` with GAMG);
- nonlinear, "newtontr" / "newtonls": PETSc SNES with the exact Jacobian (``snes.NewtonSolver``).
"""

from __future__ import annotations

from petsc4py import PETSc

from fenics_rolling.models.frames import CorotationalFrame
from fenics_rolling.models.linear import StoredTangent
from fenics_rolling.solvers.condensed import CondensedNewton
from fenics_rolling.solvers.fallback import FallbackSolver
from fenics_rolling.solvers.snes import PREFIX, NewtonSolver, written_defaults

#: "auto" (solver.snes_type, solver.linear_solver) switches a 3D mesh from the condensed solver
#: to Newton (newtonls) with GMRES + GAMG at this many dofs. Per step of the 3D tyre's impact
#: (benchmarks/bench_3d_scaling.py, serially): at 12k dofs condensed 0.90 s, Newton with GAMG
#: 1.44 s, with MUMPS 1.66 s; at 32k 3.3, 2.8 and 4.6 s.
GAMG_FROM_DOFS = 20_000


def nonlinear_solver(scene, dofs: int) -> str:
    """The nonlinear kind's solver with "auto" resolved for a mesh of ``dofs`` dofs: the
    condensed one in 2D and below ``GAMG_FROM_DOFS`` in 3D, else newtonls: with a
    Krylov solver PETSc's newtontr cuts each GMRES solve at its trust radius, and on the
    3D wheel's first impact it then stalled for 25 iterations where newtonls took 4."""
    kind = scene.solver.snes_type
    if kind != "auto":
        return kind
    return "condensed" if scene.mesh.dim == 2 or dofs < GAMG_FROM_DOFS else "newtonls"


def linear_solver(scene, dofs: int) -> str:
    """Newton's linear solver with "auto" resolved for a mesh of ``dofs`` dofs."""
    kind = scene.solver.linear_solver
    if kind != "auto":
        return kind
    return "gamg" if scene.mesh.dim == 3 and dofs >= GAMG_FROM_DOFS else "lu"


def newton_solver(problem, snes_type: str, atol: float) -> NewtonSolver:
    """PETSc SNES Newton on the nonlinear model's residual with its exact Jacobian."""
    sc, model = problem.scene, problem.model
    return NewtonSolver(problem.comm, model.residual_form, model.jacobian_form, problem.u,
                        snes_type=snes_type, max_iterations=sc.solver.max_iterations, atol=atol,
                        linear_solver=linear_solver(sc, problem.num_dofs), bcs=problem.bcs,
                        constrain=problem.constrain, before_residual=problem.brake.update,
                        rank_one=problem.brake.rank_one if sc.loads.braking_moment > 0.0
                        else None)


def create_solver(problem):
    """The solver of the problem's scene; its absolute tolerance is ``solver.force_tolerance``
    times the problem's force scale."""
    sc = problem.scene
    atol = sc.solver.force_tolerance * problem.force_scale
    iterations = sc.solver.max_iterations
    if sc.model.kind != "nonlinear":
        return CondensedNewton(problem, problem.model.tangent, atol=atol,
                               max_iterations=iterations)
    kind = nonlinear_solver(sc, problem.num_dofs)
    if kind != "condensed":
        return newton_solver(problem, kind, atol)
    tangent = StoredTangent(problem, CorotationalFrame(problem))
    condensed = CondensedNewton(problem, tangent, atol=atol, max_iterations=iterations)
    backup = "newtonls" if linear_solver(sc, problem.num_dofs) != "lu" else "newtontr"
    return FallbackSolver(problem, condensed, lambda: newton_solver(problem, backup, atol))


def unused_options(solver) -> list[str]:
    """One line for each ``-rolling_*`` PETSc option the user gave that had no effect on this
    run's solver, as PETSc's own -options_left would say: the condensed solver reads only
    ``CondensedNewton.OPTIONS``; PETSc's Newton reads the SNES, KSP and PC options (in a
    condensed run only if its fallback Newton was needed), not the condensed solver's own."""
    condensed = solver if isinstance(solver, CondensedNewton) else getattr(solver, "primary",
                                                                              None)
    newton = solver if isinstance(solver, NewtonSolver) else getattr(solver, "backup", None)
    reads = set(CondensedNewton.OPTIONS) if condensed is not None else set()
    ours = written_defaults()
    lines = []
    for name in sorted(PETSc.Options().getAll()):
        key = name[len(PREFIX):]
        if (not name.startswith(PREFIX) or name in ours or key in reads
                or (newton is not None and key not in CondensedNewton.OWN_OPTIONS)):
            continue
        if condensed is not None:
            what = ("the condensed solver reads only "
                    + ", ".join(f"-{PREFIX}{k}" for k in CondensedNewton.OPTIONS)
                    + "; exact Newton reads the others on the steps it solves, none in this run")
        else:
            what = f"it is the condensed solver's, and this run's solver is PETSc's {solver.type}"
        lines.append(f"PETSc option -{name} had no effect: {what}")
    return lines
