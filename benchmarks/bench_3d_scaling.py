"""Benchmark: the 3D wheel's cost per step with each solver, on 1 and 2 MPI ranks.

For two 3D meshes of the default wheel as a 0.2 m tyre (about 32k and 106k P2 dofs by
default) and each solver choice,

- ``condensed``: the nonlinear default, the stored corotational tangent factorised by MUMPS
  once per step size plus the exact contact block (``solvers.condensed.CondensedNewton``);
- ``newton-lu``: PETSc Newton (``newtonls``, the line search), the Jacobian refactorised by
  MUMPS every iteration (``solver.linear_solver = "lu"``);
- ``newton-gamg``: the same Newton with GMRES + GAMG and the rigid-body near-nullspace
  (``solver.linear_solver = "gamg"``);

it runs the wheel dropping onto the bedding with its load ramped in over two steps (the contact
patch forms and changes every step: the hard part of a run) for ``--steps`` steps after two
warm-up steps, in its own process under ``mpirun -n 1`` and ``-n 2``, and records the wall time
per step (the solver, the residuals and the rigid-body integrals; no output), the iterations,
the set-up (mesh, JIT, first factorisation) and the largest rank's peak memory. From the two
sizes it fits t ~ N^p per solver and projects a 1M-dof wheel's time per step and memory.

Writes ``benchmarks/output/scaling_3d.json``, ``scaling_3d.md`` (docs/3d.md's table) and
``scaling_3d.png`` (other ``--meshes``: ``scaling_3d_<meshes>.*``). Usage::

    .venv/bin/python benchmarks/bench_3d_scaling.py [--steps 6] [--quick] [--meshes coarse 32k]

``--quick`` runs the small mesh only (a few minutes); the default takes about half an hour on
2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
sys.path.insert(0, str(HERE.parent))

from fenics_rolling import study  # noqa: E402

#: solver name -> scene overrides
SOLVERS = {
    "condensed": ["solver.snes_type=condensed"],
    "newton-lu": ["solver.snes_type=newtonls", "solver.linear_solver=lu"],
    "newton-gamg": ["solver.snes_type=newtonls", "solver.linear_solver=gamg"],
}
#: mesh name -> (size, tread_size) of a 0.2 m tyre
MESHES = {"coarse": (0.06, 0.03), "32k": (0.04, 0.02), "106k": (0.025, 0.0125)}
#: the meshes of the default run (``--meshes`` picks others; ``coarse`` is the tests' size)
DEFAULT_MESHES = ("32k", "106k")
WIDTH = 0.2


def scene_overrides(size: float, tread: float, steps: int) -> list[str]:
    dt = 2e-3
    return ["mesh.dim=3", f"wheel.width={WIDTH}", f"mesh.size={size}",
            f"mesh.tread_size={tread}",   # the default's loads, per metre of width
            f"time.dt={dt}", f"loads.ramp_time={2 * dt}",
            f"time.settle_time={(steps + 4) * dt}", "output.fields=false", "output.probes=[]"]


def worker(args) -> None:
    """In-process under mpirun: build the scene, time ``steps`` steps after 2 warm-up steps."""
    import resource

    from mpi4py import MPI

    from fenics_rolling.scene import load_scene
    from fenics_rolling.simulation import Simulation

    comm = MPI.COMM_WORLD
    scene = load_scene(None, scene_overrides(args.size, args.tread, args.steps)
                       + SOLVERS[args.solver])
    start = time.perf_counter()
    sim = Simulation.from_scene(scene, comm)
    setup = time.perf_counter() - start
    dt = scene.time.dt
    sim.problem.integrator.settle_damping.value = sim.damping.value
    sim._record(0.0, 0, 0)
    sim._advance(2 * dt)                          # warm-up: first factorisations
    warm = time.perf_counter()
    iterations0 = sim.stats["newton_iterations"]
    comm.Barrier()
    clock = time.perf_counter()
    sim._advance((2 + args.steps) * dt)
    comm.Barrier()
    elapsed = time.perf_counter() - clock
    steps = sim.stats["steps"] - 2
    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                         op=MPI.MAX)
    result = {
        "solver": args.solver, "ranks": comm.size, "dofs": sim.problem.num_dofs,
        "steps": steps, "seconds_per_step": elapsed / steps,
        "iterations_per_step": (sim.stats["newton_iterations"] - iterations0) / steps,
        "setup_seconds": setup, "warmup_seconds": warm - start - setup,
        "max_rss_mb_per_rank": rss,
        "linear_iterations": getattr(getattr(sim.solver, "backup", sim.solver),
                                     "linear_iterations", None),
        "newton_fallbacks": getattr(sim.solver, "fallbacks", None),
        "normal_force_over_weight": sim.rows[-1]["normal_force"] / sim.weight,
    }
    if comm.rank == 0:
        pathlib.Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


def run_one(solver: str, mesh: str, ranks: int, steps: int, folder: pathlib.Path) -> dict:
    size, tread = MESHES[mesh]
    target = folder / f"{solver}_{mesh}_{ranks}.json"
    cmd = ["mpirun", "--oversubscribe", "-n", str(ranks), sys.executable, __file__, "--worker", "--solver", solver,
           "--size", str(size), "--tread", str(tread), "--steps", str(steps),
           "--json", str(target)]
    proc = subprocess.run(cmd, env=dict(study.ENV, PYTHONPATH=str(HERE.parent)),
                          capture_output=True, text=True)
    if proc.returncode != 0 or not target.exists():
        return {"solver": solver, "mesh": mesh, "ranks": ranks, "status": "failed",
                "stderr": proc.stderr[-2000:]}
    result = json.loads(target.read_text())
    result.update(mesh=mesh, status="completed")
    return result


def project(results: list[dict], dofs: float = 1e6) -> dict:
    """Per solver and ranks: the exponent p of t ~ N^p and memory ~ N^q between the two
    meshes, and the time per step and memory per rank at ``dofs``."""
    out = {}
    for solver in SOLVERS:
        for ranks in (1, 2):
            pts = sorted((r["dofs"], r["seconds_per_step"], r["max_rss_mb_per_rank"])
                         for r in results if r.get("status") == "completed"
                         and r["solver"] == solver and r["ranks"] == ranks)
            if len(pts) < 2:
                continue
            (n0, t0, m0), (n1, t1, m1) = pts[-2], pts[-1]      # the two largest meshes
            p = math.log(t1 / t0) / math.log(n1 / n0)
            q = math.log(m1 / m0) / math.log(n1 / n0)
            out[f"{solver}/{ranks}"] = {"time_exponent": p, "memory_exponent": q,
                                        "seconds_per_step": t1 * (dofs / n1) ** p,
                                        "max_rss_mb_per_rank": m1 * (dofs / n1) ** q}
    return out


def write_report(results: list[dict], projection: dict, stem: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in results if r.get("status") == "completed"]
    lines = ["| mesh | dofs | solver | ranks | s/step | it/step | speed-up 1->2 | "
             "set-up s | memory/rank MB |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(ok, key=lambda r: (r["dofs"], r["solver"], r["ranks"])):
        serial = [s for s in ok if s["solver"] == r["solver"] and s["mesh"] == r["mesh"]
                  and s["ranks"] == 1]
        speedup = (serial[0]["seconds_per_step"] / r["seconds_per_step"]
                   if serial and r["ranks"] == 2 else float("nan"))
        lines.append(f"| {r['mesh']} | {r['dofs']} | {r['solver']} | {r['ranks']} | "
                     f"{r['seconds_per_step']:.3f} | {r['iterations_per_step']:.2f} | "
                     f"{'' if math.isnan(speedup) else f'{speedup:.2f}x'} | "
                     f"{r['setup_seconds'] + r['warmup_seconds']:.1f} | "
                     f"{r['max_rss_mb_per_rank']:.0f} |")
    for r in results:
        if r.get("status") != "completed":
            lines.append(f"| {r['mesh']} | | {r['solver']} | {r['ranks']} | failed | | | | |")
    lines += ["", "Projection to 1M dofs (t ~ N^p, memory ~ N^q between the two meshes):", "",
              "| solver / ranks | p | s/step at 1M | q | memory/rank at 1M (GB) |",
              "|---|---|---|---|---|"]
    for key, v in projection.items():
        lines.append(f"| {key} | {v['time_exponent']:.2f} | {v['seconds_per_step']:.1f} | "
                     f"{v['memory_exponent']:.2f} | {v['max_rss_mb_per_rank'] / 1024:.1f} |")
    (OUT / f"{stem}.md").write_text("\n".join(lines) + "\n")

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for solver, marker in zip(SOLVERS, "osd"):
        for ranks, style in ((1, "-"), (2, "--")):
            pts = sorted((r["dofs"], r["seconds_per_step"]) for r in ok
                         if r["solver"] == solver and r["ranks"] == ranks)
            if pts:
                ax.loglog(*zip(*pts), style, marker=marker, label=f"{solver}, {ranks} rank(s)")
    ax.set_xlabel("dofs")
    ax.set_ylabel("wall time per step (s)")
    ax.set_title("3D wheel: cost per step (drop onto the bedding)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(OUT / f"{stem}.png", dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--quick", action="store_true", help="the 32k mesh only")
    parser.add_argument("--meshes", nargs="*", default=list(DEFAULT_MESHES), choices=MESHES)
    parser.add_argument("--solvers", nargs="*", default=list(SOLVERS))
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--solver", help=argparse.SUPPRESS)
    parser.add_argument("--size", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--tread", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--json", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return
    OUT.mkdir(exist_ok=True)
    folder = OUT / "scaling_3d"
    stem = "scaling_3d" if args.meshes == list(DEFAULT_MESHES) and not args.quick else \
        "scaling_3d_" + "_".join(["32k"] if args.quick else args.meshes)
    folder.mkdir(exist_ok=True)
    meshes = ["32k"] if args.quick else args.meshes
    results = []
    for mesh in meshes:
        for solver in args.solvers:
            for ranks in (1, 2):
                result = run_one(solver, mesh, ranks, args.steps, folder)
                results.append(result)
                print(json.dumps({k: v for k, v in result.items() if k != "stderr"}),
                      flush=True)
                if result.get("status") != "completed":
                    print(result.get("stderr", ""), file=sys.stderr)
    projection = project(results)
    (OUT / f"{stem}.json").write_text(json.dumps({"results": results,
                                                  "projection_1M": projection},
                                                 indent=2) + "\n")
    write_report(results, projection, stem)
    print((OUT / f"{stem}.md").read_text())


if __name__ == "__main__":
    main()
