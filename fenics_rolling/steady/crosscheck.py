"""The steady rolling state against the transient (Lagrangian) model that it should be an
equilibrium of (``studies/steady_crosscheck.py``).

The steady solver (``steady.solver``) with the slip as input gives the moment M and the axle
force F_Z = -F_T that hold the state; driven by these (a balanced load) and pushed to the same
speed, the transient model should tend to the same state, or oscillate about it. Measures:

- ``late_means``: the transient's averages over the last part of its drive, of the time
  series' columns that the steady summary has too;
- ``relative``: (transient - steady) / |steady| per quantity;
- ``patch_profiles``, ``profile_difference``: the contact patch (p_n, p_t, slip against
  x - z1), the transient's averaged over its last output times on a common grid, and the
  relative L2 difference of two profiles there;
- ``fit_decay``: the leading complex exponentials of a signal after the push (matrix pencil,
  ``post.exponentials``), on the whole window and on consecutive sub-windows (their spread
  is the estimate's uncertainty).
No dolfinx here: it reads run folders and arrays.
"""

from __future__ import annotations

import math

import numpy as np

from fenics_rolling.post.exponentials import fit_windows, matrix_pencil

#: timeseries.csv column -> steady summary key, for the quantities compared.
COMPARED = {"tangential_force": "tangential_force", "normal_force": "normal_force",
            "slip_velocity": "slip_velocity", "slip_ratio": "slip_ratio",
            "omega": "rigid_body_angular_velocity", "v1": "speed",
            "contact_length": "contact_length", "stick_fraction": "stick_fraction",
            "friction_ratio": "friction_ratio"}
#: patch.csv columns of the profiles compared.
PROFILES = ("pressure", "traction", "slip")
#: steady patch_rows() columns: node, theta, x - z1, y, slip, p_n, p_t, stick.
STEADY_COLUMN = {"pressure": 5, "traction": 6, "slip": 4}


