"""The 3D wheel (``mesh.dim = 3``): static equilibrium, the plane-strain limit, lateral friction.

The 3D scenes are the default wheel as a tyre of width w with the 2D scene's loads (per metre
of width in 2D and 3D alike: ``loads.basis``), on a coarse mesh (element size 0.06 m, 0.03 m at the tread; 5-7k P2
dofs), so that each test takes seconds.
"""

import math

import numpy as np
import pytest
from mpi4py import MPI

from conftest import free_problem
from fenics_rolling import compat
from fenics_rolling.scene import MODEL_KINDS, load_scene
from fenics_rolling.simulation import Simulation

COARSE_3D = ["mesh.dim=3", "mesh.size=0.06", "mesh.tread_size=0.03", "output.probes=[]",
             "output.fields=false"]


def scaled_loads(width: float, moment: float = 1450.0, axle_force: float = -4700.0):
    """A tyre of ``width`` with the 2D scene's loads given as its totals (``loads.basis =
    "total"``): the model's own basis in 3D, what the tests below check forces against."""
    return [f"wheel.width={width}", "loads.basis=total", f"loads.axle_load={3000.0 * width}",
            f"loads.moment={moment * width}", f"loads.axle_force={axle_force * width}"]


def simulation(*overrides: str) -> Simulation:
    return Simulation.from_scene(load_scene(None, list(overrides)), MPI.COMM_WORLD)


@pytest.mark.mpi
@pytest.mark.parametrize(("kind", "law"), [(kind, "arctan") for kind in MODEL_KINDS] + [
    pytest.param("nonlinear", "coulomb", marks=pytest.mark.skipif(
        MPI.COMM_WORLD.size > 1, reason="serial: the anchors on 2 ranks are test_cli's (2D)"))])
def test_settled_3d_wheel_carries_its_weight(kind, law):
    """After the settle, the integrated bedding force equals the weight to 1e-3 (the issue's
    tolerance; the settle's own at-rest test uses the same bound, and the creeping patch's
    drag on the settle damping is ~1e-4 W). The weight is the discrete tyre's: its mass
    matches rho pi (R^2 - r_h^2) w to 1e-3 on this P2 mesh (curved cells; the geometry test
    has 1e-4 on a finer one). A symmetric wheel gets no lateral force: below 1e-3 W (the
    unstructured mesh is not mirror-symmetric in z; measured 3e-4 W). For every model kind
    (the corotational one turns its frame with the best-fit 3D rotation). Under exact Coulomb
    (the return mapping onto the disc |p_t| <= kappa p_n, (x, z) anchors at every node;
    serially, for the suite's time) the same, every node of the patch within the disc to
    round-off (1e-9 of kappa times the patch's peak pressure; measured 1e-13) and the settled
    patch sticking."""
    width = 0.1
    sim = simulation(*COARSE_3D, *scaled_loads(width), "time.settle_time=0.15",
                     "loads.ramp_time=0.05", f"model.kind={kind}", f"friction.law={law}")
    sc = sim.scene
    exact = sc.material.density * math.pi * (sc.wheel.outer_radius**2
                                             - sc.wheel.hub_radius**2) * width
    assert sim.problem.wheel_mass == pytest.approx(exact, rel=1e-3)
    sim.settle()
    row = sim.rows[-1]
    assert sim.at_rest()
    assert row["normal_force"] == pytest.approx(sim.weight, rel=1e-3)
    assert abs(row["lateral_force"]) < 1e-3 * sim.weight
    # it sank onto the bedding by about the 2D section's sink (a few mm), centred in z
    assert 1e-3 < sc.reference_centre[1] - row["z2"] < 2e-2
    # exact Coulomb holds where the patch stuck as it landed: the mesh's asymmetry (the
    # lateral force above) shifts the tyre by a few tens of micrometres first (measured 1.8e-5
    # m), which the arctan law's creep takes back, to below 1e-5 m (3e-5 R). Measured: under
    # 1e-6 m on gmsh 4.8's mesh (Debian 12), 4e-6 to 5.2e-6 m on gmsh 4.13's (Debian 13: another
    # unstructured mesh of the same sizes, another asymmetry)
    assert abs(row["z3"]) < (1e-5 if law == "arctan" else 1e-4)
    rows = sim.problem.patch_rows()        # rank 0 gathers (collective)
    if law == "coulomb" and rows is not None:
        # the disc's bound to round-off on the patch's peak pressure (an edge node's own p_n
        # is near zero as it lands)
        traction, kappa_p = np.hypot(rows[:, 6], rows[:, 10]), sc.friction.coefficient * rows[:, 5]
        assert np.all(traction - kappa_p <= 1e-9 * kappa_p.max())
        assert row["stick_fraction"] > 0.5


