"""Pictures of a 3D run: the von Mises stress of tetrahedra against closed forms
(``post.stress_3d``), the footprint's integral of p_n against the run's F_N
(``post.footprint``), and ``fenics-rolling plot`` on a tiny 3D run (``post.pictures_3d``).

The stress tests use one hand-made Tetrahedron_10 with curved edges (and a P1 one); the run is
the coarsest 3D tyre of test_wheel_3d (element size 0.06 m, tread 0.06 m, 3858 dofs), settled
and driven for 0.03 s (about 10 s), shared by the tests below.
"""

from __future__ import annotations

import json
import math
import shutil
import sys

import numpy as np
import pytest

from conftest import completed_run
from fenics_rolling.post import fields as wheel_fields
from fenics_rolling.post import footprint, stress_3d

YOUNG, NU = 5.0e6, 0.3
VERTICES = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.15, 0.0], [0.05, 0.04, 0.18]])


def tetrahedron(degree: int):
    """One tetrahedron's points and cell; in P2 its midpoint nodes moved off the edges by a
    few per cent of its size (curved edges: a non-affine cell geometry)."""
    if degree == 1:
        return VERTICES.copy(), np.array([[0, 1, 2, 3]])
    mid = np.array([0.5 * (VERTICES[i] + VERTICES[j]) for i, j in stress_3d.TET_EDGES])
    mid += np.random.default_rng(3).uniform(-0.01, 0.01, mid.shape)
    return np.vstack([VERTICES, mid]), np.arange(10)[None, :]


def homogeneous(points: np.ndarray, F: np.ndarray) -> np.ndarray:
    """u = (F - I) X of the homogeneous deformation x = F X (exact in any isoparametric cell)."""
    return points @ (F - np.eye(3)).T


def lame():
    """(lambda, mu) of YOUNG, NU, written out again here."""
    return YOUNG * NU / ((1 + NU) * (1 - 2 * NU)), YOUNG / (2 * (1 + NU))


def rotation(angle: float, axis: int) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    Q = np.eye(3)
    Q[i, i], Q[i, j], Q[j, i], Q[j, j] = c, -s, s, c
    return Q


def uniaxial_von_mises(e: float) -> float:
    """x = (1 + e) X by hand: E_xx = ((1 + e)^2 - 1)/2, S = diag(lambda + 2 mu, lambda, lambda)
    E_xx, sigma = F S F^T / (1 + e) is diagonal with sigma_yy = sigma_zz, so
    sigma_vM = |sigma_xx - sigma_yy|."""
    lmbda, mu = lame()
    exx = ((1 + e) ** 2 - 1) / 2
    return abs((1 + e) ** 2 * (lmbda + 2 * mu) * exx - lmbda * exx) / (1 + e)


def shear_von_mises(g: float) -> float:
    """x = X + g Y by hand: E = [[0, g/2, 0], [g/2, g^2/2, 0], [0, 0, 0]], det F = 1,
    sigma = F S F^T, and the component form of von Mises."""
    lmbda, mu = lame()
    tr = g ** 2 / 2
    S = np.array([[lmbda * tr, mu * g, 0], [mu * g, lmbda * tr + mu * g ** 2, 0],
                  [0, 0, lmbda * tr]])
    F = np.array([[1.0, g, 0], [0, 1, 0], [0, 0, 1]])
    s = F @ S @ F.T
    return math.sqrt(0.5 * ((s[0, 0] - s[1, 1]) ** 2 + (s[1, 1] - s[2, 2]) ** 2
                            + (s[2, 2] - s[0, 0]) ** 2)
                     + 3 * (s[0, 1] ** 2 + s[1, 2] ** 2 + s[0, 2] ** 2))


