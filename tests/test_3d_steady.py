"""Steady rolling of the 3D tyre in the axle frame, under a slip angle (``steady`` in 3D).

The default wheel as a 0.1 m tyre on the coarse 3D mesh of ``test_wheel_3d`` (0.06 m, 3 cm at
the tread), meshed on one half and mirrored (``mesh.mirrored``), so that the mesh is symmetric
about the mid-plane: z -> -z maps the state at (alpha, gamma) to the state at (-alpha, -gamma)
exactly, and the symmetry tests can ask for round-off. The wheel turns at a given Omega (v =
1 m/s, near free rolling), and the slip angle or the camber is continued from straight
rolling. Poisson's ratio is 0 in the cornering states: the camber thrust is then the brush
model's, toward the side the wheel leans (at nu = 0.3 the loaded edge's Poisson bulge, held by
the sticking patch, pushes the other way and wins on this solid tyre: measured, docs/3d.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from conftest import OTHER_PARTITION, ROOT, SUBPROCESS_ENV
from fenics_rolling.scene import load_scene
from fenics_rolling.steady import stability
from fenics_rolling.steady.solver import SteadySolver

WIDTH = 0.1
#: The tyre, its loads as totals (the 2D scene's 3000 N/m over the width), rolling at v = 1 m/s
#: and Omega = 3.4174 rad/s (a slip ratio near -1e-3).
TYRE = ["mesh.dim=3", "mesh.size=0.06", "mesh.tread_size=0.03", f"wheel.width={WIDTH}",
        "mesh.mirrored=true", "loads.basis=total", f"loads.axle_load={3000.0 * WIDTH}",
        "loads.moment=0", "loads.axle_force=0", "output.probes=[]", "output.fields=false",
        "steady.speed=1.0", "steady.angular_velocity=3.4174", "steady.continuation_steps=4"]
#: The slip angle of the tests (rad): linear in the brush model, theta alpha = 0.01 (theta =
#: C_alpha / (3 kappa F_z) ~ 5 here); the camber (rad), below the flat tread's edge lift.
ALPHA, GAMMA = 0.002, 0.005
#: The cornering states' scene
CORNERING = TYRE + ["material.poisson_ratio=0.0"]


@pytest.fixture(scope="module")
def cornering():
    """The solver (nu = 0) and its states at alpha = 0, +-ALPHA and at gamma = GAMMA, each
    from the straight one: keys 0.0, ALPHA, -ALPHA, "camber"."""
    scene = load_scene(None, CORNERING)
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    states = {0.0: solver.solve(scene.steady)}
    x0, loads0 = solver.forms.x.x.array.copy(), solver.loads.copy()
    for key, alpha, gamma in ((ALPHA, ALPHA, 0.0), (-ALPHA, -ALPHA, 0.0),
                              ("camber", 0.0, GAMMA)):
        solver.forms.x.x.array[:], solver.loads[:] = x0, loads0
        solver.forms.slip_angle.value = solver.forms.camber.value = 0.0
        solver.at(-3.4174, 1.0, 1, slip_angle=alpha, camber=gamma)
        states[key] = solver.summary()
        states[key]["rows"] = solver.contact_rows()
    return solver, states


def test_the_mirrored_tyre_rolling_straight_has_no_lateral_force(cornering):
    """At alpha = 0 the problem and the mesh are symmetric about the mid-plane: no lateral
    force, no overturning or self-aligning moment, no lateral hub load, to Newton's tolerance
    (its residual, 1e-3 of a time step's, is 5e-7 N: the bound 1e-9 F_N is 5e-7 N; measured
    1e-11 N). An unsymmetric mesh of these sizes gave 0.1 N, and 17 N on a 1.5 cm tread."""
    solver, states = cornering
    s = states[0.0]
    F_N, R = s["normal_force"], solver.scene.wheel.outer_radius
    assert abs(s["lateral_force"]) < 1e-9 * F_N
    assert abs(s["lateral_axle_force"]) < 1e-9 * F_N
    for key in ("overturning_moment", "aligning_moment", "overturning_axle_moment",
                "yaw_axle_moment"):
        assert abs(s[key]) < 1e-9 * F_N * R, key


def test_lateral_force_and_moments_are_odd_in_the_slip_angle(cornering):
    """z -> -z maps (alpha, gamma) to (-alpha, -gamma): F_y, M_x and M_z are odd, F_x, F_z, the
    moment and the sink even, to Newton's tolerance on the force's scale F_N (1e-7 F_N = 5e-5 N,
    1e-5 of F_y here; measured 1e-10 F_N, and the same for gamma = +-0.005, which the suite
    does not repeat: the same symmetry)."""
    solver, states = cornering
    plus, minus = states[ALPHA], states[-ALPHA]
    F_N, R = plus["normal_force"], solver.scene.wheel.outer_radius
    for key in ("lateral_force", "lateral_axle_force"):
        assert abs(plus[key] + minus[key]) < 1e-7 * F_N, key
    for key in ("overturning_moment", "aligning_moment", "yaw_axle_moment"):
        assert abs(plus[key] + minus[key]) < 1e-7 * F_N * R, key
    for key in ("tangential_force", "normal_force", "axle_force"):
        assert abs(plus[key] - minus[key]) < 1e-7 * F_N, key
    assert abs(plus["moment"] - minus["moment"]) < 1e-7 * F_N * R
    assert abs(plus["centre_height"] - minus["centre_height"]) < 1e-9 * R


def test_the_axle_holds_what_the_bedding_pushes(cornering):
    """Steady, the wheel's momentum is constant: the axle's lateral and longitudinal forces
    (the multipliers) balance the bedding's lateral force and friction to Newton's tolerance
    (translations are test functions of the P2 space, and the inertia and internal forces do
    no work on them: 1e-8 F_N, measured 1e-12 F_N); the bedding carries the weight and F_G to
    1e-4 (the centrifugal term on the curved P2 mesh's mass centre: measured 3e-6)."""
    solver, states = cornering
    s = states[ALPHA]
    F_N = s["normal_force"]
    assert abs(s["lateral_force"] + s["lateral_axle_force"]) < 1e-8 * F_N
    assert abs(s["tangential_force"] + s["axle_force"]) < 1e-8 * F_N
    weight = solver.problem.weight
    assert F_N == pytest.approx(weight, rel=1e-4)


def test_slip_angle_and_camber_push_as_the_brush_model_says(cornering):
    """The brush model's signs (ISO 8855's axes: F_y = minus the force along t, +z here).
    - A slip angle alpha > 0 moves the centre toward +z: the sticking tread is dragged to -z
      and the bedding pushes the tyre to -z, F_y > 0, and behind the contact centre, M_z < 0
      (the self-aligning moment): the pneumatic trail -M_z/F_y lies within the patch, between
      0 and the farthest facet's distance behind the centre (measured 35 mm, the patch reaching
      56 mm; the brush's a/3 holds for a bristle bed, not this thick tyre's carcass, which
      spreads a deflection along the patch: 13 to 35 mm with nu and the longitudinal slip).
    - A camber gamma > 0 leans the top toward +z. Near the patch the rim, seen from above, is a
      parabola bending toward the lean at both ends, (xi^2 / 2R) sin gamma: the tread sticks
      where it entered, outside the rim's line, so the bedding pushes the tyre toward the lean:
      the force along +z, F_y < 0 (measured 0.86 N; the brush's C_alpha a / (3 R) gamma with
      the same tyre's C_alpha, 1.2 N, the factor again the carcass's). The camber thrust is
      far below the slip angle's (C_gamma / C_alpha ~ a / 3R ~ 0.04)."""
    solver, states = cornering
    s = states[ALPHA]
    F_y, M_z = -s["lateral_force"], s["aligning_moment"]
    assert F_y > 0.0 and M_z < 0.0
    behind = -float(np.min(s["rows"][:, 0])) if s["rows"] is not None else 1.0
    assert 0.0 < -M_z / F_y < behind
    assert F_y < 0.1 * solver.scene.friction.coefficient * s["normal_force"]    # linear range
    thrust = states["camber"]["lateral_force"]
    assert thrust > 0.0
    assert thrust / GAMMA < 0.2 * (F_y / ALPHA)


def test_plane_strain_slice_is_the_2d_steady_state():
    """The 3D tyre with u_z = 0 on both sides (``model.sides = "plane-strain"``) is the 2D
    plane-strain wheel: per metre of width, at the same Omega and v, the bedding force to 1e-3
    (it carries the weight: measured 3e-6), the sink to 5e-4 R (measured 6e-5 R), the bounce
    and the pitch eigenvalues (``stability``, the sides' constraint in K alone) to 2 % of
    |lambda| (measured 0.6 % and 0.7 %: 55.70 against 55.40 1/s, 101.48 against 100.80), and the
    slip ratio, friction force and moment within the mesh's spread. At fixed Omega near free
    rolling the friction follows the creep slope, ~1e6 N/m per unit slip: tetrahedra against
    triangles of the same sizes, 3 cm at the tread, differ by 5.5 % in the slip ratio and 6.7 %
    in F_T and M (measured; 0.7 % in the slip ratio on a 1.5 cm tread, and the 2D model's own
    F_T and M move by 5 % from 3 to 1.5 cm). The bounds: 10 %. A missing width factor or a
    wrong 3D hub moment would be off by far more."""
    common = [o for o in TYRE if not o.startswith(("mesh.dim", "mesh.mirrored", "wheel.width",
                                                   "loads."))]
    common += ["loads.moment=0", "loads.axle_force=0"]
    results, spectra = {}, {}
    for name, extra in (("2d", []), ("3d", ["mesh.dim=3", f"wheel.width={WIDTH}",
                                           "model.sides=plane-strain"])):
        scene = load_scene(None, common + extra)
        solver = SteadySolver(scene, MPI.COMM_WORLD)
        results[name] = solver.solve(scene.steady)
        modal, shares, _ = stability.spectrum(solver, 8, max_frequency=20.0)
        # the elastic oscillations (a mode mostly in the shift and relabelling, share >= 1/2,
        # is the relabelling's discrete artefact: 2D has one at 96 1/s)
        spectra[name] = [e.value for e, share in zip(modal, shares)
                         if share < 0.5 and e.value.imag > 1.0]
    flat, slab = results["2d"], results["3d"]
    bounce, pitch = sorted(spectra["2d"], key=lambda v: v.imag)[:2]
    for value in (bounce, pitch):
        nearest = min(spectra["3d"], key=lambda v: abs(v - value))
        assert abs(nearest - value) < 0.02 * abs(value)
    R = 0.3
    assert slab["normal_force"] / WIDTH == pytest.approx(flat["normal_force"], rel=1e-3)
    assert abs(slab["centre_height"] - flat["centre_height"]) < 5e-4 * R
    assert slab["slip_ratio"] == pytest.approx(flat["slip_ratio"], rel=0.1)
    for key in ("tangential_force", "moment"):
        assert slab[key] / WIDTH == pytest.approx(flat[key], rel=0.1), key
    assert "lateral_axle_force" not in slab          # held sideways by its sides


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")
def test_3d_steady_on_two_ranks_is_the_serial_state(cornering, tmp_path):
    """``fenics-rolling steady`` on 2 ranks at the slip angle gives the serial state (to
    ``conftest.OTHER_PARTITION`` of the force's scale F_N: Newton's tolerance and a partition's
    sums), and writes the 3D contact table (p_tz, slip_z and z besides the 2D columns)."""
    solver, states = cornering
    serial = states[ALPHA]
    out = tmp_path / "steady3d"
    # two continuation steps (the serial fixture took four and one): the same state
    sets = [f"--set={o}" for o in CORNERING + [f"steady.slip_angle={ALPHA}",
                                               "steady.continuation_steps=2"]]
    subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable, "-m",
                    "fenics_rolling", "steady", "--out", str(out), *sets], check=True,
                   env=SUBPROCESS_ENV, cwd=ROOT, capture_output=True, timeout=600)
    result = json.loads((out / "steady.json").read_text())
    F_N, R = serial["normal_force"], solver.scene.wheel.outer_radius
    for key in ("lateral_force", "tangential_force", "normal_force", "lateral_axle_force"):
        assert abs(result[key] - serial[key]) < OTHER_PARTITION * F_N, key
    for key in ("aligning_moment", "overturning_moment", "moment"):
        assert abs(result[key] - serial[key]) < OTHER_PARTITION * F_N * R, key
    assert (out / "footprint.png").stat().st_size > 0
    header = (out / "contact.csv").read_text().splitlines()[0].split(",")
    assert header == ["x", "y", "p_n", "p_t", "slip", "stick", "p_tz", "slip_z", "z"]
    table = np.loadtxt(out / "contact.csv", delimiter=",", skiprows=1)
    assert len(table) == len(serial["rows"])
    # the tread's lateral traction over the patch is the lateral force (facet means x areas
    # are not in the table: its sign is)
    assert np.sign(table[:, 6].sum()) == np.sign(serial["lateral_force"])