@pytest.mark.mpi
@pytest.mark.parametrize("solver", [
    pytest.param("auto", marks=pytest.mark.skipif(MPI.COMM_WORLD.size > 1,
                                                  reason="serially: the suite's time")),
    pytest.param("newtonls", marks=pytest.mark.skipif(MPI.COMM_WORLD.size == 1,
                                                      reason="on 2 ranks: the suite's time"))])
def test_plane_strain_slice_reproduces_the_2d_model(solver):
    """One scene in 2D and 3D is one wheel: the scene with ``mesh.dim = 3`` and u_z = 0 on
    both sides (``model.sides = "plane-strain"``), its loads per metre of width as the 2D
    run's, reproduces the 2D plane-strain run's rigid-body motion and its forces per width:
    settle, then a moment that rolls the wheel (sticking patch). The
    constraint enters the condensed solver (this mesh's "auto") and PETSc's Newton differently
    (zeroed rows of the bulk factor and contact block; Dirichlet rows of the Jacobian): both.

    Tolerance: the two differ by the discretisation (tetrahedra of the 3D mesh against the
    2D triangles, same element sizes). The 2D model's own mesh error on this scene, measured
    as the difference to the 2D mesh halved, is 2e-4 R on the sink and 0.2-0.35 % on v1, omega
    and alpha at the end of the drive; the 3D slice was within 5e-5 R and 0.3 % of the 2D run.
    The bounds, 5e-4 R and 1 %, leave a factor 3 on that while a missing width factor or a
    wrong 3D moment or friction term would be off by far more."""
    width = 0.05
    common = ["time.settle_time=0.1", "time.drive_time=0.1", "loads.ramp_time=0.04",
              "loads.axle_force=0.0", "mesh.size=0.06", "mesh.tread_size=0.03",
              "output.probes=[]", "output.fields=false"]
    # one scene, per metre of width: only the dimension (and the sides) differ
    common += ["loads.moment=300.0", f"wheel.width={width}"]
    flat = simulation(*common)
    slab = simulation(*common, "mesh.dim=3", "model.sides=plane-strain",
                      f"solver.snes_type={solver}")
    assert slab.scene.loads.moment == pytest.approx(300.0 * width, rel=1e-15)
    for sim in (flat, slab):
        sim.run()
    a, b = flat.rows, slab.rows
    assert len(a) == len(b)
    R = flat.scene.wheel.outer_radius
    z2 = np.array([[r["z2"] for r in rows] for rows in (a, b)])
    assert np.max(np.abs(z2[1] - z2[0])) < 5e-4 * R
    for name in ("v1", "omega", "alpha"):
        x, y = np.array([r[name] for r in a]), np.array([r[name] for r in b])
        assert abs(y[-1] - x[-1]) < 1e-2 * abs(x[-1]), name
    # forces per width; the bedding force once settled
    assert b[-1]["normal_force"] / width == pytest.approx(a[-1]["normal_force"], rel=1e-2)
    # no lateral motion under the constraint but the interior's z-motion, a discretisation
    # artefact of the mesh not being mirror-symmetric in z (measured 2e-6 of v1)
    assert abs(b[-1]["v3"]) < 1e-4 * abs(b[-1]["v1"])
    assert abs(b[-1]["lateral_slip"]) < 1e-4 * abs(b[-1]["v1"])
    # the constraint holds exactly (the condensed solver's frame, the best-fit 3D rotation,
    # has a tilt of ~1e-8 here that would otherwise leak into u_z; it did, 1e-4 m)
    p = slab.problem
    assert MPI.COMM_WORLD.allreduce(len(p.constrained)) > 0
    assert MPI.COMM_WORLD.allreduce(float(np.max(np.abs(p.u.x.array[p.constrained]),
                                                 initial=0.0)), op=MPI.MAX) == 0.0


