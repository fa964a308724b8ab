"""Newton's linear solvers: the rigid-body near-nullspace, and GMRES + GAMG against MUMPS LU.

The near-nullspace vectors are orthonormal, span the rigid motions, and lie in the kernel of the
small-strain stiffness K without Dirichlet conditions: ||K m|| / (||K||_F ||m||) < 1e-12
(measured 2e-18 to 1e-17 on the P2 wheels; a rotation in P1 on the curved wheel, which is not
in P1's span, gives 1e-5, a stretch 1e-2). The iterative solver reproduces LU's Newton
solution of a dynamic-like St. Venant-Kirchhoff step (a M + K(u), a = 1/(beta dt^2)) to 1e-6,
in the same number of Newton iterations (the Krylov tolerance 1e-8 does not cost Newton its
quadratic convergence), with a bounded number of GMRES iterations per Newton iteration. The
options database is process-wide: each solver gets its own kind's defaults, and the user's.
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import compat, geometry
from fenics_rolling.physics import kinematics, materials
from fenics_rolling.solvers import snes as solver

RHO, YOUNG, NU, DT, BETA = 1100.0, 5e6, 0.3, 2e-3, 0.25
LMBDA, MU = YOUNG * NU / ((1 + NU) * (1 - 2 * NU)), YOUNG / (2 * (1 + NU))
A_MASS = 1.0 / (BETA * DT**2)        # 1/s^2, the Newmark mass factor


def _wheel_3d():
    return geometry.build_wheel_3d(MPI.COMM_WORLD, (0.0, 0.3), 0.3, 0.18, 0.1, 0.06, 2,
                                   0.03).msh


def _wheel_2d():
    return geometry.build_wheel_2d(MPI.COMM_WORLD, (0.0, 0.3), 0.3, 0.18, 0.04, 2, 0.02).msh


def _box_3d():
    return mesh.create_box(MPI.COMM_WORLD, [np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.2, 0.1])],
                           [4, 3, 2])


def _stiffness(V) -> PETSc.Mat:
    """The small-strain stiffness inner(sigma(u), eps(v)) dx, no Dirichlet conditions."""
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    eps = lambda w: ufl.sym(ufl.grad(w))                                   # noqa: E731
    sigma = lambda w: LMBDA * ufl.tr(eps(w)) * ufl.Identity(len(w)) + 2 * MU * eps(w)  # noqa
    form = compat.create_form(ufl.inner(sigma(u), eps(v)) * ufl.dx)
    K = compat.create_matrix(form)
    compat.assemble_matrix_into(K, form)
    return K


def _kernel_defect(K: PETSc.Mat, vec: PETSc.Vec) -> float:
    y = K.createVecLeft()
    K.mult(vec, y)
    return y.norm() / (K.norm(PETSc.NormType.FROBENIUS) * vec.norm())


def _interpolated(V, field) -> PETSc.Vec:
    f = fem.Function(V)
    f.interpolate(field)
    return compat.petsc_vector(f)


def _check_rigid_body_modes(msh, degree: int) -> None:
    gdim = msh.geometry.dim
    V = compat.vector_space(msh, degree)
    K = _stiffness(V)
    modes = solver.rigid_body_modes(V).getVecs()
    assert len(modes) == (3 if gdim == 2 else 6)
    gram = np.array([[a.dot(b) for b in modes] for a in modes])
    assert np.abs(gram - np.eye(len(modes))).max() < 1e-12
    for m in modes:
        assert _kernel_defect(K, m) < 1e-12
    # they span the rigid motions: a rotation about an axis off the mean point and a translation
    # are their own projections; a stretch is neither in the span nor in the kernel
    zero = lambda x: 0.0 * x[0]                                            # noqa: E731
    rigid = (lambda x: np.vstack((-(x[1] - 0.3) + 0.5, x[0] + 0.2))) if gdim == 2 else (
        lambda x: np.vstack((-(x[1] - 0.3) + 0.5, x[0] - 2.0 * x[2], 2.0 * x[1] + 0.1)))
    stretch = (lambda x: np.vstack((x[0], zero(x)))) if gdim == 2 else (
        lambda x: np.vstack((x[0], zero(x), zero(x))))
    for field, in_span in ((rigid, True), (stretch, False)):
        vec = _interpolated(V, field)
        rest = vec.copy()
        for m in modes:
            rest.axpy(-vec.dot(m), m)
        share = rest.norm() / vec.norm()
        assert share < 1e-12 if in_span else share > 0.1
        assert (_kernel_defect(K, vec) < 1e-12) == in_span
    for vec in modes:
        vec.destroy()
    K.destroy()


@pytest.mark.mpi
def test_rigid_body_modes_3d_wheel_are_the_stiffness_kernel():
    """The 6 modes of the P2 3D tyre (7.4k dofs); serially and on 2 ranks (owned dofs only)."""
    _check_rigid_body_modes(_wheel_3d(), 2)


@pytest.mark.parametrize("case", ["wheel 2d P2", "wheel 2d P1 translations", "box 3d P1"])
def test_rigid_body_modes_2d_and_p1(case):
    """The 3 modes of the 2D wheel in P2, and the 6 of an affine box in P1; P1 on the curved
    wheel holds the translations exactly, the rotations only to O(h^2) (1e-5 here)."""
    if case == "wheel 2d P2":
        _check_rigid_body_modes(_wheel_2d(), 2)
    elif case == "box 3d P1":
        _check_rigid_body_modes(_box_3d(), 1)
    else:
        V = compat.vector_space(_wheel_2d(), 1)
        K = _stiffness(V)
        defects = [_kernel_defect(K, m) for m in solver.rigid_body_modes(V).getVecs()]
        assert max(defects[:2]) < 1e-12 and 1e-8 < defects[2] < 1e-3


def _svk_step(msh, gravity: float):
    """The residual of one implicit step of a St. Venant-Kirchhoff body from rest under a
    body force (a Newmark predictor u = 0): a rho u.v + P(u) : grad v - rho f.v."""
    V = compat.vector_space(msh, 2)
    u, v = fem.Function(V), ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(msh)
    gdim = msh.geometry.dim
    f = gravity * (ufl.as_vector((x[1] - 0.3, -1.0 - 3.0 * x[0], 5.0 * x[2])) if gdim == 3
                   else ufl.as_vector((x[1] - 0.3, -1.0 - 3.0 * x[0])))
    F = kinematics.deformation_gradient(u)
    S = materials.svk_stress(kinematics.green_strain(u), LMBDA, MU)
    R = (A_MASS * RHO * ufl.inner(u, v) + ufl.inner(F * S, ufl.grad(v)) - RHO * ufl.inner(f, v)) \
        * ufl.dx
    residual = compat.create_form(R)
    jacobian = compat.create_form(ufl.derivative(R, u, ufl.TrialFunction(V)))
    return u, residual, jacobian


def _solve(u, residual, jacobian, linear_solver: str, atol: float):
    with compat.petsc_vector(u).localForm() as local:
        local.set(0.0)
    newton = solver.NewtonSolver(MPI.COMM_WORLD, residual, jacobian, u, snes_type="newtonls",
                                 max_iterations=20, atol=atol, rtol=0.0,
                                 linear_solver=linear_solver)
    result = newton.solve()
    ksp = newton.snes.getKSP()
    types = ksp.getType(), ksp.getPC().getType()
    iterations = newton.linear_iterations
    x = compat.petsc_vector(u).copy()
    nullspace = newton.A.getNearNullSpace()
    modes = len(nullspace.getVecs()) if nullspace else 0
    newton.destroy()
    return result, x, types, iterations, modes


@pytest.mark.mpi
def test_gamg_newton_matches_lu_on_a_dynamic_svk_step():
    """Newton on a M + K(u) of the 3D P2 tyre (rho 1100, E 5 MPa, nu 0.3, dt 2 ms, 7.4k dofs)
    under a body force that moves it by up to 9 cm in the step: GMRES + GAMG gives LU's solution
    to 1e-6 in LU's number of Newton iterations (measured 4 and 4, 1e-15 apart, residual 8e-14
    of the initial one), with 5 to 40 GMRES iterations per Newton iteration (measured 102 in
    all), and the rigid-body modes on its Jacobian."""
    u, residual, jacobian = _svk_step(_wheel_3d(), 5e4)
    r0 = compat.assemble_vector_new(residual).norm()        # at u = 0
    atol = 1e-9 * r0
    lu, x_lu, types_lu, its_lu, modes_lu = _solve(u, residual, jacobian, "lu", atol)
    gamg, x_gamg, types_gamg, its_gamg, modes_gamg = _solve(u, residual, jacobian, "gamg", atol)
    if MPI.COMM_WORLD.rank == 0:
        print(f"Newton lu {lu.iterations}, gamg {gamg.iterations}; GMRES {its_gamg}")
    assert types_lu == ("preonly", "lu") and types_gamg == ("gmres", "gamg")
    assert modes_lu == 0 and modes_gamg == 6
    assert lu.converged and gamg.converged and lu.residual < atol and gamg.residual < atol
    assert 3 <= lu.iterations == gamg.iterations      # nonlinear, and quadratic also with GAMG
    assert its_lu == lu.iterations
    assert 5 * gamg.iterations <= its_gamg <= 40 * gamg.iterations
    diff = x_gamg.copy()
    diff.axpy(-1.0, x_lu)
    assert diff.norm() / x_lu.norm() < 1e-6
    # the step is a large one (9 cm): Newton needs 4 iterations
    assert x_lu.norm(PETSc.NormType.INFINITY) > 0.05


def test_options_database_keeps_the_users_and_switches_defaults():
    """A gamg solver after an lu one gets GAMG's defaults (not the lu solver's leftovers in the
    process-wide options database), an lu solver after it LU's; a user's option wins in both."""
    u, residual, jacobian = _svk_step(_wheel_2d(), 1.0)
    opts = PETSc.Options()
    kinds = []
    for name in ("lu", "gamg", "lu", "gamg"):
        newton = solver.NewtonSolver(MPI.COMM_WORLD, residual, jacobian, u, snes_type="newtonls",
                                     max_iterations=5, atol=1.0, linear_solver=name)
        ksp = newton.snes.getKSP()
        kinds.append((ksp.getType(), ksp.getPC().getType(), ksp.getPC().getFactorSolverType()
                      if name == "lu" else ksp.getTolerances()[0]))
        newton.destroy()
    assert kinds == [("preonly", "lu", "mumps"), ("gmres", "gamg", 1e-8)] * 2
    opts["rolling_ksp_rtol"] = 1e-3
    try:
        newton = solver.NewtonSolver(MPI.COMM_WORLD, residual, jacobian, u, snes_type="newtonls",
                                     max_iterations=5, atol=1.0, linear_solver="gamg")
        assert newton.snes.getKSP().getTolerances()[0] == 1e-3
        newton.destroy()
    finally:
        opts.delValue("rolling_ksp_rtol")


def test_unknown_linear_solver_is_refused():
    u, residual, jacobian = _svk_step(_wheel_2d(), 1.0)
    with pytest.raises(ValueError, match=r"solver\.linear_solver = 'cg' is not one of lu, gamg"):
        solver.NewtonSolver(MPI.COMM_WORLD, residual, jacobian, u, snes_type="newtonls",
                            max_iterations=5, atol=1.0, linear_solver="cg")
