# %% [markdown]
# # A driven visco-elastic wheel on a Winkler bedding
#
# This demo runs the default scene of `fenics_rolling`, the regime of the paper *Rolling contact
# with inertia and friction* (Sec. 4). A soft tyre (E = 5 MPa, plane strain, SI units, all
# forces per metre of width) falls onto a Winkler bedding and settles under its weight and the
# axle load F_G. Then a driving moment M is applied at the axle, while a resisting axle force
# F_Z keeps the speed low. The friction is Coulomb's, regularised by Eq. (9),
#
# $$ p_t = -\frac{2\kappa}{\pi}\, p_n \arctan\frac{s}{\nu}, \qquad \kappa = 1,\ \nu = 10^{-4}\,
#    \mathrm{m/s}, $$
#
# and the rigid-body slip $\bar s = \bar v_1 - \bar\omega\,(\bar z_2 - \text{level})$ comes out
# of the simulation. It is negative for a driven wheel that spins.
#
# Run it with `mpirun -n 2 .venv/bin/python demos/demo_rolling_wheel.py`. Under the `CI`
# environment variable it runs a shortened drive.

# %%
import os
import pathlib

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import models, output, profiling, run_folder
from fenics_rolling.scene import load_scene
from fenics_rolling.simulation import Simulation
from fenics_rolling.solvers import select
from fenics_rolling.summary import summarise

comm = MPI.COMM_WORLD
overrides = ["time.drive_time=0.05", "mesh.size=0.02", "mesh.tread_size=0.02"] \
    if os.environ.get("CI") else []
scene = load_scene(None, overrides)
folder = run_folder.prepare(pathlib.Path("results") / "demo_rolling_wheel", True, comm)

# %% [markdown]
# The scene is validated into frozen dataclasses; every value is in SI units.

# %%
PETSc.Sys.Print(f"wheel R = {scene.wheel.outer_radius} m, hub {scene.wheel.hub_radius} m; "
                f"E = {scene.material.young_modulus:.3g} Pa; bedding k = "
                f"{scene.bedding.modulus:.3g} Pa/m; M = {scene.loads.moment} N m/m; "
                f"F_Z = {scene.loads.axle_force} N/m")

# %% [markdown]
# The data flow is one way: the scene gives the mesh and the problem (with its model kind),
# the problem its solver, the mesh the output files; the time loop receives all of them.

# %%
profile = profiling.Profile(comm)               # started before the mesh: it times the set-up
problem = models.create_problem(scene, comm)
solver = select.create_solver(problem)
files = output.RunOutput(folder, comm, problem.msh, scene.output.fields)
probes = output.ProbeSet(problem.msh, scene.output.probes, scene.reference_centre,
                         scene.wheel.outer_radius)
sim = Simulation(scene, problem, solver, output.Recorder(files, probes, scene.output.every),
                 profile=profile)
try:
    sim.run()
finally:
    files.close()

# %% [markdown]
# ## What the run shows
#
# After the settle phase the bedding carries the total weight. This is the static equilibrium
# that the settle test checks to 1e-3.

# %%
settled = [r for r in sim.rows if r["phase"] == "settle"][-1]
PETSc.Sys.Print(f"settled: F_N = {settled['normal_force']:.2f} N/m, weight = "
                f"{sim.weight:.2f} N/m, F_T = {settled['tangential_force']:.2e} N/m")

# %% [markdown]
# During the drive the friction is nearly saturated, $\bar\mu = F_T/F_N \approx \kappa$. The
# tread slides backwards through the patch ($\bar s < 0$), and stick phases (μ̄ dips) alternate
# with slip phases. The energy audit balances the work of the axle loads against the kinetic,
# elastic, bedding and gravity energies and the viscous and friction dissipation.

# %%
drive = [r for r in sim.rows if r["phase"] == "drive" and r["dt"] > 0]
late = drive[len(drive) // 2:]
mu = np.array([r["friction_ratio"] for r in late])
slip = np.array([r["slip_velocity"] for r in late])
work = drive[-1]["external_work"] - drive[0]["external_work"]
residual = drive[-1]["energy_residual"] - drive[0]["energy_residual"]
PETSc.Sys.Print(f"drive: final speed {drive[-1]['v1']:.4f} m/s, mean slip {slip.mean():.3e} m/s,"
                f" mean F_T/F_N {mu.mean():.4f} (min {mu.min():.4f}), stick fraction "
                f"{np.nanmean([r['stick_fraction'] for r in late]):.3f}")
PETSc.Sys.Print(f"energy: residual over the drive {residual:.3e} J/m against "
                f"{work:.3f} J/m of external work")
summary = summarise(sim)
PETSc.Sys.Print(f"{summary['dofs']} dofs on {comm.size} rank(s): "
                f"{1e3 * summary['timings']['per_step']:.1f} ms per step, "
                f"{summary['newton']['mean_iterations_per_step']:.2f} Newton iterations per step")
# Where the time went (the same profile ``fenics-rolling run`` prints and stores in run.json):
PETSc.Sys.Print(profiling.format_profile(summary["profile"], summary["newton"]["steps"]))

# %%
PETSc.Sys.Print("fenics_rolling demo finished")
