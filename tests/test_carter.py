"""Carter's creep curve (1926): an elastic cylinder rolling on a rigid flat under a driving
tangential force, the steady state of ``fenics_rolling.steady`` against the closed form
(``steady.carter``: F_T / (kappa F_N) = 1 - (1 - |xi| / xi_s)^2, c / a = 1 - |xi| / xi_s,
xi_s = kappa a / R, a Hertz's half-width on a rigid flat, xi from free rolling).

The scene: R 0.5 m (a thick annulus, hub 0.25 m: the tread is 11 a deep), E 2 MPa, nu 0.49,
F_N = 2000 N/m (no gravity: the axle load is F_N), undamped, kappa 1, v 1 m/s, the bedding
stiff (1e10 N/m^3: the patch sinks 5.5 micrometres into it, 0.5 % of the cylinder's
indentation). The mesh is refined at the patch alone (``mesh.patch_size``, which the axle
frame allows: the patch stays at the bottom): 5 mm elements within 3 a = 66 mm of the lowest
tread point (a = 22 mm: 9 facets over the patch), 1 cm on the rest of the tread, 8 cm in the
bulk. One module-scoped curve (free rolling and xi / xi_s = 0.25, 0.5, 0.75) is shared by the
tests. ``studies/patch_refinement.py`` compares refined and uniform treads down to 1.25 mm.
"""

from __future__ import annotations

import pytest
from mpi4py import MPI

from fenics_rolling.scene import load_scene
from fenics_rolling.steady.carter import carter, curve as carter_curve

RADIUS, YOUNG, POISSON, LOAD, KAPPA, SPEED = 0.5, 2.0e6, 0.49, 2000.0, 1.0, 1.0
PATCH, TREAD = 0.005, 0.01
CARTER = [f"wheel.outer_radius={RADIUS}", "wheel.hub_radius=0.25", "mesh.size=0.08",
          f"mesh.tread_size={TREAD}", f"mesh.patch_size={PATCH}",
          f"material.young_modulus={YOUNG}",
          f"material.poisson_ratio={POISSON}", "material.retardation_time=0",
          "bedding.modulus=1e10", f"loads.axle_load={LOAD}", "loads.gravity=0",
          "loads.axle_force=0", f"friction.coefficient={KAPPA}", f"steady.speed={SPEED}",
          "output.probes=[]", "output.fields=false"]
#: Where the curve is checked: xi / xi_s.
POINTS = (0.25, 0.5, 0.75)


@pytest.fixture(scope="module")
def curve():
    """(free-rolling summary, omega_0, a, xi_s, [(r, summary, contact rows)])."""
    c = carter_curve(load_scene(None, CARTER), POINTS, MPI.COMM_WORLD)
    return c.free, c.omega_0, c.a, c.xi_s, c.points


def test_free_rolling_is_a_hertz_contact(curve):
    """At F_T = 0 the patch is Hertz's: its length 2a to 4 % (measured 2.2 % longer here, 2.9
    and 4.0 % on finer meshes, 5 and 2.5 mm with a 4 cm bulk: the bedding's sink and the
    geometric non-linearity at strains of a / 2R = 2 % widen it), under F_N = the axle load;
    the free-rolling omega_0 lies below v / h (the tread is stretched in the patch)."""
    free, omega_0, a, _, _ = curve
    assert abs(free["tangential_force"]) < 1e-5 * LOAD
    assert free["normal_force"] == pytest.approx(LOAD, rel=1e-6)
    assert free["contact_length"] == pytest.approx(2.0 * a, rel=0.04)
    assert omega_0 < SPEED / free["centre_height"]


