"""Benchmark: a wheel driven far above kappa F_N R (issue 15's fast-spinning case), the cost of
the step limit and the momentum balance of the reported forces.

R = 0.25 m, E = 60 MPa, kappa = 0.45, M = 2500 N m/m, F_Z = 0, the default 1 s drive: the wheel
spins up to ~370 rad/s. The step follows the rotation (one tread element a step), so the run
takes ~13 times the default's steps. Reported: steps, steps cut, the smallest step, wall time
and time per step, max and mean F_N / W over the drive, and the impulse check: the sum of
(F_N - W) dt and (F_T + F_Z) dt after the load ramp against the rigid body's m dv, relative to
W T. Writes ``benchmarks/output/fast_spin.json`` and ``fast_spin.png`` (F_N / W and the step
against t). Usage::

    .venv/bin/python benchmarks/bench_fast_spin.py [--ranks 1] [--set section.key=value ...]
"""

import argparse
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fenics_rolling import run_folder, study  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "output"
SCENE = ["wheel.outer_radius=0.25", "material.young_modulus=60e6", "friction.coefficient=0.45",
         "loads.moment=2500", "loads.axle_force=0", "output.probes=[]"]


def impulse_errors(run: run_folder.Run) -> tuple[float, float]:
    """(vertical, horizontal) impulse of the reported forces after the ramp less m dv, / (W T)."""
    s, meta = run.series, run.meta
    loads = meta["scene"]["loads"]
    W, m = meta["total_weight"], meta["wheel_mass"] + loads["axle_mass"]
    drive = s["phase"] == "drive"
    start = np.flatnonzero(drive & (s["t"] >= s["t"][drive][0] + loads["ramp_time"]))[0] - 1
    dt = np.diff(s["t"][start:])
    T = float(np.sum(dt))
    vertical = np.sum(dt * (s["normal_force"][start + 1:] - W)) \
        - m * (s["v2"][-1] - s["v2"][start])
    horizontal = np.sum(dt * (s["tangential_force"][start + 1:] + loads["axle_force"])) \
        - m * (s["v1"][-1] - s["v1"][start])
    return vertical / (W * T), horizontal / (W * T)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    case = study.run_case(SCENE + args.set, OUT / "fast_spin", ranks=args.ranks)
    if not case.completed:
        raise SystemExit(f"bench_fast_spin: the run ended {case.status}: {case.stderr[-2000:]}")
    run = run_folder.load(OUT / "fast_spin")
    s, meta = run.series, run.meta
    drive = run.drive_mask()
    ratio = s["normal_force"][drive] / meta["total_weight"]
    vertical, horizontal = impulse_errors(run)
    record = {"ranks": args.ranks, "steps": meta["newton"]["steps"],
              "step_control": meta["step_control"], "wall_s": case.wall_time,
              "total_s": meta["timings"]["total"],
              "wall_per_step_ms": 1e3 * meta["timings"]["wall_per_step"],
              "max_omega": float(np.max(np.abs(s["omega"]))),
              "max_F_N_over_W": float(np.max(ratio)), "mean_F_N_over_W": float(np.mean(ratio)),
              "impulse_error_vertical": vertical, "impulse_error_horizontal": horizontal,
              "final_speed": float(s["v1"][-1])}
    (OUT / "fast_spin.json").write_text(json.dumps(record, indent=2) + "\n")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    top.plot(s["force_time"][drive], ratio, lw=0.8)
    top.set_ylabel("F_N / W")
    bottom.semilogy(s["t"][drive], s["dt"][drive], lw=0.8)
    bottom.set_ylabel("dt (s)")
    bottom.set_xlabel("t (s)")
    top.set_title(f"fast spin: {record['steps']} steps, impulse error {vertical:.1e} W T")
    fig.tight_layout()
    fig.savefig(OUT / "fast_spin.png", dpi=120)
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