# Tolerances: each closed form and the cell's value are a few dozen flops on O(1) numbers and
# the inverse of a well-shaped Jacobian (condition ~10): 1e-10 relative leaves a wide margin
# over round-off (1e-15) and still fails for any wrong shape function or index (O(1) errors).
@pytest.mark.parametrize("degree", [1, 2])
@pytest.mark.parametrize("e", [0.05, -0.2])
def test_uniaxial_stretch(degree, e):
    points, cells = tetrahedron(degree)
    u = homogeneous(points, np.diag([1 + e, 1.0, 1.0]))
    vm = stress_3d.von_mises(points, cells, u, YOUNG, NU)
    np.testing.assert_allclose(vm, uniaxial_von_mises(e), rtol=1e-10)


@pytest.mark.parametrize("degree", [1, 2])
def test_simple_shear(degree):
    points, cells = tetrahedron(degree)
    F = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    vm = stress_3d.von_mises(points, cells, homogeneous(points, F), YOUNG, NU)
    np.testing.assert_allclose(vm, shear_von_mises(0.3), rtol=1e-10)


def test_rigid_rotation_is_stress_free_and_stretch_frame_indifferent():
    """x = Q X gives no stress (to round-off on the stress scale E); x = Q diag(1.1, 1, 1) X
    the stretch's."""
    points, cells = tetrahedron(2)
    Q = rotation(0.7, 0) @ rotation(-1.1, 2)
    vm = stress_3d.von_mises(points, cells, homogeneous(points, Q), YOUNG, NU)
    np.testing.assert_allclose(vm, 0.0, atol=1e-9 * YOUNG)
    F = Q @ np.diag([1.1, 1.0, 1.0])
    vm = stress_3d.von_mises(points, cells, homogeneous(points, F), YOUNG, NU)
    np.testing.assert_allclose(vm, uniaxial_von_mises(0.1), rtol=1e-10)


def test_shape_gradients_sum_to_zero_and_reproduce_linears():
    """sum_a dN_a = 0 and sum_a X_a (x) dN_a = I on the reference tetrahedron, anywhere."""
    ref = np.vstack([np.zeros(3), np.eye(3)])
    ref10 = np.vstack([ref, [0.5 * (ref[i] + ref[j]) for i, j in stress_3d.TET_EDGES]])
    for point in ((0.25, 0.25, 0.25), (0.1, 0.6, 0.2), (0.0, 0.0, 0.0)):
        for X in (ref, ref10):
            dN = stress_3d.tet_shape_gradients(point, len(X))
            np.testing.assert_allclose(dN.sum(axis=0), 0.0, atol=1e-14)
            np.testing.assert_allclose(X.T @ dN, np.eye(3), atol=1e-14)


def test_p2_gradient_of_a_quadratic_field():
    """P2 reproduces quadratics: u_i = X.A_i X + b_i.X on a straight tetrahedron has
    Grad u = (A_i + A_i^T) X + b_i at the centroid exactly (a homogeneous deformation cannot
    tell a wrong midpoint order; a quadratic one can)."""
    points = np.vstack([VERTICES, [0.5 * (VERTICES[i] + VERTICES[j])
                                   for i, j in stress_3d.TET_EDGES]])
    rng = np.random.default_rng(5)
    A, b = rng.normal(size=(3, 3, 3)), rng.normal(size=(3, 3))
    u = np.einsum("nj,ijk,nk->ni", points, A, points) + points @ b.T
    F = stress_3d.deformation_gradient(points, np.arange(10)[None, :], u)[0]
    centroid = VERTICES.mean(axis=0)
    expected = np.eye(3) + np.einsum("ijk,k->ij", A + np.swapaxes(A, 1, 2), centroid) + b
    np.testing.assert_allclose(F, expected, rtol=0, atol=1e-12)


def test_triangle_rule_integrates_polynomials():
    """The collapsed 8 x 8 rule: exact for degree 2 n - 2 = 14 (int r^a s^b = a! b!/(a+b+2)!)."""
    r, s, w = footprint.triangle_rule()
    for a, b in ((0, 0), (3, 4), (7, 7), (14, 0)):
        exact = math.factorial(a) * math.factorial(b) / math.factorial(a + b + 2)
        assert np.sum(w * r ** a * s ** b) == pytest.approx(exact, rel=1e-12)


