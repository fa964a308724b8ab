"""Figures of a run: the paper's Figs. 2-4, the contact patch over time, the energy audit.

``write_figures(run, out)`` draws a run read by ``fenics_rolling.run_folder.load`` (a diverged
or interrupted run draws what it has) into PNGs in ``out``:

- ``fig2_rigid_body.png``: z1(t) with its deviation from the best straight line through the
  drive phase, exaggerated by a factor (the paper used 20); the rigid-body slip s(t) with the
  slip velocities v_x of the probe points while they are in the patch (paper, Fig. 2);
- ``fig3_trajectory.png``: the path of a tread particle (the probe nearest the tread) relative
  to the centre, with the undeformed support line dashed (Fig. 3);
- ``fig4_forces.png``: F_N against F_T, and mu = F_T / F_N against s with the scene's
  point-wise friction law at p_n = 1 (Eq. (9), -(2 kappa / pi) arctan(s / nu), by default;
  ``physics.friction.FrictionLaw.curve``) (Fig. 4);
- ``patch.png``: the contact patch over time, the local slip velocity and the stick/slip state
  of every tread node in contact, along x - z1 (leading edge up for forward motion), with the
  patch edges;
- ``energy.png``: the terms of the energy audit and its residual;
- ``spectra.png``: the spectra of F_N, F_T, mu and s over the drive after its ramp with their
  peaks, and F_T's spectrogram (``post.vibrations``);
- ``lateral.png`` (3D runs only): the footprint of the patch and the lateral force, slip, tilt.

Every figure draws the run's own numbers, read from its CSV files; nothing is recomputed but
the straight-line fit of Fig. 2, the law curve of Fig. 4 and the spectra (``post.vibrations``).
``adhesion_zone`` summarises where the patch sticks: the mean position of its sticking nodes in
the patch coordinate xi = (x - centre of patch) / half-length, +1 at the leading edge, -1 at
the trailing edge.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fenics_rolling.physics.friction import FrictionLaw
from fenics_rolling.run_folder import Run

#: Fig. 2's exaggeration of the deviation of z1 from a straight line (the paper's factor).
DEFAULT_EXAGGERATION = 20.0
#: A probe is drawn in Fig. 2 while it is this close to the support line (fraction of R).
NEAR_CONTACT = 0.05
#: The "late drive" of the summaries: its last this fraction.
LATE = 0.5


def late_mask(run: Run) -> np.ndarray:
    """Mask of the time-series rows in the last ``LATE`` of the drive phase."""
    drive = run.drive_mask()
    if not np.any(drive):
        return drive
    t = run.series["t"]
    t0, t1 = t[drive][0], t[drive][-1]
    return drive & (t >= t1 - LATE * (t1 - t0))


def _figure(rows: int, cols: int = 1, size=(8.0, 6.0)):
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes.ravel()


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


# -- Fig. 2 -------------------------------------------------------------------------------------
def figure_rigid_body(run: Run, exaggeration: float = DEFAULT_EXAGGERATION):
    """z1(t) and its exaggerated deviation from a straight line; s(t) and the probes' slip."""
    s, drive = run.series, run.drive_mask()
    fig, (ax1, ax2) = _figure(2, size=(8.0, 6.5))
    t, z1 = s["t"][drive], s["z1"][drive]
    ax1.plot(t, z1, color="k", label=r"$\bar z_1$")
    if len(t) >= 2:
        fit = np.polyval(np.polyfit(t, z1, 1), t)
        ax1.plot(t, fit + exaggeration * (z1 - fit), color="tab:red",
                 label=f"straight line + {exaggeration:g} x deviation")
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel(r"$\bar z_1$ (m)")
    ax1.legend(loc="upper left")
    ax2.plot(t, s["slip_velocity"][drive], color="k", label=r"rigid-body slip $\bar s$")
    level = run.scene.get("bedding", {}).get("level", 0.0)
    radius = run.scene.get("wheel", {}).get("outer_radius", 1.0)
    p = run.probes
    if p and np.any(drive):
        for probe in np.unique(p["probe"]):
            near = ((p["probe"] == probe) & (p["y"] - level < NEAR_CONTACT * radius)
                    & (p["t"] >= t[0]))
            if np.any(near):
                ax2.plot(p["t"][near], p["vx"][near], ".", ms=3,
                         label=f"probe {int(probe)} near the patch: $v_x$")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("slip velocity (m/s)")
    ax2.legend(loc="best", fontsize="small")
    return fig


