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

from fenics_rolling import study, study_measures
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


def completed_run(tmp_path_factory, name: str, overrides: list[str]) -> pathlib.Path:
    """The folder of a completed ``fenics-rolling run`` of the default scene with
    ``overrides`` (in process, quiet), in a fresh temporary folder ``name``."""
    from fenics_rolling.runner import run

    folder = tmp_path_factory.mktemp(name) / "run"
    assert run(load_scene(None, overrides), str(folder), force=True, progress=False) == 0
    return folder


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


#: The costliest files, run first (seconds on one of two pytest-xdist workers, warm cache): a
#: file stays on one worker (``--dist loadfile``), and in name order the 3D file came last and
#: ran alone for minutes while the other worker idled.
COSTLY_FIRST = ("test_wheel_3d.py", "test_demos.py", "test_vibrations.py", "test_cli.py",
                "test_carter.py", "test_steady.py", "test_hard_kill.py", "test_steady_inputs.py",
                "test_dynamics.py", "test_advise.py", "test_braking.py", "test_models.py",
                "test_condensed.py", "test_checkpoint.py")


def _cost_rank(path: str) -> int:
    """The place of a test file in ``COSTLY_FIRST`` (the others after it)."""
    name = pathlib.Path(str(path).split("::", 1)[0]).name
    return COSTLY_FIRST.index(name) if name in COSTLY_FIRST else len(COSTLY_FIRST)


def pytest_collection_modifyitems(config, items):
    """The costliest files first (``COSTLY_FIRST``), the others after in name order."""
    items.sort(key=lambda item: _cost_rank(item.nodeid))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile`` handing out the files in ``COSTLY_FIRST`` order: pytest-xdist 3.6
    (Debian 13) sorts them by their number of tests instead, 3.1 (Debian 12) keeps the
    collection's order."""
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class CostlyFirst(LoadFileScheduling):
        _ordered = False

        def _assign_work_unit(self, node):
            if not self._ordered:
                for scope in sorted(self.workqueue, key=_cost_rank):
                    self.workqueue.move_to_end(scope)
                self._ordered = True
            super()._assign_work_unit(node)

    return CostlyFirst(config, log)


# -- run against run: every column on the scale of the physics it measures ----------------------
#
# Two runs of one scene that should agree (serial and 2 ranks, resumed and uninterrupted, two
# solvers of one equation) are compared column by column, each difference against the scale of
# what the column measures, never against the column's own size: a residual, a slip in free
# rolling, a lateral force or a velocity at rest is near zero by nature, and its own maximum is
# round-off. The tolerances are fractions of these scales (docs/verification.md, "to round-off").

#: Same equations, same partition (a resumed run against the uninterrupted one): bitwise equal
#: serially; on 2 ranks the order of MPI's and MUMPS' sums changes from run to run (measured up
#: to 1e-12 of the scales below over 115 steps of stick and slip, in 7 runs); 1e-8 leaves 1e4.
SAME_PARTITION = 1e-8
#: Another partition (serial against 2 ranks), or another solver of the same residual (the
#: condensed Newton against PETSc's): both solutions satisfy Newton's |R| <= atol =
#: solver.force_tolerance x F (``force_scale``; MUMPS' direct solves, GMRES to 1e-8 of each
#: residual), so they may differ by that tolerance on each scale, carried through the steps.
#: The tests that compare over settle and drive set force_tolerance = 1e-9; measured: 1.1e-9
#: condensed against Newton, up to 1.6e-10 serial against 2 ranks (2D), 5e-12 (3D, GAMG),
#: 8e-11 (the steady state); 1e-6 is 1000 times that tolerance. (test_checkpoint's resume on 2
#: ranks keeps the default 1e-6 for 25 steps: measured 1e-12, Newton's last step landing far
#: below its tolerance and both partitions taking the same iterations.)
OTHER_PARTITION = 1e-6
#: The solver's own counts, equal on one partition but not a physical result: another partition
#: or solver may take one Newton iteration more where a step's residual ends near the tolerance.
SOLVER_COUNTS = ("newton_iterations",)