@pytest.mark.mpi
def test_spinning_wheel_pushed_sideways_obeys_the_vector_friction_law():
    """Eq. (9) with s a vector: a wheel spun by a large moment (its patch slides, |s| ~ 1 m/s
    >> nu) and pushed sideways by a lateral axle force F_L = 0.05 W gets a friction force of
    magnitude kappa F_N (to 2 nu / (pi |s|) ~ 1e-4; bound 1e-3), opposite to the slip: the
    ratio F_lat / F_T of its components, averaged over the last 0.03 s, equals lateral_slip /
    slip of the rigid motion (to 3 %: the patch's points do not all slip in quite the centre's
    direction, the wheel tilts a little; measured 1.5 %, step to step 3 %), and the centre
    accelerates sideways by (F_L + F_lat) / m (momentum balance, 1 %; measured 0.03 %). kappa = 0.1 and a wide tyre keep the friction's tipping
    moment kappa F_N h well below the bedding's roll stiffness (a narrow tyre pushed harder
    capsizes, as it should)."""
    width = 0.2
    # the coarsest tread (0.06 m): the sliding patch needs no resolution for these balances
    # (ratio 1.5 %, acceleration 3e-4, |F|/(kappa F_N) 1.2e-4, as at 0.03 m; 12 s against 60)
    sim = simulation(*COARSE_3D, "mesh.tread_size=0.06",
                     *scaled_loads(width, moment=1450.0, axle_force=0.0),
                     "time.settle_time=0.15", "loads.ramp_time=0.02",
                     "friction.coefficient=0.1", f"loads.lateral_force={0.05 * sim_weight(width)}",
                     "time.drive_time=0.06")
    sim.run()
    sc = sim.scene
    late = [r for r in sim.rows if r["t"] >= sim.end_time - 0.03]
    kappa = sc.friction.coefficient
    for r in late:
        assert math.hypot(r["tangential_force"], r["lateral_force"]) == pytest.approx(
            kappa * r["normal_force"], rel=1e-3)
        assert r["slip_velocity"] < -0.5 and r["lateral_slip"] > 0.0
    mean = {k: np.mean([r[k] for r in late]) for k in late[0] if k != "phase"}
    assert mean["lateral_force"] / mean["tangential_force"] == pytest.approx(
        mean["lateral_slip"] / mean["slip_velocity"], rel=3e-2)
    t = np.array([r["t"] for r in late])
    acceleration = np.polyfit(t, [r["v3"] for r in late], 1)[0]
    force = sc.loads.lateral_force + mean["lateral_force"]
    assert acceleration == pytest.approx(force / (sim.problem.wheel_mass + sc.loads.axle_mass),
                                         rel=1e-2)


def sim_weight(width: float) -> float:
    """Weight of the tyre of the default material and wheel with the scaled axle load (N)."""
    scene = load_scene(None, [f"wheel.width={width}"])
    w, m = scene.wheel, scene.material
    return (m.density * math.pi * (w.outer_radius**2 - w.hub_radius**2) * width
            * scene.loads.gravity + 3000.0 * width)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")
