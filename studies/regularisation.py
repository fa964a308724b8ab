"""How much of a result is the friction's regularisation? The arctan law (9) against exact Coulomb.

Both laws have a regularisation: the arctan law its velocity nu (a sticking point creeps at
|s| < 6.3 nu), exact Coulomb (``friction.law = "coulomb"``) its stick spring k_t
(``friction.stick_stiffness``: a sticking point moves elastically by |Delta p_t| / k_t). For
each scene the study runs exact Coulomb at rising k_t and the arctan law at falling nu, all
with the same tread quadrature (the nodal rule the exact law needs, ``solver.contact_quadrature
= "nodal"``), so that the differences are the laws' alone, and the arctan law with the default
Gauss rule at the scene's nu, which shows what the rule itself changes. The reference is exact
Coulomb at the stiffest k_t. Over the last part of the drive (``WINDOW``: after the loads'
ramp) the study compares the means of

- the rigid-body slip s-bar, F_T, mu-bar = F_T / F_N (relative errors);
- the stick fraction of the patch, by each law's own criterion (the exact law's stick branch,
  the arctan law's |p_t| < 0.9 kappa p_n; ``timeseries.csv``) and by the same criterion for
  both (the fraction of the patch's nodes below 0.9 kappa p_n: the arctan's stick set tends to
  that set of the exact solution, not to its stick zone), and the stick zone's centre
  x_stick / a (the mean position of the sticking nodes relative to the patch's middle, over
  its half-length a), from ``patch.csv``; absolute errors;

and reports the observed order of each error in nu and in 1/k_t (least squares over the
levels whose error is above ``FLOOR``), the Newton iterations per step, and the cost per step
(run.json's ``timings.wall_per_step``) of every case against the default exact case's
(k_t = ``STICK_STIFFNESS_FACTOR`` bedding.modulus).

Scenes: ``default`` (the paper's scene: the friction nearly saturated, mu-bar ~ 0.97 kappa) and
``rolling`` (the default wheel under M = 300 N m/m and no axle force: it rolls with a large
stick zone, the regime where creep shows). Full: the 1 s drive, nu = 1e-2 ... 1e-6 m/s,
k_t = 1e10, 1e11, 1e12 Pa/m; ``--quick``: a 0.4 s drive, nu = 1e-2 ... 1e-4, k_t = 1e10, 1e11;
``--smoke`` (tests): the coarse mesh, a 0.15 s drive, nu = 1e-2 and 1e-3, k_t = 1e10, no
Gauss case.

Writes into ``--out`` (default results/regularisation): ``regularisation.json``,
``regularisation.csv`` (a row per case) and ``regularisation.png`` (the errors against nu and
k_t, the iterations and the cost per step). Run it as
``.venv/bin/python studies/regularisation.py [--quick]`` (cases on 2 MPI ranks each;
``--reuse`` measures the cases of an earlier run in ``--out`` again).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fenics_rolling import run_folder, study  # noqa: E402
from fenics_rolling.physics.contact import STICK_SATURATION  # noqa: E402
from fenics_rolling.physics.friction import STICK_STIFFNESS_FACTOR  # noqa: E402
from fenics_rolling.study_measures import observed_order, time_mean  # noqa: E402

PROG = "studies/regularisation.py"
SCENES = {"default": [], "rolling": ["loads.moment=300", "loads.axle_force=0"]}
NU = {"full": (1e-2, 1e-3, 1e-4, 1e-5, 1e-6), "quick": (1e-2, 1e-3, 1e-4),
      "smoke": (1e-2, 1e-3)}
STIFFNESS = {"full": (1e10, 1e11, 1e12), "quick": (1e10, 1e11), "smoke": (1e10,)}
DRIVE = {"full": [], "quick": ["time.drive_time=0.4"],
         "smoke": ["mesh.size=0.02", "mesh.tread_size=0.02", "time.settle_time=0.12",
                   "loads.ramp_time=0.05", "time.drive_time=0.15"]}
#: The part of the drive that is compared (fractions of the drive time): after the ramp.
WINDOW = (0.5, 1.0)
#: Errors below this (relative, or absolute for the patch's fractions) are at the level of the
#: Newton tolerance and the step-to-step chatter, and left out of the observed order.
FLOOR = 1e-5
QUANTITIES = {"slip_velocity": "relative", "tangential_force": "relative",
              "friction_ratio": "relative", "stick_fraction": "absolute",
              "stick_fraction_saturation": "absolute", "stick_centre": "absolute"}
#: The measures of a case (``measure``), each compared by ``QUANTITIES``.
MEASURES = tuple(QUANTITIES)
LABELS = {"slip_velocity": r"$\bar s$", "tangential_force": r"$F_T$",
          "friction_ratio": r"$\bar\mu$", "stick_fraction": "stick fraction",
          "stick_fraction_saturation": r"nodes below 0.9 $\kappa p_n$",
          "stick_centre": r"stick centre $x/a$"}


def cases_of(scene: str, base: list[str], nus, stiffnesses, gauss: bool = True
             ) -> dict[str, list[str]]:
    """The cases of one scene: exact Coulomb at each k_t, arctan at each nu (nodal rule), and
    (``gauss``) arctan at the scene's nu with the Gauss rule."""
    cases = {f"{scene}/coulomb_kt={k:g}": [*base, "friction.law=coulomb",
                                           f"friction.stick_stiffness={k}"]
             for k in stiffnesses}
    for nu in nus:
        cases[f"{scene}/arctan_nu={nu:g}"] = [*base, "friction.law=arctan",
                                              "solver.contact_quadrature=nodal",
                                              f"friction.regularisation_velocity={nu}"]
    if gauss:
        cases[f"{scene}/arctan_gauss"] = [*base, "friction.law=arctan",
                                          "solver.contact_quadrature=gauss"]
    return cases


