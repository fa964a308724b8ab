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
    # the energy audit over the drive (1 % of the moment's work, as in test_dynamics)
    t, moment = column(sim, "moment", "drive")
    _, omega = column(sim, "omega", "drive")
    drive = [r for r in sim.rows if r["phase"] == "drive"]
    drift = drive[-1]["energy_residual"] - drive[0]["energy_residual"]
    assert abs(drift) < 1e-2 * np.trapz(moment * omega, t)
