"""The model advisor: the cheapest model that answers a scene's question to the accuracy asked.

    fenics-rolling advise SCENE.toml --target QUANTITY=TOLERANCE [--target ...] [--out DIR]
        [--force] [--reuse] [--set section.key=value ...] [--calibration-time S] [--jobs N]
        [--fix dim|kind|degree|level ...]

A target is a quantity of the drive (``QUANTITIES``) and a tolerance, relative with a ``%``
(``friction_ratio=1%``) or absolute in the quantity's SI unit (``slip_velocity=1e-3``, m/s).
Each quantity is a number of a run's drive: the time mean over its last quarter (the paper's
F_T, F_N, μ̄ = F_T/F_N, s̄ and the speed; in 3D the lateral force and slip; forces per metre
of width, like the scene's loads), or the axle's travel z̄₁(end) - z̄₁(start of the drive).

**Calibration.** The advisor runs the scene itself, shortened to a calibration drive
(``--calibration-time``, default min(drive, max(0.2 s, the ramp plus three periods of the
slowest mode))) after its full settle, as separate
``fenics-rolling run`` processes (``study.run_case``, serial, one at a time unless ``--jobs``
says more: the costs are compared, so they are best measured alone):

- the nonlinear model, Eq. (5) with the full F (7), on three levels of one joint refinement of
  mesh and step, h and dt times 2, 1 and 1/2 (the scene's own in the middle; the coarse level
  is capped at the largest mesh size the wheel allows, and Richardson's estimate below takes
  the levels' actual ratios);
- the linearised kinds, Eq. (8) (``linear-corotational`` and ``linear``), and the other
  polynomial degree, on the scene's own level;
- for a 3D scene with free sides, the 3D model on the coarse level (the 2D model's error
  against it is the cost of the plane-strain assumption), and for a scene that needs 3D (a
  lateral axle force, which 2D cannot carry) only the 3D model: the coarse and the scene's
  own level, and the co-rotational kind on the coarse one.

**Error estimates.** For each quantity, the nonlinear ladder gives Richardson's extrapolation
Q* and the observed order p (Q_k = Q* + C h_k^p, p solved from the three levels, at most
``ORDER_MAX``; with two levels, or where the differences do not shrink (not yet asymptotic),
p = ``ORDER_ASSUMED``, the order the work-precision and regularisation studies measured for the
friction-dominated quantities, and Q* is that of the two finest levels; ``advise_ladder``). Its
uncertainty u* = |Q* - Q_finest|; a run's estimated error is |Q - Q*| + u*, which bounds the
true error when the extrapolation is at least as close as the finest run. The quantities are
time means over a window of at least three periods of the slowest mode the drive excites
(``--slowest-mode``, default 16 Hz, the default scene's pitch) after the load ramp; the default
calibration drive is lengthened to give it. The errors of the accumulated quantities (z1, the
speed) are scaled by drive / calibration time, to the full drive.

**Cannot tell.** The estimate bounds nothing where the order is not observed, is below
``ORDER_MIN``, the ladder has two levels, a level is less than 1.5 times coarser than the next,
or the window is too short (``advise_ladder.doubt``). A target on such a quantity is marked
met by no candidate: the table says "within, but cannot tell", its notes why, and the
advice is the finest
nonlinear level, with exit status 1. A candidate that was
not run (a linearised kind on another level, 3D on a finer one) adds the model's difference
measured on a level where both ran to the nonlinear level's estimate, and has its cost scaled
from the runs (``predicted`` in advice.json).

**Choice.** Among the candidates that no rule rejects, the cheapest (its predicted wall time
for the scene's full settle and drive, serially: the mesh plus the calibration's time per
simulated second, the JIT compile left out as the calibration did it) whose every estimated
error is within its target; costs within ``COST_NOISE`` of the cheapest (or a calibration
run's ``TIMING_JITTER`` scaled to the full run, if more) count as equal, and
of those the one that is cheaper by construction is taken (``_by_construction``), so that the
choice does not flip with the timing noise. The rules, each a reason in the table: a run that diverged or was warned (a step too
large for the contact, the linear kind's validity angle); the linear kind when the full drive
turns the wheel past its validity angle (``models.validity``); a step that resolves a forced
vibration of the axle (``loads.axle_force_frequency``) with fewer than ``STEPS_PER_PERIOD``
steps; 2D where the scene has a lateral force; 3D where the scene is 2D or its sides are
plane strain (the 2D model is then the same model, ``test_wheel_3d``); an aspect the user holds
with ``--fix`` (the degree, say, for P2 fields in ParaView). The integrator and the solver are
the scene's.

**Outputs** in ``--out`` (default ``results/<scene>-advice``): ``advice.json`` (targets,
calibration cases with their values and costs, Q*, p, u* per quantity, every candidate with
its errors, cost, verdict and reasons, the advice's own wall time), ``advised.toml`` (the scene
with the advised configuration, ready for ``fenics-rolling run``) and ``calibration/<case>/``
(the runs' folders, reused by ``--reuse``). A table goes to the terminal.

Exit status: 0 advised (a candidate meets every target), 1 no candidate meets them, or the
calibration cannot tell (the most accurate one is written, marked so), 2 bad input (one line
on stderr), 3 a calibration run that the estimates need failed. It imports no dolfinx.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import sys
import time
from collections.abc import Sequence

from fenics_rolling import run_folder, study
from fenics_rolling.advise_analysis import FIXABLE, VALIDITY_WARNING, analyse
from fenics_rolling.advise_ladder import (ACCUMULATED, ORDER_ASSUMED, ORDER_MAX, ORDER_MIN,
                                          SLOWEST_MODE_HZ, WINDOW, doubt, extrapolate, growth,
                                          window_doubt, window_start)
from fenics_rolling.advise_ladder import calibration_time as default_calibration_time
from fenics_rolling.advise_plan import (ADVISED, BAD_INPUT, CALIBRATION_TIME, FAILED, FORCES,
                                        LADDER, LATERAL, NOT_MET, QUANTITIES, AdviceError,
                                        Config, Plan, Target, measure, run_cost)
from fenics_rolling.scene import Scene, SceneError, load_scene, scene_to_toml

#: The advisor's names, from its modules (``advise_plan``: targets, measures, the plan;
#: ``advise_analysis``: the estimates and the choice; ``advise_ladder``: Richardson's ladder)
__all__ = ["ACCUMULATED", "ADVISED", "BAD_INPUT", "CALIBRATION_TIME", "FAILED", "FIXABLE",
           "FORCES", "LADDER", "LATERAL", "NOT_MET", "ORDER_ASSUMED", "ORDER_MAX", "ORDER_MIN",
           "QUANTITIES", "SLOWEST_MODE_HZ", "VALIDITY_WARNING", "WINDOW", "AdviceError",
           "Config", "Plan", "Target", "analyse", "doubt", "extrapolate", "growth", "main",
           "measure", "reusable", "run_cost", "window_doubt", "window_start"]
class _Parser(study.Parser):
    def error(self, message: str):        # one line, exit 2, no usage dump
        raise AdviceError(message)


def _parser() -> _Parser:
    parser = _Parser(prog="fenics-rolling advise",
                     description="The cheapest model that meets accuracy targets on a scene.")
    parser.add_argument("scene", nargs="?", help="scene file (the embedded default without)")
    parser.add_argument("--target", action="append", default=[], metavar="QUANTITY=TOL",
                        help=f"quantity ({', '.join(QUANTITIES)}) and tolerance: 2%% relative "
                             "or 1e-3 absolute (SI); repeatable, at least one")
    parser.add_argument("--out", help="output folder (default results/<scene>-advice)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument("--reuse", action="store_true",
                        help="reuse the calibration runs in --out that match their scene")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="an override of the scene (repeatable)")
    parser.add_argument("--calibration-time", type=float, default=None,
                        help=f"the calibration runs' drive (s; default min(drive, "
                             f"{CALIBRATION_TIME:g}))")
    parser.add_argument("--slowest-mode", type=float, default=SLOWEST_MODE_HZ,
                        help="the slowest mode the drive excites (Hz; default "
                             f"{SLOWEST_MODE_HZ:g}, the default scene's pitch): the averaging "
                             "window spans 3 of its periods")
    parser.add_argument("--jobs", type=int, default=1,
                        help="calibration runs at a time (serial each; default 1: more share "
                             "the cores, and the costs compared are then measured under "
                             "contention)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per run")
    parser.add_argument("--fix", action="append", default=[], choices=FIXABLE,
                        help="hold the scene's own dim, kind, degree or level (mesh and step); "
                             "repeatable")
    return parser


def _say(message: str = "") -> None:
    print(message, flush=True)


def reusable(folder: pathlib.Path, scene: Scene) -> bool:
    """Whether a calibration folder holds a completed run of exactly ``scene``."""
    meta = run_folder.read_json(folder / run_folder.SUMMARY)
    if meta.get("status") != "completed" or "scene" not in meta:
        return False
    try:
        return load_scene(None, data=meta["scene"]) == scene
    except SceneError:
        return False


def main(argv: Sequence[str] | None = None) -> int:
    start = time.perf_counter()
    try:
        args = _parser().parse_args(argv)
        if not args.target:
            raise AdviceError("give at least one --target QUANTITY=TOLERANCE, e.g. "
                              "--target friction_ratio=1%")
        targets = [Target.parse(text) for text in args.target]
        if len({t.quantity for t in targets}) < len(targets):
            raise AdviceError(f"--target: each quantity once ({', '.join(args.target)})")
        if args.jobs < 1:
            raise AdviceError(f"--jobs {args.jobs}: must be >= 1")
        if args.timeout is not None and not args.timeout > 0:
            raise AdviceError(f"--timeout {args.timeout:g}: must be > 0")
        try:
            scene = load_scene(args.scene, args.set, notes=[])
        except SceneError as err:
            raise AdviceError(f"scene error: {err}") from None
        drive = scene.time.drive_time
        if not (math.isfinite(args.slowest_mode) and args.slowest_mode > 0.0):
            raise AdviceError(f"--slowest-mode {args.slowest_mode:g}: must be a frequency "
                              "> 0 (Hz)")
        ct = (default_calibration_time(drive, scene.loads.ramp_time, CALIBRATION_TIME,
                                       args.slowest_mode)
              if args.calibration_time is None else args.calibration_time)
        if not (math.isfinite(ct) and 0.0 < ct <= drive):
            raise AdviceError(f"--calibration-time {ct:g}: must be > 0 and <= time.drive_time "
                              f"({drive:g} s)" if args.calibration_time is not None else
                              "time.drive_time = 0: the advice needs a drive to measure")
        plan = Plan(scene, ct, args.slowest_mode)
        for t in targets:
            if t.quantity in LATERAL and not plan.lateral:
                raise AdviceError(f"--target {t}: {t.quantity} is the lateral motion's, and "
                                  "the scene has no lateral force (loads.lateral_force = 0)")
        configs = plan.cases()
        scenes = {}
        for name, config in configs.items():
            try:
                scenes[name] = load_scene(args.scene, study.case_overrides(
                    [*args.set, *plan.overrides(config)]), notes=[])
            except SceneError as err:
                raise AdviceError(f"scene error: calibration case {name}: {err}") from None
        stem = os.path.splitext(os.path.basename(args.scene))[0] if args.scene else "default"
        out = pathlib.Path(args.out or os.path.join("results", f"{stem}-advice"))
        if not args.reuse:
            try:
                study.prepare_folder(out, args.force, owned=("calibration",))
            except run_folder.FolderError as err:
                raise AdviceError(f"{err} (or --reuse to reuse its runs)") from None
    except AdviceError as err:
        print(f"fenics-rolling advise: {err}", file=sys.stderr)
        return BAD_INPUT
    root = out / "calibration"
    reused = {n for n in configs if args.reuse and reusable(root / n, scenes[n])}
    todo = {n: [*args.set, *plan.overrides(c)] for n, c in configs.items() if n not in reused}
    _say(f"fenics-rolling advise: {len(configs)} calibration runs of "
         f"{args.scene or 'the default scene'} (settle {scene.time.settle_time:g} s, drive "
         f"{ct:g} s of {drive:g} s), {len(reused)} reused, {args.jobs} at a time")
    cases = {n: study.read_case([], root / n) for n in reused}
    # the most expensive first (the finest level), so that the pool ends together
    order = sorted(todo, key=lambda n: configs[n].factor)
    ran = study.run_all({n: todo[n] for n in order}, root, jobs=args.jobs,
                        timeout=args.timeout, scene=args.scene, width=34)
    cases.update(ran)
    try:
        advice = analyse(plan, cases, targets, args.fix)
    except RuntimeError as err:
        print(f"fenics-rolling advise: {err}", file=sys.stderr)
        return FAILED
    advice["advice_wall_time"] = time.perf_counter() - start
    advice["reused"] = len(reused)
    advice["scene"] = args.scene or "<embedded default>"
    advice["overrides"] = list(args.set)
    chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
    config = Config(**chosen["config"])
    advice["advised_overrides"] = plan.overrides(config, calibration=False)
    advised = load_scene(args.scene, [*args.set, *advice["advised_overrides"]], notes=[])
    (out / "advice.json").write_text(json.dumps(study.finite(advice), indent=1) + "\n")
    header = (f"# advised by fenics-rolling advise for {', '.join(map(str, targets))} on "
              f"{advice['scene']}: {config.name}\n# ({_status(advice)}"
              f"; predicted {chosen['predicted_wall_time']:.3g} s serially; advice.json)\n")
    (out / "advised.toml").write_text(header + scene_to_toml(advised))
    _table(advice, targets)
    _say(f"fenics-rolling advise: advice.json and advised.toml in {out}/")
    return ADVISED if advice["met"] else NOT_MET


def _table(advice: dict, targets: Sequence[Target]) -> None:
    """The candidates, their estimated errors (with the share of the allowed error), predicted
    cost and verdict, then the choice and the advice's own cost."""
    # an accumulated quantity's errors are scaled to the full drive: its head says by what
    heads = [(str(t) + (f" x{g:.3g}" if (g := advice["reference"][t.quantity]["growth"]) > 1.0
                        else ""))[:26] for t in targets]
    _say()
    _say(f" {'candidate':<31s}" + "".join(f"{h:>28s}" for h in heads)
         + f"{'run (s)':>10s}  {'how':<9s}  verdict")
    for c in sorted(advice["candidates"], key=lambda c: (bool(c["reasons"]),
                                                         _nan_last(c["predicted_wall_time"]))):
        cells = []
        for t in targets:
            err, allowed = c["errors"][t.quantity], c["allowed"][t.quantity]
            cells.append(f"{err:10.3g} ({err / allowed:6.2f} x tol)" if math.isfinite(err)
                         else f"{'-':>28s}")
        verdict = ("rejected: " + "; ".join(c["reasons"]) if c["reasons"] else
                   "meets" if c["meets"] else
                   "within, but cannot tell (note)" if c["within"] else "misses")
        mark = "*" if c["name"] == advice["advised"] else " "
        how = "run" if c["measured"] else "predicted" if c["config"]["kind"] != "any" else ""
        _say(f"{mark}{c['name']:<31s}" + "".join(f"{x:>28s}" for x in cells)
             + f"{c['predicted_wall_time']:10.3g}  {how:<9s}  {verdict}")
    chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
    wall = chosen["predicted_wall_time"]
    _say()
    _say(f"advised: {advice['advised']}"
         + ("" if advice["met"] else f" ({_status(advice)})")
         + f"; its full run {wall:.3g} s serially (predicted), "
         f"{wall / advice['finest_wall_time']:.2g} of the finest calibration level's "
         f"{advice['finest_wall_time']:.3g} s; the scene's own configuration "
         f"{advice['own_level_wall_time']:.3g} s")
    for note in advice["notes"]:
        _say(f"note: {note}")
    calibration = advice["calibration"]["wall_time"]
    reused = advice.get("reused", 0)
    _say(f"the advice's own cost: its calibration runs took {calibration:.0f} s in all, "
         f"{calibration / wall:.1f} times the advised run"
         + (f"; {reused} of them were reused, and this advice took "
            f"{advice['advice_wall_time']:.0f} s" if reused else
            f"; the advice took {advice['advice_wall_time']:.0f} s of wall time"))


def _nan_last(value: float) -> float:
    return value if math.isfinite(value) else math.inf


def _status(advice: dict) -> str:
    """The advice's verdict in a few words."""
    if advice["met"]:
        return "meets every target"
    if advice.get("cannot_tell"):
        return ("CANNOT TELL whether a candidate meets "
                + ", ".join(advice["cannot_tell"]) + ": the most accurate candidate")
    return "MEETS NOT EVERY TARGET: the most accurate candidate"
