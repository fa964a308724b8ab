"""The support's axes in the axle frame of a 3D steady state: camber by a tilted bedding.

The wheel stays upright in the frame (its axle along e_3, the mesh unchanged) and the support
plane tilts instead: a camber gamma, the wheel's right-hand rotation about its heading e_1
(the top toward +e_3), is the support's normal n = (0, cos gamma, -sin gamma), with the
heading e_1 and t = e_1 x n = (0, sin gamma, cos gamma) in the plane (t = e_3 at gamma = 0).
gamma is a ``fem.Constant``: it is continued on one mesh and one compiled form.

- The bedding reads a tread point in the support's axes, (x . e_1, x . n, x . t): the gap
  along n, the slip the velocity's in-plane part (V . e_1, V . t), the pressure and the friction
  of Eq. (9) as in 2D (``physics.forms.contact_traction``), its support measure
  |(J F^-T N) . n|; the traction goes back to the wheel's axes, p_x e_1 + p_n n + p_t t.
- Gravity and F_G act along -n: ``load_tilt`` adds to the residual what turns the model's
  -e_2 into -n.
- The outputs are the support's: F_N along n, F_T along e_1, the lateral force along t (ISO's
  F_y = -F . t, SAE J670's and Pacejka's sense for the slip angle; the camber's sign as above).
Pitfall (derived): the default flat tread lifts an edge once (w/2) sin gamma exceeds the
patch's sink, ~1 mm here: gamma ~ 0.01 rad; beyond, the patch narrows.
"""

from __future__ import annotations

import ufl

from fenics_rolling.physics import forms


class GroundAxes:
    """The support's axes (e_1, n, t) of the camber ``gamma`` (a fem.Constant), 3D."""

    def __init__(self, gamma):
        c, s = ufl.cos(gamma), ufl.sin(gamma)
        self.e1 = ufl.as_vector((1.0, 0.0, 0.0))
        self.n = ufl.as_vector((0.0, c, -s))
        self.t = ufl.as_vector((0.0, s, c))
        self.e2 = ufl.as_vector((0.0, 1.0, 0.0))

    def to_ground(self, a):
        """A wheel-axes vector's components along (e_1, n, t)."""
        return ufl.as_vector((a[0], ufl.dot(a, self.n), ufl.dot(a, self.t)))

    def to_wheel(self, b):
        """The wheel-axes vector of the components b along (e_1, n, t)."""
        return b[0] * self.e1 + b[1] * self.n + b[2] * self.t

    def traction(self, problem, X, u, velocity):
        """The bedding's traction on the tread per reference area in the support's axes,
        (p_x, p_n, p_t): the transient model's, given the particle velocity."""
        c = problem.params
        factor = forms.support_factor(u, ufl.FacetNormal(problem.msh),
                                      problem.scene.bedding.counted_per, self.n)
        return forms.contact_traction(self.to_ground(X), self.to_ground(u),
                                      self.to_ground(velocity), c.level, c.modulus,
                                      problem.law, factor)

    def height(self, x):
        """A point's height above the support along n (the bedding's y)."""
        return ufl.dot(x, self.n)

    def load_tilt(self, problem, du):
        """The residual's terms that turn gravity and F_G from -e_2 to -n (zero at
        gamma = 0): int rho g (n - e_2) . du, the axle's line mass alike, F_G / L on the hub."""
        c, m, ld = problem.params, problem.measures, problem.loads
        tilt = ufl.inner(self.n - self.e2, du)
        return (c.density * ld.gravity * tilt * m.dx
                + (c.line_mass * ld.gravity + ld.axle_load / c.hub_length) * tilt * m.ds_hub)