# -- Fig. 3 -------------------------------------------------------------------------------------
def tread_probe(run: Run) -> int | None:
    """The probe on the tread (within 2 % of the largest distance from the centre at the start)
    that comes lowest, i.e. passes through the patch."""
    p = run.probes
    if not p:
        return None
    first = p["t"] == p["t"][0]
    distance = np.hypot(p["x"][first] - run.series["z1"][0], p["y"][first] - run.series["z2"][0])
    candidates = p["probe"][first][distance >= 0.98 * np.max(distance)]
    lowest = [np.min(p["y"][p["probe"] == c]) for c in candidates]
    return int(candidates[int(np.argmin(lowest))])


def figure_trajectory(run: Run):
    """The path of the tread probe relative to the centre, and the support line (dashed)."""
    fig, (ax,) = _figure(1, size=(6.5, 6.0))
    probe = tread_probe(run)
    s, p = run.series, run.probes
    level = run.scene.get("bedding", {}).get("level", 0.0)
    radius = run.scene.get("wheel", {}).get("outer_radius", 1.0)
    drive = run.drive_mask()
    support = level - (np.mean(s["z2"][drive]) if np.any(drive) else s["z2"][-1])
    if probe is not None:
        mine = p["probe"] == probe
        t = p["t"][mine]
        x = p["x"][mine] - np.interp(t, s["t"], s["z1"])
        y = p["y"][mine] - np.interp(t, s["t"], s["z2"])
        ax.plot(x, y, color="k", lw=0.8, label=f"probe {probe}, relative to the centre")
        pad = 0.15 * max(np.ptp(x), np.ptp(y), 1e-3 * radius)
        ax.set_xlim(np.min(x) - pad, np.max(x) + pad)
        ax.set_ylim(min(np.min(y), support) - pad, np.max(y) + pad)
    ax.axhline(support, ls="--", color="tab:brown", label="undeformed support line")
    phi = np.linspace(0.0, 2.0 * math.pi, 361)
    ax.plot(radius * np.cos(phi), radius * np.sin(phi), ":", color="grey", lw=0.8,
            label="undeformed tread")
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x - \bar z_1$ (m)")
    ax.set_ylabel(r"$y - \bar z_2$ (m)")
    ax.legend(loc="upper right", fontsize="small")
    return fig


def _law_label(law: FrictionLaw) -> str:
    """The legend of a friction law's curve."""
    kappa = fr"$\kappa$ = {law.kappa_k:g}"
    if law.name in ("stribeck", "stribeck-arctan"):
        kappa = fr"$\kappa_k$ = {law.kappa_k:g}, $\kappa_s$ = {law.kappa_s:g}, $v_s$ = {law.v_s:g} m/s"
    if law.exact:
        return f"{law.name} (exact, sliding): {kappa}"
    return fr"{'Eq. (9)' if law.name == 'arctan' else law.name}: {kappa}, $\nu$ = {law.nu:g} m/s"


# -- Fig. 4 -------------------------------------------------------------------------------------
def figure_forces(run: Run):
    """F_N against F_T; mu against s with Eq. (9)."""
    s, drive = run.series, run.drive_mask()
    fig, (ax1, ax2) = _figure(1, 2, size=(11.0, 4.8))
    ax1.plot(s["tangential_force"][drive], s["normal_force"][drive], color="k", lw=0.6)
    ax1.set_xlabel(r"$F_T$ (N/m)")
    ax1.set_ylabel(r"$F_N$ (N/m)")
    ax1.set_title("normal against tangential force (drive)")
    slip, mu = s["slip_velocity"][drive], s["friction_ratio"][drive]
    ax2.plot(slip, mu, ".", ms=2.5, color="k", label=r"run: $\bar\mu = F_T/F_N$ vs $\bar s$")
    friction = run.scene.get("friction", {})
    law = FrictionLaw.from_table(friction)
    nu = law.nu
    span = max(np.nanmax(np.abs(slip)) if len(slip) else 0.0, 5.0 * nu)
    grid = np.linspace(-span, span, 401)
    ax2.plot(grid, law.curve(grid), color="tab:blue", label=_law_label(law))
    ax2.set_xlabel(r"$\bar s$ (m/s)")
    ax2.set_ylabel(r"$\bar\mu$")
    ax2.legend(loc="best", fontsize="small")
    return fig


# -- the contact patch ----------------------------------------------------------------------------
def direction(run: Run) -> float:
    """+1 if the wheel moves forward (+x) over the drive, else -1: the leading edge's side."""
    drive = run.drive_mask()
    if not np.any(drive):
        return 1.0
    return 1.0 if np.mean(run.series["v1"][drive]) >= 0.0 else -1.0


