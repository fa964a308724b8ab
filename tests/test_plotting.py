"""Figures and report of a run: they draw the run's own data, and read stopped runs too."""

from __future__ import annotations

import csv
import json
import pathlib
import shutil

import numpy as np
import pytest
from matplotlib.image import imread
from mpi4py import MPI

from conftest import COARSE, completed_run
from fenics_rolling import output
from fenics_rolling.cli import main
from fenics_rolling.post import figures, plotting, vibrations

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: files and figures")

#: The figures of a 2D run, in the order ``plot_folder`` returns them.
FIGURE_NAMES = ["fig2_rigid_body.png", "fig3_trajectory.png", "fig4_forces.png", "patch.png",
                "energy.png", "spectra.png"]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> pathlib.Path:
    """A short driven run on the coarse mesh, with probes and the patch record (~15 s)."""
    return completed_run(tmp_path_factory, "plot", COARSE + [
        "output.probes=[[0.0, 0.0], [0.0, 0.02]]", "time.settle_time=0.1",
        "loads.ramp_time=0.04", "time.drive_time=0.1", "output.fields=false"])


def _csv(path: pathlib.Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _column(rows, name, keep=lambda r: True) -> np.ndarray:
    return np.array([float(r[name]) for r in rows if keep(r)])


def _drive(r) -> bool:
    return r["phase"] == "drive" and float(r["dt"]) > 0


def test_figures_draw_the_csv_data(run_folder):
    """Every curve read back from the figures equals the CSV columns it claims to show
    (exactly: the figures draw the numbers, they do not recompute them)."""
    run = plotting.load_run(run_folder)
    rows = _csv(run_folder / "timeseries.csv")
    t = _column(rows, "t", _drive)
    fig2 = figures.figure_rigid_body(run, exaggeration=20.0)
    z1_line, deviation_line = fig2.axes[0].lines[:2]
    np.testing.assert_array_equal(z1_line.get_xydata(),
                                  np.column_stack((t, _column(rows, "z1", _drive))))
    z1 = _column(rows, "z1", _drive)
    fit = np.polyval(np.polyfit(t, z1, 1), t)
    np.testing.assert_allclose(deviation_line.get_ydata(), fit + 20.0 * (z1 - fit),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fig2.axes[1].lines[0].get_ydata(),
                                  _column(rows, "slip_velocity", _drive))
    fig4 = figures.figure_forces(run)
    np.testing.assert_array_equal(
        fig4.axes[0].lines[0].get_xydata(),
        np.column_stack((_column(rows, "tangential_force", _drive),
                         _column(rows, "normal_force", _drive))))
    np.testing.assert_array_equal(
        fig4.axes[1].lines[0].get_xydata(),
        np.column_stack((_column(rows, "slip_velocity", _drive),
                         _column(rows, "friction_ratio", _drive))))
    # the law of Eq. (9) over p_n, written out: mu(s) = -(2 kappa / pi) arctan(s / nu)
    friction = json.loads((run_folder / "run.json").read_text())["scene"]["friction"]
    slip, mu = fig4.axes[1].lines[1].get_xydata().T
    np.testing.assert_allclose(mu, -(2.0 * friction["coefficient"] / np.pi) * np.arctan(
        slip / friction["regularisation_velocity"]), rtol=1e-14, atol=0.0)
    assert slip.max() >= np.abs(_column(rows, "slip_velocity", _drive)).max()
    energy = figures.figure_energy(run)
    np.testing.assert_array_equal(energy.axes[1].lines[0].get_ydata(),
                                  _column(rows, "energy_residual"))
    spectra = figures.figure_spectra(run)           # F_T's spectrum, as the analysis has it
    expected = vibrations.analyse(run, probes=False)["signals"]["tangential_force"]["spectrum"]
    np.testing.assert_array_equal(spectra.axes[1].lines[0].get_ydata(), expected.amplitude)
    patch = _csv(run_folder / "patch.csv")
    assert patch, "the run records its patch"
    fig = figures.figure_patch(run)
    stick = fig.axes[1].collections[1].get_offsets()          # the lower panel's stick points
    sign = figures.direction(run)                             # leading edge up
    expected = np.array([[float(r["t"]), sign * float(r["x_rel"])] for r in patch
                         if r["stick"] == "1"])
    np.testing.assert_array_equal(np.asarray(stick), expected.reshape(-1, 2))
    probes = _csv(run_folder / "probes.csv")
    mine = [r for r in probes if r["probe"] == str(figures.tread_probe(run))]
    path = figures.figure_trajectory(run).axes[0].lines[0].get_xydata()
    tp = _column(mine, "t")
    np.testing.assert_allclose(path[:, 0], _column(mine, "x") - np.interp(
        tp, _column(rows, "t"), _column(rows, "z1")), rtol=0, atol=1e-15)


def test_every_figure_is_written_and_not_blank(run_folder):
    """Each PNG exists and has real content: many distinct pixel values, not a flat image."""
    files, note = plotting.plot_folder(run_folder, pictures=False)
    assert files == [run_folder / "figures" / name for name in FIGURE_NAMES] and note == ""
    assert sorted(p.name for p in (run_folder / "figures").iterdir()) == sorted(FIGURE_NAMES)
    for f in files:
        image = imread(f)[..., :3]
        assert image.std() > 0.05, f.name
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50, f.name
    report = (run_folder / "report.md").read_text()
    assert [line for line in report.splitlines() if line.startswith("![")] == [
        f"![{pathlib.Path(name).stem}](figures/{name})" for name in FIGURE_NAMES]
    # the key numbers are the run's: its last row and its run.json
    last = _csv(run_folder / "timeseries.csv")[-1]
    assert f"| final speed v̄₁ | {float(last['v1']):.4g} | m/s |" in report
    assert f"| time reached | {float(last['t']):.4g} | s |" in report
    meta = json.loads((run_folder / "run.json").read_text())
    assert f"| status | {meta['status']} |" in report
    assert f"<td>{float(last['v1']):.4g}</td>" in (run_folder / "report.html").read_text()


def _synthetic_run(folder: pathlib.Path, speed: float, stick_ahead: bool) -> None:
    """A hand-built run: a patch of 11 nodes from x_rel = -0.05 to 0.05 m over 50 steps; the
    nodes with x_rel > 0 stick (or those with x_rel < 0 if not ``stick_ahead``)."""
    folder.mkdir()
    times = np.arange(51) * 0.01
    with open(folder / "timeseries.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(output.TIMESERIES_COLUMNS)
        for i, t in enumerate(times):
            row = {c: 0.0 for c in output.TIMESERIES_COLUMNS}
            row.update(t=t, phase="drive" if i else "settle", dt=0.01 if i else 0.0, v1=speed,
                       z1=speed * t, z2=0.29, normal_force=1000.0, friction_ratio=0.5)
            w.writerow([row[c] for c in output.TIMESERIES_COLUMNS])
    with open(folder / "patch.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(output.PATCH_COLUMNS)
        for t in times[1:]:
            for node, x in enumerate(np.linspace(-0.05, 0.05, 11)):
                sticks = (x > 0.0) if stick_ahead else (x < 0.0)
                w.writerow([t, node, 0.0, x, -0.001, 0.0, 1e4, 0.0, int(sticks)])
    (folder / "run.json").write_text(json.dumps({"status": "completed", "scene": {}}))


@pytest.mark.parametrize("speed, stick_ahead, leading", [(0.5, True, True), (0.5, False, False),
                                                         (-0.5, True, False)])
def test_patch_map_finds_the_stick_zone_where_it_is_put(tmp_path, speed, stick_ahead, leading):
    """The stick zone of a hand-built patch is found in the leading half when the sticking
    nodes lie ahead of the centre in the direction of motion, in the trailing half otherwise:
    mean xi of the sticking nodes = +-0.6 exactly (nodes at xi = 0.2, ..., 1.0)."""
    _synthetic_run(tmp_path / "run", speed, stick_ahead)
    run = plotting.load_run(tmp_path / "run")
    zone = figures.adhesion_zone(run)
    assert zone["stick_fraction"] == pytest.approx(5.0 / 11.0)
    assert zone["mean_xi_stick"] == pytest.approx(0.6 if leading else -0.6, abs=1e-12)
    assert zone["leading_half" if leading else "trailing_half"] == 1.0
    # the map draws the stick zone on the leading side's half (up) when it leads
    stick = np.asarray(figures.figure_patch(run).axes[1].collections[1].get_offsets())
    assert np.all(stick[:, 1] > 0.0) == leading and np.all(stick[:, 1] < 0.0) == (not leading)


@pytest.mark.parametrize("status", ["interrupted", "diverged", "settle-only"])
def test_plot_reads_a_stopped_run(run_folder, tmp_path, status, capsys):
    """A run that stopped (a last row cut in the middle of writing, or no drive phase at all)
    still gets every figure and the report, through the CLI."""
    folder = tmp_path / status
    shutil.copytree(run_folder, folder, ignore=shutil.ignore_patterns("figures", "report.*"))
    meta = json.loads((folder / "run.json").read_text())
    meta["status"] = "diverged" if status == "diverged" else "interrupted"
    (folder / "run.json").write_text(json.dumps(meta))
    for name in ("timeseries.csv", "patch.csv", "probes.csv"):
        lines = (folder / name).read_text().splitlines()
        keep = 30 if status == "settle-only" else len(lines) // 2
        text = "\n".join(lines[:keep]) + "\n" + lines[keep][: len(lines[keep]) // 2]
        (folder / name).write_text(text)
    assert main(["plot", str(folder), "--no-pictures"]) == 0
    assert "report" in capsys.readouterr().out
    for name in FIGURE_NAMES:
        assert (folder / "figures" / name).stat().st_size > 1000
    report = (folder / "report.md").read_text()
    assert f"| status | {meta['status']} |" in report
    # the cut last row is left out: the time reached is the last whole row's
    whole = (folder / "timeseries.csv").read_text().splitlines()[-2]
    assert f"| time reached | {float(whole.split(',')[0]):.4g} | s |" in report


def test_spectra_of_a_drive_shorter_than_its_ramp_say_so(run_folder):
    """A run stopped within loads.ramp_time of its drive has no window to analyse: the spectra
    figure says so instead of failing the whole plot (as it did for the 3D demo's short CI
    drive)."""
    import copy

    run = copy.deepcopy(plotting.load_run(run_folder))
    run.meta["scene"]["loads"]["ramp_time"] = 0.0999         # the drive is 0.1 s
    fig = figures.figure_spectra(run)
    assert "no spectrum" in fig.axes[0].texts[0].get_text()


def test_plot_bad_input_is_one_line(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
    (tmp_path / "empty").mkdir()
    assert main(["plot", str(tmp_path / "empty")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["plot", str(tmp_path), "--exaggeration", "nan"]) == 2
