"""The solver takes each scene's settings, also after another scene in the same process."""

import pytest
from petsc4py import PETSc

from conftest import simulation


@pytest.mark.parametrize("order", [("newtonls", "newtontr"), ("newtontr", "newtonls")])
def test_each_scene_gets_its_own_snes_settings(order):
    """Two scenes in one process with different solver settings: each SNES has its own type,
    absolute tolerance (force_tolerance x force scale) and iteration limit. (An earlier version
    wrote them into PETSc's process-wide options database, where the first scene's stuck.)"""
    first = simulation(f"solver.snes_type={order[0]}", "solver.force_tolerance=1e-6",
                       "solver.max_iterations=25")
    second = simulation(f"solver.snes_type={order[1]}", "solver.force_tolerance=1e-9",
                        "solver.max_iterations=17")
    for sim, tolerance, limit in ((first, 1e-6, 25), (second, 1e-9, 17)):
        rtol, atol, stol, max_it = sim.solver.snes.getTolerances()
        assert sim.solver.type == sim.scene.solver.snes_type
        assert atol == pytest.approx(tolerance * sim.problem.force_scale, rel=1e-12)
        assert max_it == limit and stol == 0.0


def test_command_line_options_override_the_scene():
    """A PETSc option given by the user (here put in the database, as the CLI does) wins over
    the scene's value."""
    options = PETSc.Options()
    options["rolling_snes_max_it"] = 7
    options["rolling_snes_type"] = "newtonls"
    try:
        sim = simulation("solver.snes_type=newtontr", "solver.max_iterations=25")
    finally:
        options.delValue("rolling_snes_max_it")
        options.delValue("rolling_snes_type")
    assert sim.solver.snes.getTolerances()[3] == 7
    assert sim.solver.type == "newtonls"
