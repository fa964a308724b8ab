"""The "auto" rules of the solvers (``solvers/select.py``)."""

from fenics_rolling.scene import load_scene
from fenics_rolling.solvers.select import GAMG_FROM_DOFS, linear_solver, nonlinear_solver


def test_auto_solvers_resolve_by_dimension_and_size() -> None:
    """solver.snes_type/linear_solver = "auto": the condensed solver in 2D and for small 3D
    meshes, Newton with GAMG from GAMG_FROM_DOFS dofs on in 3D; an explicit choice is kept."""
    flat, solid = load_scene(None), load_scene(None, ["mesh.dim=3"])
    big = 10 * GAMG_FROM_DOFS
    assert nonlinear_solver(flat, big) == "condensed"
    assert nonlinear_solver(solid, GAMG_FROM_DOFS - 1) == "condensed"
    assert nonlinear_solver(solid, GAMG_FROM_DOFS) == "newtonls"
    assert linear_solver(flat, 10 * GAMG_FROM_DOFS) == "lu"
    assert linear_solver(solid, GAMG_FROM_DOFS - 1) == "lu"
    assert linear_solver(solid, GAMG_FROM_DOFS) == "gamg"
    chosen = load_scene(None, ["mesh.dim=3", "solver.snes_type=condensed",
                               "solver.linear_solver=lu"])
    assert nonlinear_solver(chosen, big) == "condensed"
    assert linear_solver(chosen, 10 * GAMG_FROM_DOFS) == "lu"
