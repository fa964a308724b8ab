"""``DIR/report.md`` and ``DIR/report.html``: the scene, the figures and the key numbers of a run.

The numbers are read from the run's files (``run.json``, ``timeseries.csv``, ``patch.csv``):
the final speed; over the late drive (its last half, ``figures.LATE``) the mean rigid-body
slip and slip ratio, the plateau of mu = F_T / F_N (its median) and the stick fraction; the
energy residual's drift over the drive against the work put in; where the patch sticks
(``figures.adhesion_zone``); Newton statistics and wall time. ``post.plotting.plot_folder``
writes the report after the figures and pictures it shows.
"""

from __future__ import annotations

import html
import json
import math
import pathlib

import numpy as np

from fenics_rolling.post.figures import adhesion_zone, late_mask
from fenics_rolling.run_folder import Run


def _fmt(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def key_numbers(run: Run) -> list[tuple[str, str, str]]:
    """(quantity, value, unit) rows of the report's table."""
    s, late, drive = run.series, late_mask(run), run.drive_mask()
    meta = run.meta
    newton, timings = meta.get("newton", {}), meta.get("timings", {})
    last = {k: v[-1] for k, v in s.items()}

    def mean(name):
        return float(np.nanmean(s[name][late])) if np.any(late) else float("nan")

    work = residual = float("nan")
    if np.any(drive):
        first = int(np.flatnonzero(drive)[0])
        work = float(last["external_work"] - s["external_work"][first])
        residual = float(last["energy_residual"] - s["energy_residual"][first])
    zone = adhesion_zone(run)
    late_mu = s["friction_ratio"][late]
    rows = [
        ("status", run.status, ""),
        ("model kind", meta.get("model", run.scene.get("model", {}).get("kind", "nonlinear")),
         ""),
        ("time reached", _fmt(float(last["t"])), "s"),
        ("final speed v̄₁", _fmt(float(last["v1"])), "m/s"),
        ("final rotation rate ω̄", _fmt(float(last["omega"])), "rad/s"),
        ("late drive: mean slip s̄", _fmt(mean("slip_velocity")), "m/s"),
        ("late drive: mean slip ratio", _fmt(mean("slip_ratio")), "-"),
        ("late drive: μ̄ plateau (median F_T/F_N)",
         _fmt(float(np.nanmedian(late_mu)) if len(late_mu) else float("nan")), "-"),
        ("late drive: stick fraction of the patch", _fmt(mean("stick_fraction")), "-"),
        ("late drive: mean position of the stick zone (+1 leading edge, −1 trailing)",
         _fmt(zone.get("mean_xi_stick")), "-"),
        ("energy residual drift over the drive", _fmt(residual), "J/m"),
        ("external work over the drive", _fmt(work), "J/m"),
        ("steps (retried)", f"{newton.get('steps', '–')} ({newton.get('retried_steps', '–')})",
         ""),
        ("Newton iterations per step (mean / max)",
         f"{_fmt(newton.get('mean_iterations_per_step'), 3)} / "
         f"{_fmt(newton.get('max_iterations'))}", ""),
        ("wall time (total / per step)",
         f"{_fmt(timings.get('total'), 3)} / {_fmt(1e3 * timings['per_step'], 3)}"
         if "per_step" in timings else "–", "s / ms"),
        ("dofs, processes", f"{meta.get('dofs', '–')}, {meta.get('processes', '–')}", ""),
    ]
    return rows


def _scene_text(scene: dict) -> str:
    lines = []
    for section, values in scene.items():
        lines.append(f"[{section}]")
        lines.extend(f"{key} = {json.dumps(value)}" for key, value in values.items())
        lines.append("")
    return "\n".join(lines).rstrip()


def write_report(run: Run, figures: list[pathlib.Path], pictures: list[pathlib.Path] = (),
                 note: str = "") -> tuple[pathlib.Path, pathlib.Path]:
    """Write report.md and report.html into the run's folder; figures are given by path."""
    rows = key_numbers(run)
    images = [pathlib.Path(p).relative_to(run.folder) for p in list(figures) + list(pictures)]
    title = f"Run report: {run.folder.name}"
    md = [f"# {title}", "", f"Scene source: {run.meta.get('scene_source', '–')}; started "
          f"{run.meta.get('started', '–')}.", ""]
    if note:
        md += [note, ""]
    md += ["## Key numbers", "", "| quantity | value | unit |", "|---|---|---|"]
    md += [f"| {q} | {v} | {u} |" for q, v, u in rows]
    for warning in run.meta.get("warnings", []):
        md += ["", f"**Warning:** {warning}"]
    md += ["", "## Figures", ""]
    md += [f"![{p.stem}]({p.as_posix()})" for p in images]
    md += ["", "## Scene", "", "```toml", _scene_text(run.scene), "```", ""]
    md_path = run.folder / "report.md"
    md_path.write_text("\n".join(md))

    body = [f"<h1>{html.escape(title)}</h1>",
            f"<p>Scene source: {html.escape(str(run.meta.get('scene_source', '–')))}</p>"]
    if note:
        body.append(f"<p>{html.escape(note)}</p>")
    body.append("<h2>Key numbers</h2><table border='1' cellpadding='4'>"
                "<tr><th>quantity</th><th>value</th><th>unit</th></tr>")
    body += [f"<tr><td>{html.escape(q)}</td><td>{html.escape(v)}</td><td>{html.escape(u)}"
             "</td></tr>" for q, v, u in rows]
    body.append("</table>")
    body += [f"<p><b>Warning:</b> {html.escape(w)}</p>" for w in run.meta.get("warnings", [])]
    body.append("<h2>Figures</h2>")
    body += [f"<p><img src='{html.escape(p.as_posix())}' style='max-width:100%'></p>"
             for p in images]
    body.append(f"<h2>Scene</h2><pre>{html.escape(_scene_text(run.scene))}</pre>")
    html_path = run.folder / "report.html"
    html_path.write_text("<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
                         f"{html.escape(title)}</title></head><body>" + "\n".join(body)
                         + "</body></html>\n")
    return md_path, html_path
