"""The physical scales that run-against-run comparisons judge each column by
(``conftest.physical_scales``, ``assert_runs_agree``), on hand-made series of the default scene:
every output column has one, and a difference is judged against the physics of what the column
measures, not against the column's own size."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import (COARSE, COLUMN_KINDS, OTHER_PARTITION, SAME_PARTITION, assert_runs_agree,
                      differences, force_scale, physical_scales, weight)
from fenics_rolling import output
from fenics_rolling.models import create_problem
from fenics_rolling.scene import load_scene


def test_every_output_column_has_a_physical_scale():
    """A new column of timeseries.csv (2D or 3D) or probes.csv must be given its scale."""
    columns = set(output.timeseries_columns(3)) | set(output.PROBE_COLUMNS)
    assert columns <= set(COLUMN_KINDS), sorted(columns - set(COLUMN_KINDS))


def _run(n=100):
    """A settle and a drive of the default scene, as a series of columns: the wheel sinks by
    2 mm from t = 0.01 s, then rolls up to 0.5 m/s; the energy residual is near zero (1e-3
    J/m at most)."""
    t = np.arange(1, n + 1) * 2e-3
    drive = t > 0.1
    ramp = np.clip((t - 0.01) / 0.05, 0.0, 1.0)          # the wheel touches at t = 0.01
    speed = np.where(drive, 5.0 * (t - 0.1), 0.0)
    return {
        "t": t, "phase": np.where(drive, "drive", "settle"),
        "v1": speed, "omega": speed / 0.298, "z2": 0.3 - 2e-3 * ramp,
        "slip_velocity": 1e-4 * np.sin(40.0 * t), "slip_ratio": np.where(
            speed > 0, 1e-4 * np.sin(40.0 * t) / np.maximum(speed, 1e-30), 0.0),
        "normal_force": 4953.0 * ramp, "tangential_force": np.where(drive, 1000.0, 0.0),
        "friction_ratio": np.where(ramp > 0, np.where(drive, 1000.0, 0.0)
                                   / np.maximum(4953.0 * ramp, 1e-30), np.nan),
        "kinetic_energy": 0.5 * 199.0 * speed**2,
        "external_work": 4953.0 * 2e-3 * ramp + np.where(drive, 1450.0 * (t - 0.1), 0.0),
        "gravity_energy": -1953.0 * 2e-3 * ramp,
        "energy_residual": 1e-3 * np.sin(30.0 * t),
        "newton_iterations": np.full(n, 3.0),
    }


def test_scales_are_the_physics_of_the_scene():
    """Forces against the weight (m g + F_G), the moment against F R, the centre's height
    against the static sink, speeds against sqrt(g R) (the run is slower), energies against
    the run's energy scale (the drive's work here), times against dt."""
    scene = load_scene()
    R, r = scene.wheel.outer_radius, scene.wheel.hub_radius
    weight = scene.material.density * math.pi * (R * R - r * r) * 9.81 + 3000.0
    scales = physical_scales(scene, _run())
    assert scales["normal_force"] == pytest.approx(weight, rel=1e-12)
    assert scales["v1"] == pytest.approx(math.sqrt(9.81 * R), rel=1e-12)
    assert scales["omega"] == pytest.approx(math.sqrt(9.81 * R) / R, rel=1e-12)
    assert 1e-3 < scales["z2"] < 3e-3                  # the rigid wheel's Winkler sink
    assert scales["energy_residual"] == pytest.approx(1450.0 * 0.1, rel=0.05)
    assert scales["t"] == scene.time.dt


def test_a_near_zero_column_is_judged_on_its_physical_scale():
    """The issue's failure: an energy residual near zero (1e-3 J/m) off by 1e-11 J/m, 1e-8 of
    its own maximum, is round-off against the run's 145 J/m; off by 1e-5 of that it is not.
    A force off by 2e-8 of the weight passes another partition's tolerance, not the same
    partition's; a NaN in one run only, or another phase, fails any."""
    scene, a = load_scene(), _run()
    b = {k: v.copy() for k, v in a.items()}
    b["energy_residual"] = b["energy_residual"] + 1e-11
    assert differences(scene, a, b)["energy_residual"] < 1e-12
    assert_runs_agree(scene, a, b, SAME_PARTITION)
    b["energy_residual"] = a["energy_residual"] + 1e-5 * 145.0
    with pytest.raises(AssertionError, match="energy_residual"):
        assert_runs_agree(scene, a, b, OTHER_PARTITION)
    b = {k: v.copy() for k, v in a.items()}
    b["normal_force"][50:] += 2e-8 * 4953.0
    assert_runs_agree(scene, a, b, OTHER_PARTITION)
    with pytest.raises(AssertionError, match="normal_force"):
        assert_runs_agree(scene, a, b, SAME_PARTITION)
    b = {k: v.copy() for k, v in a.items()}
    b["friction_ratio"][0] = 0.0                       # NaN in the reference only
    with pytest.raises(AssertionError, match="friction_ratio"):
        assert_runs_agree(scene, a, b, OTHER_PARTITION)
    b = {k: v.copy() for k, v in a.items()}
    b["phase"][10] = "drive"
    b["newton_iterations"][3] = 4.0
    worst = differences(scene, a, b)
    assert worst["phase"] == worst["newton_iterations"] == math.inf
    assert differences(scene, a, b, skip=("phase", "newton_iterations"))["v1"] == 0.0


def test_a_ratio_is_judged_by_the_error_of_its_numerator():
    """The slip ratio s / v at a small speed, and the friction ratio F_T / F_N as the wheel
    lands, amplify their numerators' round-off: judged by it (a slip off by 1e-9 V makes the
    ratio at 1 cm/s off by 2e-7, which is round-off), a slip ratio off by 1e-6 at full speed
    is not."""
    scene, a = load_scene(), _run()
    V = math.sqrt(9.81 * scene.wheel.outer_radius)
    b = {k: v.copy() for k, v in a.items()}
    slow = np.flatnonzero((a["v1"] > 0) & (a["v1"] < 2e-2))[0]
    b["slip_ratio"][slow] += 1e-9 * V / a["v1"][slow]
    assert_runs_agree(scene, a, b, SAME_PARTITION)
    b["slip_ratio"][-1] += 1e-6
    with pytest.raises(AssertionError, match="slip_ratio"):
        assert_runs_agree(scene, a, b, SAME_PARTITION)


def test_the_force_scale_is_newtons():
    """The scale of the forces is the one Newton's tolerance is relative to
    (``problem.force_scale``), from the scene's annulus instead of the discrete wheel's mass
    (P2 on the coarse mesh: 1e-3), the weight's or the moment's."""
    for overrides in ([], ["loads.moment=3000", "loads.axle_load=0"]):
        scene = load_scene(None, COARSE + overrides)
        p = create_problem(scene, MPI.COMM_WORLD)
        assert weight(scene) == pytest.approx(p.weight, rel=1e-3)
        assert force_scale(scene) == pytest.approx(p.force_scale, rel=1e-3)