#: The kind of every column of timeseries.csv (``output.timeseries_columns``) and probes.csv.
COLUMN_KINDS = {
    **dict.fromkeys(("t", "force_time", "dt"), "time"),
    **dict.fromkeys(("z1", "z3", "contact_length", "x", "y"), "length"),
    "z2": "sink",
    **dict.fromkeys(("alpha", "camber", "yaw"), "angle"),
    **dict.fromkeys(("v1", "v2", "v3", "slip_velocity", "patch_slip_velocity", "lateral_slip",
                     "vx", "vy"), "speed"),
    "omega": "angular_velocity",
    **dict.fromkeys(("normal_force", "tangential_force", "lateral_force"), "force"),
    "moment": "moment",
    **dict.fromkeys(("kinetic_energy", "strain_energy", "bedding_energy", "gravity_energy",
                     "external_work", "bedding_work", "viscous_dissipation",
                     "friction_dissipation", "settle_dissipation", "energy_residual"), "energy"),
    "stick_fraction": "fraction",
    "friction_ratio": "friction_ratio",
    "slip_ratio": "slip_ratio",
    **dict.fromkeys(("phase", "newton_iterations", "retries", "probe"), "exact"),
}


def series(rows) -> dict[str, np.ndarray]:
    """Columns as arrays, of ``Simulation.rows`` (a list of dicts), of rows read by
    ``csv.DictReader`` (strings) or of ``run_folder.read_csv``'s columns (kept as they are)."""
    if isinstance(rows, dict):
        return rows
    out = {}
    for name in rows[0]:
        values = [r[name] for r in rows]
        try:
            out[name] = np.array(values, dtype=float)
        except ValueError:
            out[name] = np.array(values, dtype=str)
    return out


def weight(scene) -> float:
    """The weight on the bedding, (m + m_axle) g + F_G (N/m; N in 3D), m of the scene's
    annulus (``problem.weight`` without a mesh)."""
    w, ld = scene.wheel, scene.loads
    mass = scene.material.density * math.pi * (w.outer_radius**2 - w.hub_radius**2)
    return (mass * scene.width + ld.axle_mass) * ld.gravity + ld.axle_load


def force_scale(scene) -> float:
    """The force scale F (N/m; N in 3D) that Newton's tolerance is relative to
    (``problem.force_scale``): the weight, or an axle load if larger (|M|/R, B/R, |F_Z| + |A|,
    |F_L|), at least 1e-6 E R (per width)."""
    ld, R = scene.loads, scene.wheel.outer_radius
    return max(weight(scene), abs(ld.moment) / R, ld.braking_moment / R,
               abs(ld.axle_force) + abs(ld.axle_force_amplitude), abs(ld.lateral_force),
               1e-6 * scene.material.young_modulus * R * scene.width)


def static_sink(scene) -> float:
    """The rigid wheel's sink into the Winkler bedding under its weight (m): k_b times the
    overlap's area, 4/3 a d with a = sqrt(2 R d), carries it (the soft tyre sinks somewhat
    more); R for a weightless wheel."""
    R, k = scene.wheel.outer_radius, scene.bedding.modulus * scene.width
    if weight(scene) <= 0.0:
        return R
    return (3.0 * weight(scene) / (4.0 * k * math.sqrt(2.0 * R))) ** (2.0 / 3.0)


