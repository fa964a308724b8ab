"""Pictures of the wheel: the fields and the von Mises stress against closed forms
(``post.fields``), and the drawn files (``post.pictures``).

The stress tests use two hand-made Triangle_6 cells; the drawing tests one short coarse run and
check the pixels: a white background, the wheel as a filled, coloured annulus above a black
bedding line that reaches past it, the pressure diagram under the line, and a GIF whose colour
scale does not change from frame to frame. This process has imported dolfinx (the run), so the
drawing happens in a child process, which itself takes the in-process path.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys

import numpy as np
import pytest

from conftest import completed_run
from fenics_rolling.post import fields as wheel_fields
from fenics_rolling.post import pictures

YOUNG, NU = 5.0e6, 0.3
EDGES = ((0, 1), (1, 2), (2, 0))


def p2_mesh(vertices, triangles, bulge=None):
    """Points and Triangle_6 cells of straight-sided triangles, one midpoint node per edge.

    ``bulge`` maps an edge (i, j) to an offset of its midpoint node (a curved cell edge).
    """
    points = [tuple(map(float, v)) for v in vertices]
    midpoint = {}
    cells = []
    for tri in triangles:
        cell = list(tri)
        for i, j in EDGES:
            key = tuple(sorted((tri[i], tri[j])))
            if key not in midpoint:
                mid = 0.5 * (np.asarray(vertices[key[0]]) + np.asarray(vertices[key[1]]))
                midpoint[key] = len(points)
                points.append(tuple(mid + np.asarray((bulge or {}).get(key, (0.0, 0.0)))))
            cell.append(midpoint[key])
        cells.append(cell)
    return np.array(points), np.array(cells)


SQUARE = p2_mesh([(0, 0), (0.2, 0), (0.2, 0.2), (0, 0.2)], [(0, 1, 2), (0, 2, 3)])
#: The same square with a bulging bottom edge and a bent diagonal: quadratic cell geometry.
CURVED = p2_mesh([(0, 0), (0.2, 0), (0.2, 0.2), (0, 0.2)], [(0, 1, 2), (0, 2, 3)],
                 bulge={(0, 1): (0.01, -0.04), (0, 2): (0.03, -0.02)})


def rotation(angle: float) -> np.ndarray:
    """The rotation Q by ``angle`` (rad) in the xy plane."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def homogeneous(points: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Displacement u = (F - I) X of the homogeneous deformation x = F X."""
    return points @ (F - np.eye(2)).T


def closed_form_von_mises(sxx, syy, szz, sxy=0.0):
    """sqrt(((sxx - syy)^2 + (syy - szz)^2 + (szz - sxx)^2) / 2 + 3 sxy^2) (Pa)."""
    return math.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                     + 3.0 * sxy ** 2)


def lame():
    """(lambda, mu) of YOUNG, NU, written out again here."""
    return YOUNG * NU / ((1 + NU) * (1 - 2 * NU)), YOUNG / (2 * (1 + NU))


def uniaxial_von_mises(e: float) -> float:
    """x = (1 + e) X, y = Y in plane strain, by hand."""
    lmbda, mu = lame()
    exx = ((1 + e) ** 2 - 1) / 2
    s_xx, s_yy, s_zz = (lmbda + 2 * mu) * exx, lmbda * exx, lmbda * exx
    det = 1 + e
    return closed_form_von_mises((1 + e) ** 2 * s_xx / det, s_yy / det, s_zz / det)


@pytest.mark.parametrize("mesh", [SQUARE, CURVED], ids=["straight", "curved"])
def test_rigid_rotation_is_stress_free(mesh):
    points, cells = mesh
    u = homogeneous(points, rotation(0.7))
    vm = wheel_fields.von_mises(points, cells, u, YOUNG, NU)
    assert vm.shape == (len(cells),)
    np.testing.assert_allclose(vm, 0.0, atol=1e-9 * YOUNG)


@pytest.mark.parametrize("mesh", [SQUARE, CURVED], ids=["straight", "curved"])
@pytest.mark.parametrize("e", [0.05, -0.2])
def test_uniaxial_stretch(mesh, e):
    points, cells = mesh
    u = homogeneous(points, np.diag([1 + e, 1.0]))
    vm = wheel_fields.von_mises(points, cells, u, YOUNG, NU)
    np.testing.assert_allclose(vm, uniaxial_von_mises(e), rtol=1e-10)


