"""The growth rates in a time series: a sum of complex exponentials fitted by the matrix pencil
method (Hua & Sarkar 1990; the SVD form of Sarkar & Pereira 1995).

The transient run's answer to "is the rolling state stable" is the rate lambda of its slowest
decaying (or fastest growing) oscillation, to compare with the eigenvalues of the linearised
state (``fenics_rolling.steady.eigen``). A uniformly sampled y_k = sum_i a_i z_i^k, with
z_i = exp(lambda_i dt), makes the Hankel matrix Y[j, l] = y_(j+l) of rank equal to the number
of terms, and its row space shift-invariant: with W the leading right singular vectors, the
rows 1.. of W are the rows ..-1 times a matrix whose eigenvalues are the z_i. The SVD's
truncation filters the noise (the pencil L between N/3 and N/2 comes near the Cramer-Rao
bound); the amplitudes follow by least squares. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Fit:
    """y(t_k) - mean ~ sum_i amplitudes[i] exp(rates[i] t_k), t_k = k dt from the window's
    start; the terms sorted by decreasing Re rate (a conjugate pair: Im >= 0 first)."""

    rates: np.ndarray
    """The complex rates lambda_i (1/s); |Im| below the Nyquist pi/dt."""
    amplitudes: np.ndarray
    """The complex amplitudes a_i at the window's start."""
    shares: np.ndarray
    """Each term's RMS over the window relative to the (detrended) signal's RMS."""
    residual: float
    """The reconstruction's RMS error relative to the (detrended) signal's RMS: ~ the noise
    fraction for a signal that is a sum of exponentials, near 1 for one that is not."""
    singular_values: np.ndarray
    """The Hankel matrix's singular values relative to the largest (the order's evidence)."""

    def leading(self, min_frequency_hz: float = 0.0, *, min_share: float = 0.01,
                max_residual: float = 0.1) -> complex | None:
        """The rate with the largest real part (Im >= 0) among the terms of frequency
        |Im|/(2 pi) >= ``min_frequency_hz`` and share >= ``min_share``; None when there is
        none, or when the fit leaves more than ``max_residual`` of the signal unexplained (it
        is then no model of the signal, and its rates are noise).

        After the mean's removal a decaying signal's offset remains as a real rate near 0:
        a ``min_frequency_hz`` above 0 leaves it (and slow drifts) out.
        """
        if not self.residual <= max_residual:
            return None
        keep = ((np.abs(self.rates.imag) / (2 * math.pi) >= min_frequency_hz)
                & (self.shares >= min_share) & (self.rates.imag >= 0.0))
        if not keep.any():
            return None
        rates = self.rates[keep]
        return complex(rates[np.argmax(rates.real)])


def matrix_pencil(signal, dt: float, order: int | None = None, *, pencil: int | None = None,
                  rel_tol: float = 1e-6, max_order: int = 40,
                  detrend: str = "mean") -> Fit:
    """Fit ``order`` complex exponentials to the real ``signal`` sampled every ``dt`` (s).

    ``order`` None: the number of the Hankel matrix's singular values above ``rel_tol`` times
    the largest, at most ``max_order``. The default 1e-6 suits a simulation's output (noise:
    the solver's tolerances). In noise the order runs to the cap and the extra terms fit
    noise, with small shares (``Fit.leading`` leaves them out); a ``rel_tol`` above the noise's
    singular values, ~ sigma (sqrt(N - L) + sqrt(L)) / s_max, drops them. ``pencil`` L: N // 3
    unless given. ``detrend``: "mean" removes the mean first, "none" fits the signal as it is.
    """
    y = np.asarray(signal, dtype=float).ravel()
    if detrend == "mean":
        y = y - y.mean()
    elif detrend != "none":
        raise ValueError(f"matrix_pencil: detrend={detrend!r} is not 'mean' or 'none'")
    n = y.size
    L = n // 3 if pencil is None else int(pencil)
    if not 1 <= L <= n - 2:
        raise ValueError(f"matrix_pencil: the pencil {L} must be in [1, {n - 2}] for "
                         f"{n} samples")
    rows = n - L
    hankel = y[np.arange(rows)[:, None] + np.arange(L + 1)[None, :]]
    _, s, vh = np.linalg.svd(hankel, full_matrices=False)
    relative = s / s[0] if s[0] > 0.0 else np.zeros_like(s)
    if order is None:
        m = min(int(np.count_nonzero(relative > rel_tol)), max_order, L, rows - 1)
    else:
        m = int(order)
    if not 0 <= m <= min(L, rows):
        raise ValueError(f"matrix_pencil: order {m} exceeds the pencil's {min(L, rows)}")
    basis = vh[:m].T                              # spans the Vandermonde vectors (z_i^l)_l
    z = np.linalg.eigvals(np.linalg.lstsq(basis[:-1], basis[1:], rcond=None)[0])
    with np.errstate(divide="ignore"):            # z = 0: a rank-deficient order, rate -inf
        rates = np.log(z.astype(complex)) / dt
    amplitudes, shares, residual = _amplitudes(y, z)
    by = np.lexsort((-rates.imag, -rates.real))
    return Fit(rates[by], amplitudes[by], shares[by], residual, relative)


def _amplitudes(y: np.ndarray, z: np.ndarray):
    """Least-squares amplitudes of the terms z^k, their shares of the signal and the relative
    residual. The columns are normalised first (a growing term's z^k spans decades)."""
    k = np.arange(y.size)
    with np.errstate(over="ignore", invalid="ignore"):
        vander = z[None, :] ** k[:, None]
    norms = np.linalg.norm(vander, axis=0)
    if not np.all(np.isfinite(norms)):
        raise ValueError("matrix_pencil: a term overflows over the window (shorten it)")
    rms = math.sqrt(np.mean(y**2))
    if rms == 0.0:                                # nothing to fit (a constant, detrended)
        return np.zeros(z.size, complex), np.zeros(z.size), 0.0
    coef = np.linalg.lstsq(vander / norms, y.astype(complex), rcond=None)[0]
    amplitudes = coef / norms
    shares = np.abs(coef) / math.sqrt(y.size) / rms          # |a_i| |z_i^k|_2 / sqrt(N)
    error = y - (vander @ amplitudes).real
    return amplitudes, shares, math.sqrt(np.mean(error**2)) / rms


def fit_windows(signal, dt: float, windows: int, *, min_frequency_hz: float = 0.0,
                **options) -> np.ndarray:
    """The leading rate (``Fit.leading``) of each of ``windows`` consecutive equal parts of the
    signal, each fitted on its own (``options``: of ``matrix_pencil``); nan where a part has
    none. A rate that is the signal's, not the window's, varies little from part to part."""
    y = np.asarray(signal, dtype=float).ravel()
    size = y.size // windows
    rates = np.full(windows, complex(math.nan, math.nan))
    for w in range(windows):
        lam = matrix_pencil(y[w * size:(w + 1) * size], dt, **options).leading(min_frequency_hz)
        if lam is not None:
            rates[w] = lam
    return rates
