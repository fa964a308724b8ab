"""Are the contact vibrations physical? Their spectrum under refinement, and a verdict per peak.

For each scene the study runs a reference case and families that each change one parameter of
the method: the time step dt (four levels), the mesh (three levels, the tread's size with it),
the friction's regularisation nu (three, toward smaller values), the integrator's numerical
damping (rho_inf = 1, 0.8, 0.5 and the dissipative Newmark at the scene's rho_inf) and the
model kind. Every
run's spectra (``post.vibrations``: F_N, F_T, mu, the rigid-body slip s on the force level,
the probes' velocities) are read against the reference's peaks, and each peak gets a verdict
(``post.peak_verdicts``): physical (it stays in every family and lies on a mode of the wheel or
on a forcing frequency) or numerical (it follows dt or h, or it vanishes when a parameter of
the method changes). The wheel's modes are those of the settled wheel with and without the
friction holding its patch (``steady.rest_modes``) and, for the driven scene, those of its
steady rolling state (``steady.stability``).

Scenes: ``default`` (the paper's Fig. 2 regime: a slow drive with the friction nearly
saturated) and ``driven`` (the paper's "vibrations are enforced with higher speed": the wheel
rolling at 2 m/s under the moment and axle force of its steady state at 0.5 % overspin, so
that it has a state to tend to). ``--quick``: the default scene only, a 0.75 s drive, three
levels per family. ``--smoke`` (the tests): a forced case (a harmonic axle force of 50 Hz on a
wheel at rest, rho_inf = 1, coarse mesh, 0.22 s drive) over three time steps, no mode solve.

Writes into ``--out`` (default results/vibrations): ``vibrations.json`` (every peak with its
evidence), ``verdicts.csv`` (the table), ``spectra_<scene>.png`` (F_T's spectra overlaid per
family, verdicts marked) and ``spectrogram_<scene>.png``. Run it as
``.venv/bin/python studies/vibrations.py [--quick]`` (cases on 2 MPI ranks each).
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
from fenics_rolling.post import peak_verdicts, vibrations  # noqa: E402

PROG = "studies/vibrations.py"
#: The driven scene's state: speed (m/s) and slip ratio of its steady state.
DRIVEN = (2.0, -0.005)
SMOKE_BASE = ["mesh.size=0.02", "mesh.tread_size=0.02", "time.settle_time=0.08",
              "loads.ramp_time=0.04", "time.drive_time=0.22", "loads.moment=0",
              "loads.axle_force=0", "loads.axle_force_amplitude=500",
              "loads.axle_force_frequency=50", "time.rho_inf=1", "time.dt=2e-3"]
#: Families: name -> (scene key(s), levels); the reference's value is the scene's own.
FULL = {"dt": [4e-3, 2e-3, 1e-3, 5e-4],
        "h": [(0.018, 0.009), (0.012, 0.006), (0.008, 0.004)],
        "nu": [1e-4, 3e-5, 1e-5],
        "rho_inf": [1.0, 0.8, 0.5, "newmark"],
        "kind": ["nonlinear", "linear-corotational"]}
QUICK = {"dt": [4e-3, 2e-3, 1e-3], "h": [(0.024, 0.012), (0.018, 0.009), (0.012, 0.006)],
         "nu": [1e-4, 3e-5, 1e-5], "rho_inf": [1.0, 0.8, 0.5]}
SMOKE = {"dt": [2e-3, 1e-3, 5e-4]}
#: Modes of the wheel computed per source: the slow end of the spectrum up to ~100 Hz on the
#: default wheel (12 reached only 45 Hz with the patch held).
MODES = 24
#: The segments on which a peak's decay rate is fitted, as a fraction of the window.
DECAY_SEGMENT = 0.25
#: Signals whose peaks are judged.
SIGNALS = ("normal_force", "tangential_force", "friction_ratio", "slip_velocity",
           "probe0_dvx", "probe0_dvy", "probe1_dvx", "probe2_dvx")


def level_overrides(family: str, value) -> list[str]:
    if family == "dt":
        return [f"time.dt={value}"]
    if family == "h":
        return [f"mesh.size={value[0]}", f"mesh.tread_size={value[1]}"]
    if family == "nu":
        return [f"friction.regularisation_velocity={value}"]
    if family == "rho_inf":
        return (["time.integrator=newmark"] if value == "newmark"
                else ["time.integrator=generalized-alpha", f"time.rho_inf={value}"])
    return [f"model.kind={value}"]


def parameter(family: str, value):
    """The number a family's level is compared by: the tread's size for h, the value for
    dt and nu; a label (Newmark, a model kind) as it is."""
    if family == "h":
        return value[1]
    return value


def reference_value(family: str, scene):
    return {"dt": scene.time.dt, "h": (scene.mesh.size, scene.mesh.tread_size),
            "nu": scene.friction.regularisation_velocity,
            "rho_inf": scene.time.rho_inf if scene.time.integrator != "newmark" else "newmark",
            "kind": scene.model.kind}[family]


def driven_overrides(overrides) -> list[str]:
    """The driven scene: the moment and axle force of the steady state at ``DRIVEN``."""
    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady.solver import SteadySolver

    v, slip = DRIVEN
    scene = load_scene(None, [*overrides, f"steady.speed={v}", f"steady.slip_ratio={slip}"])
    s = SteadySolver(scene).solve(scene.steady)
    return [f"time.initial_speed={v}", f"loads.moment={s['moment']:.6g}",
            f"loads.axle_force={s['axle_force']:.6g}"]


def wheel_modes(base_overrides, driven: bool) -> dict[str, list[tuple[float, float]]]:
    """{source: [(frequency (Hz), Re lambda (1/s))]}: the settled wheel with and without
    friction, and for the driven scene its steady rolling state's modes."""
    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady import rest_modes, stability
    from fenics_rolling.steady.solver import SteadySolver

    scene = load_scene(None, base_overrides)
    solver = rest_modes.settled(scene)
    modes = {"rest, stuck patch": [(m["frequency_hz"], m["real"]) for m in
                                   rest_modes.rest_modes(solver, MODES)],
             "rest, free patch": [(m["frequency_hz"], m["real"]) for m in
                                  rest_modes.rest_modes(solver, MODES, friction=False)]}
    if driven:
        v, slip = DRIVEN
        scene = load_scene(None, [*base_overrides, f"steady.speed={v}",
                                  f"steady.slip_ratio={slip}"])
        steady = SteadySolver(scene)
        steady.solve(scene.steady)
        modal, shares, _ = stability.spectrum(steady, MODES)
        modes["steady rolling"] = [(e.frequency_hz, e.value.real) for e, s in
                                   zip(modal, shares) if s < stability.NEUTRAL_SHARE]
    return modes


