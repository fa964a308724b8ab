"""Tests of fenics_rolling.post.compare and ``fenics-rolling compare`` on synthetic run folders
(pure Python, no dolfinx).

The reference has z1 = V t; the other runs add A sin(OMEGA t) and use another dt, so that their
values are interpolated onto the reference's times. Linear interpolation of a function with
|y''| <= M on steps h errs by at most h^2 M / 8, here h^2 A OMEGA^2 / 8; that bounds the error
of max |dz1| and, by the triangle inequality for the RMS, of RMS dz1. Linear and constant
columns are interpolated exactly up to rounding.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fenics_rolling.cli import EXIT_BAD_INPUT, main
from fenics_rolling.post.compare import compare_runs, differences, load_runs

V = 0.5  # m/s: z1 = V t
A = 1e-3  # m: amplitude of the z1 perturbation
OMEGA = 4.0 * math.pi  # rad/s: period 0.5 s
SETTLE = 0.25  # s: end of the settle phase
DT_REF, DT_WAVY, DT_SHORT = 0.005, 0.002, 0.004
#: What ``--out`` receives.
FILES = ["comparison.csv", "comparison.md", "differences.png", "overlay.png"]
COLUMNS = ("t", "phase", "z1", "v1", "slip_velocity", "normal_force", "tangential_force",
           "friction_ratio", "energy_residual", "dt")


def wave(t):
    return A * np.sin(OMEGA * t)


def write_run(folder: Path, dt: float, t_end: float = 1.25, status: str = "completed",
              kind: str | None = "nonlinear", per_step: float = 0.1, warnings=None,
              **columns) -> Path:
    """A run folder with rows every dt up to t_end; ``columns`` maps a column to f(t)."""
    t = np.round(np.arange(round(t_end / dt) + 1) * dt, 12)
    values = {"z1": V * t, "v1": np.full_like(t, V), "slip_velocity": np.full_like(t, -0.01),
              "normal_force": np.full_like(t, 5000.0), "tangential_force": np.full_like(t, 4000.0),
              "friction_ratio": np.full_like(t, 0.8), "energy_residual": np.full_like(t, 0.01)}
    values.update({name: f(t) for name, f in columns.items()})
    folder.mkdir(parents=True)
    with open(folder / "timeseries.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for i, ti in enumerate(t):
            writer.writerow([repr(float(ti)), "settle" if ti <= SETTLE else "drive"]
                            + [repr(float(values[c][i])) for c in COLUMNS[2:-1]]
                            + [repr(float(dt if i else 0.0))])
    steps = len(t) - 1
    meta = {"status": status, "scene": {"model": {"kind": kind}} if kind else {},
            "dofs": 1234, "processes": 1,
            "newton": {"steps": steps, "iterations": 3 * steps, "mean_iterations_per_step": 3.0},
            "timings": {"per_step": per_step, "total": per_step * steps},
            "final": {"speed": float(values["v1"][-1]),
                      "energy_residual": float(values["energy_residual"][-1])}}
    if warnings is not None:
        meta["warnings"] = warnings
    (folder / "run.json").write_text(json.dumps(meta))
    return folder


def wavy_columns() -> dict:
    return {"z1": lambda t: V * t + wave(t), "v1": lambda t: V + A * OMEGA * np.cos(OMEGA * t),
            "slip_velocity": lambda t: np.full_like(t, -0.008),
            "normal_force": lambda t: 5000.0 + 10.0 * t}


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """Reference (dt 0.005, no model kind), a wavy run (dt 0.002, twice as fast) and a short
    diverged one (dt 0.004, up to t = 0.75, half as fast, one warning)."""
    root = tmp_path_factory.mktemp("runs")
    dirs = [write_run(root / "ref", DT_REF, kind=None),
            write_run(root / "wavy", DT_WAVY, kind="linear", per_step=0.05, **wavy_columns()),
            write_run(root / "short", DT_SHORT, t_end=0.75, status="diverged", per_step=0.2,
                      warnings=["settle not at rest"], **wavy_columns())]
    out = root / "cmp"
    result = compare_runs([str(d) for d in dirs], str(out))
    return result, out


def reference_times(t_end: float) -> np.ndarray:
    """The reference's drive times up to t_end."""
    t = np.round(np.arange(round(1.25 / DT_REF) + 1) * DT_REF, 12)
    return t[(t > SETTLE) & (t <= t_end)]


