"""Does the transient model tend to the steady rolling state? (``fenics_rolling.steady``)

1. The steady state at the axle speed v (``--speed``) and Omega = -v/h0 (1 + ``--slip``), h0 the
   static centre height (a driven state), in this process, serially: its moment M and axle
   force F_Z = -F_T, a balanced load.
2. The transient model (``fenics-rolling run``, ``--ranks`` processes) with loads.moment = M,
   loads.axle_force = F_Z and the push time.initial_speed = v, the same mesh and material;
   the late drive's means (last ``--late`` of the drive) against the steady values, and the
   contact patch (p_n, p_t, slip against x - z1, averaged over the late output times) against
   the steady patch.
3. The matrix pencil's leading complex exponentials of F_T, v1, omega and the slip after the
   loads' ramp, on the whole window and on sub-windows (their spread). The run uses
   time.rho_inf = 1 by default (``--rho-inf``): generalised-alpha then has no numerical
   dissipation (energy-conserving in the linear limit), so a fitted rate is the model's.
4. With ``--stability``: the eigenvalues of the linearised motion about the steady state
   (``fenics_rolling.steady.stability``, where it exists) nearest in frequency to the fitted.

Outputs in ``--out``: crosscheck.json, timeseries.png (F_T, slip, omega against the steady
values, with the fit), patch.png, and the transient's run folder ``run/``. ``--run DIR``
reuses a finished run folder of the same loads instead of running one.

Measured (default wheel, mesh 0.02 m, v = 1 m/s, SLIP 0.005 with h0 = 0.293 m, drive 1 s at
1 ms, rho_inf = 1, 2 ranks; late 40 %): F_T and F_N agree to 4e-4 and 3e-4, omega and v1 to
1e-3; the slip ratio differs by 25 % at tread 0.01 m and 11 % at 0.005 m (the two models'
creep curves converge toward each other with the tread's element size), the stick fraction by
8.6 % and 2.9 %, p_n's profile by 3 % and 1 % (L2). After the push the oscillation decays:
-2.50 + 100.9i 1/s (16.1 Hz, damping ratio 0.025) and -1.1 + 55.5i (8.8 Hz), the same at
dt = 0.5 ms and at tread 0.005 m, within 1.5 % (rate) and 0.1 % (frequency) of the
eigenvalues -2.515 + 100.84i and -1.09 + 55.50i of steady.stability. The element-passing
harmonics (101 Hz at tread 0.01 m, 195 Hz at 0.005 m) are forced lines, Re ~ 0. Left: a slow
acceleration (dv1/dt ~ 4e-3 m/s^2, F_T - F_Z ~ 0.9 N/m): the transient's rolling resistance
moment M - F_T h (5.08 N m/m) is below the steady's (5.43).

Measured, unstable (v = 8 m/s, SLIP 0.03, full sliding, F_T/F_N = 0.9996; same mesh, drive
1 s, rho_inf = 1; 1 min 45 s at 1 ms, 2 min at 0.5 ms, 2 ranks): the push starts the wheel
near free rolling, M spins it into full sliding by ~0.15 s (stick fraction 0, friction ratio
1.000; the saturated friction does not pin the slip, which drifts from -0.29 to ~-0.65 m/s
over the growth, v1 from 8.0 to 7.7), and the pitch oscillation grows: the matrix pencil on
[0.15, 0.6] s of the drive (``studies/unstable_growth.py``) gives +2.14/+2.24/+2.36/+2.41/
+2.23/+2.46 + 99.9 ... 100.1i (F_T, F_N, omega, v1, z2, slip) at 1 ms and +2.09 ... +2.59 +
100.0 ... 100.2i at 0.5 ms, the band-passed envelope +2.20 ... +2.47; the eigenvalue +2.347 +
99.92i (the script's ``eig`` lines use the whole drive, where the saturation lowers the rate).
At 0.656 s (both steps) F_N's trough reaches 0: the contact is lost once a period, and the
growth stops at F_N's 16 Hz half-amplitude ~6000-6400 N/m (F_N 0 ... 1.3e4 N/m), omega 1.5 rad/s,
v1 0.33 m/s, z2 3.7 mm: a limit cycle at 96.0 rad/s (15.3 Hz), rate -0.15 on [0.8, 2] s of a
2 s drive (5.5 min), with brief partial sticking at its extremes (stick fraction <= 0.3).
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

from fenics_rolling import run_folder, study  # study first: its ENV is the clean environment



def _local(name):
    """fenics_rolling.steady.<name> of this checkout, also when another checkout's
    fenics_rolling comes first on the path (run so for its steady.stability)."""
    import importlib
    import importlib.util

    try:
        return importlib.import_module(f"fenics_rolling.steady.{name}")
    except ImportError:
        path = pathlib.Path(__file__).resolve().parents[1] / "fenics_rolling" / "steady"
        spec = importlib.util.spec_from_file_location(name, path / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module


xc, fits_ = _local("crosscheck"), _local("crosscheck_fits")

PROG = "steady_crosscheck"
MESH = ("mesh.size=0.02", "mesh.tread_size=0.01")
FIT_SIGNALS = ("tangential_force", "v1", "omega", "slip_velocity")


def arguments() -> argparse.ArgumentParser:
    p = study.in_process(study.Parser(prog=PROG, description=__doc__.splitlines()[0]))
    p.add_argument("--speed", type=float, default=1.0, help="axle speed v (m/s), 1")
    p.add_argument("--slip", type=float, default=0.005,
                   help="Omega = -v/h0 (1 + SLIP): 0.005 (F_T/F_N ~ 0.43 on the default wheel)")
    p.add_argument("--radius", type=float, default=None,
                   help="h0 in the Omega above (m); default: the static centre height")
    p.add_argument("--set", action="append", default=[], dest="overrides",
                   help="scene override for both models (default the coarse mesh "
                        + " ".join(MESH) + ")")
    p.add_argument("--drive-time", type=float, default=1.0)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--rho-inf", type=float, default=1.0)
    p.add_argument("--late", type=float, default=0.4, help="fraction of the drive averaged")
    p.add_argument("--fit-start", type=float, default=0.06,
                   help="the fit starts this long (s) after the drive's start (the ramp: 0.05)")
    p.add_argument("--windows", type=int, default=3)
    p.add_argument("--ranks", type=int, default=2)
    p.add_argument("--run", default=None, help="reuse this finished run folder")
    p.add_argument("--stability", type=int, default=0, metavar="MODES",
                   help="compare the fits with this many eigenvalues of "
                        "fenics_rolling.steady.stability (where it exists)")
    p.add_argument("--out", default="results/steady_crosscheck")
    p.add_argument("--force", action="store_true")
    return p


def steady(overrides, speed, slip, radius=None):
    from mpi4py import MPI

    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady.solver import SteadySolver

    clock = {}
    start = time.perf_counter()
    solver = SteadySolver(load_scene(None, overrides), MPI.COMM_SELF)
    clock["build"] = time.perf_counter() - start
    solver.static()
    h0 = solver.summary()["centre_height"]
    clock["static"] = time.perf_counter() - start - clock["build"]
    omega = -speed / (radius or h0) * (1.0 + slip)
    solver.at(omega, speed)
    clock["at"] = time.perf_counter() - start - clock["build"] - clock["static"]
    summary = solver.summary()
    clock["total"] = time.perf_counter() - start
    return solver, summary, solver.contact_rows(), dict(static_height=h0, Omega=omega,
                                                             timings=clock)


def eigen_comparison(solver, fits, modes):
    """The fitted terms against the eigenvalues of ``fenics_rolling.steady.stability``
    (``modes`` nearest its default target), nearest in frequency (``nearest_eigenvalues``)."""
    from fenics_rolling.steady import stability

    start = time.perf_counter()
    modal, shares, rigid = stability.spectrum(solver, modes)
    out = {"time": time.perf_counter() - start, "source": stability.__file__,
           "tolerance": {"frequency": 0.02, "rate": 0.25},
           "eigenvalues": [{"re": e.value.real, "im": e.value.imag, "rigid_share": sh,
                            "error": e.error} for e, sh in zip(modal, shares)]}
    out["modes"] = fits_.nearest_eigenvalues(fits, [e.value for e in modal], frequency_tol=0.02,
                                          rate_tol=0.25)
    return out


def main(argv=None) -> int:
    args = arguments().parse_args(argv)
    overrides = list(MESH) + list(args.overrides)
    study.check_scenes(PROG, overrides, {})
    out = study.prepare_out(PROG, args.out, args.force, owned=("run",))
    solver, st, rows, info = steady(overrides, args.speed, args.slip, args.radius)
    print(f"steady: M = {st['moment']:.6g} N m/m, F_Z = {st['axle_force']:.6g} N/m, "
          f"F_T/F_N = {st['friction_ratio']:.4f}, s = {st['slip_velocity']:.4g} m/s "
          f"({info['timings']['total']:.1f} s)", flush=True)
    loads = [f"loads.moment={st['moment']!r}", f"loads.axle_force={st['axle_force']!r}",
             f"time.initial_speed={args.speed!r}", f"time.drive_time={args.drive_time!r}",
             f"time.dt={args.dt!r}", f"time.rho_inf={args.rho_inf!r}", "output.every=1",
             "solver.max_iterations=40"]
    folder = pathlib.Path(args.run) if args.run else out / "run"
    if args.run is None:
        case = study.run_case(overrides + loads, folder, ranks=args.ranks)
        if not case.completed:
            study.fail(PROG, f"the transient run {case.status}: {case.last_error}")
        wall = case.wall_time
    else:
        wall = math.nan
    meta = run_folder.read_json(folder / "run.json")
    series = run_folder.read_csv(folder / "timeseries.csv")
    mean, std, drift, window = xc.late_means(series, args.late)
    rel = xc.relative(st, mean)
    resistance = {"steady": st["moment"] - st["tangential_force"] * st["centre_height"],
                  "transient": xc.rolling_resistance(series, window[0], st["moment"],
                                                     solver.scene.bedding.level)}
    patch = run_folder.read_csv(folder / "patch.csv", text_columns=())
    patch_cmp, grid, pt, ps = xc.compare_patch(rows, patch, window[0])
    t_drive, _ = xc.drive(series, "t")
    fits, run_time = {}, meta["scene"]["time"]      # the run's own step (with --run too)
    for name in FIT_SIGNALS:
        t, y = xc.drive(series, name)
        tu, yu = fits_.uniform(t, y, run_time["dt"])
        fits[name] = fits_.fit_decay(tu, yu, t_drive[0] + args.fit_start, tu[-1],
                                  windows=args.windows)
    # the Lagrangian mesh's forcing: tread elements passing the contact, omega N_el / (2 pi)
    elements = len(solver.problem.tread_nodes()[1]) // solver.scene.mesh.degree
    passing = st["rigid_body_angular_velocity"] * elements / (2 * math.pi)
    fits_.element_passing(fits, passing)
    result = {"scene_overrides": overrides, "element_passing_hz": passing,
              "transient_overrides": loads,
              "steady": st, "steady_input": info, "late_window": window,
              "transient_late_mean": mean, "transient_late_std": std,
              "transient_late_drift": drift, "relative": rel,
              "rolling_resistance_moment": resistance,
              "patch": patch_cmp, "fits": fits,
              "timings": {"steady": info["timings"], "transient_wall": wall,
                          "transient_run_json": meta.get("timings", {}),
                          "transient_steps": meta.get("newton", {}).get("steps"),
                          "transient_processes": meta.get("processes"),
                          "transient_dofs": meta.get("dofs")},
              "transient_time": run_time}
    if args.stability:
        result["stability"] = eigen_comparison(solver, fits, args.stability)
    (out / "crosscheck.json").write_text(json.dumps(result, indent=1, default=float))
    xc.figures(out, series, st, fits, pt, ps, grid, window, fits_.reconstruct)
    for col, key in xc.COMPARED.items():
        print(f"  {col:18s} steady {st[key]:+.6g}  transient {mean[col]:+.6g} "
              f"(std {std[col]:.3g}, drift {drift[col]:+.3g}/s)  rel {rel[col]:+.3e}")
    print(f"  element passing {passing:.2f} Hz ({elements} tread elements)")
    print(f"  rolling resistance M - F_T h: steady {resistance['steady']:.4g}, transient "
          f"{resistance['transient']:.4g} N m/m")
    print("  patch rel L2: " + ", ".join(f"{k} {patch_cmp[k]:.3f}" for k in
                                         (*xc.PROFILES, "traction_running_integral")))
    for name, fit in fits.items():
        terms = "; ".join(f"{m['re']:+.2f}{m['im']:+.1f}i ({m['share']:.2f}"
                          + (f", {m['element_passing_harmonic']} x passing" if
                             m["element_passing_harmonic"] else "") + ")"
                          for m in fit["main_terms"][:4])
        d = fit["dominant_followed"]
        lead = fit["leading_without_passing"]
        print(f"  fit {name:16s} {terms}   leading (no passing): "
              + (f"{lead['re']:+.2f}{lead['im']:+.1f}i" if lead else "none"))
        print(f"      {'':16s} dominant over windows: re {d.get('re_mean', math.nan):+.2f}"
              f" ± {d['re_std']:.2f}, im {d.get('im_mean', math.nan):.1f} ± {d['im_std']:.1f}")
    for name, rows in result.get("stability", {}).get("modes", {}).items():
        for r in rows:
            print(f"  eig {name:16s} fit {complex(*r['fitted']):.4g}  eig "
                  f"{complex(*r['eigenvalue']):.4g}  d_f {r['frequency_difference']:.2e} "
                  f"d_re {r['rate_difference']:.2e}  {'agree' if r['agree'] else 'DIFFER'}")
    for name, fit in fits.items():
        if fit["element_passing_terms"]:
            print(f"  element passing in {name}: " + "; ".join(
                f"{e['harmonic']}x {e['re']:+.2f}{e['im']:+.1f}i ({e['share']:.3f})"
                for e in fit["element_passing_terms"]))
    print(f"{PROG}: crosscheck.json, timeseries.png, patch.png in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
