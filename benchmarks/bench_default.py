"""Benchmark: the default scene on 1 and 2 MPI ranks.

Writes ``benchmarks/output/default_scene.json`` (one record per rank count: dofs, steps, wall
time, time per step, Newton iterations mean/max, retries, final speed and slip, energy
residual) and ``benchmarks/output/default_scene.png`` (time per step and the Newton iteration
histogram). Usage::

    .venv/bin/python benchmarks/bench_default.py [--ranks 1 2] [--set section.key=value ...]
"""

import argparse
import csv
import json
import pathlib
import subprocess
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fenics_rolling import study  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
ENV = study.ENV


def run(ranks: int, overrides: list[str]) -> dict:
    folder = OUT / f"run_np{ranks}"
    cmd = [sys.executable, "-m", "fenics_rolling", "run", "--out", str(folder), "--force",
           "--quiet"] + [a for o in overrides for a in ("--set", o)]
    if ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks)] + cmd
    start = time.perf_counter()
    subprocess.run(cmd, check=True, env=ENV)
    wall = time.perf_counter() - start
    meta = json.loads((folder / "run.json").read_text())
    with open(folder / "timeseries.csv") as f:
        its = [int(r["newton_iterations"]) for r in csv.DictReader(f) if float(r["dt"]) > 0]
    return {"ranks": ranks, "wall_time_process": wall, "dofs": meta["dofs"],
            "steps": meta["newton"]["steps"], "timings": meta["timings"],
            "newton": meta["newton"], "final": meta["final"],
            "iterations_histogram": np.bincount(its).tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    records = [run(n, args.set) for n in args.ranks]
    (OUT / "default_scene.json").write_text(json.dumps(records, indent=2) + "\n")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.bar([str(r["ranks"]) for r in records],
            [1e3 * r["timings"]["per_step"] for r in records])
    ax1.set_xlabel("MPI ranks")
    ax1.set_ylabel("assembly + solve per step (ms)")
    ax1.set_title(f"default scene, {records[0]['dofs']} dofs")
    for r in records:
        hist = r["iterations_histogram"]
        ax2.plot(range(len(hist)), hist, "o-", label=f"{r['ranks']} rank(s), mean "
                 f"{r['newton']['mean_iterations_per_step']:.2f}")
    ax2.set_xlabel("Newton iterations in a step")
    ax2.set_ylabel("steps")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(OUT / "default_scene.png", dpi=120)
    for r in records:
        print(f"{r['ranks']} rank(s): {r['dofs']} dofs, {r['steps']} steps, total "
              f"{r['timings']['total']:.1f} s ({r['wall_time_process']:.1f} s with start-up), "
              f"{1e3 * r['timings']['per_step']:.1f} ms/step, Newton mean "
              f"{r['newton']['mean_iterations_per_step']:.2f} max "
              f"{r['newton']['max_iterations']}, retried {r['newton']['retried_steps']}, "
              f"final speed {r['final']['speed']:.4f} m/s, slip "
              f"{r['final']['slip_velocity']:.3e} m/s")


if __name__ == "__main__":
    main()
