"""Does the steady state converge in h to a limit that the tread's upwinding does not set?

The steady solver (``fenics_rolling.steady``) upwinds the friction's transport along the tread
with tau = UPWIND h_t / (2 |Omega| R) (``steady.forms``). This study solves the default wheel's
steady state at the speed v and the angular velocity Omega of each point, on tread meshes h_t,
with UPWIND = 0 (Galerkin), 0.5, 1 and 2, in the solver's formulation (the friction's test
function shifted alone) and in the consistent one (the tread's boundary equation P N = t
upwinded as a whole, ``consistent=True``), and records F_T, the stick fraction, the upwinding's own power against
the friction's, and (``--modes``) the bounce and pitch eigenvalues of ``stability.spectrum``.

The measure of each mesh is the spread of F_T over UPWIND 0.5 ... 2, against kappa F_N: it
shrinks like h^p with the order p printed; a limit that does not depend on UPWIND has p > 0 and
the same F_T at every UPWIND on the finest mesh.

Outputs in ``--out`` (default results/upwind_convergence): upwind_convergence.csv (a row per
case), upwind_convergence.md (the spread per mesh and formulation).

    PYTHONPATH=. .venv/bin/python studies/upwind_convergence.py [--quick] [--out DIR] [--force]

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
from fenics_rolling.steady import stability
from fenics_rolling.steady.solver import SteadyDiverged, SteadySolver

PROG = "upwind_convergence"
UPWINDS = (1.0, 0.5, 2.0, 0.0)
#: (v m/s, Omega rad/s): partial slip at 0.4 % overspin and nearly full sliding at 1.5 %
POINTS = ((1.0, 3.46), (1.0, 3.50))
FULL = dict(tread_sizes=(0.01, 0.005, 0.0025), points=POINTS)
QUICK = dict(tread_sizes=(0.01, 0.005), points=POINTS[:1])
COLUMNS = ("formulation", "tread_size", "mesh_size", "speed", "angular_velocity", "upwind",
           "status", "tangential_force", "normal_force", "friction_ratio", "stick_fraction",
           "upwind_power", "friction_power", "newton_iterations", "bounce_real", "bounce_imag",
           "pitch_real", "pitch_imag", "seconds", "message")


def modes_of(solver, modes: int) -> dict:
    """The bounce and the pitch: the two slowest oscillating elastic modes."""
    if modes == 0:
        return {}
    modal, shares, _ = stability.spectrum(solver, modes)
    swinging = sorted((e for e, s in zip(modal, shares)
                       if s < stability.NEUTRAL_SHARE and e.value.imag > 1.0),
                      key=lambda e: e.value.imag)
    out = {}
    for name, pick in (("bounce", swinging[:1]), ("pitch", swinging[1:2])):
        out[f"{name}_real"] = pick[0].value.real if pick else math.nan
        out[f"{name}_imag"] = pick[0].value.imag if pick else math.nan
    return out


def cases(overrides, tread_size, point, consistent, modes):
    """The rows of one mesh, point and formulation: the state at UPWIND 1 by continuation from
    the static one, the other UPWIND values by Newton from it."""
    v, omega = point
    scene = load_scene(None, [*overrides, f"mesh.size={max(0.02, 2.0 * tread_size)}",
                              f"mesh.tread_size={tread_size}", "output.probes=[]",
                              f"steady.speed={v}", f"steady.angular_velocity={omega}"])
    base = dict(formulation="consistent" if consistent else "friction-only",
                tread_size=tread_size, mesh_size=scene.mesh.size, speed=v,
                angular_velocity=omega)
    start = time.perf_counter()
    solver = SteadySolver(scene, MPI.COMM_WORLD, consistent=consistent)
    rows = []
    for upwind in UPWINDS:
        solver.forms.upwind.value = upwind
        row = dict(base, upwind=upwind)
        try:
            if upwind == UPWINDS[0]:
                solver.solve(scene.steady)
            else:
                solver.newton()
            m = solver.summary()
            row.update(status="ok", **{k: m[k] for k in (
                "tangential_force", "normal_force", "friction_ratio", "stick_fraction",
                "upwind_power", "friction_power", "newton_iterations")})
            row.update(modes_of(solver, modes))
        except SteadyDiverged as err:
            row.update(status="diverged", message=str(err))
        row["seconds"] = time.perf_counter() - start
        start = time.perf_counter()
        rows.append(row)
        print(f"  {row['formulation']:13s} h_t {tread_size:.4f} Omega {omega:.3f} UPWIND "
              f"{upwind:3.1f}: {row['status']}" + (
                  f", F_T {row['tangential_force']:8.2f} N/m, stick "
                  f"{row['stick_fraction']:.3f}, upwind power {row['upwind_power']:+.3g} W/m "
                  f"({row['seconds']:.0f} s)" if row["status"] == "ok" else ""), flush=True)
    return rows


def spreads(rows) -> list[dict]:
    """Per formulation, point and mesh: the spread of F_T over UPWIND > 0 against kappa F_N,
    Galerkin's distance from the UPWIND 1 state, and the order of the spread between meshes."""
    out = []
    groups = {}
    for r in rows:
        if r["status"] == "ok":
            groups.setdefault((r["formulation"], r["angular_velocity"]), {}).setdefault(
                r["tread_size"], []).append(r)
    for (formulation, omega), meshes in groups.items():
        previous = None
        for h in sorted(meshes, reverse=True):
            sel = meshes[h]
            upwinded = [r["tangential_force"] for r in sel if r["upwind"] > 0.0]
            scale = max(r["normal_force"] for r in sel)    # kappa F_N with kappa = 1 (default)
            spread = (max(upwinded) - min(upwinded)) / scale if len(upwinded) > 1 else math.nan
            order = (math.log(previous[1] / spread) / math.log(previous[0] / h)
                     if previous and spread > 0 else math.nan)
            out.append(dict(formulation=formulation, angular_velocity=omega, tread_size=h,
                            spread=spread, order=order,
                            F_T=[(r["upwind"], r["tangential_force"]) for r in sel]))
            previous = (h, spread)
    return out