def test_simple_shear():
    """x = X + g Y: E = [[0, g/2], [g/2, g^2/2]], det F = 1, sigma = F S F^T by hand."""
    points, cells = CURVED
    g = 0.3
    lmbda, mu = lame()
    tr = g ** 2 / 2
    S = np.array([[lmbda * tr, mu * g], [mu * g, lmbda * tr + mu * g ** 2]])
    F = np.array([[1.0, g], [0.0, 1.0]])
    sigma = F @ S @ F.T
    expected = closed_form_von_mises(sigma[0, 0], sigma[1, 1], lmbda * tr, sigma[0, 1])
    vm = wheel_fields.von_mises(points, cells, homogeneous(points, F), YOUNG, NU)
    np.testing.assert_allclose(vm, expected, rtol=1e-10)


def test_rotation_after_stretch_keeps_von_mises():
    """Frame indifference: x = Q diag(1 + e, 1) X has the stress of the stretch alone."""
    points, cells = CURVED
    F = rotation(-1.1) @ np.diag([1.1, 1.0])
    vm = wheel_fields.von_mises(points, cells, homogeneous(points, F), YOUNG, NU)
    np.testing.assert_allclose(vm, uniaxial_von_mises(0.1), rtol=1e-10)


def test_shape_gradients_sum_to_zero_and_reproduce_linears():
    """sum_a dN_a = 0 and sum_a X_a (x) dN_a = I on the reference triangle, anywhere."""
    ref, _ = p2_mesh([(0, 0), (1, 0), (0, 1)], [(0, 1, 2)])
    for r, s in ((1 / 3, 1 / 3), (0.1, 0.7), (0.0, 0.0)):
        dN = wheel_fields.p2_shape_gradients(r, s)
        np.testing.assert_allclose(dN.sum(axis=0), 0.0, atol=1e-14)
        np.testing.assert_allclose(ref.T @ dN, np.eye(2), atol=1e-14)


# -- a real run ---------------------------------------------------------------------------------
RUN = ["mesh.size=0.02", "mesh.tread_size=0.02", "output.probes=[]", "time.settle_time=0.1",
       "loads.ramp_time=0.04", "time.drive_time=0.04", "output.every=5"]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    return completed_run(tmp_path_factory, "pictures", RUN)


def test_read_fields(run_folder):
    fields = wheel_fields.read_fields(run_folder)
    xdmf = (run_folder / "fields.xdmf").read_text()
    expected = sorted({float(v) for v in re.findall(r'<Time Value="([^"]+)"', xdmf)})
    np.testing.assert_allclose(fields.times, expected, rtol=0, atol=1e-12)
    assert fields.points.shape[1] == 2 and fields.cells.shape[1] == 6
    settle, drive = wheel_fields.phase_times(run_folder, fields)
    # the settle phase lasts until the wheel is at rest, at least time.settle_time
    with open(run_folder / "timeseries.csv") as f:
        rows = [line.split(",")[:2] for line in f.readlines()[1:]]
    settle_end = max(float(t) for t, phase in rows if phase == "settle")
    assert settle_end >= 0.1 - 1e-12
    assert np.all(settle <= settle_end) and np.all(drive > settle_end)
    assert len(settle) + len(drive) == len(fields.times) and len(drive) == 4
    assert wheel_fields.default_times(run_folder, fields) == [settle[-1], drive[2], drive[-1]]
    state = fields.at(drive[-1] + 1e-6)
    assert state.time == drive[-1]
    assert state.displacement.shape == state.velocity.shape == fields.points.shape
    # the stored pressure is the bedding law p_n = k max(level - y, 0) at the nodes
    info = wheel_fields.read_run_info(run_folder)
    k = json.loads((run_folder / "run.json").read_text())["scene"]["bedding"]["modulus"]
    y = fields.points[:, 1] + state.displacement[:, 1]
    np.testing.assert_allclose(state.pressure, k * np.maximum(info.level - y, 0.0),
                               atol=1e-6 * state.pressure.max())
    assert state.pressure.max() > 0