# -- a tiny 3D run --------------------------------------------------------------------------------
RUN_3D = ["mesh.dim=3", "mesh.size=0.06", "mesh.tread_size=0.06", "output.probes=[]",
          "wheel.width=0.1", "time.settle_time=0.06", "loads.ramp_time=0.03",
          "time.drive_time=0.03", "output.every=3"]


@pytest.fixture(scope="module")
def run_3d(tmp_path_factory):
    return completed_run(tmp_path_factory, "pictures_3d", RUN_3D)


def _settled(folder):
    """The fields, the support, the series and the output time closest to the settle's end."""
    from fenics_rolling import run_folder

    fields = wheel_fields.read_fields(folder)
    series = run_folder.read_csv(folder / "timeseries.csv")
    end = float(series["t"][series["phase"] == "settle"].max())
    return fields, footprint.read_support(folder), series, fields.nearest(end)


def test_read_3d_fields_and_the_tread(run_3d):
    fields, support, _, t = _settled(run_3d)
    assert fields.dim == 3 and fields.cell_type == "Tetrahedron_10"
    state = fields.at(t)
    assert state.displacement.shape == fields.points.shape == (len(fields.points), 3)
    # the stored pressure is the bedding law p_n = k max(level - y, 0) at the nodes
    y = fields.points[:, 1] + state.displacement[:, 1]
    np.testing.assert_allclose(state.pressure, support.modulus * np.maximum(support.level - y, 0),
                               atol=1e-6 * state.pressure.max())
    # the run's nodes 4..9 are the midpoints of TET_EDGES: straight interior edges exactly
    # (most of them), curved tread and hub edges off by their sagitta, at most h^2/(8 r_hub)
    # = 2.5e-3 m (measured 2.45e-3); a wrong order puts nodes half an edge away (~0.03 m)
    X = fields.points[fields.cells]
    for k, (i, j) in enumerate(stress_3d.TET_EDGES):
        off = np.linalg.norm(X[:, 4 + k] - 0.5 * (X[:, i] + X[:, j]), axis=1)
        assert np.median(off) < 1e-12 and off.max() < 3e-3
    # the tread faces tile the cylinder: their area is 2 pi R w to the P2 surface's error,
    # O((h/R)^4) = 2e-3 at h = 0.06 m (measured 8e-7); the sides and hub are left out (they
    # would add 2 pi (R^2 - r_h^2) + 2 pi r_h w, 60 % more)
    faces = footprint.tread_faces(fields.points, fields.cells, support.axle, support.radius)
    r, s, w = footprint.triangle_rule()
    _, dN = footprint.triangle_shape(r, s, 6)
    tangents = np.einsum("qaj,fai->fqij", dN, fields.points[faces])
    area = np.sum(np.linalg.norm(np.cross(tangents[..., 0], tangents[..., 1]), axis=-1) * w)
    assert area == pytest.approx(2 * math.pi * support.radius * 0.1, rel=2e-3)


def test_footprint_integral_is_the_runs_normal_force(run_3d):
    """At the settle's end (at rest) the footprint's integral of p_n is the time series' F_N.

    With the run's own rule (basix's Gauss rule of solver.contact_quadrature_degree = 6) it is
    the model's integral: equal to 2e-4, the stored state against the step's force level of
    the creeping settle (measured 2e-5). With the footprint's fine rule (8 x 8) it is the
    exact integral of the discrete field, to which the run's degree-6 rule adds its error at
    the contact edge's kink: 1.2 % on this coarsest tread (4 faces across the patch), so 3 %.
    """
    basix = pytest.importorskip("basix")
    fields, support, series, t = _settled(run_3d)
    state = fields.at(t)
    faces = footprint.tread_faces(fields.points, fields.cells, support.axle, support.radius)
    points, weights = basix.make_quadrature(basix.CellType.triangle, 6)
    own = footprint.normal_force(fields.points, state.displacement, faces, support.level,
                                 support.modulus, rule=(points[:, 0], points[:, 1], weights))
    fp = footprint.footprint(fields, state, support, series, {})
    assert fp.normal_force > 0.0 and fp.time == t
    assert own == pytest.approx(fp.normal_force, rel=2e-4)
    assert fp.integral == pytest.approx(fp.normal_force, rel=3e-2)
    assert fp.patch.empty                          # no patch.csv columns given


