"""The growing pitch oscillation of a fully sliding wheel in the transient model: fits of a
``studies/steady_crosscheck.py`` run folder's drive on chosen windows (the growth before the
contact is lost), against an eigenvalue.

For each window [a, b] (s after the drive's start) and each signal: the matrix pencil's
(``steady.crosscheck_fits.fit_decay``) dominant term near the pitch frequency and its spread
over sub-windows; and an independent envelope rate: the signal band-passed about the pitch
frequency (FFT mask, +-30 %), its peak-to-peak per period, a straight line through the log of
one-period windows' extremes (every half period). Also the lift-off (first step with F_N = 0) and the amplitude at
which the growth stops.

    python studies/unstable_growth.py RUN_FOLDER [--window 0.15 0.6] ... [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from fenics_rolling import run_folder
from fenics_rolling.steady import crosscheck_fits as fits_

SIGNALS = ("tangential_force", "normal_force", "omega", "v1", "z2", "slip_velocity")


def envelope_rate(t, y, omega_pitch, band=0.3):
    """The growth rate of y's band (omega_pitch (1 +- band)) from the log of its
    one-period windows' half peak-to-peak: (rate, amplitudes at the period centres, their times)."""
    y = y - np.mean(y)
    n = len(y)
    dt = t[1] - t[0]
    w = 2 * np.pi * np.fft.rfftfreq(n, dt)
    spec = np.fft.rfft(y)
    spec[(w < omega_pitch * (1 - band)) | (w > omega_pitch * (1 + band))] = 0.0
    yb = np.fft.irfft(spec, n)
    period = 2 * np.pi / omega_pitch
    k = max(1, int(round(period / dt)))
    times, amps = [], []
    for s in range(k // 2, n - k - k // 2, max(1, k // 2)):  # one period, every half period,
        # skipping half a period at either end (the mask's leakage)
        seg = yb[s:s + k]
        times.append(t[s] + 0.5 * k * dt)
        amps.append(0.5 * (seg.max() - seg.min()))
    times, amps = np.array(times), np.array(amps)
    rate = np.polyfit(times, np.log(amps), 1)[0] if len(times) > 2 else math.nan
    return float(rate), amps, times


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("--window", nargs=2, type=float, action="append")
    p.add_argument("--pitch", type=float, default=99.9, help="the eigenvalue's Im (rad/s)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    windows = args.window or [[0.15, 0.6]]
    s = run_folder.read_csv(pathlib.Path(args.run) / "timeseries.csv")
    dt = run_folder.read_json(pathlib.Path(args.run) / "run.json")["scene"]["time"]["dt"]
    drive = np.array(s["phase"]) == "drive"
    t_all = np.array(s["t"], float)[drive]
    t0 = t_all[0]
    fn = np.array(s["normal_force"], float)[drive]
    lift = t_all[fn <= 0]
    out = {"run": args.run, "dt": dt, "drive_start": float(t0),
           "lift_off": float(lift[0] - t0) if lift.size else None, "windows": []}
    print(f"{args.run}: dt {dt}, first F_N = 0 at {out['lift_off']} s after the drive's start")
    for a, b in windows:
        rec = {"window": [a, b], "signals": {}}
        for name in SIGNALS:
            tu, yu = fits_.uniform(t_all, np.array(s[name], float)[drive], dt)
            fit = fits_.fit_decay(tu, yu, t0 + a, t0 + b, windows=3)
            keep = (tu >= t0 + a - 1e-12) & (tu <= t0 + b + 1e-12)
            env, amps, times = envelope_rate(tu[keep], yu[keep], args.pitch)
            # the whole window's term nearest the pitch frequency (share >= 5 %)
            terms = [m for m in fit["main_terms"] if m["share"] >= 0.05]
            near = min(terms, key=lambda m: abs(m["im"] - args.pitch)) if terms else None
            d = fit["dominant_followed"]
            rec["signals"][name] = {"nearest_pitch": near, "dominant_followed": d,
                                    "main_terms": fit["main_terms"], "envelope_rate": env,
                                    "envelope_first_last": [float(amps[0]), float(amps[-1])]}
            print(f"  [{a:.2f}, {b:.2f}] {name:16s} pencil "
                  + (f"{near['re']:+.3f}{near['im']:+.2f}i (share {near['share']:.2f})"
                     if near else "none")
                  + f"  windows {d.get('re_mean', math.nan):+.2f} ± {d['re_std']:.2f},"
                    f" {d.get('im_mean', math.nan):.1f} ± {d['im_std']:.1f}"
                  + f"  envelope {env:+.3f} 1/s (half-amplitude {amps[0]:.4g} -> {amps[-1]:.4g})")
        out["windows"].append(rec)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
