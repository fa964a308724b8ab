"""The run-folder reader and writer (``fenics_rolling.run_folder``), and the layering of
``post/`` on top of it: pure Python, no dolfinx."""

from __future__ import annotations

import ast
import csv
import io
import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from fenics_rolling import run_folder
from fenics_rolling.run_folder import FolderError

PACKAGE = pathlib.Path(run_folder.__file__).resolve().parent


def test_read_csv_leaves_out_a_cut_last_row(tmp_path):
    path = tmp_path / "timeseries.csv"
    path.write_text("t,phase,v1\n0.0,settle,0.5\n0.1,drive,0.25\n0.2,dri")
    columns = run_folder.read_csv(path)
    np.testing.assert_array_equal(columns["t"], [0.0, 0.1])
    np.testing.assert_array_equal(columns["v1"], [0.5, 0.25])
    assert list(columns["phase"]) == ["settle", "drive"]
    assert run_folder.read_csv(tmp_path / "absent.csv") == {}
    (tmp_path / "header.csv").write_text("t,phase\n")
    assert run_folder.read_csv(tmp_path / "header.csv") == {}


def test_read_csv_names_a_bad_cell(tmp_path):
    path = tmp_path / "timeseries.csv"
    path.write_text("t,phase,v1\n0.0,settle,0.5\n0.1,drive,abc\n")
    with pytest.raises(FolderError, match=r"line 3: v1 = 'abc' is not a number"):
        run_folder.read_csv(path)


def test_read_json(tmp_path):
    path = tmp_path / "run.json"
    assert run_folder.read_json(path) == {}
    with pytest.raises(FolderError, match="does not exist"):
        run_folder.read_json(path, missing_ok=False)
    path.write_text('{"status": "runn')                       # killed while writing it
    assert run_folder.read_json(path) == {}
    with pytest.raises(FolderError, match="cannot read"):
        run_folder.read_json(path, missing_ok=False)
    path.write_text("[1, 2]")
    with pytest.raises(FolderError, match="does not hold a JSON object"):
        run_folder.read_json(path)


def test_write_csv_writes_what_csv_dictwriter_writes(tmp_path):
    """The cells of the study tables and comparison.csv: str of each value at full precision
    (numpy scalars too), None and missing cells empty, unknown keys left out."""
    rows = [{"a": 0.1, "b": np.float64(1 / 3), "c": None, "d": 7, "e": "x,y", "extra": 1},
            {"a": math.nan, "b": np.float32(0.1), "d": np.int64(3), "e": math.inf}]
    columns = ["a", "b", "c", "d", "e"]
    run_folder.write_csv(tmp_path / "t.csv", rows, columns)
    text = (tmp_path / "t.csv").read_bytes().decode()
    assert text == ("a,b,c,d,e\r\n0.1,0.3333333333333333,,7,\"x,y\"\r\n"
                    "nan,0.1,,3,inf\r\n")
    expected = io.StringIO(newline="")
    writer = csv.DictWriter(expected, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    assert text == expected.getvalue()
    run_folder.write_csv(tmp_path / "default.csv", rows[:1])     # the first row's keys
    assert (tmp_path / "default.csv").read_text().splitlines()[0] == "a,b,c,d,e,extra"


def test_prepare(tmp_path):
    out = tmp_path / "out"
    assert run_folder.prepare(out, force=False) == out and out.is_dir()
    (out / "keep.txt").write_text("keep")
    (out / "sub").mkdir()
    with pytest.raises(FolderError, match="already holds files; pass --force"):
        run_folder.prepare(out, force=False)
    assert (out / "keep.txt").read_text() == "keep"
    run_folder.prepare(out, force=True)
    assert list(out.iterdir()) == []
    (tmp_path / "file").write_text("")
    with pytest.raises(FolderError, match="exists and is not a folder"):
        run_folder.prepare(tmp_path / "file", force=True)
    run = tmp_path / "runs" / "a"
    run.mkdir(parents=True)
    with pytest.raises(FolderError) as err:
        run_folder.prepare(tmp_path / "runs", force=True, protect=[run])
    assert str(err.value) == (f"output folder '{tmp_path / 'runs'}' holds the run folder "
                              f"'{run}'; choose another --out")
    assert run.is_dir()


def _run(folder: pathlib.Path, series: str) -> pathlib.Path:
    folder.mkdir()
    (folder / "timeseries.csv").write_text(series)
    (folder / "run.json").write_text(json.dumps({"status": "completed", "scene": {"a": {}}}))
    return folder


def test_load_and_check(tmp_path):
    with pytest.raises(FolderError, match="run folder '.*missing' does not exist"):
        run_folder.load(tmp_path / "missing")
    (tmp_path / "file").write_text("")
    with pytest.raises(FolderError, match="is not a folder"):
        run_folder.check(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FolderError, match=r"is not a run folder \(no timeseries.csv or run"):
        run_folder.load(tmp_path / "empty")
    bare = _run(tmp_path / "bare", "t,phase,dt\n")
    (tmp_path / "no_json").mkdir()
    (tmp_path / "no_json" / "timeseries.csv").write_text("t\n0\n")
    with pytest.raises(FolderError, match=r"is not a run folder \(no run.json\)$"):
        run_folder.check(tmp_path / "no_json")
    with pytest.raises(FolderError, match="holds no time step yet"):
        run_folder.load(bare)
    assert run_folder.load(bare, need_series=False).series == {}
    run = run_folder.load(_run(tmp_path / "run", "t,phase,dt\n0,settle,0\n0.1,settle,0.1\n"
                                                 "0.2,drive,0.1\n0.3,drive,0.1\n"))
    assert run.status == "completed" and run.scene == {"a": {}}
    assert run.probes == {} and run.patch == {}
    np.testing.assert_array_equal(run.drive_mask(), [False, False, True, True])
    assert run.settle_end == 0.1


# -- the layering of post/ ----------------------------------------------------------------------
def _imports(path: pathlib.Path) -> set[str]:
    """The fenics_rolling modules a module imports (anywhere in it), as dotted names."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _module(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_the_package_has_no_import_cycle():
    """The graph of the imports between the package's modules (also those inside functions)
    has no cycle."""
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph = {m: {n for n in _imports(p) if n in modules and n != m} for m, p in modules.items()}
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for other in sorted(graph[node]):
            assert state.get(other) != 1, "import cycle: " + " -> ".join(stack + [other])
            if other not in state:
                visit(other, stack + [other])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert "fenics_rolling.post.report" in graph["fenics_rolling.post.plotting"]
    assert "fenics_rolling.post.plotting" not in graph["fenics_rolling.post.report"]


def test_post_imports_neither_dolfinx_nor_petsc_nor_mpi():
    code = ("import sys\n"
            "import fenics_rolling.run_folder\n"
            "from fenics_rolling.post import compare, fields, figures, pictures, plotting, report\n"
            "print(sorted(m for m in ('dolfinx', 'petsc4py', 'mpi4py') if m in sys.modules))")
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=PACKAGE.parent, check=True)
    assert child.stdout.strip() == "[]"