def test_footprint_patch_rows(run_3d):
    """The patch at an output time of the drive: its rows, and the stick flag as the time
    series' criterion, |(v_x, v_z)| < stick_velocity(nu) for the arctan law."""
    from fenics_rolling import run_folder
    from fenics_rolling.physics.contact import stick_velocity

    fields, support, series, _ = _settled(run_3d)
    patch = run_folder.read_csv(run_3d / "patch.csv")
    t = fields.times[-1]
    fp = footprint.footprint(fields, fields.at(t), support, series, patch)
    rows = patch["t"] == t
    assert len(fp.patch.stick) == rows.sum() > 0
    speed = np.hypot(patch["slip"][rows], patch["slip_z"][rows])
    np.testing.assert_array_equal(fp.patch.stick, speed < stick_velocity(1e-4))
    # each patch node is a field node in contact, in the same plane coordinates (x - z1, z):
    # within 1e-3 m, above the force level's shift (alpha_f of a step's motion, |v| dt < 2e-4
    # m here) and far below the node spacing (0.025 m), which a wrong axis or centre would miss
    contact = fp.pressure > 0.0
    gap = np.linalg.norm(fp.patch.position[:, None, :] - fp.plane[None, contact, :], axis=-1)
    assert np.all(gap.min(axis=1) < 1e-3)


def _coloured_fraction(image: np.ndarray) -> float:
    rgb = image[..., :3].astype(int)
    return float(np.mean(rgb.max(axis=-1) - rgb.min(axis=-1) > 30))


def test_plot_draws_a_3d_run(run_3d, tmp_path, capsys):
    """``fenics-rolling plot`` on a 3D run: three PNGs at each default time, in the report."""
    pytest.importorskip("pyvista")
    iio = pytest.importorskip("imageio.v3")
    from fenics_rolling.cli import main

    folder = tmp_path / "run"
    shutil.copytree(run_3d, folder)
    assert main(["plot", str(folder)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "(" not in out[0]                     # no note: nothing skipped
    fields = wheel_fields.read_fields(folder)
    times = wheel_fields.default_times(folder, fields)
    names = [f"{stem}_t{t:.4f}.png" for t in times
             for stem in ("tyre_von_mises", "tyre_pressure", "footprint")]
    report = (folder / "report.md").read_text()
    html = (folder / "report.html").read_text()
    for name in names:
        assert f"(figures/{name})" in report and f"src='figures/{name}'" in html
        image = iio.imread(folder / "figures" / name)
        assert image.shape[:2] == (800, 1000)
        assert np.all(image[:8, :8, :3] == 255)                     # white background
        # the tyre or the footprint's colours fill a good part of the picture (measured
        # 12-50 %), not just the scalar bar (2 %)
        assert _coloured_fraction(image) > 0.08, name


def test_plot_without_pyvista_or_fields_is_one_line(run_3d, tmp_path, capsys, monkeypatch):
    from fenics_rolling.cli import main

    folder = tmp_path / "run"
    shutil.copytree(run_3d, folder, ignore=shutil.ignore_patterns("figures", "report.*"))
    monkeypatch.setitem(sys.modules, "pyvista", None)      # makes `import pyvista` fail
    assert main(["plot", str(folder)]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    out = captured.out.strip().splitlines()
    assert len(out) == 1 and "no tyre pictures: pyvista is not installed: run make setup" in out[0]
    assert "pyvista is not installed" in (folder / "report.md").read_text()
    (folder / "fields.xdmf").unlink()
    assert main(["plot", str(folder), "--exaggeration", "10"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "no fields.xdmf: no wheel pictures" in out[0]
    assert json.loads((folder / "run.json").read_text())["scene"]["mesh"]["dim"] == 3
