# %% [markdown]
# # The quasi-stationary rolling state and its stability
#
# The classical rolling-contact theories compute one state only: constant speed v and rotation
# rate, fields constant in the frame of the axle, the slip given. `fenics_rolling.steady`
# computes that state for the same model as the transient runs (the full F, St. Venant-Kirchhoff,
# Kelvin-Voigt, the Winkler bedding, the arctan friction of Eq. (9)) with the material flowing
# through a mesh that does not turn, and then the modes of the motion linearised about it. The
# paper asks whether its driven wheel has a stable quasi-stationary state; this demo draws
#
# 1. the creep curve: the friction ratio F_T / F_N against the slip ratio, from a sweep of
#    slip inputs (rotation rates a little above the free-rolling one);
# 2. the contact patch of one driven state: p_n, p_t and the slip along the arc, and where the
#    points stick;
# 3. the spectrum of that state in the complex plane (Re lambda > 0 grows);
# 4. the leading growth rate over speed and slip: a stability diagram; and the leading mode.
#
# Run it with `mpirun -n 2 .venv/bin/python demos/demo_steady_rolling.py` (`CI` set: a coarse
# mesh, fewer points). `fenics-rolling steady|stability` compute one state of a scene.

# %%
import os
import pathlib

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from fenics_rolling.scene import load_scene
from fenics_rolling.steady import stability
from fenics_rolling.steady.solver import SteadySolver

comm = MPI.COMM_WORLD
ci = bool(os.environ.get("CI"))
mesh = ["mesh.size=0.02", "mesh.tread_size=0.02"] if ci else ["mesh.size=0.015",
                                                              "mesh.tread_size=0.0075"]
out = pathlib.Path("results") / "demo_steady_rolling"
if comm.rank == 0:
    out.mkdir(parents=True, exist_ok=True)
scene = load_scene(None, mesh + ["output.probes=[]"])
solver = SteadySolver(scene, comm)
solver.static()
height = solver.summary()["centre_height"]

# %% [markdown]
# ## 1. The creep curve
#
# The wheel rolls at v = 1 m/s; the rotation rate is raised from v / h in steps, each state
# continued from the last. At small creep F_T grows linearly (the adhesion zone carries it); it
# saturates at kappa F_N once the whole patch slips.

# %%
speed = 1.0
overspin = [0.0, 0.01] if ci else [0.0, 0.001, 0.002, 0.004, 0.007,
                                                        0.01, 0.015, 0.02, 0.03, 0.05]
curve = []
for extra in overspin:
    solver.at(-(1.0 + extra) * speed / height, speed, 2)
    curve.append(solver.summary())
    PETSc.Sys.Print(f"slip ratio {curve[-1]['slip_ratio']:+.4e}: F_T/F_N = "
                    f"{curve[-1]['friction_ratio']:.4f}, M = {curve[-1]['moment']:.1f} N m/m, "
                    f"stick fraction {curve[-1]['stick_fraction']:.2f}")

# %% [markdown]
# ## 2. The contact patch of a driven state, and 3. its spectrum
#
# The state at 1 % overspin. Its modes come from the quadratic eigenproblem
# (lambda^2 M + lambda C + K) phi = 0 (SLEPc, shift-and-invert): the wheel's bounce on the
# bedding, its pitch and the tread's bending modes. A slow mode made of the horizontal shift
# and the relabelling rotation (its `rigid_share` near 1) is the discretised neutral motion:
# its frequency falls with h.

# %%
solver.at(-1.01 * speed / height, speed, 2)
state = solver.summary()
rows = solver.contact_rows()      # per tread facet: x - z1, y, p_n, p_t, slip, stick
modal, shares, _ = stability.spectrum(solver, 4 if ci else 12)
lead = stability.verdict(modal, shares)["leading_eigenvalue"]
pair = next(e for e, share in zip(modal, shares) if share < stability.NEUTRAL_SHARE)
shape = fem.Function(solver.problem.V)
stability.displacement_part(solver, pair.real, shape)
owned = solver.problem.V.dofmap.index_map.size_local
nodes = comm.gather((solver.problem.V.tabulate_dof_coordinates()[:owned, :2],
                     shape.x.array.reshape(-1, 2)[:owned]), root=0)