def physical_scales(scene, reference) -> dict[str, object]:
    """The scale of each column of the reference run (``series``): a number, or per row an
    array for the ratios. Times: dt; lengths: R; the centre's height z2: the static sink (its
    motion is the sink and the bounce); angles: 1 rad; speeds: V = the larger of sqrt(g R),
    the initial speed and the run's top |v1|; angular velocities V / R; forces F
    (``force_scale``); the moment F R; energies: the run's energy scale E
    (``study_measures.energy_measures``: the settle's and the drive's work, the top kinetic
    energy; F times the sink for a run too short to have one); stick fraction: 1. A ratio is
    judged by the error its numerator carries: the friction ratio F_T / F_N by
    (1 + |mu|) F / F_N, the slip ratio s / max(|v1|, |omega| h) by
    (1 + |ratio|) V / max(|v1|, |omega| h) (nothing at rest, where it is 0 / 0). "exact": 0."""
    ref = series(reference)
    R, F = scene.wheel.outer_radius, force_scale(scene)
    top = float(np.nanmax(np.abs(ref["v1"]))) if "v1" in ref else 0.0
    V = max(math.sqrt(scene.loads.gravity * R), abs(scene.time.initial_speed), top)
    kinds = {"time": scene.time.dt, "length": R, "sink": static_sink(scene), "angle": 1.0,
             "speed": V, "angular_velocity": V / R, "force": F, "moment": F * R,
             "fraction": 1.0, "exact": 0.0}
    if "energy_residual" in ref:
        energy = study_measures.energy_measures(ref)["energy_scale"]
        kinds["energy"] = energy if energy > 0.0 else F * kinds["sink"]
    if "friction_ratio" in ref:
        with np.errstate(divide="ignore", invalid="ignore"):
            kinds["friction_ratio"] = (1.0 + np.abs(ref["friction_ratio"])) * F / np.abs(
                ref["normal_force"])
    if "slip_ratio" in ref:
        moving = np.maximum(np.abs(ref["v1"]),
                            np.abs(ref["omega"]) * (ref["z2"] - scene.bedding.level))
        with np.errstate(divide="ignore"):
            kinds["slip_ratio"] = np.where(moving > 1e-9, (1.0 + np.abs(ref["slip_ratio"])) * V
                                           / moving, np.inf)
    return {name: kinds[COLUMN_KINDS[name]] for name in ref}


def differences(scene, reference, other, columns=None, skip=()) -> dict[str, float]:
    """Per column, max |other - reference| over the rows, in units of its physical scale
    (``physical_scales``); NaN where both are NaN counts as equal, NaN in one only as inf; a
    column of "exact" kind gives 0 if equal, inf if not. ``columns`` defaults to all the
    reference's but ``skip``."""
    a, b = series(reference), series(other)
    scales = physical_scales(scene, a)
    out = {}
    for name in columns or [c for c in a if c not in skip]:
        x, y, scale = a[name], b[name], scales[name]
        assert len(x) == len(y), f"{name}: {len(x)} rows against {len(y)}"
        if COLUMN_KINDS[name] == "exact":
            out[name] = 0.0 if np.array_equal(x, y) else math.inf
            continue
        same_nan = np.isnan(x) == np.isnan(y)
        with np.errstate(invalid="ignore"):
            ratio = np.abs(x - y) / scale
        ratio = np.where(np.isnan(x) & np.isnan(y), 0.0, np.where(same_nan, ratio, np.inf))
        out[name] = float(np.max(np.nan_to_num(ratio, nan=np.inf), initial=0.0))
    return out


def assert_runs_agree(scene, reference, other, tolerance: float, columns=None,
                      skip=()) -> None:
    """Every column (or ``columns``; all but ``skip``) of ``other`` equals ``reference``'s to
    ``tolerance`` of its physical scale (``differences``; SAME_PARTITION or OTHER_PARTITION).
    With ROLLING_PRINT_DIFFERENCES=1 (and pytest -s) rank 0 prints the differences and scales,
    to measure them on another machine."""
    worst = differences(scene, reference, other, columns, skip)
    if os.environ.get("ROLLING_PRINT_DIFFERENCES") and MPI.COMM_WORLD.rank == 0:
        scales = physical_scales(scene, series(reference))
        print("\n" + " ".join(f"{k}={v:.2g}" for k, v in worst.items()))
        print("scales: " + " ".join(f"{k}={v:.3g}" for k, v in scales.items()
                                    if np.ndim(v) == 0))
    bad = {k: v for k, v in worst.items() if not v <= tolerance}
    assert not bad, (f"differ by more than {tolerance:g} of their physical scales: "
                     + ", ".join(f"{k} {v:.3g}" for k, v in bad.items()))
