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


def test_condensed_solver_takes_the_snes_options():
    """The default (condensed) solver reads -rolling_snes_max_it, _rtol, _atol as PETSc's
    Newton would: they act on it (an earlier version ignored them silently)."""
    options = PETSc.Options()
    options["rolling_snes_max_it"] = 3
    options["rolling_snes_atol"] = 0.25
    options["rolling_snes_rtol"] = 1e-3
    try:
        sim = simulation("time.settle_time=0.02", "loads.ramp_time=0.01", "time.drive_time=0.0")
    finally:
        for name in ("rolling_snes_max_it", "rolling_snes_atol", "rolling_snes_rtol"):
            options.delValue(name)
    condensed = sim.solver.primary
    assert (condensed.max_iterations, condensed.atol, condensed.rtol) == (3, 0.25, 1e-3)
    sim.run()
    assert sim.stats["max_newton_iterations"] <= 3 or sim.solver.fallbacks > 0
    assert sim.warnings == []


def test_an_option_without_effect_is_named():
    """A -rolling_* option that no solver of the run read gets one warning line naming it, as
    PETSc's -options_left would; one that acted does not."""
    options = PETSc.Options()
    options["rolling_ksp_type"] = "gmres"
    options["rolling_snes_max_it"] = 20
    try:
        sim = simulation("time.settle_time=0.02", "loads.ramp_time=0.01", "time.drive_time=0.0")
        sim.run()
    finally:
        options.delValue("rolling_ksp_type")
        options.delValue("rolling_snes_max_it")
    assert sim.solver.fallbacks == 0
    lines = [w for w in sim.warnings if w.startswith("PETSc option")]
    assert len(lines) == 1 and lines[0].startswith("PETSc option -rolling_ksp_type had no effect")