def judge(scene_name, cases, plan, reference_name, modes, forcing):
    """(verdicts on the reference's peaks in every signal (see ``post.peak_verdicts``), the
    reference's analysis, every case's analysis); no verdicts if the reference failed."""
    ref = cases[reference_name]
    if not ref.completed:
        print(f"  note: {reference_name} did not complete ({ref.status}): no verdicts for "
              f"{scene_name}")
        return [], None, {}
    ref_run = run_folder.load(ref.folder)
    result = vibrations.analyse(ref_run)
    res, lines = result["resolution"], result["lines"]
    # the slowest mode the verdicts need (a free patch's near-zero turn, < 1 Hz, is rigid)
    why = peak_verdicts.refusal(res, [f for m in modes.values() for f, _ in m if f >= 1.0])
    if why:
        print(f"  refused: {scene_name}: {why}")
        return [], None, {}
    ref_signals = vibrations.signals(ref_run, result["window"])
    spectra = {name: result if name == reference_name else
               vibrations.analyse(run_folder.load(c.folder), result["window"], result["segment"])
               if c.completed else None for name, c in cases.items()}
    found = {}          # (case, signal): the level's peaks, detected once

    def level_peaks(case_name, signal):
        if (case_name, signal) not in found:
            sig = spectra[case_name]["signals"].get(signal)
            found[case_name, signal] = peak_verdicts.level_peaks(sig["spectrum"]) if sig \
                else []
        return found[case_name, signal]

    for name, c in cases.items():
        if not c.completed:
            print(f"  note: {name} did not complete ({c.status}): left out of its family")
    verdicts = []
    for signal in SIGNALS:
        if signal not in result["signals"]:
            continue
        families = {}
        for family, levels in plan.items():
            rows, ref_param = [], None
            kept = {}           # the dt family: one level per step taken
            for value, case_name in levels:
                if spectra.get(case_name) is None:       # did not complete: no evidence
                    continue
                a = spectra[case_name]
                # the step the run took (a failed step is halved and may stay so)
                par = a["lines"].get("dt", value) if family == "dt" else parameter(family,
                                                                                   value)
                row = (par, case_name)
                if case_name == reference_name:
                    ref_param = par
                if family != "dt":
                    rows.append(row)
                    continue
                # a level that stepped at another level's step repeats it: keep the run that
                # asked for that step (the reference above all)
                asked = 2 if case_name == reference_name else int(abs(par - value) < 1e-12)
                key = round(par, 12)
                if key not in kept or asked > kept[key][0]:
                    kept[key] = (asked, row)
            if family == "dt":
                rows = [row for _, row in kept.values()]
            families[family] = {"parameter": family, "reference": ref_param,
                                "levels": [(par, level_peaks(name, signal))
                                           for par, name in rows]}
        peaks = result["signals"][signal]["peaks"][:6]
        t, y, _ = ref_signals[signal]
        for peak in peaks:
            others = [p["frequency"] for p in peaks if p is not peak]
            v = peak_verdicts.verdict(dict(peak, signal=signal), families, res,
                                      modes={k: [f for f, _ in m] for k, m in modes.items()},
                                      forcing=forcing, nyquist=lines["nyquist"], others=others)
            # its decay over the window against the nearest mode's Re lambda
            v["decay_rate"] = vibrations.decay_rate(t, y, peak["frequency"],
                                                    DECAY_SEGMENT * (t[-1] - t[0]))
            near = [(abs(f - peak["frequency"]), f, re, k) for k, m in modes.items()
                    for f, re in m]
            if near:
                _, f, re, k = min(near)
                v["nearest_mode"] = {"source": k, "frequency_hz": f, "real": re}
            v["scene"] = scene_name
            verdicts.append(v)
    return verdicts, result, spectra


