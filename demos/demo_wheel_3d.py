# %% [markdown]
# # A driven 3D tyre on a Winkler bedding
#
# The wheel of the default scene as a tyre of width w = 0.2 m (paper, Sec. 2: Omega in R^3),
# meshed with quadratic tetrahedra. The loads are totals (N, N m): the 2D scene's per-metre
# values times w, and a lateral axle force F_L along the axle z. Friction is Eq. (9) with the
# slip a vector in the support plane, p_t = -(2 kappa/pi) p_n arctan(|s|/nu) s/|s|, so the
# patch slips backwards (the drive) and sideways (F_L) at once; the lateral contact force and
# lateral slip are outputs next to F_T and the longitudinal slip.
#
# Run it with `mpirun -n 2 .venv/bin/python demos/demo_wheel_3d.py` (the scene is
# `demos/scenes/wheel_3d.toml`). Under the `CI` environment variable it runs a coarse mesh
# and a short drive. Results go to `results/demo_wheel_3d`: the time series, the patch, the
# fields for ParaView, and the figures (`figures/lateral.png` has the footprint).

# %%
import os
import pathlib

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import run_folder, runner
from fenics_rolling.post import plotting
from fenics_rolling.scene import load_scene

comm = MPI.COMM_WORLD
here = pathlib.Path(__file__).resolve().parent
overrides = ["time.drive_time=0.02", "mesh.size=0.06", "mesh.tread_size=0.06",
             "time.settle_time=0.08", "output.every=5"] if os.environ.get("CI") else []
scene = load_scene(here / "scenes" / "wheel_3d.toml", overrides)
folder = run_folder.prepare(pathlib.Path("results") / "demo_wheel_3d", True, comm)

# %%
w = scene.wheel
PETSc.Sys.Print(f"tyre R = {w.outer_radius} m, hub {w.hub_radius} m, width {w.width} m; "
                f"F_G = {scene.loads.axle_load} N, M = {scene.loads.moment} N m, "
                f"F_Z = {scene.loads.axle_force} N, F_L = {scene.loads.lateral_force} N")
# the command line's runner: run.json, time series, patch, probes and fields, profile printed
status = runner.run(scene, str(folder), force=True, progress=False,
                    scene_source="demos/scenes/wheel_3d.toml", comm=comm)
assert status == 0, f"the run ended with status {status}"

# %% [markdown]
# ## What the run shows
#
# Settled, the bedding carries the weight (the 3D tests check 1e-3). In the drive the friction
# force (F_T, F_lat) is opposite to the rigid-body slip (s, s_lat) and, where the patch
# slides, of magnitude kappa F_N.

# %%
if comm.rank == 0:
    run = plotting.load_run(folder)
    s = run.series
    settle = s["phase"] == "settle"
    print(f"settled: F_N = {s['normal_force'][settle][-1]:.2f} N, weight = "
          f"{run.meta['total_weight']:.2f} N")
    drive = np.flatnonzero(s["phase"] == "drive")
    late = drive[len(drive) // 2:]
    mean = {k: float(np.mean(s[k][late])) for k in
            ("v1", "slip_velocity", "lateral_slip", "tangential_force", "lateral_force",
             "normal_force", "camber")}
    friction = np.hypot(mean["tangential_force"], mean["lateral_force"]) / mean["normal_force"]
    print(f"drive (second half): speed {mean['v1']:.4f} m/s, slip {mean['slip_velocity']:.3e} "
          f"m/s, lateral slip {mean['lateral_slip']:.3e} m/s; F_T = "
          f"{mean['tangential_force']:.1f} N, F_lat = {mean['lateral_force']:.2f} N, "
          f"|F_t|/F_N = {friction:.3f}, camber {mean['camber']:.2e} rad")
    t = run.meta["timings"]
    print(f"{run.meta['dofs']} dofs on {comm.size} rank(s): {1e3 * t['per_step']:.1f} ms per "
          f"step, {run.meta['newton']['mean_iterations_per_step']:.2f} iterations per step")

# %% [markdown]
# The figures of a run, as `fenics-rolling plot` draws them (3D: no wheel pictures; open
# `fields.xdmf` in ParaView, e.g. with a "Warp By Vector" of the displacement).

# %%
if comm.rank == 0:
    files, note = plotting.plot_folder(folder, pictures=False)
    print(f"figures in {folder}/figures: {', '.join(f.name for f in files)}")
PETSc.Sys.Print("fenics_rolling demo finished")
