"""Measures of runs for the parameter studies (``studies/``): errors, orders, energy, chatter.

All take arrays of a run's time series (``run_folder.read_csv``: the columns of
``timeseries.csv``, or a drive phase ``(tau, values)`` from ``study.Case.drive``), so they can
be checked on hand-made series. Errors against a reference:

- ``relative_rms_error``: RMS of the difference over a window of the drive, over RMS(ref);
- ``running_error``: the same over a trailing window at each time, over the RMS of the whole
  reference (the linear kind's error as the wheel turns);
- ``observed_order`` (least-squares slope of log error against log h), ``richardson_order``
  (from three runs that halve dt, no reference needed), ``pareto_front`` (cost against error).

A run's own health: ``energy_measures`` (how far its energy audit, ``energy_residual`` =
Delta(K + U + V_g) - W_ext - W_bed + D, misses closing, against the run's energy scale) and
``chatter`` (the step-to-step alternating part of F_T). It imports no dolfinx.
"""

from __future__ import annotations

import math

import numpy as np


def time_mean(tau: np.ndarray, values: np.ndarray, lo: float, hi: float) -> float:
    """Time-weighted (trapezoid) mean of values over tau in [lo, hi]; nan without 2 samples."""
    keep = (tau >= lo - 1e-12) & (tau <= hi + 1e-12) & np.isfinite(values)
    if keep.sum() < 2:
        return math.nan
    t, v = tau[keep], values[keep]
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def relative_rms_error(tau: np.ndarray, values: np.ndarray, tau_ref: np.ndarray,
                       ref: np.ndarray, window: tuple[float, float] | None = None) -> float:
    """RMS of (values - ref) over the reference times in ``window``, divided by RMS(ref).

    ``values`` is interpolated linearly onto the reference times; the window defaults to the
    whole overlap of the two drive phases. A run that did not reach the window's end gives nan.
    """
    lo, hi = window if window is not None else (0.0, float(tau_ref[-1]))
    if len(tau) == 0 or tau[-1] < hi - 1e-9 * max(hi, 1.0):
        return math.nan
    keep = (tau_ref >= lo) & (tau_ref <= hi)
    if not keep.any():
        return math.nan
    diff = np.interp(tau_ref[keep], tau, values) - ref[keep]
    scale = math.sqrt(float(np.mean(ref[keep] ** 2)))
    return math.sqrt(float(np.mean(diff**2))) / scale if scale > 0 else math.nan


def running_error(tau_ref: np.ndarray, ref: np.ndarray, tau: np.ndarray, values: np.ndarray,
                  window: float) -> np.ndarray:
    """RMS of (values - ref) over [tau_ref - window, tau_ref] / RMS(ref), at each tau_ref.

    ``values`` is interpolated linearly onto ``tau_ref``; reference times after the end of
    ``tau`` give nan.
    """
    scale = math.sqrt(float(np.mean(ref**2))) if len(ref) else 0.0
    if len(tau) < 2 or scale == 0.0:
        return np.full(len(tau_ref), math.nan)
    square = (np.interp(tau_ref, tau, values) - ref) ** 2
    out = np.full(len(tau_ref), math.nan)
    for i, t in enumerate(tau_ref):
        if t > tau[-1] + 1e-12:
            break
        keep = (tau_ref >= t - window) & (tau_ref <= t)
        out[i] = math.sqrt(float(np.mean(square[keep]))) / scale
    return out


def first_crossing(error: np.ndarray, threshold: float) -> int | None:
    """Index of the first error above ``threshold``, or None."""
    above = np.flatnonzero(np.nan_to_num(error, nan=-1.0) > threshold)
    return int(above[0]) if len(above) else None


def observed_order(h: np.ndarray, error: np.ndarray) -> float:
    """Least-squares slope of log(error) against log(h): the observed order of convergence."""
    h, error = np.asarray(h, float), np.asarray(error, float)
    keep = np.isfinite(error) & (error > 0) & (h > 0)
    if keep.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(h[keep]), np.log(error[keep]), 1)[0])