def patch_measures(folder: pathlib.Path, start: float, window: tuple[float, float],
                   kappa: float) -> dict:
    """Means over the window (drive times), from patch.csv: the stick zone's centre over the
    patch half-length (the law's own stick criterion), and the fraction of the patch's nodes
    whose friction is below ``contact.STICK_SATURATION`` kappa p_n, whatever the law (the
    regularised laws' stick criterion, applied to the exact law too)."""
    try:
        patch = run_folder.read_csv(folder / run_folder.PATCH)
    except (run_folder.FolderError, FileNotFoundError, OSError):
        return {"stick_centre": math.nan, "stick_fraction_saturation": math.nan}
    tau = patch["t"] - start
    keep = (tau >= window[0] - 1e-12) & (tau <= window[1] + 1e-12)
    centres, fractions = [], []
    for t in np.unique(tau[keep]):
        at = keep & (tau == t)
        x, stick = patch["x_rel"][at], patch["stick"][at] > 0
        below = np.abs(patch["traction"][at]) < STICK_SATURATION * kappa * patch["pressure"][at]
        fractions.append(np.mean(below))
        half = 0.5 * (x.max() - x.min())
        if stick.any() and half > 0:
            centres.append((np.mean(x[stick]) - 0.5 * (x.max() + x.min())) / half)
    return {"stick_centre": float(np.mean(centres)) if centres else math.nan,
            "stick_fraction_saturation": float(np.mean(fractions)) if fractions else math.nan}


def measure(case: study.Case, window_fraction=WINDOW) -> dict:
    """A case's window means, its Newton iterations and its costs per step."""
    if not case.completed:
        return {"status": case.status, "error": case.last_error}
    drive = case.summary["scene"]["time"]["drive_time"]
    window = (window_fraction[0] * drive, window_fraction[1] * drive)
    out = {"status": case.status}
    for name in ("slip_velocity", "tangential_force", "friction_ratio", "stick_fraction"):
        tau, values = case.drive(name)
        out[name] = time_mean(tau, values, *window)
    out.update(patch_measures(case.folder, case.settle_end, window,
                              case.summary["scene"]["friction"]["coefficient"]))
    newton = case.summary.get("newton", {})
    out["steps"] = newton.get("steps", 0)
    out["iterations_per_step"] = newton.get("mean_iterations_per_step", math.nan)
    out["failed_solves"] = newton.get("failed_solves", 0)
    out["solve_per_step"] = case.timing("per_step")
    out["total_per_step"] = case.timing("wall_per_step")
    out["total"] = case.timing("total")
    return out


def errors(reference: dict, result: dict) -> dict:
    """The errors of a case's means against the reference's (``QUANTITIES``)."""
    out = {}
    for name, kind in QUANTITIES.items():
        ref, value = reference.get(name, math.nan), result.get(name, math.nan)
        scale = abs(ref) if kind == "relative" else 1.0
        out[name] = abs(value - ref) / scale if scale > 0 else math.nan
    return out