def test_3d_mpirun_two_ranks_reproduces_serial(tmp_path):
    """The 3D time series (settle, then a drive with a lateral force) on 2 ranks equals the
    serial one, with the solver of large 3D meshes (Newton, GMRES + GAMG; the condensed one is
    the 2D test's, test_cli). Every column to OTHER_PARTITION, 1e-6 of its physical scale
    (conftest.physical_scales: the lateral force against the weight, the lateral slip and v3
    against the speed scale, z3 against R), as in the 2D test: partitioning changes the
    round-off and GAMG's aggregates, and both are held below the Newton tolerance (1e-9 of the
    weight; GMRES to 1e-8 of each Newton residual)."""
    import subprocess
    import sys

    from conftest import OTHER_PARTITION, SOLVER_COUNTS, SUBPROCESS_ENV, assert_runs_agree
    from fenics_rolling import run_folder

    # the coarsest tread (3858 dofs) and a settle cut at 4 x 0.03 s, before the wheel is at
    # rest: the partitions are what is compared, and both runs do the same (18 s serially,
    # against 45 s at tread 0.03 with the settle to rest)
    scene = COARSE_3D + ["mesh.tread_size=0.06"] + scaled_loads(0.1) + [
        "time.settle_time=0.03", "loads.ramp_time=0.015", "time.drive_time=0.03",
        "loads.lateral_force=20.0", "solver.force_tolerance=1e-9",
        "solver.snes_type=newtonls", "solver.linear_solver=gamg"]
    sets = [a for o in scene for a in ("--set", o)]
    cli = [sys.executable, "-m", "fenics_rolling", "run", "--quiet"]
    for name, prefix in (("serial", []), ("mpi", ["mpirun", "--oversubscribe", "-n", "2"])):
        result = subprocess.run(prefix + cli + ["--out", str(tmp_path / name), *sets],
                                capture_output=True, text=True, env=SUBPROCESS_ENV,
                                timeout=900)
        assert result.returncode == 0, result.stderr[-3000:]

    a, b = (run_folder.read_csv(tmp_path / name / "timeseries.csv") for name in ("serial", "mpi"))
    assert len(a["t"]) == len(b["t"]) > 10

    assert_runs_agree(load_scene(None, scene), a, b, OTHER_PARTITION, skip=SOLVER_COUNTS)


def rotation_matrix(axis: int, angle: float) -> np.ndarray:
    """Counter-clockwise rotation by ``angle`` about the coordinate axis ``axis``."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    D = np.eye(3)
    D[i, i] = D[j, j] = math.cos(angle)
    D[i, j], D[j, i] = -math.sin(angle), math.sin(angle)
    return D


@pytest.mark.mpi
def test_rigid_body_quantities_of_a_rigid_3d_motion():
    """Eq. (6)'s averages recover a rigid motion given to the mesh exactly (1e-9: P2 holds a
    rigid motion exactly and the averages are integrals): the centre, the
    angle and rate about the axle of a wheel also shifted along the axle, the velocity, and
    the axle's tilt (camber for a rotation about x, yaw about y); no spurious tilt rates."""
    sim = simulation(*COARSE_3D, "wheel.width=0.1")
    p = sim.problem
    X = p.V.tabulate_dof_coordinates()
    Xc = np.array(p.mass_centre)
    shift, velocity, alpha, omega = np.array([0.01, -0.005, 0.05]), np.array([0.2, 0.0, 0.1]), \
        0.3, 1.7

    def move(D, rate=0.0):
        x = (X - Xc) @ D.T + Xc + shift
        p.u_n.x.array[:] = (x - X).ravel()
        r = x - (Xc + shift)
        v = velocity + rate * np.column_stack((-r[:, 1], r[:, 0], np.zeros(len(r))))
        p.v_n.x.array[:] = v.ravel()
        return p.rigid_body()

    body = move(rotation_matrix(2, alpha), omega)
    assert np.allclose(body.centre, Xc + shift, rtol=0, atol=1e-9)
    assert np.allclose(body.velocity, velocity, rtol=0, atol=1e-9)
    assert body.angle_wrapped == pytest.approx(alpha, abs=1e-9)
    assert body.omega_z == pytest.approx(omega, rel=1e-9)
    assert abs(body.omega_x) < 1e-9 * omega and abs(body.omega_y) < 1e-9 * omega
    assert abs(body.camber) < 1e-9 and abs(body.yaw) < 1e-9
    tilt = 0.02
    assert move(rotation_matrix(0, tilt)).camber == pytest.approx(-tilt, abs=1e-9)
    assert move(rotation_matrix(1, tilt)).yaw == pytest.approx(tilt, abs=1e-9)
    # a yawed tyre spinning about its turned axle, and turning about y as well: the rates are
    # I^-1 L with the current inertia tensor (L_x / I_xx read the spin's L_x as a rate about x,
    # 1.8 times the yaw rate on the default tyre)
    yaw = 0.3
    D = rotation_matrix(1, yaw)
    rates = np.array([0.0, 0.4, 0.0]) + omega * D[:, 2]           # spin about the turned axle
    x = (X - Xc) @ D.T + Xc + shift
    p.u_n.x.array[:] = (x - X).ravel()
    p.v_n.x.array[:] = (velocity + np.cross(rates, x - (Xc + shift))).ravel()
    body = p.rigid_body()
    assert np.allclose((body.omega_x, body.omega_y, body.omega_z), rates, rtol=0, atol=1e-9)
    assert body.yaw == pytest.approx(yaw, abs=1e-9)