PETSc.Sys.Print(f"leading mode: {lead['real']:.4g} {lead['imag']:+.4g}i 1/s "
                f"({lead['frequency_hz']:.3g} Hz, damping ratio {lead['damping_ratio']:.3g})")

# %% [markdown]
# ## 4. A stability diagram: the leading growth rate over speed and overspin, and the figures

# %%
speeds = [2.0] if ci else [0.5, 1.0, 2.0, 4.0]
spins = [0.01] if ci else [0.002, 0.005, 0.01, 0.02]
growth = np.zeros((len(speeds), len(spins)))
for i, v in enumerate(speeds):
    for j, extra in enumerate(spins):
        solver.at(-(1.0 + extra) * v / height, v, 4)
        m, s, _ = stability.spectrum(solver, 4)
        growth[i, j] = stability.verdict(m, s)["leading_eigenvalue"]["real"]

# %%
if comm.rank == 0:                                 # the figures
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    ax[0, 0].plot([-c["slip_ratio"] for c in curve], [c["friction_ratio"] for c in curve], "o-")
    ax[0, 0].axhline(scene.friction.coefficient, ls=":", c="k")
    ax[0, 0].set(xlabel="-slip ratio", ylabel="F_T / F_N", title="steady creep curve")
    x = rows[:, 0]
    ax[0, 1].plot(x, rows[:, 2], label="p_n")
    ax[0, 1].plot(x, rows[:, 3], label="p_t")
    ax[0, 1].plot(x, scene.friction.coefficient * rows[:, 2], ":", label="kappa p_n")
    stick = rows[:, 5] > 0
    ax[0, 1].plot(x[stick], 0 * x[stick], "k|", ms=12, label="stick")
    ax[0, 1].set(xlabel="x - z1 (m), + ahead", ylabel="Pa", title="contact patch, 1 % overspin")
    ax[0, 1].legend()
    lam = np.array([e.value for e in modal])
    ax[1, 0].plot(lam.real, lam.imag / (2 * np.pi), "o")
    ax[1, 0].axvline(0.0, c="k", lw=0.5)
    ax[1, 0].set(xlabel="Re lambda (1/s)", ylabel="Im lambda / 2 pi (Hz)", title="spectrum")
    image = ax[1, 1].imshow(growth, origin="lower", aspect="auto", cmap="coolwarm",
                            extent=(-0.5, len(spins) - 0.5, -0.5, len(speeds) - 0.5))
    ax[1, 1].set_xticks(range(len(spins)), [f"{s:.3g}" for s in spins])
    ax[1, 1].set_yticks(range(len(speeds)), [f"{v:.3g}" for v in speeds])
    ax[1, 1].set(xlabel="overspin", ylabel="speed (m/s)", title="leading Re lambda (1/s)")
    fig.colorbar(image, ax=ax[1, 1])
    fig.tight_layout()
    fig.savefig(out / "steady_rolling.png", dpi=120)
    X, U = (np.vstack(part) for part in zip(*nodes))
    fig, ax = plt.subplots(figsize=(6, 6))          # the leading mode, drawn on the wheel
    ax.scatter(*(X + 0.03 * U / np.abs(U).max()).T, c=np.hypot(*U.T), s=2, cmap="viridis")
    ax.set(aspect="equal", title=f"leading mode, {lead['frequency_hz']:.3g} Hz")
    fig.savefig(out / "leading_mode.png", dpi=120)
    print(f"figures in {out}/: steady_rolling.png, leading_mode.png")
    print("fenics_rolling demo finished")

# %% [markdown]
# ## What a reader sees
#
# - **The creep curve** rises linearly and bends over towards kappa as the stick zone shrinks.
# - **The patch.** The points stick at the leading edge, where they enter the patch unloaded
#   and unstrained, and slip towards the trailing edge, as Carter's theory says; the stick zone
#   is resolved by the mesh only to within a few elements (the friction is upwinded along the
#   tread; docs/steady.md).
# - **The spectrum.** Every elastic mode of the default regime decays: the bounce at ~8.8 Hz
#   (damping ratio 1.5 %) is the slowest, the 16 Hz pitch next: the 8 and 16 Hz the transient
#   runs show in F_N and F_T. The paper's driven wheel has a stable quasi-stationary state.
