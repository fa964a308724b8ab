"""Shared helpers for the physics tests.

Simulations run in-process on ``MPI.COMM_WORLD``: under ``mpirun -n 2 pytest -m mpi`` each
``mpi``-marked test runs distributed. Scenes use a coarse mesh unless a test needs more; every
scene of one mesh degree shares the compiled forms (the parameters are fem.Constants), so only
the first simulation pays the JIT compile.
"""

from __future__ import annotations

import math
import os
import pathlib

import numpy as np
import pytest
from mpi4py import MPI

from fenics_rolling import study
from fenics_rolling.scene import load_scene
from fenics_rolling.simulation import Simulation

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The environment of a test's subprocesses (the CLI, demos, study scripts, mpirun as root).
SUBPROCESS_ENV = dict(study.ENV,
                      PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

#: Common overrides: coarse mesh, no probes, no field output.
COARSE = ["mesh.size=0.02", "mesh.tread_size=0.02", "output.probes=[]", "output.fields=false"]


def free_problem(overrides):
    """A problem of the default scene with ``overrides`` in free space (no bedding, loads or
    gravity), with a residual that is the elastic plus viscous force at (u_n, v_n): inertia
    off, alpha_f = 1."""
    from fenics_rolling.models import create_problem
    p = create_problem(load_scene(None, list(overrides)), MPI.COMM_WORLD)
    p.params.level.value = -100.0          # the bedding far below the wheel
    p.loads.set(0.0, 0.0, 0.0, 0.0)
    it = p.integrator
    it.inertia.value, it.settle_damping.value, it.dt.value = 0.0, 0.0, 1e-3
    it.set_scheme(0.0, 1.0, 0.25, 0.5)
    return p


def simulation(*overrides: str) -> Simulation:
    """A Simulation of the default scene with the coarse mesh and the given overrides."""
    return Simulation.from_scene(load_scene(None, COARSE + list(overrides)), MPI.COMM_WORLD)


def annulus_mass(sim: Simulation) -> float:
    """Analytic mass per width of the wheel, rho pi (R^2 - r_h^2) (kg/m)."""
    w, m = sim.scene.wheel, sim.scene.material
    return m.density * math.pi * (w.outer_radius**2 - w.hub_radius**2)


def annulus_polar_inertia(sim: Simulation) -> float:
    """Analytic polar moment of inertia per width of the annulus, m (R^2 + r_h^2) / 2."""
    w = sim.scene.wheel
    return 0.5 * annulus_mass(sim) * (w.outer_radius**2 + w.hub_radius**2)


def column(sim: Simulation, name: str, phase: str | None = None, t_from: float = -np.inf):
    """Arrays (t, values) of one time-series column, optionally of one phase and after t_from."""
    rows = [r for r in sim.rows if (phase is None or r["phase"] == phase) and r["t"] >= t_from
            and r["dt"] > 0]
    return np.array([r["t"] for r in rows]), np.array([r[name] for r in rows])


def slope(t, y) -> float:
    """Least-squares slope of y(t)."""
    return float(np.polyfit(t, y, 1)[0])


@pytest.fixture
def shared_tmp(tmp_path):
    """A temporary folder that is the same on every MPI rank."""
    return pathlib.Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    """Under mpirun only rank 0 reports, so the run ends with one clean summary line."""
    if MPI.COMM_WORLD.rank > 0:
        reporter = config.pluginmanager.getplugin("terminalreporter")
        if reporter is not None:
            config.pluginmanager.unregister(reporter)
