# %% [markdown]
# # Linearised against nonlinear: Eq. (8) in the global frame, in the rigid frame, and F in full
#
# The paper computes with the linear system (8): mass, stiffness and damping matrices made once
# in a preprocessing, with the stress of small strain, and claims that its error stays below the
# uncertainty of Coulomb's law. This demo runs the default scene (the driven tyre of
# `demo_rolling_wheel.py`) three times, with one key changed, `model.kind`:
#
# - `"nonlinear"`: the total-Lagrangian model with the full deformation gradient F (Eq. (7)),
#   St. Venant–Kirchhoff and Kelvin–Voigt on the Green strain, solved by Newton with the exact
#   Jacobian, refactorised every iteration;
# - `"linear-corotational"`: Eq. (8) in the frame of the rigid motion eta of Eq. (6). The
#   elastic displacement is measured after taking out the best-fit rotation D(alpha) and centre
#   z, the precomputed K acts on it and the force is rotated back;
# - `"linear"`: Eq. (8) literally, F ~ I in the global frame.
#
# The two linear kinds factorise their bulk matrix once per step size and condense the contact
# patch onto it; only the bedding, the friction and the axle loads are assembled per iteration.
#
# Run it with `mpirun -n 2 .venv/bin/python demos/demo_linear_vs_nonlinear.py`. Under the `CI`
# environment variable it runs a coarse mesh and a shortened drive.

# %%
import os
import pathlib

from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import runner
from fenics_rolling.post.compare import compare_runs
from fenics_rolling.scene import load_scene

comm = MPI.COMM_WORLD
quick = ["time.drive_time=0.05", "mesh.size=0.02", "mesh.tread_size=0.02"] \
    if os.environ.get("CI") else []
root = pathlib.Path("results") / "demo_linear_vs_nonlinear"
kinds = ("nonlinear", "linear-corotational", "linear")
folders = [root / kind for kind in kinds]

# %% [markdown]
# Each run writes the same files as `fenics-rolling run`: `timeseries.csv`, `probes.csv`,
# `fields.xdmf` and `run.json` (with the timings and, for `"linear"`, its validity warning).

# %%
for kind, folder in zip(kinds, folders):
    scene = load_scene(None, quick + [f"model.kind={kind}"])
    code = runner.run(scene, str(folder), force=True, progress=False,
                      scene_source=f"default scene, model.kind = {kind}", comm=comm)
    if code != 0:
        raise SystemExit(code)

# %% [markdown]
# ## The comparison
#
# `compare_runs` (the `fenics-rolling compare` command) interpolates each run onto the drive
# phase of the first one, the nonlinear reference, and writes `comparison.md`, `comparison.csv`,
# `overlay.png` and `differences.png` into `comparison/`.

# %%
result = compare_runs([str(f) for f in folders], str(root / "comparison"), force=True,
                      comm=comm)
for row in result["rows"]:
    PETSc.Sys.Print(f"{row['kind']:>20s}: {row['ms_per_step']:6.1f} ms/step "
                    f"(x{row['speedup']:.1f}), {row['iterations_per_step']:.2f} it/step; "
                    f"final speed {row['final_speed']:.4f} m/s; "
                    f"max |ds| {row['max_abs_d_slip_velocity']:.2e} m/s, "
                    f"max |dF_T| {row['max_abs_d_tangential_force']:.3g} N/m, "
                    f"max |dmu| {row['max_abs_d_friction_ratio']:.3g}")
PETSc.Sys.Print(f"tables and plots in {root / 'comparison'}/")

# %% [markdown]
# ## What a reader sees
#
# - **Cost.** The linear kinds take a fraction of the nonlinear time per step. Their factor is
#   made once per step size (once per run here); a step costs a few residual assemblies of the
#   boundary terms and two solves with the stored factor per iteration.
# - **`linear-corotational` against `nonlinear`.** The forces, speed and slip follow the
#   nonlinear run closely. What differs is the constitutive error of small strain, of the order
#   of the strain itself: the soft default tyre reaches strains of a few per cent in the patch.
#   The slip, a small difference of two large velocities, shows it most.
# - **`linear` against `nonlinear`.** Eq. (8) in the global frame strains a rotating body by
#   (cos alpha - 1) I. Worse, at first order in alpha it leaves the stress of the settled wheel
#   unturned while the body turns: a spurious torsional spring of about R F_N. In the default
#   scene that spring holds the wheel below 0.06 rad, and it never rolls.
# - **How `linear` tells you.** The run warns once, and records the warning in `run.json`
#   (`"warnings"`). It does so when the angle passes the smaller of two limits: where the
#   spurious strain exceeds the elastic strain of the settled wheel, and where the spring's
#   moment exceeds 5 % of the axle's moment. The paper's argument for (8) holds only in the
#   rigid frame of Eq. (6).

# %%
PETSc.Sys.Print("fenics_rolling demo finished")
