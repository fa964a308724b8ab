"""Checks of the model advisor: does the advised configuration meet its targets on the full run?

For each scene of ``SCENES`` (the default driven wheel; a stiff wheel rolling for two
revolutions, ``demos/scenes/stiff_rolling.toml``; a tyre with a lateral force,
``demos/scenes/lateral_3d.toml``) with its targets, it runs ``fenics-rolling advise``, then the
full scene twice, serially, one run at a time: in the advised configuration (``advised.toml``)
and in a much finer one (the calibration ladder's finest level, h and dt halved from the scene's
own in 2D; in 3D, where that is out of reach, h and dt times ``FINE_3D``). It measures the targets'
quantities on both (``advise.measure``: the same time means over the drive's last quarter) and
reports, per quantity, the advice's predicted error, the measured difference to the fine run and
the fine run's own estimated error, the two runs' wall times, and the advice's own.

    .venv/bin/python studies/advice_checks.py [--out results/advice_checks] [--only NAME]
        [--force | --reuse]

Writes ``checks.json`` and ``checks.md`` (docs/advisor.md's table) in ``--out``, and the folders of
the advice and the runs. Hours of CPU for all three; ``--only`` one scene.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import subprocess
import sys

from fenics_rolling import advise, study
from fenics_rolling.scene import load_scene

ROOT = pathlib.Path(__file__).resolve().parent.parent

#: The fine run's factor in 3D (h and dt x 0.7: 3 times the dofs of the scene's own mesh).
FINE_3D = 0.7
#: Its solver: at 44k dofs "auto" takes Newton with GMRES + GAMG (select.GAMG_FROM_DOFS),
#: which took 14 s a step on the lateral scene's drive (8-25 iterations); the condensed solver
#: settled it at 0.75 s a step.
FINE_SOLVER_3D = ["solver.snes_type=condensed"]
#: name: (scene file or None, targets, the advice's variants: extra arguments of each)
SCENES = {
    "default": (None, ["friction_ratio=1%", "slip_velocity=10%"], [[]]),
    # the accumulated travel and a tighter slip (issue 28's check)
    "default_travel": (None, ["z1=0.1%", "slip_velocity=5%"], [[]]),
    # the travel alone, to a tolerance the ladder can vouch for (its order is observed)
    "default_z1": (None, ["z1=3%"], [[]]),
    "stiff_rolling": (ROOT / "demos/scenes/stiff_rolling.toml",
                      ["z1=2%", "friction_ratio=2%"], [[], ["--fix", "degree"]]),
    "lateral_3d": (ROOT / "demos/scenes/lateral_3d.toml",
                   ["lateral_force=5%", "friction_ratio=10%"], [[]]),
}


def check(name: str, out: pathlib.Path, reuse: bool = False) -> dict:
    """The advice (each variant; the later ones reuse the calibration) and its check: the
    advised full run against the fine one (run once)."""
    scene_file, targets, variants = SCENES[name]
    folder = out / name
    scene = load_scene(scene_file)
    width = scene.wheel.width

    def full_run(role: str, overrides: list[str]) -> dict:
        if reuse and advise.reusable(folder / role, load_scene(
                scene_file, study.case_overrides(overrides))):
            case = study.read_case(overrides, folder / role)
        else:
            case = study.run_case(overrides, folder / role, scene=scene_file)
        print(f"  {name} {role}: {case.status}, {case.timing('total'):.1f} s", flush=True)
        dim = int(case.summary.get("scene", {}).get("mesh", {}).get("dim", 2))
        return dict(status=case.status, wall_time=case.timing("total"),
                    values=advise.measure(case, width if dim == 3 else 1.0,
                                          scene.loads.ramp_time),
                    overrides=overrides)

    results, fine = {}, None
    for i, extra in enumerate(variants):
        cmd = [sys.executable, "-m", "fenics_rolling", "advise",
               *([str(scene_file)] if scene_file else []), "--out", str(folder / "advice"),
               "--reuse" if i or reuse else "--force", *extra]
        for target in targets:
            cmd += ["--target", target]
        print(" ".join(cmd), flush=True)
        result = subprocess.run(cmd, env=study.ENV, text=True, capture_output=True)
        print(result.stdout[-6000:], result.stderr[-2000:], flush=True)
        advice = json.loads((folder / "advice" / "advice.json").read_text())
        plan = advise.Plan(scene, advice["calibration"]["time"])
        chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
        finest = advise.Config(plan.dim, "nonlinear", scene.mesh.degree,
                               FINE_3D if plan.dim == 3 else min(plan.factors))
        if fine is None:
            fine = full_run("fine", plan.overrides(finest, calibration=False)
                            + (FINE_SOLVER_3D if plan.dim == 3 else []))
        advised = full_run(f"advised-{chosen['name']}", chosen_overrides(plan, chosen))
        fine_config = next((c for c in advice["candidates"] if c["name"] == finest.name), None)
        rows = []
        for text in targets:
            target = advise.Target.parse(text)
            q = target.quantity
            star = advice["reference"][q]["value"]
            rows.append(dict(target=str(target), allowed=target.allowed(fine["values"][q]),
                             predicted=chosen["errors"][q],
                             predicted_relative=chosen["errors"][q] / abs(star),
                             measured_relative=abs(advised["values"][q] - fine["values"][q])
                             / abs(fine["values"][q]),
                             measured=abs(advised["values"][q] - fine["values"][q]),
                             fine_estimated=(fine_config["errors"][q] if fine_config
                                             else math.nan),
                             advised_value=advised["values"][q], fine_value=fine["values"][q]))
        label = " ".join([name, *extra])
        results[label] = dict(
            scene=str(scene_file or "<embedded default>"), advised=advice["advised"],
            met=advice["met"], advice_wall_time=advice["advice_wall_time"],
            calibration_wall_time=advice["calibration"]["wall_time"],
            predicted_wall_time=chosen["predicted_wall_time"],
            runs=dict(advised=advised, fine=fine), rows=rows, fine=finest.name)
    return results


def chosen_overrides(plan: advise.Plan, chosen: dict) -> list[str]:
    return plan.overrides(advise.Config(**chosen["config"]), calibration=False)


def table(results: dict) -> str:
    """docs/advisor.md's table: per scene (and variant) and target, the advice's predicted error
    (on the calibration drive) and the advised full run's distance to the fine full run, both
    relative to the value, and the wall times (serial, the machine shared by two checks)."""
    lines = ["| scene | advised | target | predicted error | advised vs fine run | advised "
             "run | fine run | calibration |", "|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for i, row in enumerate(r["rows"]):
            lead = f"| {name} | {r['advised']}{'' if r['met'] else ' (not met)'} |" \
                if i == 0 else "| | |"
            tail = (f" {r['runs']['advised']['wall_time']:.0f} s | "
                    f"{r['runs']['fine']['wall_time']:.0f} s ({r['fine']}) | "
                    f"{r['calibration_wall_time']:.0f} s |" if i == 0 else " | | |")
            lines.append(f"{lead} {row['target']} | {100 * row['predicted_relative']:.2g} % | "
                         f"{100 * row['measured_relative']:.2g} % |{tail}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/advice_checks")
    parser.add_argument("--only", choices=list(SCENES))
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--reuse", action="store_true",
                        help="reuse the calibration and the full runs that match their scene")
    args = parser.parse_args(argv)
    out = (pathlib.Path(args.out) if args.reuse else study.prepare_out(
        "advice_checks", args.out, args.force,
        owned=tuple(SCENES) if args.only is None else (args.only,)))
    path = out / "checks.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    for name in ([args.only] if args.only else SCENES):
        results.update(check(name, out, args.reuse))
        path.write_text(json.dumps(study.finite(results), indent=1) + "\n")
        (out / "checks.md").write_text(table(results))
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
