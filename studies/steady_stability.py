"""How the leading eigenvalues of the steady rolling state move with h, nu, damping, kappa, speed.

Every case is a steady state of ``fenics_rolling.steady`` (``SteadySolver.at``) at the speed v
and the overspin e (Omega = -(1 + e) v / h, h the static centre height) and its modes
(``stability.spectrum``, shift-and-invert at the default real target). Groups (coarse mesh
0.02 / 0.01 m unless the group varies it; v = 1 m/s, e = 1 %):

- ``mesh``: h = 0.02/0.01, 0.015/0.0075, 0.01/0.005 (bounce, pitch and the neutral mode);
- ``nu``, ``damping``, ``kappa``: friction.regularisation_velocity, material.retardation_time,
  friction.coefficient;
- ``speed``: v = 0.5 ... 16 m/s, each state continued from the previous speed, at e = 0.2, 1, 3 %;
- ``check``: the speed-group states with a growing elastic mode (the slowest such state and the
  strongest growth) again on finer meshes, at other nu, and without Kelvin-Voigt damping or at
  kappa = 0.3 (which mechanism), the same mode tracked (the nearest eigenvalue).

Outputs in ``--out`` (default results/steady_stability): stability_study.csv (a row per case),
stability_study.json (the rows with all their modes), stability_mesh_parameters.png,
stability_speed.png.

    PYTHONPATH=. .venv/bin/python studies/steady_stability.py [--quick] [--out DIR] [--force]

Serial (one process). Exit 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import json
import math
import sys
import time

from mpi4py import MPI

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.scene import SceneError, load_scene
from fenics_rolling.steady import stability
from fenics_rolling.steady.solver import SteadyDiverged, SteadySolver

PROG = "steady_stability"
MESHES = {"coarse": (0.02, 0.01), "medium": (0.015, 0.0075), "fine": (0.01, 0.005)}
FULL = dict(meshes=("coarse", "medium", "fine"), nu=(1e-3, 1e-4, 3e-5),
            damping=(0.0, 1e-4, 5e-4, 2e-3), kappa=(0.3, 1.0),
            speeds=(0.5, 1.0, 2.0, 4.0, 8.0, 12.0, 16.0), spins=(0.002, 0.01, 0.03),
            spin_speeds=(1.0, 4.0, 8.0, 12.0, 16.0), check_meshes=("medium", "fine"),
            check_nu=(1e-3, 3e-5), check_cause=({"damping": 0.0}, {"kappa": 0.3}))
QUICK = dict(meshes=("coarse", "medium"), nu=(1e-3, 1e-4), damping=(0.0, 5e-4), kappa=(1.0,),
             speeds=(1.0, 8.0, 16.0), spins=(0.01,), spin_speeds=(), check_meshes=("medium",),
             check_nu=(1e-3,), check_cause=({"kappa": 0.3},))
KEYS = {"nu": "friction.regularisation_velocity", "damping": "material.retardation_time",
        "kappa": "friction.coefficient"}
MODE_KEYS = ("real", "imag", "frequency_hz", "damping_ratio", "rigid_share")
COLUMNS = ("case", "group", "status", "mesh_size", "tread_size", "unknowns", "nu",
           "retardation_time", "kappa", "speed", "overspin", "angular_velocity", "slip_ratio",
           "friction_ratio", "stick_fraction", "newton_iterations", "steady_s", "eigen_s",
           "growing_elastic", *(f"{m}_{k}" for m in ("lead", "bounce", "pitch", "neutral",
                                                      "tracked") for k in MODE_KEYS), "message")


def chain(name, group, overrides, points, modes, track=None):
    """The cases of one scene: the static state, then each (v, e) of ``points`` continued from
    the last (4 steps, 8 from rest); rows with their modes. A Newton failure ends the chain."""
    scene = load_scene(None, overrides)
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    t = time.perf_counter()
    solver.static()
    height = solver.summary()["centre_height"]
    rows, base, iterations = [], dict(group=group, mesh_size=scene.mesh.size,
                                      tread_size=scene.mesh.tread_size,
                                      unknowns=solver.forms.W.dofmap.index_map.size_global
                                      * solver.forms.W.dofmap.index_map_bs,
                                      nu=scene.friction.regularisation_velocity,
                                      retardation_time=scene.material.retardation_time,
                                      kappa=scene.friction.coefficient), solver.iterations
    for i, (v, spin) in enumerate(points):
        row = dict(base, case=f"{name}_v{v:g}_e{spin:g}", speed=v, overspin=spin,
                   angular_velocity=(1.0 + spin) * v / height)
        rows.append(row)
        try:
            solver.at(-(1.0 + spin) * v / height, v, steps=8 if i == 0 and v > 2 else 4)
        except SteadyDiverged as err:
            row.update(status="diverged", message=str(err))
            print(f"  {row['case']}: {err}", flush=True)
            break
        m = solver.summary()
        row.update(status="ok", steady_s=time.perf_counter() - t,
                   newton_iterations=solver.iterations - iterations,
                   **{k: m[k] for k in ("slip_ratio", "friction_ratio", "stick_fraction")})
        iterations = solver.iterations
        t = time.perf_counter()
        modal, shares, _ = stability.spectrum(solver, modes)
        row["eigen_s"] = time.perf_counter() - t
        describe(row, modal, shares, track and track.get((v, spin)))
        print(f"  {row['case']:<34} slip {row['slip_ratio']:+.4f} F_T/F_N "
              f"{row['friction_ratio']:.3f} stick {row['stick_fraction']:.2f}  lead "
              f"{row['lead_real']:+.4f}{row['lead_imag']:+.2f}i  ({row['steady_s']:.0f} s + "
              f"{row['eigen_s']:.0f} s)", flush=True)
        t = time.perf_counter()
    return rows


def describe(row, modal, shares, track):
    """The modes into the row: all of them (``modes``), the leading elastic one, the bounce and
    the pitch (the two slowest oscillating elastic modes), the slowest neutral one
    (rigid_share >= NEUTRAL_SHARE) and, with ``track`` (an eigenvalue), the nearest mode."""
    modes = [dict(zip(MODE_KEYS, (e.value.real, e.value.imag, e.frequency_hz, e.damping_ratio,
                                  s))) for e, s in zip(modal, shares)]
    row["modes"] = modes
    elastic = [m for m in modes if m["rigid_share"] < stability.NEUTRAL_SHARE]
    neutral = [m for m in modes if m["rigid_share"] >= stability.NEUTRAL_SHARE]
    swinging = sorted((m for m in elastic if m["imag"] > 1.0), key=lambda m: m["imag"])
    row["growing_elastic"] = sum(m["real"] > 0.0 for m in elastic)
    picks = {"lead": elastic[:1], "bounce": swinging[:1], "pitch": swinging[1:2],
             "neutral": sorted(neutral, key=lambda m: abs(complex(m["real"], m["imag"])))[:1]}
    if track is not None:
        picks["tracked"] = sorted(elastic, key=lambda m: abs(complex(m["real"], m["imag"])
                                                             - track))[:1]
    for name, pick in picks.items():
        for k in MODE_KEYS:
            row[f"{name}_{k}"] = pick[0][k] if pick else math.nan


def figures(rows, out):
    plt = study.pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    mesh = [r for r in rows if r["group"] == "mesh" and r["status"] == "ok"]
    h = [r["tread_size"] for r in mesh]
    for name, mark in (("bounce", "o-"), ("pitch", "s-"), ("neutral", "^--")):
        ax[0, 0].plot(h, [r[f"{name}_real"] for r in mesh], mark, label=name)
        ax[0, 1].plot(h, [r[f"{name}_frequency_hz"] for r in mesh], mark, label=name)
    ax[0, 0].set(xlabel="tread element size (m)", ylabel="Re lambda (1/s)",
                 title="v = 1 m/s, 1 % overspin")
    ax[0, 1].set(xlabel="tread element size (m)", ylabel="frequency (Hz)", yscale="log")
    for (group, column), mark in zip((("nu", "nu"), ("damping", "retardation_time"),
                                      ("kappa", "kappa")), "os^"):
        sel = [r for r in rows if r["group"] == group and r["status"] == "ok"]
        ax[1, 0].plot(range(len(sel)), [r["bounce_real"] for r in sel], mark + "-",
                      label=f"{group}: bounce")
        ax[1, 0].plot(range(len(sel)), [r["pitch_real"] for r in sel], mark + ":",
                      label=f"{group}: pitch")
        for i, r in enumerate(sel):
            ax[1, 0].annotate(f"{r[column]:g}", (i, r["pitch_real"]), fontsize=7)
    ax[1, 0].set(xlabel="case in group", ylabel="Re lambda (1/s)", title="nu, tau, kappa")
    tracked = {}
    for r in rows:
        if r["status"] == "ok" and not math.isnan(r.get("tracked_real", math.nan)):
            key = f"v {r['speed']:g}, e {r['overspin']:g}" + "".join(
                f", {k} {x:g}" for k, x in r["extra"].items())
            tracked.setdefault(key, []).append((r["tread_size"], r["tracked_real"]))
    for key, points in tracked.items():
        ax[1, 1].plot(*zip(*sorted(points)), "o-", label=key)
    ax[1, 1].axhline(0.0, c="k", lw=0.5)
    ax[1, 1].set(xlabel="tread element size (m)", ylabel="Re lambda (1/s), tracked mode",
                 title="growing modes on finer meshes")
    [a.legend(fontsize=7) for a in ax.flat if a.get_legend_handles_labels()[0]]
    fig.tight_layout()
    fig.savefig(out / "stability_mesh_parameters.png", dpi=110)
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    speed = [r for r in rows if r["group"] == "speed" and r["status"] == "ok"]
    for spin, c in zip(sorted({r["overspin"] for r in speed}), ("tab:blue", "tab:red", "tab:green")):
        sel = [(r["speed"], m) for r in speed if r["overspin"] == spin for m in r["modes"]
               if m["rigid_share"] < stability.NEUTRAL_SHARE and m["real"] > -30.0]
        ax[0].plot([v for v, _ in sel], [m["real"] for _, m in sel], "o", c=c, ms=4,
                   label=f"overspin {100 * spin:g} %")
        ax[1].plot([v for v, _ in sel], [m["frequency_hz"] for _, m in sel], "o", c=c, ms=4)
    ax[0].axhline(0.0, c="k", lw=0.5)
    ax[0].set(xlabel="v (m/s)", ylabel="Re lambda (1/s), elastic modes", title="speed, coarse")
    ax[1].set(xlabel="v (m/s)", ylabel="frequency in the axle frame (Hz)")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "stability_speed.png", dpi=110)


def make_parser(prog: str, description: str, out: str, quick: str, modes: int) -> study.Parser:
    """The options of a serial steady-state study: --out, --force, --quick, --modes, --set,
    --verbose (a bad one: one line, exit 2)."""
    parser = study.Parser(prog=prog, description=description)
    parser.add_argument("--out", default=out)
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument("--quick", action="store_true", help=quick)
    parser.add_argument("--modes", type=int, default=modes,
                        help=f"modes per spectrum (default {modes})")
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="SECTION.KEY=VALUE", help="an override for every case")
    return study.in_process(parser)


def main(argv=None) -> int:
    parser = make_parser(PROG, __doc__.splitlines()[0], "results/steady_stability",
                         "a short version (16 cases, ~3.5 min)", 8)
    args = parser.parse_args(argv)
    if args.modes < 4:
        parser.error(f"--modes {args.modes}: must be >= 4")
    try:                                                     # a bad --set: one line, exit 2
        load_scene(None, args.overrides)
    except SceneError as err:
        study.fail(PROG, f"scene error: {err}")
    plan = QUICK if args.quick else FULL
    out = study.prepare_out(PROG, args.out, args.force)
    start = time.perf_counter()

    def scene(mesh="coarse", **extra):
        size, tread = MESHES[mesh]
        return [*args.overrides, f"mesh.size={size}", f"mesh.tread_size={tread}",
                "output.probes=[]", *(f"{KEYS[k]}={float(v)!r}" for k, v in extra.items())]

    def run(name, group, points, modes=args.modes, mesh="coarse", track=None, **extra):
        return [dict(r, extra=extra)
                for r in chain(name, group, scene(mesh, **extra), points, modes, track)]

    rows = []
    for mesh in plan["meshes"]:
        rows += run(f"mesh_{mesh}", "mesh", [(1.0, 0.01)], mesh=mesh)
    for group in ("nu", "damping", "kappa"):
        for value in plan[group]:
            rows += run(f"{group}{value:g}", group, [(1.0, 0.01)], **{group: value})
    for spin in plan["spins"]:
        speeds = plan["speeds"] if spin == 0.01 else plan["spin_speeds"]
        rows += run("speed", "speed", [(v, spin) for v in speeds], max(args.modes, 12))
    growing = [r for r in rows if r.get("growing_elastic")]
    speed = [r for r in growing if r["group"] == "speed"]
    picks = [r for r in growing if r["group"] != "speed"]
    picks += [min(speed, key=lambda r: r["speed"])] if speed else []
    picks += [max(speed, key=lambda r: r["lead_real"])] if speed else []
    for ref in {r["case"]: r for r in picks}.values():
        ref.update({f"tracked_{k}": ref[f"lead_{k}"] for k in MODE_KEYS})
        point, extra = (ref["speed"], ref["overspin"]), ref["extra"]
        track = {point: complex(ref["lead_real"], ref["lead_imag"])}
        tag = "".join(f"_{k}{x:g}" for k, x in extra.items())
        for mesh in plan["check_meshes"]:
            rows += run(f"check{tag}_{mesh}", "check", [point], mesh=mesh, track=track,
                        **extra)
        for more in [{"nu": nu} for nu in plan["check_nu"]] + list(plan["check_cause"]):
            if more.items() <= extra.items():
                continue
            (k, x), = more.items()
            rows += run(f"check{tag}_{k}{x:g}", "check", [point], track=track,
                        **{**extra, **more})
    if MPI.COMM_WORLD.rank == 0:
        write_csv(out / "stability_study.csv", rows, COLUMNS)
        meta = dict(plan=plan, modes=args.modes, overrides=args.overrides,
                    wall_s=time.perf_counter() - start)
        (out / "stability_study.json").write_text(json.dumps(dict(meta=meta, cases=rows),
                                                             indent=1, default=str))
        figures(rows, out)
        print(f"{len(rows)} cases in {time.perf_counter() - start:.0f} s; results in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
