"""The matrix pencil fit of complex exponentials (``fenics_rolling.post.exponentials``) on
synthetic signals: a growing and a decaying oscillation on an offset, with and without noise,
and pure noise."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from fenics_rolling.post.exponentials import fit_windows, matrix_pencil

DT, N = 1e-3, 600                                  # 0.6 s at 1 kHz: 24 periods of the 40 Hz
T = np.arange(N) * DT
GROWING = 3.0 + 2j * math.pi * 40.0                # 1/s
DECAYING = -8.0 + 2j * math.pi * 95.0
CLEAN = (2.0 + np.exp(GROWING.real * T) * np.cos(GROWING.imag * T + 0.3)
         + 0.6 * np.exp(DECAYING.real * T) * np.cos(DECAYING.imag * T - 1.0))


def _noisy(seed: int = 0, level: float = 0.01) -> np.ndarray:
    """CLEAN plus white noise of ``level`` times the oscillation's RMS (2.2)."""
    rms = np.sqrt(np.mean((CLEAN - CLEAN.mean())**2))
    return CLEAN + level * rms * np.random.default_rng(seed).standard_normal(N)


def test_a_clean_signal_is_fitted_to_round_off():
    fit = matrix_pencil(CLEAN, DT)
    assert fit.residual < 1e-10                    # measured 1e-13: the model is exact
    assert fit.leading() == pytest.approx(GROWING, rel=1e-10)
    assert np.min(abs(fit.rates - DECAYING)) < 1e-10 * abs(DECAYING)
    assert list(fit.rates.real) == sorted(fit.rates.real, reverse=True)


def test_two_modes_and_an_offset_in_one_percent_noise():
    """The Cramer-Rao bound of a sinusoid's frequency, sqrt(12) sigma / (A sqrt(N) T) with
    sigma / A = 0.007 (A: the growing mode's RMS amplitude), N = 600, T = 0.6 s, is 1.7e-3 1/s,
    7e-6 of |lambda| (the rate's is alike); the pencil, with the second mode and the offset in
    the way, comes within a factor of ~5 (measured over 20 seeds: at most 4e-5 |lambda|).
    1e-3 |lambda| for the real part (0.25 1/s, 8 % of the growth rate: 1 % of |lambda| would
    accept a rate off by 80 %) and 1e-3 in frequency leave room for that, and catch a wrong
    dt, log branch, pencil or order."""
    fit = matrix_pencil(_noisy(), DT)
    lam = fit.leading()
    assert abs(lam.real - GROWING.real) <= 1e-3 * abs(GROWING)
    assert abs(lam.imag - GROWING.imag) <= 1e-3 * GROWING.imag
    other = fit.rates[np.argmin(abs(fit.rates - DECAYING))]
    assert abs(other - DECAYING) <= 1e-3 * abs(DECAYING)   # measured 1.6e-4
    # the fit leaves the noise: 1 % less the part the 40 terms absorb, 1 % sqrt(1 - 80/600)
    assert 0.007 < fit.residual < 0.011           # measured 0.0087


def test_pure_noise_gives_no_leading_mode():
    """White noise is no sum of few exponentials: the fit's 40 terms reconstruct 13-24 % of
    its energy (a random 80-dimensional fit of 600 samples would take 13 %), the residual is
    ~0.9, and ``leading`` declines. Without that guard it would report a 'mode' (shares ~0.1,
    above the default 1 %)."""
    unguarded = []
    for seed in range(5):
        fit = matrix_pencil(np.random.default_rng(seed).standard_normal(N), DT)
        assert fit.residual > 0.5                  # measured 0.87-0.93
        assert fit.leading() is None
        unguarded.append(fit.leading(max_residual=1.0))
    assert any(lam is not None and lam.real > 0 for lam in unguarded)


def test_the_offset_is_a_zero_rate_left_out_by_a_minimum_frequency():
    decaying = 2.0 + np.exp(-5.0 * T) * np.cos(2 * math.pi * 40.0 * T)
    fit = matrix_pencil(decaying, DT, detrend="none")
    assert abs(fit.leading()) < 1e-9               # the offset: z = 1, measured 2e-13
    assert fit.leading(1.0) == pytest.approx(-5.0 + 2j * math.pi * 40.0, rel=1e-10)
    # the mean removed, what remains of the offset is below the default share of 1 %
    assert matrix_pencil(decaying, DT).leading() == pytest.approx(fit.leading(1.0), rel=1e-10)


def test_fit_windows_agree_on_the_leading_rate():
    clean = fit_windows(CLEAN, DT, 4)
    # noise-free, each 150-sample window recovers the rate to round-off (measured 3e-15)
    assert np.ptp(clean.real) <= 1e-9 * abs(GROWING) and np.ptp(clean.imag) <= 1e-9 * abs(GROWING)
    assert clean[0] == pytest.approx(GROWING, rel=1e-10)
    # with 1 % noise the bound grows as N^(-3/2), 4^1.5 = 8 times the whole signal's, and
    # more in the first window, where the mode is 3 times smaller and the 95 Hz one 3 times
    # larger (measured spread: 8e-4 |lambda| in the real part, 3e-4 in Im)
    noisy = fit_windows(_noisy(), DT, 4)
    assert np.ptp(noisy.real) <= 3e-3 * abs(GROWING) and np.ptp(noisy.imag) <= 3e-3 * abs(GROWING)


def test_bad_arguments():
    with pytest.raises(ValueError, match="detrend"):
        matrix_pencil(CLEAN, DT, detrend="linear")
    with pytest.raises(ValueError, match="pencil"):
        matrix_pencil(CLEAN[:10], DT, pencil=9)
    with pytest.raises(ValueError, match="order"):
        matrix_pencil(CLEAN, DT, order=N)


def test_the_module_imports_neither_dolfinx_nor_petsc_nor_mpi():
    code = ("import sys\nimport fenics_rolling.post.exponentials\n"
            "print(sorted(m for m in ('dolfinx', 'petsc4py', 'mpi4py') if m in sys.modules))")
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True)
    assert child.stdout.strip() == "[]"