def richardson_order(coarse, mid, fine, column: str, window: tuple[float, float]) -> float:
    """Richardson's order of three runs at steps 4 dt, 2 dt and dt (``study.Case``):
    p = log2(|q(4 dt) - q(2 dt)| / |q(2 dt) - q(dt)|), each difference the relative RMS of
    ``column`` over ``window`` (``relative_rms_error``). It needs no reference, so the error of
    the mesh does not enter: the order of the time integration alone. nan if not computable."""
    d_coarse = relative_rms_error(*coarse.drive(column), *mid.drive(column), window)
    d_fine = relative_rms_error(*mid.drive(column), *fine.drive(column), window)
    return math.log2(d_coarse / d_fine) if d_coarse > 0 and d_fine > 0 else math.nan


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by rising cost."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    order = [i for i in np.argsort(cost, kind="stable") if np.isfinite(error[i])
             and np.isfinite(cost[i])]
    front, best = [], math.inf
    for i in order:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=int)


def energy_measures(series: dict) -> dict:
    """The energy scale E (J/m), the residual and kinetic-excess measures of a run.

    E = max(W_settle, |W_drive|, max K): W_settle = W_ext - V_g at the end of the settle (what
    the weight gives up as the wheel sinks into the bedding), W_drive the work of the loads
    over the drive, K the kinetic energy; the largest energies that pass through the run. The
    residual measure is energy_residual(end) / E; the kinetic excess max_t (K - (W_ext - V_g))
    / E, > 0 only if the wheel moves faster than the work put in and the potential released
    allow (U, B, D >= 0 and K(0) = 0), checked at every step.

    Returns the keys ``energy_scale``, ``energy_residual_fraction`` (signed: positive when the
    books hold more energy, stored and dissipated, than was put in; negative when energy went
    missing, e.g. to numerical dissipation), ``energy_measure`` (its absolute value) and
    ``kinetic_excess``; nan when the series is empty.
    """
    nan = {"energy_scale": math.nan, "energy_residual_fraction": math.nan,
           "energy_measure": math.nan, "kinetic_excess": math.nan}
    if not series or len(series.get("t", ())) < 2:
        return nan
    work, gravity = series["external_work"], series["gravity_energy"]
    kinetic, residual = series["kinetic_energy"], series["energy_residual"]
    drive = np.flatnonzero(series["phase"] == "drive")
    settle_end = max(drive[0] - 1, 0) if len(drive) else len(work) - 1
    settle_work = work[settle_end] - gravity[settle_end]
    drive_work = work[-1] - work[settle_end]
    scale = max(abs(settle_work), abs(drive_work), float(np.max(kinetic)))
    if not scale > 0.0:
        return nan
    fraction = float(residual[-1]) / scale
    return {"energy_scale": scale, "energy_residual_fraction": fraction,
            "energy_measure": abs(fraction),
            "kinetic_excess": float(np.max(kinetic - (work - gravity))) / scale}


def chatter(series: dict) -> float:
    """Amplitude of the period-2 (step-to-step alternating) part of F_T over the drive,
    relative to F_N: RMS(F_T[n+1] - 2 F_T[n] + F_T[n-1]) / (4 RMS(F_N)).

    A tangential force that flips between +A and -A every step gives A / F_N (about kappa when
    the patch chatters between full forward and backward sliding); a force that varies
    smoothly over the step gives ~0.
    """
    if not series or "phase" not in series:
        return math.nan
    keep = (series["phase"] == "drive") & (series["dt"] > 0)
    force, normal = series["tangential_force"][keep], series["normal_force"][keep]
    if len(force) < 3:
        return math.nan
    second = force[2:] - 2.0 * force[1:-1] + force[:-2]
    scale = 4.0 * math.sqrt(float(np.mean(normal**2)))
    return math.sqrt(float(np.mean(second**2))) / scale if scale > 0 else math.nan