def test_consistent_acceleration_keeps_the_constrained_sides():
    """With u_z = 0 on the sides (model.sides = "plane-strain") the consistent acceleration
    (after a push, at the drive's start) is 0 along z there, exactly, also where the forces
    have z components nearby: the mass matrix's constrained rows and columns are the
    identity's. The state is a shear u_y = e y^2 z, whose stress sigma_yz = mu e y^2 pulls
    along z inside the tyre (without the constraint in M, a_z at the sides was of the same size
    as inside)."""
    sim = simulation(*COARSE_3D, "model.sides=plane-strain", "loads.gravity=0.0",
                     "loads.axle_load=0.0", "wheel.initial_gap=0.5")
    p = sim.problem
    X = p.V.tabulate_dof_coordinates()
    u = np.zeros_like(X)
    u[:, 1] = 1e-3 * (X[:, 1] - 0.8) ** 2 * X[:, 2]
    p.u_n.x.array[:] = u.ravel()
    p.v_n.x.array[:] = 0.0
    sim.consistent_acceleration()
    a_z = p.a_n.x.array.reshape(-1, 3)[:, 2]
    owned = p.V.dofmap.index_map.size_local
    sides = p.constrained // 3
    inside = np.setdiff1d(np.arange(owned), sides)
    assert MPI.COMM_WORLD.allreduce(len(sides)) > 0
    assert MPI.COMM_WORLD.allreduce(float(np.max(np.abs(a_z[sides]), initial=0.0)),
                                    op=MPI.MAX) == 0.0
    assert MPI.COMM_WORLD.allreduce(float(np.max(np.abs(a_z[inside]), initial=0.0)),
                                    op=MPI.MAX) > 1e-3


def _free_3d_problem(kind: str = "linear-corotational"):
    """A 3D tyre of the kind in free space, its residual the bulk force at (u_n, v_n)."""
    return free_problem(COARSE_3D + ["wheel.width=0.1", f"model.kind={kind}"])


#: A cambered (0.2 rad about x), spinning (1 rad about the turned axle) and yawed (0.1 rad) tyre
CAMBERED = rotation_matrix(1, 0.1) @ rotation_matrix(0, 0.2) @ rotation_matrix(2, 1.0)


def _owned_rows_3d(p):
    n = p.V.dofmap.index_map.size_local
    return p.V.tabulate_dof_coordinates()[:n] - np.asarray(p.mass_centre)


def _global_sum(x) -> np.ndarray:
    return MPI.COMM_WORLD.allreduce(np.asarray(x, dtype=float))


def _rotation_angle(R: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0))))


@pytest.mark.mpi
def test_corotational_frame_turns_a_cambered_3d_wheel():
    """A 3D tyre in free space turned rigidly about a tilted axis (camber 0.2 rad, yaw 0.1 rad,
    a spin of 1 rad): the linear-corotational kind reads no strain energy and no force, as the
    2D ``test_rigid_rotation_strain_energy_and_force`` (bounds 1e-12 and 1e-9 of E V (1 - cos
    theta) and of that over R, theta the total angle), and a rigid velocity (a spin about a
    tilted axis and a translation) no viscous force. The frame's rotation, the one the
    condensed solver applies to every node, is the rigid one. A frame turning about z only read
    the tilt as strain (energy ~1e-3 of the scale)."""
    p = _free_3d_problem()
    mat = p.scene.material
    r = _owned_rows_3d(p)
    turned = r @ CAMBERED.T
    d = turned - r
    n = len(p.u_n.x.array) // 3
    full = p.V.tabulate_dof_coordinates()[:n] - np.asarray(p.mass_centre)
    for f in (p.u_n, p.u):
        f.x.array[:] = (full @ CAMBERED.T - full).ravel()
    p.v_n.x.array[:] = 0.0
    p.a_n.x.array[:] = 0.0
    volume = p.body.mass / mat.density
    theta = _rotation_angle(CAMBERED)
    scale = mat.young_modulus * volume * (1.0 - math.cos(theta))
    energy = p.scalar("strain_energy")
    assert abs(energy) <= 1e-12 * scale
    b = compat.assemble_vector_new(p.model.tangent.boundary_form)
    p.assemble_residual(b)
    assert b.norm() <= 1e-9 * scale / p.scene.wheel.outer_radius
    assert np.allclose(p.model.tangent.rotation(), CAMBERED, rtol=0.0, atol=1e-12)
    # a rigid velocity: spin about a tilted axis, and a translation
    model = p.model
    force = model.K.createVecLeft()
    model.bulk_force(d, np.zeros_like(d), force)
    elastic = force.array_r.copy()
    rigid = np.cross(np.array([0.7, -0.4, 3.0]), turned) + np.array([0.5, -0.2, 0.3])
    model.bulk_force(d, rigid, force)
    assert _global_sum(np.sum(np.abs(force.array_r - elastic))) \
        <= 1e-9 * scale / p.scene.wheel.outer_radius