def test_undamped_frictionless_3d_rolling_is_conservative():
    """Without Kelvin-Voigt damping and friction, on a bedding counted per reference area (a
    conservative spring), the rolling tyre's linearised motion is gyroscopic and conservative
    but for the follower moment's small tangent and the discrete annulus's departure from
    rotational invariance: its oscillations neither grow nor decay, |Re lambda| <= 2e-4
    |lambda|, nearly a hundredth of the damped tyre's slowest decay (Kelvin-Voigt: 1.7e-2
    |lambda| for the bounce, 4.4e-2 for the slow yaw-roll mode). Measured up to 5e-7 |lambda|
    on gmsh 4.8's mesh and 5.9e-5 on gmsh 4.13's (the 11 Hz lateral mode: the mesh's, not
    the machine's, since round-off is 1e-12 here). And the verdict is not "unstable": the
    yaw, free without friction, is a real pair +-4e-4 1/s inside its error bar. A check of the 3D inertia: the skew gyroscopic term, the
    centrifugal term on Y_perp (on Y the axial body force rho Omega^2 z would be a spurious
    load) and the dead hub moments."""
    scene = load_scene(None, TYRE + ["material.retardation_time=0", "friction.law=none",
                                     "bedding.counted_per=reference"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    solver.solve(scene.steady)
    modal, shares, _ = stability.spectrum(solver, 8, max_frequency=20.0)
    swinging = [e for e, share in zip(modal, shares)
                if share < stability.NEUTRAL_SHARE and abs(e.value.imag) > 1.0]
    assert len(swinging) >= 4
    for e in swinging:
        assert abs(e.value.real) <= 2e-4 * abs(e.value), e.value
    assert stability.verdict(modal, shares)["verdict"] != "unstable"
