"""``compat.py`` is the one home of the APIs that differ between Debian 12's dolfinx 0.5.2 and
Debian 13's 0.9 (and numpy 1 and 2): no other module of the tree names one, and compat's own
functions give the same answers on the release it runs on."""

import pathlib
import re

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI

from conftest import ROOT
from fenics_rolling import compat

#: Spellings that exist on one release only (0.5.2, UFL 2022, numpy 1 / 0.9, UFL 2024, numpy 2).
CHANGED = [r"\bVectorFunctionSpace\b", r"\bfem\.FunctionSpace\(", r"\bfem\.functionspace\b",
           r"\bufl\.(Vector|Mixed|Finite)Element\b", r"\bbasix\.ufl\b", r"\.vector\.array",
           r"\bu(_n)?\.vector\b", r"\.x\.petsc_vec\b", r"\bla\.orthonormalize\b",
           r"\bBoundingBoxTree\b", r"\bbb_tree\b", r"\bcompute_collisions(_points)?\b",
           r"\bgmshio\b", r"\bnp\.trapz\b", r"\bnp\.trapezoid\b", r"\binterpolation_points\b"]


def test_no_module_outside_compat_names_a_changed_api():
    """Every .py file of the package, tests, demos, studies and benchmarks, but compat.py and
    this file, is free of the spellings that differ between the releases (code, not docs:
    comments and docstrings may name them)."""
    offenders = []
    for folder in ("fenics_rolling", "tests", "demos", "studies", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name in ("compat.py", pathlib.Path(__file__).name):
                continue
            for number, line in enumerate(path.read_text().splitlines(), 1):
                code = line.split("#", 1)[0]
                if code.lstrip().startswith(('"', "'", "-", "``")):
                    continue
                for pattern in CHANGED:
                    if re.search(pattern, code):
                        offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


@pytest.fixture(scope="module")
def square():
    return mesh.create_unit_square(MPI.COMM_WORLD, 4, 4)


def test_spaces_have_the_asked_shape(square):
    """Vector P2 (2 components), DG0 with 6 and the mixed (u, Z) space hold the number of dofs
    that the element counts give on a 4 x 4 unit square (P2: (2 * 4 + 1)^2 nodes, DG0: 32
    cells)."""
    assert compat.global_dofs(compat.vector_space(square, 2)) == 2 * 81
    assert compat.global_dofs(compat.vector_space(square, 0, family="DG", dim=6)) == 6 * 32
    assert compat.global_dofs(compat.scalar_space(square, 1)) == 25
    W = compat.mixed_vector_space(square, 1, 2)
    assert compat.global_dofs(W) == 2 * 2 * 25
    V0, _ = W.sub(0).collapse()
    assert compat.global_dofs(V0) == 2 * 25


def test_petsc_vector_wraps_the_dof_array(square):
    """The PETSc vector and the Function's array are the same memory."""
    u = fem.Function(compat.vector_space(square, 1))
    compat.petsc_vector(u).array[:] = 3.0
    assert np.all(u.x.array[:compat.petsc_vector(u).getLocalSize()] == 3.0)


def test_expression_and_point_location(square):
    """x[0] + 2 x[1] interpolated by a compiled Expression is exact in P1; the points located
    by the bounding-box tree lie in their cells (owned somewhere, once across ranks)."""
    V = compat.scalar_space(square, 1)
    x = ufl.SpatialCoordinate(square)
    u = fem.Function(V)
    u.interpolate(compat.expression(x[0] + 2.0 * x[1], V))
    xy = V.tabulate_dof_coordinates()[:, :2]
    assert np.allclose(u.x.array, xy[:, 0] + 2.0 * xy[:, 1], atol=1e-12)
    points = np.array([[0.3, 0.6, 0.0], [0.9, 0.1, 0.0]])
    cells = compat.locate_points(square, points)
    found = MPI.COMM_WORLD.allreduce((cells >= 0).astype(int), op=MPI.SUM)
    assert np.all(found >= 1)


def test_trapezoid_integrates_a_line_exactly():
    """The trapezoidal rule of numpy 1 or 2: exact for y = 2 t + 1 on [0, 3] (12)."""
    t = np.linspace(0.0, 3.0, 7)
    assert compat.trapezoid(2.0 * t + 1.0, t) == pytest.approx(12.0, rel=1e-14)
