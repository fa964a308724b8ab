"""The plain ``linear`` kind's rotation error: at what angle does it stop being valid?

Part of the stability map (``stability_map.py`` runs it, with its ``--threshold`` and
``--reference`` options, into the same ``--out``). ``model.kind = "linear"`` is Eq. (8) in the
global frame: it reads a rigid rotation as strain, and the settled wheel's unturned stress acts
as a spurious torsional spring. The wheel is driven with the ``linear`` kind and with a
reference kind (``linear-corotational`` by default: it differs from ``linear`` only by the
rotated frame, so the difference is the rotation error alone) at each driving moment M of the
mode (the axle force F_Z scaled like M from the default's -4700 N/m at 1450 N m/m), with the
default adaptive step control.

Both runs of a moment are interpolated onto the reference's drive times tau. The running error
of a quantity q (the tangential force F_T, the slip velocity s̄ and the speed v̄₁) is the RMS of
q_linear - q_reference over [tau - w, tau] (the mode's ``window`` w: 0.02 s, ten steps; 0.01 s
in smoke mode) over the RMS of q_reference over the whole drive: a fixed scale (for F_T its
plateau), in the spirit of the validity angle's definition (the spurious moment against a
fraction of the axle's moment), not the 0/0 of a local ratio while the loads ramp in. The error
is drawn against the reference's angle |ᾱ|, the wheel's true rotation: the linear wheel is held
back by its spurious spring, so its own angle falls behind (its value at the crossing is in
the CSV too; the run's warning compares the run's own angle with the validity angle).

Outputs: ``linear_rotation.csv`` (a row per moment: the crossing angles, the run.json validity
angle, strain and moment, the spurious stiffness, the statuses), ``linear_rotation_curves.csv``
(the error curves, ``CURVE_COLUMNS``) and ``linear_rotation.png``.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from fenics_rolling import study
from fenics_rolling.run_folder import write_csv
from fenics_rolling.study_measures import first_crossing, running_error

DEFAULT_MOMENT, DEFAULT_AXLE_FORCE = 1450.0, -4700.0


@dataclasses.dataclass(frozen=True)
class RotationCase:
    """One run of the rotation study: a kind at a driving moment (N m/m)."""

    kind: str
    moment: float

    @property
    def axle_force(self) -> float:
        """The default axle force scaled like the moment, F_Z = -4700 M / 1450 (N/m)."""
        return DEFAULT_AXLE_FORCE * self.moment / DEFAULT_MOMENT

    @property
    def name(self) -> str:
        return f"rotation/{self.kind}_M{self.moment:g}"

    def overrides(self, mode, extra=()) -> list[str]:
        """Base scene, ``extra``, the longer drive, the default (adaptive) step control."""
        return [*mode.mesh, *extra, f"time.settle_time={mode.settle_time}",
                f"time.drive_time={mode.rotation_drive}", f"time.dt={float(mode.rotation_dt)!r}",
                f"model.kind={self.kind}", f"loads.moment={float(self.moment)!r}",
                f"loads.axle_force={float(self.axle_force)!r}"]


def rotation_cases(mode, reference: str) -> list[RotationCase]:
    """The linear kind and the reference at each moment of ``mode`` (a ``stability_map.Mode``:
    its mesh, settle time, ``moments``, ``rotation_drive``, ``rotation_dt`` and ``window``)."""
    return [RotationCase(kind, m) for m in mode.moments for kind in ("linear", reference)]


#: The quantities of the study: name -> timeseries column. F_T and the slip, and the speed v1,
#: which shows the spurious spring's hold on the wheel most plainly.
ROTATION_QUANTITIES = {"tangential_force": "tangential_force", "slip": "slip_velocity",
                       "speed": "v1"}
#: Their labels and line styles in linear_rotation.png.
ROTATION_STYLES = {"tangential_force": ("F_T", "-"), "slip": ("s̄", "--"), "speed": ("v₁", "-.")}
#: Columns of linear_rotation_curves.csv.
CURVE_COLUMNS = ("moment", "tau", "alpha_reference", "alpha_linear",
                 *(f"error_{name}" for name in ROTATION_QUANTITIES))


def rotation_analysis(linear: study.Case, reference: study.Case, moment: float,
                      axle_force: float, threshold: float, window: float) -> tuple[dict, dict]:
    """The rotation study of one moment: a row of linear_rotation.csv and the curves.

    The row holds the crossing angles of F_T and of the slip (the reference's |alpha|, rad, and
    the linear run's own |alpha| at that time), the run's validity angles and both statuses;
    nan where the error never passes the threshold.
    """
    row = {"moment": moment, "axle_force": axle_force, "reference": reference.summary.get(
        "model", "?"), "linear_status": linear.status, "reference_status": reference.status,
        "threshold": threshold, "window": window}
    validity = linear.summary.get("validity", {}) or {}
    row.update(validity_angle=linear.summary.get("validity_angle") or math.nan,
               validity_strain=validity.get("strain", math.nan),
               validity_moment=validity.get("moment", math.nan),
               spurious_rotation_stiffness=linear.summary.get("spurious_rotation_stiffness")
               or math.nan,
               linear_warned=bool(linear.summary.get("warnings")))
    curves = {}
    if not (linear.series and reference.series):
        return row, curves
    tau_ref, alpha_ref = reference.drive("alpha")
    tau_lin, alpha_lin = linear.drive("alpha")
    curves = {"tau": tau_ref, "alpha_reference": np.abs(alpha_ref),
              "alpha_linear": np.abs(np.interp(tau_ref, tau_lin, alpha_lin))}
    for name, column in ROTATION_QUANTITIES.items():
        _, ref = reference.drive(column)
        tau, values = linear.drive(column)
        error = running_error(tau_ref, ref, tau, values, window)
        curves[f"error_{name}"] = error
        i = first_crossing(error, threshold)
        row[f"angle_{name}"] = float(curves["alpha_reference"][i]) if i is not None else math.nan
        row[f"linear_angle_{name}"] = float(curves["alpha_linear"][i]) if i is not None \
            else math.nan
        row[f"tau_{name}"] = float(tau_ref[i]) if i is not None else math.nan
        row[f"final_error_{name}"] = float(error[np.isfinite(error)][-1]) \
            if np.isfinite(error).any() else math.nan
    row["final_alpha_reference"] = float(np.abs(alpha_ref[-1])) if len(alpha_ref) else math.nan
    row["final_alpha_linear"] = float(np.abs(alpha_lin[-1])) if len(alpha_lin) else math.nan
    row["max_alpha_linear"] = float(np.max(np.abs(alpha_lin))) if len(alpha_lin) else math.nan
    return row, curves


def plot_rotation(rows: list[dict], curves: dict, threshold: float,
                  path: pathlib.Path) -> None:
    """The linear kind's running error of F_T (solid), s (dashed) and v1 (dash-dotted) against
    the reference's |alpha|, per moment, with the threshold, the crossings (dots) and run.json's
    validity angle (dotted vertical lines)."""
    plt = study.pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, row in enumerate(rows):
        colour = colours[n % len(colours)]
        curve = curves.get(row["moment"], {})
        if curve:
            alpha = curve["alpha_reference"]
            keep = alpha > 1e-4
            for name, (label, style) in ROTATION_STYLES.items():
                ax.plot(alpha[keep], curve[f"error_{name}"][keep], style, color=colour,
                        label=f"M = {row['moment']:g} N m/m: {label}")
                if np.isfinite(row.get(f"angle_{name}", math.nan)):
                    ax.plot(row[f"angle_{name}"], threshold, "o", color=colour, zorder=4)
        if np.isfinite(row["validity_angle"]):
            ax.axvline(row["validity_angle"], color=colour, linestyle=":", linewidth=1.5,
                       label=f"validity angle (run.json), M = {row['moment']:g}")
    ax.axhline(threshold, color="k", linewidth=0.8, label=f"threshold {threshold:.0%}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("rotation |ᾱ| of the reference (rad)")
    ax.set_ylabel("running RMS error / RMS of the reference")
    reference = rows[0]["reference"] if rows else "?"
    ax.set_title(f"model.kind = linear against {reference}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def analyse(cases: dict, mode, reference: str, threshold: float,
            out: pathlib.Path) -> list[dict]:
    """The rotation study of the finished ``cases`` ({name: Case}) of ``mode``: writes its two
    CSV files and its chart into ``out``; returns the rows of linear_rotation.csv."""
    rows, curves, curve_rows = [], {}, []
    for m in mode.moments:
        lin, ref = (cases[RotationCase(k, m).name] for k in ("linear", reference))
        row, curve = rotation_analysis(lin, ref, m, RotationCase("linear", m).axle_force,
                                       threshold, mode.window)
        rows.append(row)
        curves[m] = curve
        for i in range(len(curve.get("tau", ()))):
            curve_rows.append({"moment": m, **{k: float(v[i]) for k, v in curve.items()}})
    write_csv(out / "linear_rotation.csv", rows)
    write_csv(out / "linear_rotation_curves.csv", curve_rows, CURVE_COLUMNS)
    plot_rotation(rows, curves, threshold, out / "linear_rotation.png")
    return rows


def summary_lines(rows: list[dict]) -> list[str]:
    """A line per moment: the crossing angles, the validity angle, the linear wheel's angle."""
    lines = []
    for row in rows:
        angles = [row.get(f"angle_{q}", math.nan) for q in ROTATION_QUANTITIES]
        text = ", ".join(f"{ROTATION_STYLES[q][0]} {a:.3g}" if np.isfinite(a) else
                         f"{ROTATION_STYLES[q][0]} never (up to "
                         f"{row.get('final_alpha_reference', math.nan):.3g})"
                         for q, a in zip(ROTATION_QUANTITIES, angles))
        lines.append(
            f"  linear vs {row['reference']}, M = {row['moment']:g} N m/m: the error passes "
            f"{row['threshold']:.0%} at |alpha| = {text} rad; run.json validity angle "
            f"{row['validity_angle']:.3g} rad; the linear wheel turns at most "
            f"{row.get('max_alpha_linear', math.nan):.3g} rad")
    return lines