def test_the_creep_curve_is_carters(curve):
    """F_T / (kappa F_N) at xi / xi_s = 0.25, 0.5, 0.75 within 0.025 of Carter's 0.4375, 0.75,
    0.9375: measured +0.0037, +0.0053, -0.0000 on this mesh (5 mm at the patch), +0.0003,
    +0.0004, -0.0074 on a uniform 5 mm tread, -0.011, -0.019, -0.018 with a 4 cm bulk, and
    -0.007, -0.016, -0.019 on a uniform 1.25 mm tread (``studies/patch_refinement.py``). The
    friction's upwinding (``steady.forms.UPWIND``) is part of it, O(h): UPWIND 0.5 instead of
    1 gave -0.007, -0.013, -0.014 on 5 mm and -0.006, -0.010, -0.017 on 2.5 mm. So the
    model's own limit lies 1 to 2 % of kappa F_N below Carter's at xi/xi_s = 0.75 (with
    kappa 0.5, nu 2e-5 m/s: -0.008, -0.011, -0.008 on 5 mm), and the coarse bulk's error
    cancels part of it: Carter's is the limit a / R -> 0 of linear
    elasticity with nu = 0.5, and here a / R = 0.044 (strains of 2 %, shear strains of
    kappa p_0 / G = 8 % in the SVK material), nu = 0.49 leaves a normal-tangential coupling
    (1 - 2 nu) / (2 (1 - nu)) = 0.02, and the patch is 2 to 4 % longer than Hertz's. The
    arctan law's regularisation (nu = 1e-4 m/s against slips of 1e-2 in the slip zone) costs
    less than 0.3 %. The curve rises and stays below kappa."""
    _, _, _, _, points = curve
    ratios = []
    for r, state, _ in points:
        ratio = state["tangential_force"] / (KAPPA * state["normal_force"])
        print(f"Carter: xi/xi_s = {r}: F_T/(kappa F_N) = {ratio:.5f} against {carter(r):.5f}")
        assert ratio == pytest.approx(carter(r), abs=0.025)
        ratios.append(ratio)
    assert ratios == sorted(ratios) and ratios[-1] < 1.0


def test_the_adhesion_zone_is_carters(curve):
    """The stick zone lies at the leading edge, its length 2c with c / a = 1 - xi / xi_s: 0.75,
    0.5, 0.25 within 0.06 (a quarter of a 5 mm facet over a = 22 mm is 0.057 a). c from the
    stick length at the quadrature points (|s| < 6.3 nu, where the regularised law reaches
    0.9 kappa p_n: ``stick_fraction``): measured 0.758, 0.531, 0.267 here, 0.767, 0.471,
    0.214 on a uniform 5 mm tread, 0.774, 0.526, 0.271 with a 4 cm bulk, 0.770, 0.532, 0.306
    on a uniform 1.25 mm tread (the patch 4 % longer than Hertz's). The span of the sticking facets' centres (``steady.json``'s
    stick_from, stick_to) is one facet shorter than the zone: half a facet (0.11 a) short in c,
    what the issue's 0.63 a and 0.13 a against 0.75 and 0.25 were.

    Every sticking facet lies ahead of every sliding one, and the leading facet's traction is
    below saturation (|p_t| < 0.9 kappa p_n); its slip, a mean over a facet that is partly
    out of contact, is not a measure of sticking."""
    _, _, a, _, points = curve
    for r, state, rows in points:
        c = 0.5 * state["stick_fraction"] * state["contact_length"]
        print(f"Carter: xi/xi_s = {r}: c/a = {c / a:.4f} against {1.0 - r:.4f}")
        assert c / a == pytest.approx(1.0 - r, abs=0.06)
        if MPI.COMM_WORLD.rank == 0:
            x, p_n, p_t, stick = rows[:, 0], rows[:, 2], rows[:, 3], rows[:, 5] > 0
            assert abs(p_t[-1]) < 0.9 * KAPPA * p_n[-1], rows[-1]
            inner = slice(0, len(x) - 1)
            x, stick = x[inner], stick[inner]
            assert stick.any() and not stick.all()
            assert x[stick].min() > x[~stick].max(), rows
