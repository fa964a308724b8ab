"""Benchmark: a steady rolling state against running the transient model to it.

1. The steady state (``fenics_rolling.steady``) of the scene at the axle speed ``--speed`` and
   Omega = -v/h0 (1 + ``--overspin``), h0 the static centre height, serially in this process:
   build, static solve, continuation; Newton iterations, factorisations and chord steps (the
   factor reused, ``REUSE_CONTRACTION``). Then once more with a fresh Jacobian at every
   iteration and the static load in ``LOAD_STEPS`` (the solver before the reuse), for the
   ratio measured in the same run.
2. The transient model (``fenics-rolling run``, serially) driven by the state's balanced loads
   (loads.moment = M, loads.axle_force = F_Z = -F_T) and pushed to v, for ``--drive-time``.
   It reaches the state at a tolerance when F_T and F_N stay within it times F_N, omega within
   it times the steady omega and the slip within it times v, from then on. Its cost to get
   there is the run's wall time up to that step: set-up, settle and the drive's steps, each at
   the run's mean time per step.

Writes ``benchmarks/output/steady_vs_transient.json`` (timings, reach times, cost ratios) and
``steady_vs_transient.png`` (F_T, F_N, omega against t with the tolerance bands). Usage::

    .venv/bin/python benchmarks/bench_steady_vs_transient.py [--speed 1] [--overspin 0.005]
        [--drive-time 2] [--set key=value ...]
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

from fenics_rolling import run_folder, study

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
TOLERANCES = (0.01, 0.003)
#: timeseries.csv column -> (steady summary key, scale: "normal_force", "self" or "speed")
WATCHED = {"tangential_force": ("tangential_force", "normal_force"),
           "normal_force": ("normal_force", "normal_force"),
           "omega": ("rigid_body_angular_velocity", "self"),
           "slip_velocity": ("slip_velocity", "speed")}


def steady_state(overrides, speed, overspin, fresh=False):
    """The steady state and its costs (s), serially; ``fresh``: no factor reuse, the static
    load in steps."""
    from mpi4py import MPI

    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady import solver as steady_solver

    saved = steady_solver.REUSE_CONTRACTION
    if fresh:
        steady_solver.REUSE_CONTRACTION = 0.0
    try:
        start = time.perf_counter()
        solver = steady_solver.SteadySolver(load_scene(None, overrides), MPI.COMM_SELF)
        built = time.perf_counter()
        if fresh:
            solver._static(steady_solver.LOAD_STEPS)
        else:
            solver.static()
        h0 = solver.summary()["centre_height"]
        static = time.perf_counter()
        solver.at(-speed / h0 * (1.0 + overspin), speed, solver.scene.steady.continuation_steps)
        state = solver.summary()
        done = time.perf_counter()
    finally:
        steady_solver.REUSE_CONTRACTION = saved
    return state, {"build": built - start, "static": static - built, "continuation": done - static,
                   "total": done - start, "newton_iterations": solver.iterations,
                   "factorisations": solver.factorisations, "chord_steps": solver.chord_steps}


def reach_times(series, state, speed, tolerance):
    """The drive time after which every watched column stays within its tolerance band."""
    drive = series["phase"] == "drive"
    t = series["t"][drive]
    out = {}
    for column, (key, scale) in WATCHED.items():
        ref = state[key]
        unit = {"normal_force": state["normal_force"], "self": abs(ref), "speed": speed}[scale]
        outside = np.nonzero(np.abs(series[column][drive] - ref) > tolerance * unit)[0]
        if len(outside) and outside[-1] == len(t) - 1:
            out[column] = None                         # still outside at the end
        else:
            out[column] = float(t[outside[-1] + 1] - t[0]) if len(outside) else 0.0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--overspin", type=float, default=0.005)
    parser.add_argument("--drive-time", type=float, default=2.0)
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    state, cost = steady_state(args.overrides, args.speed, args.overspin)
    _, cost_fresh = steady_state(args.overrides, args.speed, args.overspin, fresh=True)
    print(f"steady: {cost['total']:.2f} s ({cost['factorisations']} factorisations, "
          f"{cost['chord_steps']} chord steps); without the reuse {cost_fresh['total']:.2f} s "
          f"({cost_fresh['factorisations']} factorisations)", flush=True)
    folder = OUT / "steady_vs_transient_run"
    loads = [f"loads.moment={state['moment']!r}", f"loads.axle_force={state['axle_force']!r}",
             f"time.initial_speed={args.speed!r}", f"time.drive_time={args.drive_time!r}",
             "output.fields=false"]
    cmd = [sys.executable, "-m", "fenics_rolling", "run", "--out", str(folder), "--force",
           "--quiet"] + [a for o in args.overrides + loads for a in ("--set", o)]
    env = dict(study.ENV, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    started = time.perf_counter()
    subprocess.run(cmd, check=True, env=env)
    wall = time.perf_counter() - started
    meta = run_folder.read_json(folder / "run.json")
    series = run_folder.read_csv(folder / "timeseries.csv")
    timings = meta["timings"]
    steps = int(timings["timed_steps"])
    settle_steps = int(np.count_nonzero(series["phase"] == "settle"))
    fixed = wall - timings["per_step"] * steps          # start-up, mesh, JIT, set-up, output
    result = {"machine": os.uname().nodename, "overrides": args.overrides,
              "speed": args.speed, "overspin": args.overspin, "steady": state,
              "steady_cost": cost, "steady_cost_without_reuse": cost_fresh,
              "reuse_speed_up": cost_fresh["total"] / cost["total"],
              "transient": {"wall": wall, "steps": steps, "per_step": timings["per_step"],
                            "settle_steps": settle_steps, "drive_time": args.drive_time,
                            "final": {c: float(series[c][-1]) for c in WATCHED}},
              "reach": {}}
    dt = meta["scene"]["time"]["dt"]
    for tol in TOLERANCES:
        times = reach_times(series, state, args.speed, tol)
        entry = {"columns": times}
        if all(v is not None for v in times.values()):
            t_reach = max(times.values())
            to_reach = fixed + timings["per_step"] * (settle_steps + t_reach / dt)
            entry.update(time=t_reach, transient_cost=to_reach,
                         ratio=to_reach / cost["total"],
                         ratio_without_reuse=to_reach / cost_fresh["total"])
        result["reach"][f"{tol:g}"] = entry
        said = (f"reached after {entry['time']:.3f} s of drive: {entry['transient_cost']:.1f} s, "
                f"{entry['ratio']:.1f} times the steady solve"
                if "time" in entry else "not reached within the drive "
                f"({', '.join(c for c, v in times.items() if v is None)} still outside)")
        print(f"transient at {tol:g}: {said}", flush=True)
    (OUT / "steady_vs_transient.json").write_text(json.dumps(result, indent=2) + "\n")
    figure(series, state, args.speed, result)
    print(f"wrote {OUT / 'steady_vs_transient.json'} and the figure", flush=True)


def figure(series, state, speed, result) -> None:
    plt = study.pyplot()
    drive = series["phase"] == "drive"
    t = series["t"][drive] - series["t"][drive][0]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    tol = TOLERANCES[0]
    for ax, column in zip(axes, ("tangential_force", "normal_force", "omega")):
        key, scale = WATCHED[column]
        ref = state[key]
        unit = state["normal_force"] if scale == "normal_force" else abs(ref)
        ax.plot(t, series[column][drive], lw=0.7, label="transient")
        ax.axhline(ref, color="k", ls="--", lw=1, label="steady")
        ax.axhspan(ref - tol * unit, ref + tol * unit, color="0.85", zorder=0,
                   label=f"±{tol:g} band")
        reach = result["reach"][f"{tol:g}"].get("time")
        if reach is not None:
            ax.axvline(reach, color="r", lw=0.8)
        ax.set_ylabel(column)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[-1].set_xlabel("t - t_drive (s); red: the transient stays within the band from here")
    fig.tight_layout()
    fig.savefig(OUT / "steady_vs_transient.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
