"""Static equilibrium after the settle phase, and the Winkler contact width."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import annulus_mass, simulation
from fenics_rolling.scene import MODEL_KINDS
from fenics_rolling.physics.contact import rigid_winkler_half_width


@pytest.mark.mpi
@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_settled_wheel_carries_its_weight(kind):
    """After the settle phase F_N = (m + m_axle) g + F_G and F_T = 0, at rest.

    Tolerance 1e-3 relative (the issue's). The weight here comes from the analytic annulus mass
    (the order-2 mesh reproduces it to ~1e-6), not from the code's own sum, so a lost or doubled
    load, a wrong axle mass or a wrong contact integral fails the test. At rest the patch still
    creeps at |s| << nu (regularised friction) and the settle damping's drag on that creep is
    ~1e-4 of the weight, well inside the tolerance.
    """
    sim = simulation(f"model.kind={kind}", "loads.axle_mass=40.0", "time.drive_time=0.0")
    sim.settle()
    loads = sim.scene.loads
    weight = (annulus_mass(sim) + loads.axle_mass) * loads.gravity + loads.axle_load
    settled = sim.rows[-1]
    assert settled["phase"] == "settle"
    assert settled["normal_force"] == pytest.approx(weight, rel=1e-3)
    assert abs(settled["tangential_force"]) < 1e-3 * weight
    # at rest: no vertical motion left, kinetic energy a tiny fraction of W times the sink
    sink = sim.scene.reference_centre[1] - settled["z2"]
    assert settled["kinetic_energy"] < 1e-5 * weight * sink
    assert abs(settled["v2"]) < 1e-4


def test_stiff_wheel_contact_half_width_matches_rigid_winkler():
    """A nearly rigid wheel (E = 1e11 Pa) pressed by W: half-width a = (3 W R / (2 k))^(1/3).

    Tolerance 2 %: the contact length is the quadrature of the in-contact indicator, resolved to
    a quarter of a 2.5 mm tread facet (~1 % of a = 28 mm) at each edge; springs per reference
    tread length and the arc-versus-chord difference are O((a/R)^2) ~ 1 % of W, 0.3 % of a; the
    wheel's own compliance is ~1e-4 of the bedding's.
    """
    W, k = 6000.0, 1.0e8
    sim = simulation("mesh.size=0.03", "mesh.tread_size=0.0025", "material.young_modulus=1e11",
                     "loads.gravity=0.0", f"loads.axle_load={W}", f"bedding.modulus={k}",
                     "time.settle_time=0.05", "loads.ramp_time=0.04", "time.drive_time=0.0")
    sim.settle()
    row = sim.rows[-1]
    R = sim.scene.wheel.outer_radius
    a = rigid_winkler_half_width(W, R, k)
    assert row["normal_force"] == pytest.approx(W, rel=1e-3)   # at rest (see the settle test)
    assert 0.5 * row["contact_length"] == pytest.approx(a, rel=2e-2)
    # the centre sinks by the rigid-cylinder indentation delta = a^2 / (2 R) (measured 1e-4; 0.5 %)
    delta = sim.scene.reference_centre[1] - row["z2"]
    assert delta == pytest.approx(a * a / (2.0 * R), rel=5e-3)


@pytest.mark.parametrize("counted_per", ["support", "reference"])
def test_winkler_springs_are_counted_per_length_of_support(counted_per):
    """A wheel pressed rigidly down by delta and stretched horizontally by (1 + e): Winkler's
    springs stand on the support, so F_N = k times the area of the penetrating segment of the
    deformed tread, (1 + e) A_seg(delta) with A_seg = R^2 acos(1 - delta/R) - (R - delta)
    sqrt(2 R delta - delta^2). Counted per reference tread length instead ("reference") the
    stretch is missed: F_N = k times the arc integral of g, about A_seg / (1 + e) times the
    stretch less. Tolerance 1 % (the P2 circle and the kink of max(g, 0) inside the facets at
    contact quadrature degree 6; measured 6e-5, and 0.912 of it per reference length); e = 0.1
    tells the two apart by 9 %."""
    from fenics_rolling.models import create_problem
    from fenics_rolling.scene import load_scene

    scene = load_scene(None, ["mesh.size=0.02", "mesh.tread_size=0.005", "output.probes=[]",
                              f"bedding.counted_per={counted_per}"])
    p = create_problem(scene, MPI.COMM_WORLD)
    R, k, delta, e = scene.wheel.outer_radius, scene.bedding.modulus, 0.004, 0.1
    X = p.V.tabulate_dof_coordinates()[:, :2]
    u = np.column_stack((e * (X[:, 0] - scene.reference_centre[0]),
                         np.full(len(X), -delta)))
    for f in (p.u_n, p.u_force):
        f.x.array[:] = u.ravel()
    segment = R**2 * math.acos(1.0 - delta / R) - (R - delta) * math.sqrt(2 * R * delta
                                                                          - delta**2)
    expected = k * (1.0 + e) * segment
    F_N = p.scalar("normal_force")
    if counted_per == "support":
        assert F_N == pytest.approx(expected, rel=1e-2)
    else:
        assert F_N < expected / (1.0 + 0.8 * e)
