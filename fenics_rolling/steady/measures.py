"""What a steady state measures beyond the time series' quantities: the contact patch facet by
facet, and in 3D the lateral force and the moments about the contact centre (``solver``).

Code axes: x_1 the heading, x_2 up, x_3 the axle (``geometry.add_wheel_3d``). ISO 8855's
tyre axes are X = e_1, Y = -e_3 (to the left of the heading), Z = e_2, so ISO's F_y is minus
``lateral_force``, M_x is ``overturning_moment`` and M_z ``aligning_moment``; a positive slip
angle (the centre moving toward +x_3) gives F_y > 0 (SAE J670's and Pacejka's sense).
"""

from __future__ import annotations

import math

import numpy as np

from fenics_rolling import compat
from fenics_rolling.physics.contact import stick_velocity
from fenics_rolling.steady.gauges import LOADS_3D


def contact_rows(solver) -> np.ndarray | None:
    """The tread facets in contact, each by its means (the residual's quadrature): rows
    (x - z1, y, p_n, p_t, slip, stick), in 3D then (p_tz, slip_z, z), stick judged on the
    slip's magnitude; sorted by x - z1 (+ ahead), gathered on rank 0 (None elsewhere). Facet
    means, not nodal values: the slip's derivative D u is two-valued at a vertex, and in the
    stick zone, where p_t/p_n follows s/nu ~ 1e-4 of the speed, nodal values alternate between
    vertex and mid-edge nodes."""
    p = solver.problem
    width = 6 if p.gdim == 2 else 9
    if solver._patch is None:
        Q = compat.vector_space(p.msh, 0, family="DG", dim=width)
        solver._patch = (Q, compat.create_form(solver.forms.patch_form(Q)))
    Q, form = solver._patch
    b = compat.assemble_vector_new(form)
    owned = Q.dofmap.index_map.size_local
    sums = b.array_r.reshape(-1, width)[:owned]
    b.destroy()
    rows = sums[sums[:, 0] > 0.0]
    means = rows[:, 1:] / rows[:, :1]
    p_n, p_t, slip, x, y = means.T[:5]
    lateral = means[:, 5:]          # 3D: p_tz, s_z, z
    hit = p_n > 0.0
    body = p.body.motion(p.u_force, p.v_force)
    nu = solver.scene.friction.regularisation_velocity
    speed = np.hypot(slip, lateral[:, 1]) if width == 9 else np.abs(slip)
    stick = speed < stick_velocity(nu)
    local = np.column_stack([x - body.centre[0], y, p_n, p_t, slip, stick, lateral])[hit]
    gathered = solver.comm.gather(local, root=0)
    if solver.comm.rank != 0:
        return None
    rows = np.vstack(gathered)
    return rows[np.argsort(rows[:, 0])]


def lateral(solver, m: dict, F_N: float, F_T: float) -> dict:
    """3D: the slip angle and camber, the bedding's lateral force (+ along t, +x_3 at zero
    camber: ``steady.ground``), its moments about the contact centre C (the mid-plane on the
    support below the centre), about the heading (overturning) and about the support's normal
    (self-aligning), the horizontal force's ratio to F_N, the centre's lateral velocity, and
    the multipliers that hold the hub (``steady.gauges``); ``m``: the solver's scalar
    measures."""
    F_L = m["lateral_force"]
    held = dict(zip(LOADS_3D[2:], solver.loads[2:]))
    return {"slip_angle": float(solver.forms.slip_angle.value),
            "camber": float(solver.forms.camber.value), "lateral_force": F_L,
            "lateral_velocity": m["momentum_z"] / solver.problem.wheel_mass,
            "overturning_moment": m["overturning_moment"],
            "aligning_moment": m["aligning_moment"],
            "horizontal_friction_ratio": (math.hypot(F_T, F_L) / F_N if F_N > 0
                                          else float("nan")), **held}
