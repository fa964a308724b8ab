"""The decaying oscillation after the push: complex exponentials fitted to the transient's
time series (``post.exponentials``' matrix pencil) for ``studies/steady_crosscheck.py``.

- ``uniform``: a column on a uniform grid (a run's steps after a halving land on it);
- ``fit_decay``: the leading terms on a window, and their spread over sub-windows;
- ``element_passing``: marks the terms at harmonics of the tread elements' passing frequency
  omega N_el / (2 pi), the Lagrangian mesh's forcing (an artefact; Re ~ 0);
- ``nearest_eigenvalues``: the fitted terms against the linearised state's eigenvalues;
- ``reconstruct``: the fitted sum at given times (for the figure).
numpy only.
"""

from __future__ import annotations

import math

import numpy as np

from fenics_rolling.post.exponentials import fit_windows, matrix_pencil


def uniform(t, y, dt):
    """y on the uniform grid of step dt from t[0]."""
    grid = t[0] + dt * np.arange(int(round((t[-1] - t[0]) / dt)) + 1)
    return grid, np.interp(grid, t, y)


def element_passing(fits: dict, passing_hz: float, tol: float = 0.01,
                    min_share: float = 0.05) -> None:
    """Mark, in place, each fit's main terms with their harmonic k of ``passing_hz`` (0: none;
    within ``tol`` of k passing_hz), list every term of the whole fit that is one, and give
    the whole fit's leading rate without them (``leading_without_passing``)."""
    def harmonic(frequency_hz):
        k = max(1, round(frequency_hz / passing_hz))
        return k if abs(frequency_hz - k * passing_hz) < tol * k * passing_hz else 0

    for fit in fits.values():
        for term in fit["main_terms"]:
            term["element_passing_harmonic"] = harmonic(term["frequency_hz"])
        fit["element_passing_terms"] = [
            {"harmonic": harmonic(im / (2 * math.pi)), "re": re, "im": im, "share": sh}
            for (re, im), sh in zip(fit["model"]["rates"], fit["model"]["shares"])
            if im > 0 and harmonic(im / (2 * math.pi))]
        # the leading rate (largest Re, share >= min_share, >= 2 Hz) of the other terms
        rest = [complex(re, im) for (re, im), sh in zip(fit["model"]["rates"],
                                                        fit["model"]["shares"])
                if im >= 2 * 2 * math.pi and sh >= min_share and not harmonic(im / (2 * math.pi))]
        fit["leading_without_passing"] = (_rate(max(rest, key=lambda z: z.real)) if rest
                                          else None)


def _rate(lam) -> dict:
    lam = complex(lam)
    return {"re": lam.real, "im": lam.imag, "frequency_hz": lam.imag / (2 * math.pi),
            "damping_ratio": -lam.real / abs(lam) if lam != 0 else math.nan}


def fit_decay(t: np.ndarray, y: np.ndarray, t_start: float, t_end: float, *,
              windows: int = 3, min_frequency_hz: float = 2.0, min_share: float = 0.05,
              terms: int = 4, rel_tol: float = 1e-4) -> dict:
    """The leading terms of y on [t_start, t_end] (uniform samples): the whole window's fit
    (its ``terms`` largest-share terms of Im >= 0 and frequency >= ``min_frequency_hz``) and
    its ``Fit.leading`` (largest Re among the terms of share >= ``min_share``: the terms of
    ~1 % share of a 40-term fit come and go from window to window); then, on ``windows``
    consecutive sub-windows and on as many staggered ones (the last 2/3 of the window from a
    later start each), the leading rate and the term nearest in frequency to the whole
    window's dominant one (``dominant_followed``: its spread is the estimate's); and
    ``fit_windows``' own leading rates (share >= 1 %) on the consecutive sub-windows."""
    keep = (t >= t_start - 1e-12) & (t <= t_end + 1e-12)
    tt, yy = t[keep], y[keep]
    dt = float(np.median(np.diff(tt)))
    if np.ptp(np.diff(tt)) > 1e-3 * dt:
        raise ValueError("fit_decay: the samples are not uniform (output.every=1, fixed dt)")
    nan = complex(math.nan, math.nan)

    def fit(part):
        f = matrix_pencil(part, dt, rel_tol=rel_tol)
        lead = f.leading(min_frequency_hz, min_share=min_share, max_residual=0.2)
        return f, nan if lead is None else lead

    whole, lead = fit(yy)
    sel = (whole.rates.imag >= 0) & (whole.rates.imag / (2 * math.pi) >= min_frequency_hz)
    by_share = np.argsort(-whole.shares[sel])[:terms]
    main = [dict(_rate(whole.rates[sel][i]), share=float(whole.shares[sel][i]))
            for i in by_share]
    dominant = complex(main[0]["re"], main[0]["im"]) if main else nan
    n = len(yy)
    parts = [yy[k * n // windows:(k + 1) * n // windows] for k in range(windows)]
    parts += [yy[k * n // (3 * windows):k * n // (3 * windows) + 2 * n // 3]
              for k in range(windows)]
    leads, follow = [], []
    for part in parts:
        f, lam = fit(part)
        leads.append(lam)
        ok = (f.rates.imag >= 0) & (f.shares >= min_share)
        follow.append(complex(f.rates[ok][np.argmin(np.abs(f.rates[ok].imag - dominant.imag))])
                      if ok.any() and main else nan)

    def spread(values):
        v = np.array([z for z in values if np.isfinite(z)])
        if v.size == 0:
            return {"values": [], "re_std": math.nan, "im_std": math.nan}
        return {"values": [[z.real, z.imag] for z in v], "re_mean": float(v.real.mean()),
                "im_mean": float(v.imag.mean()), "re_std": float(v.real.std()),
                "im_std": float(v.imag.std())}

    return {"window": [float(tt[0]), float(tt[-1])], "dt": dt, "samples": int(n),
            "order": int(whole.rates.size), "residual": float(whole.residual),
            "main_terms": main, "leading": None if not np.isfinite(lead) else _rate(lead),
            "windows_leading": spread(leads), "dominant_followed": spread(follow),
            # post.exponentials.fit_windows as it is (its leading: share >= 1 %)
            "fit_windows_leading": spread(fit_windows(yy, dt, windows, rel_tol=rel_tol,
                                                      min_frequency_hz=min_frequency_hz)),
            "model": {"rates": [[z.real, z.imag] for z in whole.rates],
                      "amplitudes": [[a.real, a.imag] for a in whole.amplitudes],
                      "shares": [float(x) for x in whole.shares],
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
