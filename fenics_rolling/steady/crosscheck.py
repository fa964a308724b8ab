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
- ``figures``: the time series against the steady values, and the patches.
The fits of the oscillation are in ``crosscheck_fits``. No dolfinx here: arrays only.
"""

from __future__ import annotations

import math

import numpy as np

from fenics_rolling import compat


#: timeseries.csv column -> steady summary key, for the quantities compared.
COMPARED = {"tangential_force": "tangential_force", "normal_force": "normal_force",
            "slip_velocity": "slip_velocity", "slip_ratio": "slip_ratio",
            "omega": "rigid_body_angular_velocity", "v1": "speed",
            "contact_length": "contact_length", "stick_fraction": "stick_fraction",
            "friction_ratio": "friction_ratio"}
#: patch.csv columns of the profiles compared.
PROFILES = ("pressure", "traction", "slip")
#: ``SteadySolver.contact_rows`` columns (facet means): x - z1, y, p_n, p_t, slip, stick.
STEADY_COLUMN = {"pressure": 2, "traction": 3, "slip": 4}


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
        mean[column] = float(compat.trapezoid(y, tt) / np.ptp(tt))
        std[column] = float(np.sqrt(compat.trapezoid((y - mean[column]) ** 2, tt) / np.ptp(tt)))
        drift[column] = float(np.polyfit(tt - tt[0], y, 1)[0])
    return mean, std, drift, (float(t0), float(t[-1]))


def rolling_resistance(series: dict, t0: float, moment: float, level: float = 0.0) -> float:
    """M - <F_T h> over the drive's t >= t0 (h = z2 - level): the transient's rolling
    resistance moment (N m/m), to set against the steady M - F_T h."""
    t, f = drive(series, "tangential_force")
    _, z2 = drive(series, "z2")
    keep = t >= t0
    return float(moment - compat.trapezoid(f[keep] * (z2[keep] - level), t[keep]) / np.ptp(t[keep]))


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
    """The steady patch (``SteadySolver.contact_rows``: facet means) as profiles on ``grid``."""
    x = rows[:, 0]
    order = np.argsort(x)
    out = {name: np.interp(grid, x[order], rows[order, STEADY_COLUMN[name]], left=0.0,
                           right=0.0) for name in PROFILES}
    out.update(front=float(x.max()), rear=float(x.min()),
               node_stick_fraction=float(np.mean(rows[:, 5])))
    return out


def profile_difference(reference: np.ndarray, other: np.ndarray, mask=None) -> float:
    """|other - reference|_2 / |reference|_2 on the grid (over ``mask`` if given)."""
    if mask is not None:
        reference, other = reference[mask], other[mask]
    norm = np.linalg.norm(reference)
    return float(np.linalg.norm(other - reference) / norm) if norm > 0 else math.nan


def compare_patch(rows: np.ndarray, patch: dict, t0: float, points: int = 400):
    """The steady patch rows against the transient's patch.csv from t0: relative L2
    differences of the profiles (the slip's inside the steady contact), of the traction's
    running integral from the rear (blind to node-to-node wiggles), the edges and the nodes'
    stick fractions; and (grid, transient profiles, steady profiles) for the figure."""
    grid = np.linspace(1.3 * rows[:, 0].min(), 1.3 * rows[:, 0].max(), points)
    pt, ps = patch_profiles(patch, t0, grid), steady_profiles(rows, grid)
    inside = (grid >= ps["rear"]) & (grid <= ps["front"])
    out = {name: profile_difference(ps[name], pt[name], inside if name == "slip" else None)
           for name in PROFILES}
    running = [np.concatenate([[0.0], np.cumsum(0.5 * (d["traction"][1:] + d["traction"][:-1])
                                                * np.diff(grid))]) for d in (ps, pt)]
    out["traction_running_integral"] = profile_difference(*running)
    out.update({f"{k}_{w}": d[k] for k in ("front", "rear", "node_stick_fraction")
                for w, d in (("steady", ps), ("transient", pt))})
    return out, grid, pt, ps


def figures(out, series, st, fits, patch_t, patch_s, grid, window, reconstruct):
    """timeseries.png (F_T, slip, omega; the steady value; the fit on its window) and
    patch.png (p_n, p_t, slip against x - z1) into the folder ``out``."""
    from fenics_rolling.study import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, col, key, label in zip(axes, ("tangential_force", "slip_velocity", "omega"),
                                   ("tangential_force", "slip_velocity",
                                    "rigid_body_angular_velocity"),
                                   ("F_T (N/m)", "slip s (m/s)", "omega (rad/s)")):
        t, y = drive(series, col)
        ax.plot(t, y, lw=0.8, label="transient")
        ax.axhline(st[key], color="k", ls="--", lw=1, label="steady")
        if col in fits:
            tf = np.linspace(*fits[col]["window"], 2000)
            ax.plot(tf, reconstruct(fits[col]["model"], tf), "r", lw=0.6, alpha=0.7,
                    label="matrix pencil fit")
        ax.axvspan(*window, color="0.9", zorder=0)
        ax.set_ylabel(label)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[0].set_ylim(0.0, 1.3 * max(st["tangential_force"], 1.0))
    axes[-1].set_xlabel("t (s); shaded: the late window averaged")
    fig.tight_layout()
    fig.savefig(out / "timeseries.png", dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for ax, name, label in zip(axes, PROFILES, ("p_n (Pa)", "p_t (Pa)", "slip (m/s)")):
        ax.plot(grid * 1e3, patch_s[name], "k--", label="steady")
        ax.plot(grid * 1e3, patch_t[name], label=f"transient, mean of {patch_t['times']} "
                                                 "late outputs")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("x - z1 (mm)")
    fig.tight_layout()
    fig.savefig(out / "patch.png", dpi=120)
    plt.close(fig)