def _strained_cambered_state(p, seed: int = 1):
    """Owned rows (d, v): a smooth 3D strain, then the rigid turn CAMBERED; a velocity that spins
    about a tilted axis and deforms."""
    r = _owned_rows_3d(p)
    rng = np.random.default_rng(seed)
    a = rng.normal(size=6) * 1e-2
    strain = np.column_stack((a[0] * r[:, 0] + a[1] * r[:, 1] ** 2 + a[4] * r[:, 2],
                              a[2] * r[:, 0] * r[:, 1] + a[3] * r[:, 1],
                              a[5] * r[:, 2] + a[1] * r[:, 0] * r[:, 2]))
    x = (r + strain) @ CAMBERED.T
    d = x - r
    v = np.cross(np.array([0.5, -0.3, 3.0]), x) + 0.1 * strain[:, ::-1]
    return d, v


def _norm3(x) -> float:
    return math.sqrt(_global_sum(np.sum(np.asarray(x) ** 2)))


@pytest.mark.mpi
def test_corotational_3d_force_is_the_gradient_and_has_no_moment():
    """A strained, cambered, yawed and spinning 3D state: the linear-corotational force is
    dU/dd + dPsi/dv by central differences along random unit directions (to 1e-6 |f|, as the 2D
    ``test_linearised_forces_are_gradients_of_energy_and_dissipation``), and the elastic and the
    viscous force have no moment about any axis through the centre (1e-9 R sum |f|)."""
    p = _free_3d_problem()
    model = p.model
    d, v = _strained_cambered_state(p)
    force, zero = model.K.createVecLeft(), np.zeros_like(v)
    model.bulk_force(d, zero, force)
    elastic = force.array_r.copy()
    model.bulk_force(d, v, force)
    viscous = force.array_r - elastic
    tau = float(p.params.retardation_time.value)

    def energies(d, v):
        u_el, u_rate, _ = model.frame.state(d, v)
        return 0.5 * model.energy_form(u_el), 0.5 * tau * model.energy_form(u_rate)

    rng = np.random.default_rng(7)
    for _ in range(3):
        e = rng.normal(size=d.shape)
        e /= _norm3(e)
        h = 1e-6 * _norm3(d)
        dU = (energies(d + h * e, v)[0] - energies(d - h * e, v)[0]) / (2.0 * h)
        hv = 1e-4 * _norm3(v)
        dPsi = (energies(d, v + hv * e)[1] - energies(d, v - hv * e)[1]) / (2.0 * hv)
        f_e = _global_sum(np.sum(elastic * e.ravel()))
        f_v = _global_sum(np.sum(viscous * e.ravel()))
        assert abs(f_e - dU) <= 1e-6 * _norm3(elastic)
        assert abs(f_v - dPsi) <= 1e-6 * _norm3(viscous)
    z = model.frame.fit(d)[0]
    arm = _owned_rows_3d(p) + np.asarray(p.mass_centre) + d - z
    R = p.scene.wheel.outer_radius
    for f in (elastic, viscous):
        moment = _global_sum(np.sum(np.cross(arm, f.reshape(-1, 3)), axis=0))
        assert np.max(np.abs(moment)) <= 1e-9 * R * _global_sum(np.sum(np.abs(f)))
