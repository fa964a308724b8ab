"""Benchmark: the speed targets, each against the floor of one residual and one stored solve.

Measures, on 2 MPI ranks (``--ranks``):

1. the floor of a step, per model kind: the time of one residual assembly plus one solve with a
   stored factorisation (PETSc LU on each rank's copy, the condensed solver's default; MUMPS is
   reported beside it), measured in-process on the settled default wheel, averaged over
   ``--repeat`` calls;
2. the default scene (settle + 1 s drive, fields written as ``make demo`` does) with each kind,
   and the nonlinear kind with PETSc's exact Newton (``solver.snes_type=newtontr``) as well:
   total time, solver time per step, iterations per step, the profile of run.json;
3. the targets of the speed-accuracy issue: the default scene in 60 s or less; at most 3
   iterations per step (nonlinear, nu = 1e-4 m/s); linear-corotational at least 5x faster per
   step than nonlinear; a step within 10x (nonlinear) and 5x (linearised) of its floor.

Writes ``benchmarks/output/targets.json``, ``targets.md`` (the table of docs/performance.md's
"Performance and accuracy" section) and ``targets.png`` (per-step cost by profile section,
with the floor). Usage::

    .venv/bin/python benchmarks/bench_targets.py [--ranks 2] [--drive-time 1.0]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
sys.path.insert(0, str(HERE.parent))

from fenics_rolling import study  # noqa: E402

KINDS = ("nonlinear", "linear-corotational", "linear")
SECTIONS = ("residual assembly", "jacobian assembly", "factorisation", "solve",
            "rigid-body integrals", "output", "python")


# -- the floor, in-process under mpirun -------------------------------------------------------
def measure_floor(kind: str, repeat: int) -> dict:
    """ms of one residual assembly and one stored solve (LU copy and MUMPS), on the settled
    default wheel of ``kind``; collective, the slowest rank's mean."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from fenics_rolling.scene import load_scene
    from fenics_rolling.simulation import Simulation
    from fenics_rolling.solvers.bulk_factor import BulkFactor

    comm = MPI.COMM_WORLD
    overrides = [f"model.kind={kind}", "time.drive_time=0.0", "output.fields=false"]
    if kind == "nonlinear":
        overrides.append("solver.snes_type=condensed")
    sim = Simulation.from_scene(load_scene(None, overrides), comm)
    sim.settle()
    p, solver = sim.problem, sim.solver
    condensed = getattr(solver, "primary", solver)
    b, tangent = condensed.b, condensed.tangent
    x = tangent.K.createVecLeft()

    def mean_ms(action) -> float:
        action()
        comm.Barrier()
        start = time.perf_counter()
        for _ in range(repeat):
            action()
        comm.Barrier()
        return comm.allreduce(1e3 * (time.perf_counter() - start) / repeat, op=MPI.MAX)

    residual = mean_ms(lambda: p.assemble_residual(b))
    factors = {}
    for backend in ("redundant", "mumps"):
        a_mass, a_stiff = tangent.coefficients()
        A = tangent.K.duplicate(copy=True)
        A.scale(a_stiff)
        A.axpy(a_mass, p.mass_matrix, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        factor = BulkFactor(A, comm, backend)
        factors[backend] = mean_ms(lambda: factor.solve(b, x))
        factor.destroy()
        A.destroy()
    return {"kind": kind, "dofs": p.num_dofs, "residual_ms": residual,
            "solve_lu_copy_ms": factors["redundant"], "solve_mumps_ms": factors["mumps"],
            "floor_ms": residual + factors["redundant"]}


def floor_main(repeat: int) -> None:
    from mpi4py import MPI

    records = [measure_floor(kind, repeat) for kind in KINDS]
    if MPI.COMM_WORLD.rank == 0:
        print("FLOOR " + json.dumps(records), flush=True)


# -- the runs -------------------------------------------------------------------------------
def run(name: str, overrides: list[str], ranks: int) -> dict:
    case = study.run_case(overrides + ["output.fields=true"], OUT / "targets" / name,
                          ranks=ranks)
    if not case.completed:
        raise SystemExit(f"bench_targets: {name} ended {case.status}: {case.stderr[-2000:]}")
    s = case.summary
    drive = case.series["phase"] == "drive"
    its = case.series["newton_iterations"]
    return {"name": name, "overrides": overrides, "dofs": s["dofs"],
            "steps": s["newton"]["steps"], "total_s": s["timings"]["total"],
            "process_s": case.wall_time, "solver_ms_per_step": 1e3 * s["timings"]["per_step"],
            "wall_ms_per_step": 1e3 * s["timings"]["wall_per_step"],
            "iterations_per_step": s["newton"]["mean_iterations_per_step"],
            "drive_iterations_per_step": float(its[drive].mean()),
            "settle_iterations_per_step": float(its[(~drive) & (case.series["dt"] > 0)].mean()),
            "retries": s["newton"]["retried_steps"], "fallbacks": s.get("newton_fallbacks"),
            "factorisations": s.get("factorisations"), "solver": s["snes_type"],
            "final_speed": s["final"]["speed"], "final_slip": s["final"]["slip_velocity"],
            "profile_ms_per_step": {k: v["ms_per_step"] for k, v in s["profile"].items()}}


def targets(runs: dict, floors: dict) -> list[dict]:
    nl, nl_newton, corot, lin = (runs[k] for k in ("nonlinear", "nonlinear-newtontr",
                                                    "linear-corotational", "linear"))
    rows = [
        ("default scene, settle + drive, 2 cores", "<= 60 s", nl["total_s"], "s",
         nl["total_s"] <= 60.0),
        ("nonlinear: iterations per step, nu = 1e-4 (condensed)", "<= 3",
         nl["iterations_per_step"], "", nl["iterations_per_step"] <= 3.0),
        ("nonlinear: iterations per step, nu = 1e-4 (exact Newton)", "<= 3",
         nl_newton["iterations_per_step"], "", nl_newton["iterations_per_step"] <= 3.0),
        ("corotational faster per step than nonlinear (exact Newton)", ">= 5x",
         nl_newton["solver_ms_per_step"] / corot["solver_ms_per_step"], "x",
         nl_newton["solver_ms_per_step"] >= 5.0 * corot["solver_ms_per_step"]),
        ("corotational faster per step than nonlinear (condensed)", ">= 5x",
         nl["solver_ms_per_step"] / corot["solver_ms_per_step"], "x",
         nl["solver_ms_per_step"] >= 5.0 * corot["solver_ms_per_step"]),
    ]
    for run_name, kind, limit in (("nonlinear", "nonlinear", 10.0),
                                  ("nonlinear-newtontr", "nonlinear", 10.0),
                                  ("linear-corotational", "linear-corotational", 5.0),
                                  ("linear", "linear", 5.0)):
        ratio = runs[run_name]["solver_ms_per_step"] / floors[kind]["floor_ms"]
        rows.append((f"{run_name}: step / floor", f"<= {limit:g}x", ratio, "x",
                     ratio <= limit))
    return [{"target": t, "goal": g, "measured": m, "unit": u, "reached": bool(r)}
            for t, g, m, u, r in rows]


def write_markdown(path: pathlib.Path, meta: dict, runs: dict, floors: dict,
                   rows: list[dict]) -> None:
    lines = [f"Measured {meta['date']} on {meta['machine']}, {meta['ranks']} MPI ranks, "
             f"command `{meta['command']}`.", "",
             "| target | goal | measured | reached |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['target']} | {r['goal']} | {r['measured']:.3g} {r['unit']} | "
                     f"{'yes' if r['reached'] else '**no**'} |")
    lines += ["", "| run | solver | total | solver per step | wall per step | it/step "
              "(settle / drive) | floor (residual + solve) |", "|---|---|---|---|---|---|---|"]
    for name, r in runs.items():
        kind = name.split("-newtontr")[0]
        f = floors[kind]
        lines.append(f"| {name} | {r['solver']} | {r['total_s']:.1f} s | "
                     f"{r['solver_ms_per_step']:.1f} ms | {r['wall_ms_per_step']:.1f} ms | "
                     f"{r['iterations_per_step']:.2f} ({r['settle_iterations_per_step']:.2f} / "
                     f"{r['drive_iterations_per_step']:.2f}) | {f['floor_ms']:.2f} ms "
                     f"({f['residual_ms']:.2f} + {f['solve_lu_copy_ms']:.2f}; MUMPS solve "
                     f"{f['solve_mumps_ms']:.2f}) |")
    path.write_text("\n".join(lines) + "\n")


def plot(path: pathlib.Path, runs: dict, floors: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(runs)
    fig, ax = plt.subplots(figsize=(9, 4.2))
    bottom = np.zeros(len(names))
    for section in SECTIONS:
        values = np.array([runs[n]["profile_ms_per_step"].get(section, 0.0) for n in names])
        ax.bar(names, values, bottom=bottom, label=section)
        bottom += values
    for i, n in enumerate(names):
        floor = floors[n.split("-newtontr")[0]]["floor_ms"]
        ax.plot([i - 0.4, i + 0.4], [floor, floor], "k-", lw=2)
        ax.text(i + 0.42, floor, "floor", va="center", fontsize=8)
    ax.set_ylabel("wall time per step (ms), largest rank")
    ax.set_title("default scene: where a step's time goes (2 ranks)")
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--drive-time", type=float, default=1.0)
    parser.add_argument("--floor-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor_only:
        floor_main(args.repeat)
        return
    OUT.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, __file__, "--floor-only", "--repeat", str(args.repeat)]
    if args.ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-n", str(args.ranks)] + cmd
    proc = subprocess.run(cmd, env=study.ENV, capture_output=True, text=True, check=True)
    line = next(x for x in proc.stdout.splitlines() if x.startswith("FLOOR "))
    floors = {r["kind"]: r for r in json.loads(line[6:])}
    drive = [f"time.drive_time={args.drive_time}"]
    runs = {kind: run(kind, drive + [f"model.kind={kind}"], args.ranks) for kind in KINDS}
    runs["nonlinear-newtontr"] = run("nonlinear-newtontr", drive + [
        "model.kind=nonlinear", "solver.snes_type=newtontr"], args.ranks)
    meta = {"date": time.strftime("%Y-%m-%d"), "ranks": args.ranks,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, "
                       f"{platform.freedesktop_os_release().get('PRETTY_NAME', platform.system())}",
            "command": "make benchmark (benchmarks/bench_targets.py)"}
    rows = targets(runs, floors)
    (OUT / "targets.json").write_text(json.dumps(
        {"meta": meta, "floors": floors, "runs": runs, "targets": rows}, indent=2) + "\n")
    write_markdown(OUT / "targets.md", meta, runs, floors, rows)
    plot(OUT / "targets.png", runs, floors)
    print((OUT / "targets.md").read_text())


if __name__ == "__main__":
    main()
