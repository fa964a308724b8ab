"""Benchmark: the three model kinds on the default scene, cost and convergence.

1. Runs the default scene with ``model.kind`` = nonlinear, linear-corotational and linear (same
   mesh, same dt) under ``mpirun -n RANKS`` and compares them (``fenics-rolling compare``).
2. Reruns a short drive of each kind with the residual monitor on and records every Newton
   (nonlinear: PETSc SNES; linear kinds: the condensed Newton) residual history, to show the
   convergence of the methods.

Writes ``benchmarks/output/linear_vs_nonlinear/`` (the runs and ``comparison/``),
``benchmarks/output/linear_vs_nonlinear.json`` (per kind: time per step, iterations, the
nonlinear/kind time ratio, factorisations, contraction factors of the iterations) and
``benchmarks/output/linear_vs_nonlinear.png`` (residual histories and iteration histograms).
Usage::

    .venv/bin/python benchmarks/bench_linear_vs_nonlinear.py [--ranks 2] [--set key=value ...]
"""

import argparse
import csv
import json
import pathlib
import re
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fenics_rolling import study  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
KINDS = ("nonlinear", "linear-corotational", "linear")
ENV = study.ENV
MONITOR = re.compile(r"^\s*(\d+) (?:SNES Function|condensed Newton residual) norm (\S+)")


def command(ranks: int, folder: pathlib.Path, overrides: list[str], extra=()) -> list[str]:
    cmd = [sys.executable, "-m", "fenics_rolling", "run", "--out", str(folder), "--force",
           "--quiet"] + [a for o in overrides for a in ("--set", o)] + list(extra)
    return (["mpirun", "--oversubscribe", "-n", str(ranks)] if ranks > 1 else []) + cmd


def histories(text: str) -> list[list[float]]:
    """Residual norms of every solve, from the monitor lines (a solve starts at iteration 0)."""
    solves = []
    for line in text.splitlines():
        match = MONITOR.match(line)
        if match:
            if int(match.group(1)) == 0:
                solves.append([])
            solves[-1].append(float(match.group(2)))
    return solves


def contraction(solves: list[list[float]]) -> dict:
    """Median ratio r_{k+1}/r_k at the first, second and third iteration of the solves (the
    settle phase leaves the settle damping out of the linear kinds' tangent, see docs/performance.md)."""
    out = {}
    for k in range(3):
        ratios = [s[k + 1] / s[k] for s in solves if len(s) > k + 1 and s[k] > 0]
        out[f"r{k + 1}/r{k}"] = float(np.median(ratios)) if ratios else None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    args = parser.parse_args()
    root = OUT / "linear_vs_nonlinear"
    root.mkdir(parents=True, exist_ok=True)
    records = {}
    for kind in KINDS:
        folder = root / kind
        subprocess.run(command(args.ranks, folder, args.overrides + [f"model.kind={kind}"]),
                       check=True, env=ENV)
        meta = json.loads((folder / "run.json").read_text())
        records[kind] = {"dofs": meta["dofs"], "processes": meta["processes"],
                         "newton": meta["newton"], "timings": meta["timings"],
                         "factorisations": meta["factorisations"],
                         "matrix_assemblies": meta["matrix_assemblies"],
                         "warnings": meta["warnings"], "final": meta["final"]}
    reference = records["nonlinear"]["timings"]
    for record in records.values():
        record["ratio_per_step"] = reference["per_step"] / record["timings"]["per_step"]
        record["ratio_wall"] = reference["wall_per_step"] / record["timings"]["wall_per_step"]
    subprocess.run([sys.executable, "-m", "fenics_rolling", "compare"]
                   + [str(root / k) for k in KINDS]
                   + ["--out", str(root / "comparison"), "--force"], check=True, env=ENV)

    # convergence: a short drive with the monitor on (its printing is not timed)
    short = args.overrides + ["time.drive_time=0.3", "output.fields=false"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind, colour in zip(KINDS, ("k", "tab:blue", "tab:orange")):
        folder = root / f"monitor_{kind}"
        result = subprocess.run(command(args.ranks, folder, short + [f"model.kind={kind}"],
                                        ["-rolling_snes_monitor"]),
                                check=True, env=ENV, capture_output=True, text=True)
        solves = histories(result.stdout)
        with open(folder / "timeseries.csv") as f:
            phases = [r["phase"] for r in csv.DictReader(f) if float(r["dt"]) > 0]
        settle = phases.count("settle")
        # one solve per step when no step was retried (then the phases split the solves)
        split = len(solves) == len(phases)
        records[kind]["contraction_median"] = {
            "settle": contraction(solves[:settle]) if split else None,
            "drive": contraction(solves[settle:]) if split else contraction(solves)}
        records[kind]["monitored_solves"] = len(solves)
        for i, s in enumerate(solves[-200:]):   # the drive
            axes[0].semilogy(range(len(s)), s, color=colour, alpha=0.15, lw=0.8,
                             label=kind if i == 0 else None)
        axes[1].hist([len(s) - 1 for s in solves], bins=np.arange(0, 16) - 0.5, alpha=0.5,
                     color=colour, label=kind)
    axes[0].set_xlabel("iteration")
    axes[0].set_ylabel("residual norm (N/m)")
    axes[0].set_title("residual histories, last 200 steps of a 0.3 s drive")
    axes[0].legend()
    axes[1].set_xlabel("iterations per step")
    axes[1].set_ylabel("steps")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(OUT / "linear_vs_nonlinear.png", dpi=120)
    (OUT / "linear_vs_nonlinear.json").write_text(json.dumps(records, indent=2))
    for kind, r in records.items():
        print(f"{kind:>20s}: {1e3 * r['timings']['per_step']:6.1f} ms/step solve, "
              f"{1e3 * r['timings']['wall_per_step']:6.1f} ms/step wall, "
              f"x{r['ratio_per_step']:.1f} (wall x{r['ratio_wall']:.1f}), "
              f"{r['newton']['mean_iterations_per_step']:.2f} it/step, contraction "
              f"{r['contraction_median']}")


if __name__ == "__main__":
    main()
