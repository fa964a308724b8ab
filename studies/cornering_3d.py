"""The cornering curve of the 3D tyre: steady F_y, M_z, M_x and F_x against the slip angle.

The default wheel as a tyre of ``--width`` on a mirrored 3D mesh (``mesh.mirrored``: symmetric
about its mid-plane, so that straight rolling has no lateral force from the mesh), rolling at
v = 1 m/s and the Omega of the scene's steady section (default: near free rolling), from
straight rolling through saturation by continuation in the slip angle (``steady`` in 3D).
ISO 8855 axes and signs (``steady.measures``): F_y > 0 for alpha > 0, M_z the self-aligning
moment.

Besides the curve it gives the cornering stiffness C_alpha = dF_y/dalpha at alpha = 0 (from the
secants S at alpha_1 and 2 alpha_1: 2 S(alpha_1) - S(2 alpha_1), which removes the brush's
|alpha| term), the pneumatic trail t_p = -M_z/F_y at the smallest angle against the brush
model's a/3 (a the patch's half-length), and the brush (Fiala) curve F_y/(kappa F_z) =
1 - (1 - theta sigma)^3, sigma = tan alpha, with theta = C_alpha / (3 kappa F_z) from the
stiffness: the shape of the tyre's own curve against the brush's.

Outputs in ``--out`` (default results/cornering_3d): cornering.csv (a row per angle),
cornering.md (the table and the fits), cornering.png (F_y and M_z against alpha, the brush
curve dashed).

    PYTHONPATH=. .venv/bin/python studies/cornering_3d.py [--quick] [--out DIR] [--force]
        [--set KEY=VALUE ...]

Serial (one process). Exit 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import math
import sys
import time

from mpi4py import MPI

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.scene import SceneError, load_scene
from fenics_rolling.steady.solver import SteadyDiverged, SteadySolver

PROG = "cornering_3d"
#: The tyre (the default wheel as a 0.1 m tyre, loads as totals) and its mesh.
TYRE = ["mesh.dim=3", "wheel.width=0.1", "mesh.mirrored=true", "loads.basis=total",
        "loads.axle_load=300", "loads.moment=0", "loads.axle_force=0", "output.probes=[]",
        "steady.speed=1.0", "steady.angular_velocity=3.4174", "steady.continuation_steps=4"]
FULL = dict(mesh=["mesh.size=0.06", "mesh.tread_size=0.02"],
            angles=(0.001, 0.002, 0.005, 0.01, 0.02, 0.035, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3))
QUICK = dict(mesh=["mesh.size=0.06", "mesh.tread_size=0.03"],
             angles=(0.001, 0.002, 0.01, 0.05, 0.1, 0.2))
COLUMNS = ("slip_angle", "slip_angle_deg", "F_y", "M_z", "M_x", "F_x", "F_z", "mu_y",
           "horizontal_friction_ratio", "stick_fraction", "trail", "fiala_F_y",
           "newton_iterations", "seconds")


def curve(overrides, angles):
    """The rows of the curve: straight rolling, then each angle by continuation from the last."""
    scene = load_scene(None, [*TYRE, *overrides])
    start = time.perf_counter()
    solver = SteadySolver(scene, MPI.COMM_WORLD, progress=True)
    solver.solve(scene.steady)
    print(f"{PROG}: straight rolling in {time.perf_counter() - start:.0f} s "
          f"({solver.forms.W.dofmap.index_map.size_global} unknowns)", flush=True)
    omega, speed = -scene.steady.angular_velocity, scene.steady.speed
    rows = []
    for alpha in angles:
        start = time.perf_counter()
        try:
            solver.at(omega, speed, 2, slip_angle=alpha)
        except SteadyDiverged as err:
            print(f"{PROG}: alpha = {alpha:g}: {err}", flush=True)
            break
        s = solver.summary()
        F_y, M_z = -s["lateral_force"], s["aligning_moment"]
        rows.append(dict(slip_angle=alpha, slip_angle_deg=math.degrees(alpha), F_y=F_y,
                         M_z=M_z, M_x=s["overturning_moment"], F_x=s["tangential_force"],
                         F_z=s["normal_force"], mu_y=F_y / s["normal_force"],
                         horizontal_friction_ratio=s["horizontal_friction_ratio"],
                         stick_fraction=s["stick_fraction"], trail=-M_z / F_y,
                         half_length=s["contact_length"] / (2.0 * scene.wheel.width),
                         newton_iterations=s["newton_iterations"],
                         seconds=time.perf_counter() - start))
        print(f"{PROG}: alpha {alpha:.4f} rad ({math.degrees(alpha):.2f} deg): F_y "
              f"{F_y:9.3f} N, M_z {M_z:+8.4f} N m, M_x {s['overturning_moment']:+8.4f} N m, "
              f"|F_h|/F_z {s['horizontal_friction_ratio']:.4f}, stick "
              f"{s['stick_fraction']:.2f} ({rows[-1]['seconds']:.0f} s)", flush=True)
    return scene, rows


def fits(scene, rows) -> dict:
    """C_alpha from the two smallest angles (2 S(a) - S(2a) when the second is twice the
    first, else the first secant), theta, the trail against a/3, and the Fiala curve."""
    kappa = scene.friction.coefficient
    (a1, f1), (a2, f2) = [(r["slip_angle"], r["F_y"]) for r in rows[:2]]
    stiffness = 2.0 * f1 / a1 - f2 / a2 if abs(a2 - 2.0 * a1) < 1e-12 else f1 / a1
    F_z = rows[0]["F_z"]
    theta = stiffness / (3.0 * kappa * F_z)
    for r in rows:
        x = min(1.0, theta * math.tan(r["slip_angle"]))
        r["fiala_F_y"] = kappa * F_z * (1.0 - (1.0 - x) ** 3)
    return dict(cornering_stiffness=stiffness, theta=theta, trail=rows[0]["trail"],
                brush_trail=rows[0]["half_length"] / 3.0)


def write_outputs(out, rows, fit) -> None:
    lines = [f"C_alpha = {fit['cornering_stiffness']:.5g} N/rad, theta = C_alpha/(3 kappa F_z) "
             f"= {fit['theta']:.4g}; trail at the smallest angle {1e3 * fit['trail']:.2f} mm "
             f"against the brush's a/3 = {1e3 * fit['brush_trail']:.2f} mm", "",
             "| alpha (deg) | F_y (N) | Fiala F_y (N) | M_z (N m) | M_x (N m) | F_x (N) | "
             "abs(F_h)/F_z | stick |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['slip_angle_deg']:.3g} | {r['F_y']:.2f} | {r['fiala_F_y']:.2f} | "
                     f"{r['M_z']:+.4f} | {r['M_x']:+.4f} | {r['F_x']:.2f} | "
                     f"{r['horizontal_friction_ratio']:.4f} | {r['stick_fraction']:.2f} |")
    (out / "cornering.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    plt = study.pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    deg = [r["slip_angle_deg"] for r in rows]
    ax1.plot(deg, [r["F_y"] for r in rows], "o-", label="fenics_rolling, steady 3D")
    ax1.plot(deg, [r["fiala_F_y"] for r in rows], "--", label="brush (Fiala), same C_alpha")
    ax1.set_xlabel("slip angle (deg)")
    ax1.set_ylabel("F_y (N)")
    ax1.legend()
    ax2.plot(deg, [r["M_z"] for r in rows], "o-")
    ax2.set_xlabel("slip angle (deg)")
    ax2.set_ylabel("M_z (N m)")
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "cornering.png", dpi=120)


def main(argv=None) -> int:
    parser = study.serial_arguments(PROG, __doc__.splitlines()[0], out="results/cornering_3d",
                                    quick="a 3 cm tread, six angles (about 2 minutes)")
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    try:
        load_scene(None, [*TYRE, *plan["mesh"], *args.overrides])
    except SceneError as err:
        study.fail(PROG, f"scene error: {err}")
    out = study.prepare_out(PROG, args.out, args.force)
    scene, rows = curve([*plan["mesh"], *args.overrides], plan["angles"])
    if len(rows) < 2:
        study.fail(PROG, "fewer than two angles converged: no curve")
    fit = fits(scene, rows)
    write_csv(out / "cornering.csv", rows, COLUMNS)
    write_outputs(out, rows, fit)
    print(f"{PROG}: results in {out}/")
    print(study.FINISHED)
    return 0


if __name__ == "__main__":
    sys.exit(main())