def orders(levels, errs) -> dict:
    """Observed order of each quantity's error in the regularisation parameter (nu, or 1/k_t),
    over the levels whose error is above ``FLOOR``."""
    out = {}
    for name in QUANTITIES:
        e = np.array([errs[i][name] for i in range(len(levels))], dtype=float)
        keep = np.isfinite(e) & (e > FLOOR)
        out[name] = observed_order(np.asarray(levels)[keep], e[keep]) if keep.sum() >= 2 \
            else math.nan
    return out


def analyse(results: dict, nus, stiffnesses, gauss_nu: float) -> dict:
    """One scene's report: the reference (exact Coulomb at the stiffest k_t that completed),
    every case's errors against it, and the orders in nu and 1/k_t."""
    exact = [k for k in stiffnesses if results[f"coulomb_kt={k:g}"]["status"] == "completed"]
    ref_name = f"coulomb_kt={exact[-1]:g}" if exact else None
    ref = results[ref_name] if ref_name else {}
    errs = {name: errors(ref, r) for name, r in results.items()}
    errs["gauss_vs_nodal"] = errors(results.get(f"arctan_nu={gauss_nu:g}", {}),
                                    results.get("arctan_gauss", {}))
    softer = exact[:-1]
    return {"reference": ref_name, "nu": [f"{nu:g}" for nu in nus],
            "stick_stiffness": [f"{k:g}" for k in stiffnesses], "cases": results,
            "errors": errs,
            "orders_nu": orders(nus, [errs[f"arctan_nu={nu:g}"] for nu in nus]),
            "orders_stiffness": orders([1.0 / k for k in softer],
                                       [errs[f"coulomb_kt={k:g}"] for k in softer])}


