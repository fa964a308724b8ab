"""Friction-induced instability: the steady rolling state under a falling (Stribeck) friction law.

The law is ``friction.law = "stribeck-arctan"``: Eq. (9) with the coefficient
kappa(s) = kappa_k + (kappa_s - kappa_k) exp(-|s| / v_s) (``physics.friction``). Its slope
d(kappa p_n)/d|s| = -(kappa_s - kappa_k) p_n exp(-|s|/v_s) / v_s is negative: where the patch
slides at |s| ~ v_s, friction feeds energy into a motion that increases the slip (a negative
damper), against the Kelvin-Voigt damping and the arctan's positive slope. For each static
coefficient kappa_s (kappa_k fixed) the study computes the steady state at the speed v and the
overspin e (``SteadySolver.at``, as ``studies/steady_stability.py``) and its leading
eigenvalues (``stability.spectrum``), and reports the largest real part of an elastic mode
against the falling slope (kappa_s - kappa_k) / v_s: the onset of the instability is where it
crosses zero.

Cases (coarse mesh 0.02 / 0.01 m, v = 1 m/s, e = 1 %, kappa_k = 0.5, v_s = 0.01 m/s, nu = 1e-4):
kappa_s = 0.5 (Coulomb's arctan law), 0.6, 0.75, 1, 1.5, 2, 3, 3.5, 4, 4.5, 5 (2 min);
``--quick``: 0.5, 0.75, 5.

Writes ``stribeck_stability.csv``, ``stribeck_stability.json`` and ``stribeck_stability.png``
into ``--out`` (default results/stribeck_stability). Serial:

    .venv/bin/python studies/stribeck_stability.py [--quick] [--out DIR] [--force]
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

from fenics_rolling import study  # noqa: E402
from fenics_rolling.run_folder import write_csv  # noqa: E402
from fenics_rolling.scene import SceneError, load_scene  # noqa: E402
from steady_stability import chain, make_parser  # noqa: E402

PROG = "studies/stribeck_stability.py"
KINETIC, STRIBECK_VELOCITY = 0.5, 0.01
STATIC = {"full": (0.5, 0.6, 0.75, 1.0, 1.5, 2.0, 3.0, 3.5, 4.0, 4.5, 5.0),
          "quick": (0.5, 0.75, 5.0)}
POINT = (1.0, 0.01)
BASE = ["mesh.size=0.02", "mesh.tread_size=0.01", "output.probes=[]",
        "friction.law=stribeck-arctan", f"friction.coefficient={KINETIC}",
        f"friction.stribeck_velocity={STRIBECK_VELOCITY}"]
COLUMNS = ("case", "status", "static_coefficient", "falling_slope", "slip_ratio",
           "friction_ratio", "stick_fraction", "growing_elastic", "lead_real", "lead_imag",
           "lead_frequency_hz", "bounce_real", "pitch_real", "steady_s", "eigen_s", "message")


def draw(rows, out):
    plt = study.pyplot()
    ok = [r for r in rows if r["status"] == "ok"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    slope = [r["falling_slope"] for r in ok]
    ax[0].plot(slope, [r["lead_real"] for r in ok], "o-", label="leading elastic mode")
    ax[0].plot(slope, [r["bounce_real"] for r in ok], "s--", label="bounce")
    ax[0].plot(slope, [r["pitch_real"] for r in ok], "^:", label="pitch")
    ax[0].axhline(0.0, color="k", lw=0.6)
    top = 1.5 * max([r["lead_real"] for r in ok if r["lead_imag"] > 1.0] + [1.0])
    for r in ok:                       # a real (non-oscillating) growth off the scale
        if r["lead_real"] > top:
            ax[0].annotate(f"real, +{r['lead_real']:.0f}/s", (r["falling_slope"], top),
                           fontsize=7, ha="center", va="top")
    ax[0].set_ylim(-4.0, top)
    ax[0].set(xlabel=r"falling slope $(\kappa_s - \kappa_k)/v_s$ (s/m)",
              ylabel=r"Re $\lambda$ (1/s)",
              title=f"v = {POINT[0]:g} m/s, overspin {100 * POINT[1]:g} %, "
                    rf"$\kappa_k$ = {KINETIC:g}, $v_s$ = {STRIBECK_VELOCITY:g} m/s")
    ax[0].legend(fontsize=8)
    for r in ok:
        elastic = [m for m in r["modes"] if m["rigid_share"] < 0.5]
        ax[1].plot([m["imag"] / (2 * math.pi) for m in elastic], [m["real"] for m in elastic],
                   "o", ms=4, label=rf"$\kappa_s$ = {r['static_coefficient']:g}")
    ax[1].axhline(0.0, color="k", lw=0.6)
    ax[1].set(xlabel="Im lambda / 2 pi (Hz)", ylabel="Re lambda (1/s)",
              title="the elastic modes computed")
    ax[1].legend(fontsize=7)
    fig.savefig(out / "stribeck_stability.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = make_parser(PROG, __doc__.splitlines()[0], "results/stribeck_stability",
                         "three cases", 16)
    args = parser.parse_args(argv)
    try:
        for static in STATIC["full"]:
            load_scene(None, [*BASE, *args.overrides, f"friction.static_coefficient={static}"])
    except SceneError as err:
        study.fail(PROG, f"scene error: {err}")
    out = study.prepare_out(PROG, args.out, args.force)
    start = time.perf_counter()
    rows = []
    for static in STATIC["quick" if args.quick else "full"]:
        case = chain(f"static{static:g}", "stribeck",
                     [*BASE, *args.overrides, f"friction.static_coefficient={static}"],
                     [POINT], args.modes)
        for r in case:
            r.update(static_coefficient=static,
                     falling_slope=(static - KINETIC) / STRIBECK_VELOCITY)
        rows += case
    write_csv(out / "stribeck_stability.csv", rows, COLUMNS)
    (out / "stribeck_stability.json").write_text(json.dumps(
        dict(point=POINT, kinetic=KINETIC, stribeck_velocity=STRIBECK_VELOCITY, cases=rows,
             wall_s=time.perf_counter() - start), indent=1, default=str))
    draw(rows, out)
    print(f"\n{'kappa_s':>8s} {'slope':>8s} {'F_T/F_N':>8s} {'stick':>6s} {'lead Re':>9s} "
          f"{'f (Hz)':>8s} growing")
    for r in rows:
        print(f"{r['static_coefficient']:8.3g} {r['falling_slope']:8.3g} "
              f"{study.fmt(r.get('friction_ratio'), '8.4f')} "
              f"{study.fmt(r.get('stick_fraction'), '6.2f')} "
              f"{study.fmt(r.get('lead_real'), '9.3f')} "
              f"{study.fmt(r.get('lead_frequency_hz'), '8.2f')} {r.get('growing_elastic', '-')}")
    print(f"{PROG}: {len(rows)} cases in {time.perf_counter() - start:.0f} s; {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