def floor(analysis, band) -> dict:
    """The RMS of the amplitude spectra of F_N and F_T over a band of frequencies (Hz) above
    the wheel's strong modes: the broadband floor (the discrete tread's content), by signal."""
    if not analysis:
        return {}
    out = {}
    for name in ("normal_force", "tangential_force"):
        spec = analysis["signals"][name]["spectrum"]
        inside = (spec.frequency >= band[0]) & (spec.frequency <= band[1])
        out[name] = float(np.sqrt(np.mean(spec.amplitude[inside] ** 2)))
    return out


def group(verdicts, resolution) -> list[dict]:
    """One row per frequency: the verdict of the signal where the peak is strongest relative
    to that signal's largest peak; the signals it shows in."""
    rows = []
    for v in sorted(verdicts, key=lambda v: v["frequency"]):
        for row in rows:
            if abs(row["frequency"] - v["frequency"]) <= peak_verdicts.tolerance(
                    row["frequency"], resolution) and row["scene"] == v["scene"]:
                row["signals"].append(v["signal"])
                row["all"].append(v)
                break
        else:
            rows.append({"scene": v["scene"], "frequency": v["frequency"],
                         "signals": [v["signal"]], "all": [v]})
    for row in rows:
        best = max(row["all"], key=lambda v: v["relative"])
        row.update(frequency=best["frequency"], relative=best["relative"],
                   decay_rate=best.get("decay_rate"), nearest_mode=best.get("nearest_mode"),
                   verdict=best["verdict"], match=best["match"],
                   coverage=best.get("coverage", math.nan),
                   strongest=best["signal"], evidence=best["evidence"],
                   verdicts=sorted({v["verdict"] for v in row["all"]}))
        del row["all"]
    return rows