def test_wavy_run_against_closed_forms(compared) -> None:
    result, _ = compared
    row = result["rows"][1]
    assert (row["run"], row["kind"], row["status"]) == ("wavy", "linear", "completed")
    bound = DT_WAVY**2 * A * OMEGA**2 / 8.0  # interpolation error of the sine, 7.9e-8 m
    # 200 reference points over two whole periods, a sample on each peak: max A, mean sin^2 1/2
    assert row["max_abs_d_z1"] == pytest.approx(A, abs=bound)
    assert row["rms_d_z1"] == pytest.approx(A / math.sqrt(2.0), abs=bound)
    assert row["max_abs_d_slip_velocity"] == pytest.approx(0.002, rel=1e-9)
    assert row["rms_d_slip_velocity"] == pytest.approx(0.002, rel=1e-9)
    # dF_N = 10 t on t_k = a + k h (k < N): mean t^2 = ((a + b) / 2)^2 + h^2 (N^2 - 1) / 12
    a, b, n = SETTLE + DT_REF, 1.25, 200
    assert reference_times(1.25).size == n
    mean_t2 = ((a + b) / 2.0) ** 2 + DT_REF**2 * (n**2 - 1) / 12.0
    assert row["max_abs_d_normal_force"] == pytest.approx(10.0 * b, rel=1e-9)
    assert row["rms_d_normal_force"] == pytest.approx(10.0 * math.sqrt(mean_t2), rel=1e-9)
    for q in ("tangential_force", "friction_ratio"):  # constants interpolate exactly
        assert row[f"max_abs_d_{q}"] == 0.0 and row[f"rms_d_{q}"] == 0.0
    assert (row["t_from"], row["t_to"]) == (a, b)
    assert row["d_final_speed"] == pytest.approx(A * OMEGA * math.cos(OMEGA * b), rel=1e-9)
    assert row["speedup"] == pytest.approx(2.0)
    assert row["ms_per_step"] == pytest.approx(50.0)


def test_short_run_is_compared_over_what_it_has(compared) -> None:
    result, out = compared
    row = result["rows"][2]
    assert row["status"] == "diverged" and row["warnings"] == 1
    assert (row["t_from"], row["t_to"]) == (SETTLE + DT_REF, 0.75)
    bound = DT_SHORT**2 * A * OMEGA**2 / 8.0  # 3.2e-7 m
    # 100 reference points over one whole period, samples on both peaks
    assert reference_times(0.75).size == 100
    assert row["max_abs_d_z1"] == pytest.approx(A, abs=bound)
    assert row["rms_d_z1"] == pytest.approx(A / math.sqrt(2.0), abs=bound)
    assert row["speedup"] == pytest.approx(0.5)
    text = (out / "comparison.md").read_text()
    assert "**diverged**" in text and "- short: settle not at rest" in text


def test_reference_row_is_exactly_zero(compared) -> None:
    result, _ = compared
    row = result["rows"][0]
    assert (row["run"], row["kind"], row["status"]) == ("ref", "nonlinear", "completed")
    assert all(v == 0.0 for k, v in row.items() if k.startswith(("max_abs_d_", "rms_d_")))
    assert row["d_final_speed"] == 0.0 and row["speedup"] == 1.0
    assert result["reference"] == "ref" and result["window"] == (SETTLE + DT_REF, 1.25)


