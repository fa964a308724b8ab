"""The footprint of a 3D steady state as a map (``fenics-rolling steady`` in 3D: footprint.png).

From contact.csv's rows (``steady.measures.contact_rows``: each tread facet in contact by its
means): p_n at the facet's centre on the support plane, x - z1 along the heading (+ ahead)
against z across, the tangential traction (p_t, p_tz) as arrows, and the sticking facets
ringed (their slip speed |(s, s_z)| below the stick velocity: the friction under 90 % of its
bound). In the axle frame the patch stays put, so this is the steady patch itself.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def draw(rows: list[dict], path: str | os.PathLike, title: str) -> None:
    """footprint.png of the contact rows (dicts with x, z, p_n, p_t, p_tz, stick)."""
    fig = Figure(figsize=(7.0, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    if rows:
        x, z, p_n, p_t, p_tz, stick = (np.array([r[k] for r in rows], dtype=float)
                                       for k in ("x", "z", "p_n", "p_t", "p_tz", "stick"))
        dots = ax.scatter(x * 1e3, z * 1e3, c=p_n * 1e-3, s=40, cmap="viridis",
                          marker="s")
        fig.colorbar(dots, ax=ax, label="p_n (kPa)")
        ax.quiver(x * 1e3, z * 1e3, p_t, p_tz, color="tab:red", angles="xy",
                  label="tangential traction (p_t, p_tz)")
        held = stick > 0.5
        ax.scatter(x[held] * 1e3, z[held] * 1e3, s=90, facecolors="none",
                   edgecolors="white", linewidths=1.2, label="sticking")
        ax.legend(loc="upper right", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no facet in contact", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("x - z1 (mm, + ahead)")
    ax.set_ylabel("z (mm, along the axle)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