def draw(out, scene_name, plan, spectra, rows, lines, modes, signal="tangential_force"):
    plt = study.pyplot()
    fams = list(plan)
    fig, axes = plt.subplots(len(fams), 1, figsize=(9, 2.6 * len(fams)), squeeze=False)
    for ax, family in zip(axes[:, 0], fams):
        for value, name in plan[family]:
            a = spectra.get(name)
            if a and signal in a["signals"]:
                sp = a["signals"][signal]["spectrum"]
                ax.semilogy(sp.frequency, sp.amplitude, lw=0.8, label=f"{family} = {value}")
        for row in rows:
            colour = "tab:green" if row["verdict"].startswith("physical") else \
                "tab:red" if row["verdict"].startswith("numerical") else "tab:gray"
            ax.axvline(row["frequency"], color=colour, lw=0.6, ls="--")
        for k, freqs in enumerate(modes.values()):      # one row of triangles per source
            ax.plot([f for f, _ in freqs], [0.04 + 0.06 * k] * len(freqs), ls="none", marker="^",
                    color=("k", "tab:purple", "tab:brown")[k % 3], ms=4,
                    transform=ax.get_xaxis_transform())
        ax.axvline(lines["nyquist"], color="k", lw=0.8, ls=":")
        band = lines.get("node_passing_band")       # the tread nodes' line, folded
        if band and all(math.isfinite(x) for x in band):
            ax.axvspan(band[0], max(band[1], band[0] + 0.5), color="tab:orange", alpha=0.15,
                       lw=0)
        ax.set_xlim(0, 1.05 * lines["nyquist"])
        ax.set_ylabel(f"|F_T| ({'N/m'})")
        ax.legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(f"{scene_name}: F_T per family (dashed: peaks, green physical, red "
                         "numerical; triangles: modes, " + ", ".join(modes) + "; dotted: "
                         "Nyquist; shaded: the tread nodes' passing band, folded below it)",
                         fontsize=8)
    axes[-1, 0].set_xlabel("frequency (Hz)")
    fig.tight_layout()
    fig.savefig(out / f"spectra_{scene_name}.png", dpi=100)
    plt.close(fig)