def draw(out: pathlib.Path, report: dict) -> None:
    plt = study.pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(16.0, 4.8), constrained_layout=True)
    colours = dict(zip(QUANTITIES, ("tab:blue", "tab:orange", "tab:green", "tab:red",
                                    "tab:brown", "tab:purple")))
    for scene, rep in report["scenes"].items():
        style = "-" if scene == "default" else "--"
        nus = [float(n) for n in rep["nu"]]
        for name in ("slip_velocity", "friction_ratio", "stick_fraction_saturation",
                     "stick_centre"):
            e = [rep["errors"][f"arctan_nu={nu:g}"][name] for nu in nus]
            axes[0].loglog(nus, np.maximum(e, 1e-12), "o" + style, color=colours[name],
                           label=f"{scene}: {LABELS[name]} (order "
                                 f"{study.fmt(rep['orders_nu'][name], '.2f').strip()})")
        ks = [float(k) for k in rep["stick_stiffness"]][:-1]
        for name in ("slip_velocity", "stick_fraction", "stick_centre"):
            e = [rep["errors"][f"coulomb_kt={k:g}"][name] for k in ks]
            if ks:
                axes[1].loglog(ks, np.maximum(e, 1e-12), "s" + style, color=colours[name],
                               label=f"{scene}: {LABELS[name]}")
        default = rep["default_stiffness"]
        base = rep["cases"].get(f"coulomb_kt={default:g}", {})
        cost = base.get("total_per_step", math.nan)
        axes[2].semilogx(nus, [rep["cases"][f"arctan_nu={nu:g}"].get("total_per_step", math.nan)
                               / cost for nu in nus], "o" + style, color="k",
                         label=f"{scene}: arctan, nodal rule")
        axes[2].axhline(1.0, color="tab:red", ls=style, lw=0.8,
                        label=f"{scene}: exact Coulomb, k_t = {default:g} Pa/m")
    axes[0].set(xlabel=r"$\nu$ (m/s)", ylabel="error against exact Coulomb",
                title="the arctan law (9) against exact Coulomb (stiffest $k_t$)")
    axes[1].set(xlabel=r"stick stiffness $k_t$ (Pa/m)", ylabel="error against the stiffest",
                title="exact Coulomb's own regularisation")
    axes[2].set(xlabel=r"$\nu$ (m/s)", ylabel="wall time per step / exact Coulomb's",
                title="cost (2 ranks)")
    for ax in axes[:2]:
        ax.axhline(FLOOR, color="0.7", lw=0.5)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6.5)
    axes[0].invert_xaxis()
    axes[2].invert_xaxis()
    fig.savefig(out / "regularisation.png", dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    parser = study.arguments(PROG, "The arctan law's regularisation against exact Coulomb.",
                             out="results/regularisation", ranks=None)
    parser.add_argument("--reuse", action="store_true",
                        help="measure the cases already in --out/cases (run none)")
    args = study.parse(parser, argv)
    started = time.perf_counter()
    nus, stiffnesses = NU[args.mode], STIFFNESS[args.mode]
    scenes = {"default": SCENES["default"]} if args.mode == "smoke" else SCENES
    runs = {}
    for scene, extra in scenes.items():
        runs.update(cases_of(scene, [*args.overrides, *DRIVE[args.mode], *extra], nus,
                             stiffnesses, gauss=args.mode != "smoke"))
    scene_of = study.check_scenes(PROG, args.overrides, runs)
    flat = {name.replace("/", "__"): items for name, items in runs.items()}
    if args.reuse:
        out = pathlib.Path(args.out)
        cases = {name: study.read_case(items, out / "cases" / name)
                 for name, items in flat.items()}
    else:
        out = study.prepare_out(PROG, args.out, args.force)
        cases = study.run_all(flat, out / "cases", ranks=args.ranks, width=36)
    report, rows = {"mode": args.mode, "window": WINDOW, "floor": FLOOR, "scenes": {}}, []
    for scene in scenes:
        results = {name.split("__", 1)[1]: measure(case) for name, case in cases.items()
                   if name.startswith(scene + "__")}
        own = scene_of[f"{scene}/coulomb_kt={stiffnesses[0]:g}"]
        rep = report["scenes"][scene] = analyse(results, nus, stiffnesses,
                                                own.friction.regularisation_velocity)
        rep["default_stiffness"] = STICK_STIFFNESS_FACTOR * own.bedding.modulus
        for name, r in results.items():
            rows.append({"scene": scene, "case": name, **{k: r.get(k, math.nan) for k in (
                "status", *MEASURES, "iterations_per_step", "failed_solves", "total_per_step")},
                **{f"error_{k}": rep["errors"][name].get(k, math.nan) for k in QUANTITIES}})
    report["elapsed"] = time.perf_counter() - started
    (out / "regularisation.json").write_text(
        json.dumps(study.finite(report), indent=1, allow_nan=False) + "\n")
    run_folder.write_csv(out / "regularisation.csv", rows, list(rows[0]))
    draw(out, report)
    for scene, rep in report["scenes"].items():
        print(f"\n{scene}: errors against {rep['reference']} (window {WINDOW[0]:g}-"
              f"{WINDOW[1]:g} of the drive; relative for s, F_T, mu; absolute for the patch)")
        print(f"  {'case':>18s} " + " ".join(f"{k[:13]:>13s}" for k in QUANTITIES)
              + f" {'it/step':>8s} {'s/step':>8s}")
        for name, case in rep["cases"].items():
            print(f"  {name:>18s} " + " ".join(study.fmt(rep["errors"][name][k], "13.2e")
                                               for k in QUANTITIES)
                  + f" {study.fmt(case.get('iterations_per_step'), '8.2f')}"
                  + f" {study.fmt(case.get('total_per_step'), '8.4f')}"
                  + ("" if case["status"] == "completed" else f"  {case['status']}"))
        print(f"  {'gauss vs nodal':>18s} " + " ".join(
            study.fmt(rep["errors"]["gauss_vs_nodal"][k], "13.2e") for k in QUANTITIES))
        for what in ("nu", "stiffness"):
            print(f"  {'order in ' + ('nu' if what == 'nu' else '1/k_t'):>18s} " + " ".join(
                study.fmt(rep[f"orders_{what}"][k], "13.2f") for k in QUANTITIES))
        ref = rep["cases"].get(rep["reference"], {})
        print(f"  {'reference values':>18s} " + " ".join(study.fmt(ref.get(k), "13.4g")
                                                       for k in QUANTITIES))
    print(f"\n{PROG}: {len(cases)} cases in {report['elapsed']:.0f} s; {out}/regularisation.csv",
          flush=True)
    print(study.FINISHED, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