def test_files_are_written(compared) -> None:
    result, out = compared
    assert sorted(p.name for p in out.iterdir()) == FILES
    written = ("comparison.csv", "comparison.md", "overlay.png", "differences.png")
    assert result["files"] == [str(out / name) for name in written]
    with open(out / "comparison.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["run"] for r in rows] == ["ref", "wavy", "short"]
    assert list(rows[0])[:4] == ["run", "path", "kind", "status"]
    assert list(rows[0])[-3:] == ["final_speed", "d_final_speed", "final_energy_residual"]
    # every number at full precision (str of the float), a missing one as an empty cell
    for row, returned in zip(rows, result["rows"]):
        assert row == {k: "" if v is None else str(v) for k, v in returned.items()}
    assert float(rows[1]["max_abs_d_z1"]) == pytest.approx(A, abs=DT_WAVY**2 * A * OMEGA**2 / 8)
    assert rows[1]["path"] == str((out.parent / "wavy").resolve())
    text = (out / "comparison.md").read_text()
    assert "Reference: **ref**" in text and "t = 0.255–1.25 s" in text
    assert "speed-up" in text and "max \\|ΔF_N\\| (N/m)" in text
    table = [line for line in text.splitlines() if line.startswith("| wavy |")]
    assert len(table) == 2 and "| 2 |" in table[0]  # the speed-up, in %.3g
    for name in ("overlay.png", "differences.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_identical_run_and_colliding_names(tmp_path) -> None:
    first = write_run(tmp_path / "a" / "run", DT_REF)
    second = write_run(tmp_path / "b" / "run", DT_REF)
    rows = compare_runs([str(first), str(second), str(first)], str(tmp_path / "cmp"))["rows"]
    assert [r["run"] for r in rows] == [f"{first} [1]", str(second), f"{first} [3]"]
    for row in rows:
        assert all(v == 0.0 for k, v in row.items() if k.startswith(("max_abs_d_", "rms_d_")))


def test_nan_samples_are_left_out(tmp_path) -> None:
    ref = write_run(tmp_path / "ref", DT_REF,
                    friction_ratio=lambda t: np.where(t == SETTLE + DT_REF, np.nan, 0.8))
    other = write_run(tmp_path / "other", DT_REF,
                      friction_ratio=lambda t: np.where(t == 0.5, np.nan, 0.9))
    runs = load_runs([str(ref), str(other)])
    delta = differences(runs[0], runs[1], "friction_ratio")
    assert np.isnan(delta).sum() == 2  # same times: only the two NaN samples drop out
    row = compare_runs([str(ref), str(other)], str(tmp_path / "cmp"))["rows"][1]
    assert row["max_abs_d_friction_ratio"] == pytest.approx(0.1, rel=1e-12)
    assert row["rms_d_friction_ratio"] == pytest.approx(0.1, rel=1e-12)


def test_run_without_drive_phase_or_statistics(tmp_path) -> None:
    """A run killed during the settle (run.json still "running") is listed, with no numbers."""
    ref = write_run(tmp_path / "ref", DT_REF)
    killed = write_run(tmp_path / "killed", DT_REF, t_end=0.1)
    (killed / "run.json").write_text(json.dumps({"status": "running"}))
    out = tmp_path / "cmp"
    row = compare_runs([str(ref), str(killed)], str(out))["rows"][1]
    assert (row["status"], row["kind"], row["steps"]) == ("running", "nonlinear", None)
    assert math.isnan(row["t_from"]) and math.isnan(row["max_abs_d_z1"])
    assert math.isnan(row["speedup"]) and row["final_speed"] == V
    line = [s for s in (out / "comparison.md").read_text().splitlines()
            if s.startswith("| killed |")][1]
    assert line == "| killed | – |" + " – |" * 10


def bad_input(capsys, argv: list[str], *words: str) -> None:
    """The CLI exits 2 with one line on stderr that holds ``words``."""
    assert main(argv) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("fenics-rolling: ")
    for word in words:
        assert word in captured.err, captured.err


def test_cli_missing_folder(tmp_path, capsys) -> None:
    ref = write_run(tmp_path / "ref", DT_REF)
    missing = tmp_path / "nope"
    bad_input(capsys, ["compare", str(ref), str(missing), "--out", str(tmp_path / "cmp")],
              str(missing), "does not exist")
    assert not (tmp_path / "cmp").exists()


def test_cli_refuses_existing_output_without_force(tmp_path, capsys) -> None:
    ref = write_run(tmp_path / "ref", DT_REF)
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    bad_input(capsys, ["compare", str(ref), "--out", str(out)], str(out), "--force")
    assert (out / "notes.txt").read_text() == "keep"
    assert main(["compare", str(ref), "--out", str(out), "--force"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out.count("\n") == 1 and str(out) in captured.out
    assert sorted(p.name for p in out.iterdir()) == FILES


def test_cli_other_bad_input(tmp_path, capsys) -> None:
    ref = write_run(tmp_path / "ref", DT_REF)
    bad_input(capsys, ["compare", "--out", str(tmp_path / "cmp")], "DIR")
    (tmp_path / "bare").mkdir()
    bad_input(capsys, ["compare", str(ref), str(tmp_path / "bare"), "--out",
                       str(tmp_path / "cmp")], "bare", "timeseries.csv")
    settle = write_run(tmp_path / "settle", DT_REF, t_end=SETTLE)
    bad_input(capsys, ["compare", str(settle), str(ref), "--out", str(tmp_path / "cmp")],
              "settle", "no drive-phase rows")
    bad_input(capsys, ["compare", str(ref), "--out", str(tmp_path), "--force"],
              "holds the run folder")
    assert (ref / "run.json").is_file()