def draw_spectrogram(out, scene_name, folder):
    plt = study.pyplot()
    run = run_folder.load(folder)
    t, y, _ = vibrations.signals(run, probes=False)["tangential_force"]
    mid, freq, amp = vibrations.spectrogram(t, y, segment=0.12)
    fig, ax = plt.subplots(figsize=(8, 4))
    mesh = ax.pcolormesh(mid, freq, np.log10(amp.T + 1e-12), shading="auto")
    fig.colorbar(mesh, label="log10 |F_T| (N/m)")
    ax.set_ylim(0, min(200.0, freq[-1]))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(f"{scene_name}: spectrogram of F_T over the drive (0.12 s segments)")
    fig.tight_layout()
    fig.savefig(out / f"spectrogram_{scene_name}.png", dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = study.arguments(PROG, "Spectra of the contact vibrations under refinement.",
                             out="results/vibrations", ranks=None)
    parser.add_argument("--no-modes", action="store_true",
                        help="skip the wheel's eigen-solves (verdicts then match forcing only)")
    parser.add_argument("--reuse", action="store_true",
                        help="judge the cases already in --out/cases (run none; the wheel's "
                             "modes from --out/vibrations.json if there)")
    args = study.parse(parser, argv)
    started = time.perf_counter()
    families = {"smoke": SMOKE, "quick": QUICK, "full": FULL}[args.mode]
    scenes = {"forced": SMOKE_BASE} if args.mode == "smoke" else {"default": []}
    if args.mode == "full":
        scenes["driven"] = None              # its loads come from a steady solve
    study.check_scenes(PROG, args.overrides, {})
    runs, plans, scene_of = {}, {}, {}
    for scene_name, base in scenes.items():
        base = [*args.overrides, *(base or [])]
        if scene_name == "driven":
            base = [*args.overrides, *driven_overrides(args.overrides)]
        if args.mode == "quick":
            base.append("time.drive_time=0.75")
        scenes[scene_name] = base
        scene = scene_of[scene_name] = study.check_scenes(PROG, [], {scene_name: base})[
            scene_name]
        ref_name = f"{scene_name}/reference"
        runs[ref_name] = base
        plan = {}
        for family, levels in families.items():
            ref = reference_value(family, scene)
            rows = []
            for value in levels:
                same = value == ref or (family == "h" and tuple(value) == tuple(ref))
                label = "_".join(map(str, value)) if isinstance(value, tuple) else value
                name = ref_name if same else f"{scene_name}/{family}={label}"
                if not same:
                    runs[name] = [*base, *level_overrides(family, value)]
                rows.append((value, name))
            if ref_name not in [n for _, n in rows]:
                rows.append((ref, ref_name))
            plan[family] = rows
        plans[scene_name] = plan
    study.check_scenes(PROG, args.overrides, runs)
    out = pathlib.Path(args.out) if args.reuse else study.prepare_out(PROG, args.out,
                                                                       args.force)
    modes = {}
    earlier = out / "vibrations.json"
    if args.reuse and earlier.exists():         # the modes of the earlier judging
        modes = {k: v["modes"] for k, v in json.loads(earlier.read_text())["scenes"].items()}
        if set(modes) != set(scenes):
            print(f"  note: {earlier} holds the modes of {sorted(modes)}, not of "
                  f"{sorted(scenes)}: those without are judged without modes")
    elif not (args.no_modes or args.mode == "smoke"):
        for scene_name, base in scenes.items():
            modes[scene_name] = wheel_modes(base, scene_name == "driven")
            print(f"  wheel modes of {scene_name}: " + "; ".join(
                f"{k}: " + ", ".join(f"{f:.1f}" for f, _ in v[:6]) for k, v in
                modes[scene_name].items()), flush=True)
    flat = {name.replace("/", "__"): items for name, items in runs.items()}
    if args.reuse:
        cases = {name: _Finished(out / "cases" / name) for name in flat}
    else:
        cases = study.run_all(flat, out / "cases", ranks=args.ranks, width=48,
                              drop=("patch.csv",))
    cases = {name.replace("__", "/"): case for name, case in cases.items()}
    table, report = [], {"mode": args.mode, "scenes": {}}
    for scene_name, base in scenes.items():
        sc = scene_of[scene_name]
        forcing = ([sc.loads.axle_force_frequency] if sc.loads.axle_force_amplitude else [])
        mine = {n: c for n, c in cases.items() if n.startswith(scene_name + "/")}
        verdicts, ref, spectra = judge(scene_name, mine, plans[scene_name],
                                       f"{scene_name}/reference", modes.get(scene_name, {}),
                                       forcing)
        if ref is None:
            continue
        for v in verdicts:
            top = ref["signals"][v["signal"]]["peaks"][0]["amplitude"]
            v["relative"] = v["amplitude"] / top
        rows = group(verdicts, ref["resolution"])
        table += rows
        report["scenes"][scene_name] = {
            "overrides": base, "window": ref["window"], "resolution": ref["resolution"],
            "lines": ref["lines"], "modes": modes.get(scene_name, {}), "verdicts": verdicts,
            "band_coverage": max((v["coverage"] for v in verdicts), default=0.0),
            "rows": rows, "cases": {n: {"status": c.status, "wall_time": c.wall_time,
                                        "dt_taken": (spectra.get(n) or {"lines": {}})[
                                            "lines"].get("dt")} for n, c in mine.items()}}
        band = (0.3 * ref["lines"]["nyquist"], 0.8 * ref["lines"]["nyquist"])
        report["scenes"][scene_name]["floor_band"] = band
        for n, c in report["scenes"][scene_name]["cases"].items():
            c["floor"] = floor(spectra.get(n), band)
            asked = dict(item.split("=", 1) for item in runs[n]).get("time.dt")
            if c["dt_taken"] and asked and abs(c["dt_taken"] - float(asked)) > 1e-12:
                print(f"  note: {n} asked time.dt = {asked} s and stepped at "
                      f"{c['dt_taken']:.3g} s (failed steps halved): judged at that step")
        draw(out, scene_name, plans[scene_name], spectra, rows, ref["lines"],
             modes.get(scene_name, {}))
        draw_spectrogram(out, scene_name, cases[f"{scene_name}/reference"].folder)
    report["elapsed"] = time.perf_counter() - started
    (out / "vibrations.json").write_text(
        json.dumps(study.finite(report), indent=1, default=_plain, allow_nan=False) + "\n")
    csv_rows = [{"scene": r["scene"], "frequency_hz": r["frequency"],
                 "relative_amplitude": r["relative"], "verdict": r["verdict"],
                 "match": "; ".join(r["match"]), "band_coverage": r["coverage"],
                 "strongest_in": r["strongest"],
                 "decay_rate": r["decay_rate"],
                 "mode_real": (r["nearest_mode"] or {}).get("real", math.nan),
                 "signals": " ".join(r["signals"]),
                 **{f"{fam}_finest_change": r["evidence"][fam]["finest_change"]
                    for fam in r["evidence"]},
                 **{f"{fam}_order": r["evidence"][fam]["observed_order"]
                    for fam in r["evidence"]}} for r in table]
    run_folder.write_csv(out / "verdicts.csv", csv_rows,
                         list(csv_rows[0]) if csv_rows else ["scene"])
    print(f"\n{'scene':8s} {'f (Hz)':>8s} {'rel':>6s}  {'verdict':44s} match / strongest in")
    for r in table:
        print(f"{r['scene']:8s} {r['frequency']:8.2f} {r['relative']:6.3f}  {r['verdict']:44s} "
              f"{'; '.join(r['match']) or '-'} / {r['strongest']}")
    for scene_name, rep in report["scenes"].items():
        lo, hi = rep["floor_band"]
        print(f"\n{scene_name}: broadband floor of F_T, RMS of its spectrum over {lo:.0f}-"
              f"{hi:.0f} Hz (N/m): " + ", ".join(
                  f"{n.split('/')[1]} {c['floor'].get('tangential_force', math.nan):.3g}"
                  for n, c in rep["cases"].items()))
    print(f"\n{PROG}: {len(cases)} cases in {report['elapsed']:.0f} s; {out}/verdicts.csv",
          flush=True)
    print(study.FINISHED, flush=True)
    return 0


class _Finished:
    """A case folder of an earlier run of the study (``--reuse``)."""

    def __init__(self, folder):
        self.folder = folder
        meta = run_folder.read_json(folder / run_folder.SUMMARY)
        self.status = meta.get("status", "missing")
        self.completed = self.status == "completed"
        self.wall_time = meta.get("timings", {}).get("total", math.nan)


def _plain(value):
    """numpy scalars as Python numbers (json's ``default``)."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(type(value))


if __name__ == "__main__":
    raise SystemExit(main())
