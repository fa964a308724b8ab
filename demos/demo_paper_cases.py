# %% [markdown]
# # Driving, braking, towed and free rolling: the paper's cases side by side
#
# The paper names four ways to load a wheel through its axle: a driving moment M, a braking
# moment B, a longitudinal force F_Z (towed), and none at all (free rolling, which must come to
# rest through the tyre's damping). `demos/scenes/` holds one scene for each. Every scene file
# only sets what differs from the default scene.
#
# The demo runs the four scenes, then writes each run's figures and report with
# `fenics-rolling plot`. It puts the views side by side: the rigid-body slip, the forces, and
# the map of the contact patch. The map answers the question the paper raises against Carter's
# classical picture: where does the patch stick, at the leading edge or elsewhere?
#
# Run it with `mpirun -n 2 .venv/bin/python demos/demo_paper_cases.py`. Under the `CI`
# environment variable it runs a coarse mesh and short phases.

# %%
import os
import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling import runner
from fenics_rolling.post import figures, plotting
from fenics_rolling.scene import load_scene

comm = MPI.COMM_WORLD
here = pathlib.Path(__file__).resolve().parent
quick = ["mesh.size=0.02", "mesh.tread_size=0.02", "time.settle_time=0.06",
         "loads.ramp_time=0.04", "time.drive_time=0.05", "output.fields=false"] \
    if os.environ.get("CI") else []
root = pathlib.Path("results") / "demo_paper_cases"
cases = ("driving", "braking", "towed", "free_rolling")

# %% [markdown]
# ## The runs
#
# Each run writes what `fenics-rolling run` writes. That includes `patch.csv`: at every step,
# every tread node in contact, with its slip velocity, pressure, traction and stick state.

# %%
for case in cases:
    scene = load_scene(here / "scenes" / f"{case}.toml", quick)
    code = runner.run(scene, str(root / case), force=True, progress=False,
                      scene_source=f"demos/scenes/{case}.toml", comm=comm)
    if code != 0:
        raise SystemExit(code)

# %% [markdown]
# ## The figures, and where each patch sticks
#
# `plot_folder` writes `figures/` and `report.md` into each run folder; the wheel pictures
# need pyvista and the fields. The adhesion zone is summarised by the mean position of the
# sticking nodes in the patch coordinate xi, which is +1 at the leading edge and −1 at the
# trailing edge, over the last half of the drive.

# %%
zones = {}
if comm.rank == 0:
    for case in cases:
        plotting.plot_folder(root / case, pictures=not os.environ.get("CI"))
        run = plotting.load_run(root / case)
        zones[case] = figures.adhesion_zone(run)
        late = figures.late_mask(run)
        print(f"{case:>13s}: final speed {run.series['v1'][-1]:+.3f} m/s, late mean slip "
              f"{np.mean(run.series['slip_velocity'][late]):+.2e} m/s, mu "
              f"{np.median(run.series['friction_ratio'][late]):+.3f}; stick fraction "
              f"{zones[case].get('stick_fraction', float('nan')):.2f}, stick zone at xi = "
              f"{zones[case].get('mean_xi_stick', float('nan')):+.2f}", flush=True)

# %% [markdown]
# ## Side by side
#
# One column per case: Fig. 2 (z̄₁ and the slip), Fig. 4 (the forces and μ̄ against s̄ with
# Eq. (9)), and the patch map (slip velocity, then stick in blue and slip in orange, with the
# leading edge up).

# %%
if comm.rank == 0:
    rows = ("fig2_rigid_body.png", "fig4_forces.png", "patch.png")
    fig = Figure(figsize=(4.0 * len(cases), 3.4 * len(rows)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), len(cases), squeeze=False)
    for j, case in enumerate(cases):
        for i, name in enumerate(rows):
            axes[i, j].imshow(imread(root / case / "figures" / name))
            axes[i, j].set_axis_off()
        axes[0, j].set_title(case.replace("_", " "))
    fig.tight_layout()
    fig.savefig(root / "side_by_side.png", dpi=100)
PETSc.Sys.Print(f"side-by-side figure: {root / 'side_by_side.png'}")

# %% [markdown]
# ## What a reader sees
#
# - **Driving.** The friction is nearly saturated and the slip is negative: the tread slides
#   backwards through most of the patch. What sticks is a thin zone at the leading edge. That
#   is where Carter puts the adhesion zone for a driving wheel.
# - **Braking.** The traction is smaller and the slip positive. The stick zone covers much of
#   the patch, again from the leading edge.
# - **Towed.** Friction has to spin the wheel up, so F_T < 0 and the patch is in partial slip.
# - **Free rolling.** The wheel slows down monotonically once the patch has adjusted its
#   rolling radius. μ̄ stays tiny: the only resistance is the tyre's Kelvin–Voigt hysteresis.
#
# The patch maps show the details a mean value hides. In the default scene the stick zone
# comes and goes with the contact vibrations.

# %%
PETSc.Sys.Print("fenics_rolling demo finished")