def drive(series: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) of one time-series column over the drive phase."""
    keep = series["phase"] == "drive"
    return series["t"][keep], series[name][keep]


def late_means(series: dict, fraction: float) -> tuple[dict, dict, dict, tuple[float, float]]:
    """Time averages, standard deviations and drifts (the slope of a straight line fitted,
    per s) of the compared columns over the last ``fraction`` of the drive, and that window
    (t0, t1). Time-weighted (trapezoid): the step may halve and grow back."""
    t, _ = drive(series, "t")
    t0 = t[-1] - fraction * (t[-1] - t[0])
    mean, std, drift = {}, {}, {}
    for column in COMPARED:
        tt, y = drive(series, column)
        tt, y = tt[tt >= t0], y[tt >= t0]
        mean[column] = float(np.trapz(y, tt) / np.ptp(tt))
        std[column] = float(np.sqrt(np.trapz((y - mean[column]) ** 2, tt) / np.ptp(tt)))
        drift[column] = float(np.polyfit(tt - tt[0], y, 1)[0])
    return mean, std, drift, (float(t0), float(t[-1]))


def rolling_resistance(series: dict, t0: float, moment: float, level: float = 0.0) -> float:
    """M - <F_T h> over the drive's t >= t0 (h = z2 - level): the transient's rolling
    resistance moment (N m/m), to set against the steady M - F_T h."""
    t, f = drive(series, "tangential_force")
    _, z2 = drive(series, "z2")
    keep = t >= t0
    return float(moment - np.trapz(f[keep] * (z2[keep] - level), t[keep]) / np.ptp(t[keep]))


def relative(steady: dict, transient: dict) -> dict:
    """(transient - steady) / |steady| of the compared quantities."""
    out = {}
    for column, key in COMPARED.items():
        ref = steady[key]
        out[column] = (transient[column] - ref) / abs(ref) if ref != 0.0 else math.nan
    return out


def patch_profiles(patch: dict, t0: float, grid: np.ndarray) -> dict:
    """The transient patch's profiles on ``grid`` (x - z1), each output time's nodal profile
    interpolated there (0 outside its contact) and averaged over the output times >= t0;
    also the mean contact extent and stick fraction (of the nodes) over those times."""
    times = np.unique(patch["t"][patch["t"] >= t0 - 1e-12])
    sums = {name: np.zeros_like(grid) for name in PROFILES}
    front, rear, stick = [], [], []
    for t in times:
        rows = np.abs(patch["t"] - t) < 1e-9
        x = patch["x_rel"][rows]
        order = np.argsort(x)
        x = x[order]
        for name in PROFILES:
            sums[name] += np.interp(grid, x, patch[name][rows][order], left=0.0, right=0.0)
        front.append(x[-1])
        rear.append(x[0])
        stick.append(float(np.mean(patch["stick"][rows])))
    out = {name: sums[name] / max(len(times), 1) for name in PROFILES}
    out.update(times=len(times), front=float(np.mean(front)), rear=float(np.mean(rear)),
               node_stick_fraction=float(np.mean(stick)))
    return out


def steady_profiles(rows: np.ndarray, grid: np.ndarray) -> dict:
    """The steady patch rows (``problem.patch_rows``) as profiles on ``grid``."""
    x = rows[:, 2]
    order = np.argsort(x)
    out = {name: np.interp(grid, x[order], rows[order, STEADY_COLUMN[name]], left=0.0,
                           right=0.0) for name in PROFILES}
    out.update(front=float(x.max()), rear=float(x.min()),
               node_stick_fraction=float(np.mean(rows[:, 7])))
    return out


def profile_difference(reference: np.ndarray, other: np.ndarray, mask=None) -> float:
    """|other - reference|_2 / |reference|_2 on the grid (over ``mask`` if given)."""
    if mask is not None:
        reference, other = reference[mask], other[mask]
    norm = np.linalg.norm(reference)
    return float(np.linalg.norm(other - reference) / norm) if norm > 0 else math.nan


def _rate(lam) -> dict:
    lam = complex(lam)
    return {"re": lam.real, "im": lam.imag, "frequency_hz": lam.imag / (2 * math.pi),
            "damping_ratio": -lam.real / abs(lam) if lam != 0 else math.nan}


def fit_decay(t: np.ndarray, y: np.ndarray, t_start: float, t_end: float, *,
              windows: int = 3, min_frequency_hz: float = 2.0, terms: int = 4,
              rel_tol: float = 1e-4) -> dict:
    """The leading terms of y on [t_start, t_end] (uniform samples): the whole window's fit
    (its ``terms`` largest-share terms of Im >= 0 and frequency >= ``min_frequency_hz``),
    the leading rate of ``windows`` consecutive sub-windows (``fit_windows``) and of windows
    with staggered starts (each the last 2/3 of the window from a later start)."""
    keep = (t >= t_start - 1e-12) & (t <= t_end + 1e-12)
    tt, yy = t[keep], y[keep]
    dt = float(np.median(np.diff(tt)))
    if np.ptp(np.diff(tt)) > 1e-3 * dt:
        raise ValueError("fit_decay: the samples are not uniform (output.every=1, fixed dt)")
    fit = matrix_pencil(yy, dt, rel_tol=rel_tol)
    sel = (fit.rates.imag >= 0) & (fit.rates.imag / (2 * math.pi) >= min_frequency_hz)
    by_share = np.argsort(-fit.shares[sel])[:terms]
    main = [dict(_rate(fit.rates[sel][i]), share=float(fit.shares[sel][i]))
            for i in by_share]
    lead = fit.leading(min_frequency_hz, max_residual=0.2)
    subs = fit_windows(yy, dt, windows, min_frequency_hz=min_frequency_hz, rel_tol=rel_tol)
    staggered = []
    for k in range(windows):
        start = k * len(yy) // (3 * windows)
        f = matrix_pencil(yy[start:start + 2 * len(yy) // 3], dt, rel_tol=rel_tol)
        lam = f.leading(min_frequency_hz, max_residual=0.2)
        staggered.append(complex(math.nan, math.nan) if lam is None else lam)
    # the dominant term followed across the windows: nearest in frequency to the main one
    dominant = complex(main[0]["re"], main[0]["im"]) if main else complex(math.nan, math.nan)
    follow = []
    for k in range(windows):
        a = k * len(yy) // windows
        f = matrix_pencil(yy[a:a + len(yy) // windows], dt, rel_tol=rel_tol)
        ok = (f.rates.imag >= 0) & (f.shares >= 0.05)
        if ok.any() and main:
            near = f.rates[ok][np.argmin(np.abs(f.rates[ok].imag - dominant.imag))]
            follow.append(complex(near))
        else:
            follow.append(complex(math.nan, math.nan))

    def spread(values):
        v = np.array([z for z in values if np.isfinite(z)])
        if v.size == 0:
            return {"values": [], "re_std": math.nan, "im_std": math.nan}
        return {"values": [[z.real, z.imag] for z in v], "re_mean": float(v.real.mean()),
                "im_mean": float(v.imag.mean()), "re_std": float(v.real.std()),
                "im_std": float(v.imag.std())}

    return {"window": [float(tt[0]), float(tt[-1])], "dt": dt, "samples": int(len(yy)),
            "order": int(fit.rates.size), "residual": float(fit.residual),
            "main_terms": main, "leading": None if lead is None else _rate(lead),
            "sub_windows_leading": spread(subs), "staggered_leading": spread(staggered),
            "dominant_followed": spread(follow),
            "model": {"rates": [[z.real, z.imag] for z in fit.rates],
                      "amplitudes": [[a.real, a.imag] for a in fit.amplitudes],
                      "mean": float(np.mean(yy)), "t0": float(tt[0])}}


def nearest_eigenvalues(fits: dict, eigenvalues, *, terms: int = 3, frequency_tol: float = 0.02,
                        rate_tol: float = 0.25) -> dict:
    """Each signal's ``terms`` largest fitted terms against the eigenvalue nearest in
    frequency (Im >= 0): they agree when the frequencies differ by at most ``frequency_tol``
    (relative) and the rates Re lambda by at most ``rate_tol`` (relative to the eigenvalue's)."""
    lam = np.asarray(eigenvalues, dtype=complex)
    lam = lam[lam.imag > 0]
    out = {}
    for name, fit in fits.items():
        rows = []
        for term in fit["main_terms"][:terms]:
            z = complex(term["re"], term["im"])
            e = complex(lam[np.argmin(np.abs(lam.imag - z.imag))])
            d_f = abs(z.imag - e.imag) / e.imag
            d_r = abs(z.real - e.real) / abs(e.real) if e.real else math.inf
            rows.append({"fitted": [z.real, z.imag], "share": term["share"],
                         "eigenvalue": [e.real, e.imag], "frequency_difference": d_f,
                         "rate_difference": d_r,
                         "agree": bool(d_f <= frequency_tol and d_r <= rate_tol)})
        out[name] = rows
    return out


def reconstruct(model: dict, t: np.ndarray) -> np.ndarray:
    """The fitted sum of exponentials (``fit_decay``'s ``model``) at times t."""
    rates = np.array([complex(*r) for r in model["rates"]])
    amps = np.array([complex(*a) for a in model["amplitudes"]])
    tau = np.asarray(t) - model["t0"]
    return model["mean"] + (np.exp(np.outer(tau, rates)) @ amps).real
