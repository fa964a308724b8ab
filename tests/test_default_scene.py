"""The embedded default scene, in full, at the paper's nu = 1e-4 m/s: it runs with the default
settings (no retries needed) and shows the paper's regime."""

import numpy as np
import pytest
from mpi4py import MPI

from conftest import column
from fenics_rolling.scene import load_scene
from fenics_rolling.simulation import Simulation


@pytest.mark.slow
def test_default_scene_runs_in_the_papers_regime():
    scene = load_scene()
    assert scene.friction.regularisation_velocity == 1e-4
    assert scene.friction.coefficient == 1.0
    sim = Simulation.from_scene(scene, MPI.COMM_WORLD)
    sim.run()
    assert sim.status == "completed"
    # robust at the paper's parameters: no step had to be retried
    assert sim.stats["retries"] == 0
    half = sim.settle_end + 0.5 * scene.time.drive_time
    _, mu = column(sim, "friction_ratio", "drive", t_from=half)
    _, slip = column(sim, "slip_velocity", "drive", t_from=half)
    _, v = column(sim, "v1", "drive", t_from=half)
    # nearly saturated friction, spinning (negative slip), rolling forward at a slow speed
    assert 0.8 < np.mean(mu) < 1.0
    assert np.mean(slip) < 0.0
    assert 0.1 < v[-1] < 1.5
    # the energy audit over the drive: 2 % of the kinetic energy gained and the Kelvin-Voigt
    # dissipation, as in test_dynamics (the whole run's residual is 0.5 % of that)
    drive = [r for r in sim.rows if r["phase"] == "drive"]
    gained = {k: drive[-1][k] - drive[0][k] for k in ("energy_residual", "kinetic_energy",
                                                      "viscous_dissipation")}
    assert abs(gained["energy_residual"]) < 2e-2 * (gained["kinetic_energy"]
                                                    + gained["viscous_dissipation"])
