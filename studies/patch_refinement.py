"""Refine where the patch is: Carter's creep curve on a mesh fine at the patch alone, against
uniformly fine treads, and what each costs.

In the axle frame the contact patch stays at the bottom of the mesh (``fenics_rolling.steady``),
so ``mesh.patch_size`` refines there alone (``geometry.Patch``: the fine zone reaches
``mesh.patch_distance`` from the lowest tread point, 3 a by default, and the size grows at 0.3
beyond it and with depth). This study solves Carter's test (``steady.carter``: an elastic
cylinder, R 0.5 m, E 2 MPa, nu 0.49, 2000 N/m on a stiff bedding; free rolling and
xi / xi_s = 0.25, 0.5, 0.75) on uniform treads h_t and on patch-refined meshes h_p with a
coarser rest of the tread, and records per mesh: the unknowns, the wall time of the whole curve,
F_T/(kappa F_N) and c/a at each point, their differences to Carter's and to the finest uniform
mesh (the reference: the discretisation's own limit is what a refinement has to reach).

Outputs in ``--out`` (default results/patch_refinement): patch_refinement.csv (a row per mesh
and point), patch_refinement.md (the table, with each mesh's cost against the finest uniform).

    PYTHONPATH=. .venv/bin/python studies/patch_refinement.py [--quick] [--out DIR] [--force]

Serial (one process). Exit 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import sys

from mpi4py import MPI

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.scene import SceneError, load_scene
from fenics_rolling.steady.carter import curve

PROG = "patch_refinement"
CARTER = ["wheel.outer_radius=0.5", "wheel.hub_radius=0.25", "mesh.size=0.08",
          "material.young_modulus=2e6", "material.poisson_ratio=0.49",
          "material.retardation_time=0", "bedding.modulus=1e10", "loads.axle_load=2000",
          "loads.gravity=0", "loads.axle_force=0", "friction.coefficient=1", "steady.speed=1",
          "output.probes=[]", "output.fields=false"]
POINTS = (0.25, 0.5, 0.75)
#: (label, tread_size, patch_size or None); the first is the reference
FULL = (("uniform", 0.00125, None), ("uniform", 0.0025, None), ("uniform", 0.005, None),
        ("patch", 0.01, 0.00125), ("patch", 0.01, 0.0025), ("patch", 0.02, 0.0025),
        ("patch", 0.01, 0.005))
QUICK = (("uniform", 0.0025, None), ("uniform", 0.005, None), ("patch", 0.01, 0.0025),
         ("patch", 0.01, 0.005))
COLUMNS = ("mesh", "tread_size", "patch_size", "patch_distance", "dofs", "seconds", "r",
           "friction_ratio", "carter_ratio", "c_over_a", "carter_c_over_a", "ratio_error",
           "ratio_to_reference", "c_to_reference")


def solve(overrides, label, tread, patch) -> list[dict]:
    """The rows of one mesh (a row per point)."""
    keys = [*CARTER, *overrides, f"mesh.tread_size={tread}"]
    if patch is not None:
        keys.append(f"mesh.patch_size={patch}")
    scene = load_scene(None, keys)
    c = curve(scene, POINTS, MPI.COMM_WORLD)
    base = dict(mesh=label, tread_size=tread, patch_size=patch or "",
                patch_distance=scene.mesh.patch_distance if patch else "", dofs=c.dofs,
                seconds=c.seconds)
    rows = [dict(base, **t, ratio_error=t["friction_ratio"] - t["carter_ratio"])
            for t in c.table()]
    print(f"  {label:7s} h_t {tread:.5f} h_p {patch or '-'}: {c.dofs} unknowns, "
          f"{c.seconds:.1f} s; F_T/(kappa F_N) "
          + ", ".join(f"{r['friction_ratio']:.4f}" for r in rows) + "; c/a "
          + ", ".join(f"{r['c_over_a']:.3f}" for r in rows), flush=True)
    return rows


def write_table(out, rows) -> None:
    reference = {r["r"]: r for r in rows if r is rows[0] or (
        r["mesh"] == rows[0]["mesh"] and r["tread_size"] == rows[0]["tread_size"]
        and r["patch_size"] == rows[0]["patch_size"])}
    ref_seconds = rows[0]["seconds"]
    for r in rows:
        ref = reference[r["r"]]
        r["ratio_to_reference"] = r["friction_ratio"] - ref["friction_ratio"]
        r["c_to_reference"] = r["c_over_a"] - ref["c_over_a"]
    lines = ["| mesh | h_t (mm) | h_p (mm) | unknowns | time (s) | cost / reference | "
             "F_T/(kappa F_N) at xi/xi_s = " + ", ".join(map(str, POINTS)) + " | "
             "- reference (max) | - Carter (max) | c/a | c/a - reference (max) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    meshes = {}
    for r in rows:
        meshes.setdefault((r["mesh"], r["tread_size"], r["patch_size"]), []).append(r)
    for (label, tread, patch), sel in meshes.items():
        head = sel[0]
        lines.append(
            f"| {label} | {1e3 * tread:g} | {1e3 * patch if patch else '-'} | {head['dofs']} | "
            f"{head['seconds']:.1f} | {head['seconds'] / ref_seconds:.3f} | "
            + ", ".join(f"{r['friction_ratio']:.4f}" for r in sel)
            + f" | {max(abs(r['ratio_to_reference']) for r in sel):.4f} | "
            f"{max(abs(r['ratio_error']) for r in sel):.4f} | "
            + ", ".join(f"{r['c_over_a']:.3f}" for r in sel)
            + f" | {max(abs(r['c_to_reference']) for r in sel):.3f} |")
    (out / "patch_refinement.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> int:
    parser = study.serial_arguments(PROG, __doc__.splitlines()[0],
                                    out="results/patch_refinement",
                                    quick="four meshes, the reference 2.5 mm (about 3 minutes)")
    args = parser.parse_args(argv)
    try:
        load_scene(None, [*CARTER, *args.overrides])
    except SceneError as err:
        study.fail(PROG, f"scene error: {err}")
    out = study.prepare_out(PROG, args.out, args.force)
    rows = []
    for label, tread, patch in (QUICK if args.quick else FULL):
        rows += solve(args.overrides, label, tread, patch)
    write_table(out, rows)
    write_csv(out / "patch_refinement.csv", rows, COLUMNS)
    print(f"{PROG}: results in {out}/")
    print(study.FINISHED)
    return 0


if __name__ == "__main__":
    sys.exit(main())