def patch_edges(patch: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, min x_rel, max x_rel) of the nodes in contact at each time."""
    if not patch:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t, x = patch["t"], patch["x_rel"]
    times, index = np.unique(t, return_inverse=True)
    low = np.full(len(times), np.inf)
    high = np.full(len(times), -np.inf)
    np.minimum.at(low, index, x)
    np.maximum.at(high, index, x)
    return times, low, high


def adhesion_zone(run: Run, t_from: float | None = None) -> dict:
    """Where the patch sticks, after ``t_from`` (default: the late drive).

    xi = sign (x_rel - patch centre) / half-length per node, with sign = ``direction``, so
    xi = +1 is the leading edge. Returns the stick fraction of the nodes in contact, the mean
    xi of the sticking ones, and the fractions of sticking nodes in the leading and trailing
    halves.
    """
    patch = run.patch
    if not patch:
        return {"rows": 0}
    if t_from is None:
        late = late_mask(run)
        t_from = run.series["t"][late][0] if np.any(late) else -np.inf
    times, low, high = patch_edges(patch)
    index = np.searchsorted(times, patch["t"])
    centre = 0.5 * (low + high)[index]
    half = np.maximum(0.5 * (high - low)[index], 1e-300)
    xi = direction(run) * (patch["x_rel"] - centre) / half
    keep = (patch["t"] >= t_from) & ((high - low)[index] > 0.0)
    stick = keep & (patch["stick"] > 0.5)
    n_stick = int(np.sum(stick))
    return {
        "rows": int(np.sum(keep)),
        "t_from": float(t_from),
        "stick_fraction": n_stick / max(int(np.sum(keep)), 1),
        "mean_xi_stick": float(np.mean(xi[stick])) if n_stick else float("nan"),
        "leading_half": float(np.mean(xi[stick] > 0.0)) if n_stick else float("nan"),
        "trailing_half": float(np.mean(xi[stick] < 0.0)) if n_stick else float("nan"),
    }


def figure_patch(run: Run):
    """Space-time maps of the patch: local slip velocity, and stick (dark) / slip (light)."""
    fig, (ax1, ax2) = _figure(2, size=(9.0, 7.0))
    patch = run.patch
    sign = direction(run)
    if patch:
        t, x = patch["t"], sign * patch["x_rel"]
        slip = patch["slip"]
        # colour range: the 98th percentile of |slip|, so that a push's first steps do not
        # wash out the rest
        limit = max(float(np.percentile(np.abs(slip), 98.0)), 1e-12)
        art = ax1.scatter(t, x, c=slip, s=6, marker="s", cmap="coolwarm", vmin=-limit,
                          vmax=limit, linewidths=0)
        fig.colorbar(art, ax=ax1, label="slip velocity $v_x$ (m/s)")
        stick = patch["stick"] > 0.5
        ax2.scatter(t[~stick], x[~stick], s=6, marker="s", color="tab:orange", linewidths=0,
                    label="slip")
        ax2.scatter(t[stick], x[stick], s=6, marker="s", color="tab:blue", linewidths=0,
                    label="stick (friction > 90 % of $\\kappa p_n$)")
        times, low, high = patch_edges(patch)
        for ax in (ax1, ax2):
            edges = sorted((sign * low, sign * high), key=lambda e: np.mean(e))
            ax.plot(times, edges[1], color="k", lw=0.7, label="leading edge")
            ax.plot(times, edges[0], color="grey", lw=0.7, label="trailing edge")
    for ax in (ax1, ax2):
        ax.set_xlabel("t (s)")
        ax.set_ylabel(r"$\pm(x - \bar z_1)$ (m), leading edge up")
    if patch:
        ax2.legend(loc="upper left", fontsize="small", markerscale=2)
    ax1.set_title("tread nodes in contact" if patch else "no patch.csv in this run")
    return fig


def figure_lateral(run: Run):
    """3D runs: the footprint of the patch at its last output step (nodes in contact in the
    support plane, coloured by the bedding pressure), and the lateral force, slip and tilt."""
    fig, (ax1, ax2) = _figure(2, size=(9.0, 8.0))
    patch, s = run.patch, run.series
    if patch and "z" in patch:
        last = patch["t"] == patch["t"][-1]
        art = ax1.scatter(patch["x_rel"][last], patch["z"][last], c=patch["pressure"][last],
                          s=18, cmap="viridis", linewidths=0)
        fig.colorbar(art, ax=ax1, label="bedding pressure $p_n$ (Pa)")
        ax1.set_aspect("equal", adjustable="datalim")   # fill the panel, true shape
        ax1.set_xlabel(r"$x - \bar z_1$ (m)")
        ax1.set_ylabel("z (m), along the axle")
        ax1.set_title(f"contact footprint at t = {patch['t'][-1]:.4g} s")
    ax2.plot(s["t"], s["lateral_force"], label="lateral contact force (N)")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("force (N)")
    twin = ax2.twinx()
    twin.plot(s["t"], s["lateral_slip"], color="tab:orange", label="lateral slip (m/s)")
    twin.plot(s["t"], s["camber"], color="tab:green", ls="--", label="camber (rad)")
    twin.set_ylabel("slip (m/s), camber (rad)")
    lines = ax2.get_lines() + twin.get_lines()
    ax2.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize="small")
    return fig


# -- the energy audit -----------------------------------------------------------------------------
ENERGY_TERMS = ("kinetic_energy", "strain_energy", "bedding_energy", "gravity_energy",
                "external_work", "bedding_work", "viscous_dissipation", "friction_dissipation",
                "settle_dissipation", "energy_residual")


def figure_energy(run: Run):
    """Each term of the energy audit (J/m) and, below, its residual."""
    s = run.series
    fig, (ax1, ax2) = _figure(2, size=(8.0, 6.5))
    for name in ENERGY_TERMS[:-1]:
        ax1.plot(s["t"], s[name], label=name.replace("_", " "))
    ax1.set_ylabel("energy (J/m)")
    ax1.legend(loc="best", fontsize="small", ncol=2)
    ax2.plot(s["t"], s["energy_residual"], color="k")
    ax2.set_ylabel("energy residual (J/m)")
    for ax in (ax1, ax2):
        ax.set_xlabel("t (s)")
    return fig


def figure_spectra(run: Run):
    """The amplitude spectra of F_N, F_T, mu and s over the drive after its ramp
    (``post.vibrations``), their peaks marked, with the step's Nyquist frequency and the
    element-passing frequency at the window's mean speed; below, F_T's spectrogram."""
    from fenics_rolling.post import vibrations

    fig, axes = _figure(5, size=(8.0, 11.0))
    try:
        result = vibrations.analyse(run, probes=False)
        t, y, _ = vibrations.signals(run, result["window"], probes=False)["tangential_force"]
        if not result["signals"] or len(t) < 16:
            raise ValueError(f"{len(t)} time steps after the load ramp")
    except (ValueError, KeyError) as err:  # no drive, or too short a window (a stopped run)
        axes[0].text(0.5, 0.5, f"no spectrum: {err}", ha="center", transform=axes[0].transAxes)
        return fig
    lines = result["lines"]
    for ax, (name, unit) in zip(axes, vibrations.SERIES_SIGNALS.items()):
        sig = result["signals"].get(name)
        if sig is None:
            continue
        spec = sig["spectrum"]
        ax.semilogy(spec.frequency, spec.amplitude, color="k", lw=0.8)
        for peak in sig["peaks"][:5]:
            ax.annotate(f"{peak['frequency']:.1f}", (peak["frequency"], peak["amplitude"]),
                        fontsize=7, color="tab:blue", ha="center", va="bottom")
        ax.axvline(lines["nyquist"], color="tab:red", ls=":", lw=0.8)
        ax.axvspan(*lines["element_passing_range"], color="tab:orange", alpha=0.12, lw=0)
        ax.set_ylabel(f"|{name.replace('_', ' ')}| ({unit})", fontsize=8)
        ax.set_xlim(0.0, lines["nyquist"] * 1.02)
    axes[0].set_title(f"spectra over t = {result['window'][0]:.3g} … {result['window'][1]:.3g}"
                      f" s, resolution {result['resolution']:.2g} Hz (dotted: Nyquist, "
                      "shaded: element passing over the window)", fontsize=8)
    axes[3].set_xlabel("frequency (Hz)")
    segment = min(0.12, 0.5 * (t[-1] - t[0]))
    mid, freq, amp = vibrations.spectrogram(t, y, segment)
    mesh = axes[4].pcolormesh(mid, freq, np.log10(amp.T + 1e-12), shading="auto")
    fig.colorbar(mesh, ax=axes[4], label="log10 |F_T|")
    axes[4].set_ylim(0.0, min(200.0, freq[-1]))
    axes[4].set_xlabel("t (s)")
    axes[4].set_ylabel(f"F_T: f (Hz), {segment:.2g} s segments", fontsize=8)
    return fig


FIGURES = {
    "fig2_rigid_body.png": figure_rigid_body,
    "fig3_trajectory.png": figure_trajectory,
    "fig4_forces.png": figure_forces,
    "patch.png": figure_patch,
    "energy.png": figure_energy,
    "spectra.png": figure_spectra,
}


def write_figures(run: Run, out: pathlib.Path,
                  exaggeration: float = DEFAULT_EXAGGERATION) -> list[pathlib.Path]:
    """Write the figures of ``run`` into the folder ``out`` (which must exist); their paths."""
    figures = dict(FIGURES)
    if "lateral_force" in run.series:
        figures["lateral.png"] = figure_lateral
    return [_save(build(run, exaggeration) if build is figure_rigid_body else build(run),
                  out / name) for name, build in figures.items()]