def moved_pixels(a: np.ndarray, b: np.ndarray) -> int:
    """Pixels set in one mask with none set within one pixel in the other."""
    def grown(m):
        p = np.pad(m, 1)
        return np.any([p[1 + i:p.shape[0] - 1 + i, 1 + j:p.shape[1] - 1 + j]
                       for i in (-1, 0, 1) for j in (-1, 0, 1)], axis=0)
    return int((a & ~grown(b)).sum() + (b & ~grown(a)).sum())


def coloured(image: np.ndarray) -> np.ndarray:
    """Pixels that are not grey: their channels spread by more than 30."""
    rgb = image[..., :3].astype(int)
    return rgb.max(axis=-1) - rgb.min(axis=-1) > 30


def check_wheel_picture(image: np.ndarray, hub_ratio: float, diagram: bool) -> None:
    """White corners; a coloured annulus over a black line that reaches past it."""
    h, w = image.shape[:2]
    rgb = image[..., :3].astype(int)
    for corner in (rgb[:8, :8], rgb[:8, -8:], rgb[-8:, :8], rgb[-8:, -8:]):
        assert np.all(corner == 255)
    assert rgb.std() > 10
    black = np.all(rgb < 60, axis=-1)
    black[: h // 8] = False                                  # the title
    line = int(np.argmax(black[:, : int(0.8 * w)].sum(axis=1)))
    mask = coloured(rgb)
    mask[:, int(0.8 * w):] = False                           # the scalar bar
    above = mask.copy()
    above[line - 2:] = False
    rows, cols = np.nonzero(above)
    top, bottom, left, right = rows.min(), rows.max(), cols.min(), cols.max()
    width, height = right - left + 1, bottom - top + 1
    assert width > 0.4 * w and 0.9 < height / width < 1.1
    annulus = math.pi / 4 * width * height * (1 - hub_ratio ** 2)
    assert above[top:bottom + 1, left:right + 1].sum() > 0.9 * annulus
    assert not mask[(top + bottom) // 2, (left + right) // 2]   # the hub hole
    assert black[line, : left - 10].sum() > 15 and black[line, right + 10:].sum() > 15
    under = mask[line + 3:, left:right + 1].sum()
    assert (under > 50) if diagram else (under == 0)


@pytest.fixture(scope="module")
def rendered(run_folder, tmp_path_factory):
    pytest.importorskip("pyvista")
    out = tmp_path_factory.mktemp("pictures") / "out"
    return out, pictures.render_wheel(run_folder, out, window_size=(500, 400))


def test_render_wheel(run_folder, rendered):
    iio = pytest.importorskip("imageio.v3")
    out, paths = rendered
    fields = wheel_fields.read_fields(run_folder)
    times = wheel_fields.default_times(run_folder, fields)
    expected = [out / f"wheel_{kind}_t{t:.4f}.png" for t in times
                for kind in ("von_mises", "pressure")]
    assert paths == expected and all(p.is_file() for p in paths)
    wheel = json.loads((run_folder / "run.json").read_text())["scene"]["wheel"]
    for path in paths:
        image = iio.imread(path)
        assert image.shape[:2] == (400, 500)
        check_wheel_picture(image, wheel["hub_radius"] / wheel["outer_radius"],
                            diagram="pressure" in path.name)


def test_render_wheel_snaps_to_output_times(run_folder, tmp_path):
    pytest.importorskip("pyvista")
    paths = pictures.render_wheel(run_folder, tmp_path, times=[0.1301], window_size=(300, 240))
    assert [p.name for p in paths] == ["wheel_von_mises_t0.1300.png", "wheel_pressure_t0.1300.png"]


def test_draws_in_a_child_process_once_dolfinx_is_imported(run_folder, tmp_path, monkeypatch):
    """With dolfinx in sys.modules the drawing runs in a fresh interpreter that imports the
    package from this source tree; it writes the same files."""
    pytest.importorskip("pyvista")
    import types

    monkeypatch.setitem(sys.modules, "dolfinx", sys.modules.get("dolfinx")
                        or types.ModuleType("dolfinx"))
    paths = pictures.render_wheel(run_folder, tmp_path, times=[0.1301], window_size=(300, 240))
    assert [p.name for p in paths] == ["wheel_von_mises_t0.1300.png", "wheel_pressure_t0.1300.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_animate_drive(run_folder, tmp_path):
    pytest.importorskip("pyvista")
    iio = pytest.importorskip("imageio.v3")
    path = pictures.animate_drive(run_folder, tmp_path, window_size=(400, 300))
    assert path == tmp_path / "drive.gif"
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 4 and frames.shape[1:3] == (300, 400)
    # the fixed colour range: the scalar bar's labels (dark grey pixels; the bar's colours go
    # through each frame's GIF palette) are the same in every frame; the wheel is in each.
    # Each frame's palette moves some antialiased glyph-edge pixels across the grey threshold
    # (5 % of them where the patch turns bright), so a text pixel counts as moved only where
    # the other frame has none within one pixel (measured 0; a label shifted by 3 px: 21 %)
    bar = frames[:, 30:, int(0.82 * 400):, :3].astype(int)
    text = (bar.max(axis=-1) < 180) & ~coloured(bar)
    assert text[0].sum() > 100
    assert all(moved_pixels(t, text[0]) < 0.02 * text[0].sum() for t in text)
    assert all(coloured(f)[:, : int(0.8 * 400)].sum() > 2000 for f in frames)
    two = pictures.animate_drive(run_folder, tmp_path / "two", max_frames=2,
                                 window_size=(200, 150))
    assert iio.imread(two, index=None).shape[0] == 2


def test_stopped_run(run_folder, tmp_path):
    """A run cut short: the last output time lacks two fields, the last CSV row is cut."""
    import h5py

    folder = tmp_path / "stopped"
    shutil.copytree(run_folder, folder)
    full = wheel_fields.read_fields(run_folder)
    last = full.sources[-1]
    with h5py.File(folder / last.h5.relative_to(run_folder), "a") as h5:
        for name in ("velocity", "contact_pressure"):
            del h5[last.datasets[name]]
    lines = (folder / "timeseries.csv").read_text().splitlines()
    (folder / "timeseries.csv").write_text("\n".join(lines[:-3] + [lines[-3][:7]]))
    fields = wheel_fields.read_fields(folder)
    np.testing.assert_array_equal(fields.times, full.times[:-1])
    settle, drive = wheel_fields.phase_times(folder, fields)
    assert len(settle) + len(drive) == len(fields.times) and len(drive) == 3
    assert wheel_fields.default_times(folder, fields)[-1] == fields.times[-1]
    (folder / "timeseries.csv").unlink()                      # no phases known: all drive
    assert len(wheel_fields.phase_times(folder, fields)[1]) == len(fields.times)
    (folder / "timeseries.csv").write_text("t,phase\n0.0,settle\n9.0,settle\n")
    assert wheel_fields.default_times(folder, fields) == [fields.times[-1]]
    pytest.importorskip("pyvista")
    with pytest.raises(wheel_fields.NothingToDraw, match="no field output in the drive phase"):
        pictures.animate_drive(folder, tmp_path)


def test_frame_times():
    times = np.arange(10.0)
    np.testing.assert_array_equal(pictures._frame_times(times, 20), times)
    np.testing.assert_array_equal(pictures._frame_times(times, 4), [0, 3, 6, 9])


def test_no_fields(tmp_path):
    with pytest.raises(FileNotFoundError, match="no field output"):
        wheel_fields.read_fields(tmp_path)


def test_without_pyvista(monkeypatch, tmp_path):
    """Stresses need no pyvista; drawing says how to install it."""
    monkeypatch.setitem(sys.modules, "pyvista", None)      # makes `import pyvista` fail
    points, cells = SQUARE
    assert wheel_fields.von_mises(points, cells, np.zeros_like(points), YOUNG, NU).max() == 0.0
    with pytest.raises(RuntimeError, match="pyvista is not installed: run make setup"):
        pictures.render_wheel(tmp_path, tmp_path)
    with pytest.raises(RuntimeError, match="pyvista is not installed"):
        pictures.animate_drive(tmp_path, tmp_path)
