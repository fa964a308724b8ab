"""Every demo runs under mpirun -n 2, and serially but for ``MPI_ONLY`` (shortened by the CI
variable)."""

import pathlib
import subprocess
import sys

import pytest
from mpi4py import MPI

from conftest import ROOT, SUBPROCESS_ENV

DEMOS = sorted((ROOT / "demos").glob("demo_*.py"))
ENV = dict(SUBPROCESS_ENV, CI="1")

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


def test_demos_are_the_short_literate_scripts_and_documented():
    """demos/ holds the literate demos only (every script in it is run below; the parameter
    studies live in studies/), each short enough to read and named in the README."""
    scripts = sorted((ROOT / "demos").glob("*.py"))
    assert scripts == DEMOS and len(DEMOS) >= 4
    readme = (ROOT / "README.md").read_text()
    assert [p.name for p in DEMOS if f"demos/{p.name}" not in readme] == []
    assert [p.name for p in DEMOS if len(p.read_text().splitlines()) > 150] == []


#: Demos run under mpirun -n 2 only, as their headers say to run them: their serial paths are
#: the suite's own (tests/test_wheel_3d.py, tests/test_steady.py, the paper's cases those of
#: tests/test_default_scene.py and tests/test_dynamics.py, the kinds' tests/test_models.py),
#: and their serial runs cost 37 s, 7 s, 21 s and 9 s of the suite's 15 minutes.
MPI_ONLY = ("demo_wheel_3d", "demo_steady_rolling", "demo_paper_cases",
            "demo_linear_vs_nonlinear")


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("demo", DEMOS, ids=lambda p: p.stem)
def test_demo_runs(demo: pathlib.Path, ranks: int, tmp_path):
    if ranks == 1 and demo.stem in MPI_ONLY:
        pytest.skip("run under mpirun -n 2 only (MPI_ONLY)")
    cmd = [sys.executable, str(demo)]
    if ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks)] + cmd
    result = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    # it ran to its end, and rank 0 alone speaks
    assert result.stdout.count("fenics_rolling demo finished") == 1