def write_table(out, table) -> None:
    lines = ["| formulation | Omega (rad/s) | h_t (m) | F_T at UPWIND 0 / 0.5 / 1 / 2 (N/m) | "
             "spread / F_N | order |", "|---|---|---|---|---|---|"]
    for t in table:
        forces = dict(t["F_T"])
        values = " / ".join(f"{forces[u]:.1f}" if u in forces else "-" for u in (0, 0.5, 1, 2))
        lines.append(f"| {t['formulation']} | {t['angular_velocity']:g} | {t['tread_size']:g} "
                     f"| {values} | {100 * t['spread']:.2f} % | {study.fmt(t['order'], '.2f')} |")
    (out / "upwind_convergence.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> int:
    parser = study.serial_arguments(PROG, __doc__.splitlines()[0],
                                    out="results/upwind_convergence",
                                    quick="two meshes, the partial-slip point (about 3 minutes)")
    parser.add_argument("--modes", type=int, default=0,
                        help="modes per spectrum for the bounce and pitch (default 0: none)")
    args = parser.parse_args(argv)
    if args.modes < 0 or 0 < args.modes < 4:
        parser.error(f"--modes {args.modes}: must be 0 or >= 4")
    try:
        load_scene(None, args.overrides)
    except SceneError as err:
        study.fail(PROG, f"scene error: {err}")
    plan = QUICK if args.quick else FULL
    out = study.prepare_out(PROG, args.out, args.force)
    rows = []
    for point in plan["points"]:
        for consistent in (False, True):
            for h in plan["tread_sizes"]:
                rows += cases(args.overrides, h, point, consistent, args.modes)
    write_csv(out / "upwind_convergence.csv", rows, COLUMNS)
    write_table(out, spreads(rows))
    print(f"{PROG}: results in {out}/")
    print(study.FINISHED)
    return 0


if __name__ == "__main__":
    sys.exit(main())
