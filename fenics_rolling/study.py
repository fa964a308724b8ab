"""Parameter studies: run scenes as separate processes and read back what they wrote.

The work-precision study and the stability map (``studies/``) run dozens of scenes of the
default wheel that differ in a few ``--set`` overrides. This module is what they share:

- ``run_case`` runs one case as its own ``fenics-rolling run`` process (under ``mpirun`` when
  ``ranks > 1``), so a case that diverges or crashes cannot take the study down, PETSc's
  options database starts clean, and the timings are the ones a user gets; ``run_all`` runs
  a list of cases, several at a time in a thread pool if asked, with a progress line each;
- ``Case``: what a finished (or failed) case left in its run folder, read back through
  ``run_folder`` (``run.json`` and ``timeseries.csv``);
- the command line both studies have (``arguments``, ``parse``): ``--quick``/``--smoke``,
  ``--out``, ``--force``, ``--ranks``, ``--timeout`` and ``--set``; ``check_scenes``
  validates ``--set`` and every case's overrides through ``scene.load_scene`` before
  anything runs, and ``prepare_out`` the output folder. A bad input ends the study with one
  line on stderr and exit status 2 (``fail``).

The measures the studies compute from the time series are in ``study_measures``. Neither
module imports dolfinx (nor matplotlib, until ``pyplot`` is called).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import itertools
import math
import os
import pathlib
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from typing import NoReturn

import numpy as np

from fenics_rolling import run_folder
from fenics_rolling.scene import SceneError, load_scene

#: Exit statuses of ``fenics-rolling run`` (``cli.py``), by name.
STATUS_BY_CODE = {0: "completed", 2: "bad-input", 3: "diverged", 130: "interrupted"}

#: What an MPI start leaves in a process's environment for its children (Open MPI's singleton
#: or mpirun launch, PMIx): a child that inherits it takes the parent's job for its own, and an
#: ``mpirun`` started there exits with status 1 and no word (a test worker of pytest-xdist,
#: started by a process that had imported mpi4py, inherited it).
_LAUNCH_PREFIXES = ("PMIX_", "PRTE_", "OMPI_COMM_WORLD_", "OMPI_APP_CTX_", "OMPI_MCA_ess",
                    "OMPI_MCA_orte_", "OMPI_MCA_pmix", "OMPI_MCA_prte_", "OMPI_MCA_initial_wdir",
                    "OMPI_MCA_mpi_oversubscribe", "OMPI_MCA_shmem_RUNTIME_QUERY_hint")
_LAUNCH_NAMES = ("OMPI_ARGV", "OMPI_COMMAND", "OMPI_FILE_LOCATION", "OMPI_FIRST_RANKS",
                 "OMPI_NUM_APP_CTX", "OMPI_UNIVERSE_SIZE")


def launch_environment(environ=os.environ) -> dict:
    """The environment for a case's process: ``environ`` less an MPI start's variables, with
    Open MPI allowed as root and one thread per process (the cases are timed)."""
    clean = {k: v for k, v in environ.items()
             if not (k.startswith(_LAUNCH_PREFIXES) or k in _LAUNCH_NAMES)}
    return dict(clean, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")


ENV = launch_environment()

#: Overrides every case gets before its own: no field output.
CASE_BASE = ("output.fields=false",)

#: The last line of a study's standard output when it ran to its end.
FINISHED = "fenics_rolling demo finished"


# -- a case ------------------------------------------------------------------------------------
@dataclasses.dataclass
class Case:
    """One finished (or failed) run of a study.

    ``status`` is the run's own status from run.json ("completed", "diverged", ...), or the exit
    status by name when run.json is missing, or "timeout". ``run`` is the run folder as read
    back (``run_folder.Run``; empty where the run wrote nothing); ``summary`` is its run.json,
    ``series`` its time series (float arrays, ``phase`` as strings).
    """

    overrides: list[str]
    folder: pathlib.Path
    status: str
    returncode: int
    wall_time: float
    run: run_folder.Run
    stderr: str = ""

    @property
    def summary(self) -> dict:
        return self.run.meta

    @property
    def series(self) -> dict[str, np.ndarray]:
        return self.run.series

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    @property
    def settle_end(self) -> float:
        """Time at which the drive phase began (nan if the run never reached it)."""
        return self.run.settle_end

    def drive(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(tau, values) of one column over the drive phase, tau = t - start of the drive."""
        if "phase" not in self.series:
            return np.zeros(0), np.zeros(0)
        keep = self.series["phase"] == "drive"
        return self.series["t"][keep] - self.settle_end, self.series[name][keep]

    def timing(self, key: str) -> float:
        return float(self.summary.get("timings", {}).get(key, math.nan))

    @property
    def last_error(self) -> str:
        """Why the run failed: the last line of its stderr that the run wrote ("fenics-rolling:
        ..."; else the last that is not one of mpirun's rules of dashes), or its exit status."""
        lines = [line for line in self.stderr.strip().splitlines() if line.strip("-= ")]
        own = [line for line in lines if line.startswith("fenics-rolling:")]
        return (own or lines or [f"exit {self.returncode}"])[-1]


def case_overrides(overrides: Sequence[str]) -> list[str]:
    """The overrides a case runs with: ``CASE_BASE``, then its own (which win)."""
    return [*CASE_BASE, *overrides]


def run_case(overrides: list[str], folder: str | os.PathLike, *, ranks: int = 1,
             timeout: float | None = None, petsc_options: list[str] = (),
             scene: str | os.PathLike | None = None) -> Case:
    """Run the default scene (or the file ``scene``) with ``overrides`` into ``folder``
    (overwritten) and read it back.

    Output fields and progress lines are off; ``petsc_options`` (e.g. ``["-rolling_bulk_factor",
    "mumps"]``) go on the command line.
    """
    folder = pathlib.Path(folder)
    cmd = [sys.executable, "-m", "fenics_rolling", "run", *([str(scene)] if scene else []),
           "--out", str(folder), "--force", "--quiet"]
    for item in case_overrides(overrides):
        cmd += ["--set", item]
    cmd += list(petsc_options)
    if ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks)] + cmd
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)
        code, stderr = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired as err:
        code, stderr = -1, (err.stderr or b"").decode() if isinstance(err.stderr, bytes) \
            else (err.stderr or "")
    return read_case(overrides, folder, code, time.perf_counter() - start, stderr)


def read_case(overrides: Sequence[str], folder: str | os.PathLike, code: int = 0,
              wall: float = math.nan, stderr: str = "") -> Case:
    """The ``Case`` of a run folder: just run (exit status ``code``, -1 for a timeout), or of
    an earlier run of a study (``--reuse``: its status as its run.json has it)."""
    folder = pathlib.Path(folder)
    summary = run_folder.read_json(folder / run_folder.SUMMARY)
    try:
        series = run_folder.read_csv(folder / run_folder.TIMESERIES)
    except run_folder.FolderError as err:        # a garbled file: the case has no series
        series, stderr = {}, f"{stderr}\n{err}"
    if code == -1:
        status = "timeout"
    else:
        status = summary.get("status") or STATUS_BY_CODE.get(code, f"exit {code}")
        if status == "running":          # killed without writing its end
            status = STATUS_BY_CODE.get(code, f"exit {code}")
    return Case(list(overrides), folder, status, code, wall,
                run_folder.Run(folder, summary, series, {}, {}), stderr or summary.get(
                    "message", ""))


def run_all(cases: Mapping[str, Sequence[str]], root: str | os.PathLike, *, ranks: int = 1,
            timeout: float | None = None, jobs: int = 1, drop: Sequence[str] = (),
            width: int = 44, scene: str | os.PathLike | None = None) -> dict[str, Case]:
    """Run every case ``{name: overrides}`` into ``root/name``, ``jobs`` at a time; returns
    ``{name: Case}`` in the order given; ``scene``: the scene file they override (the
    default scene without it).

    Cases start in the order given (put the most expensive first when ``jobs > 1``). A line
    is printed as each case ends: its count, name (padded to ``width``), status, run.json's
    total time, the process's wall time and the study's elapsed time, and for a case that did
    not complete the last line of its stderr. The files named in ``drop`` (e.g.
    ``"patch.csv"``) are deleted once the case has been read, to keep a large study small.
    """
    root = pathlib.Path(root)
    start, done = time.perf_counter(), {}

    def one(name: str) -> tuple[str, Case]:
        case = run_case(list(cases[name]), root / name, ranks=ranks, timeout=timeout,
                        scene=scene)
        for file in drop:
            (case.folder / file).unlink(missing_ok=True)
        return name, case

    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for future in concurrent.futures.as_completed([pool.submit(one, n) for n in cases]):
            name, case = future.result()
            done[name] = case
            note = "" if case.completed else f"  <- {case.last_error[:120]}"
            print(f"  [{len(done):4d}/{len(cases)}] {name:<{width}s} {case.status:<10s} "
                  f"{case.timing('total'):7.1f} s (process {case.wall_time:6.1f} s, elapsed "
                  f"{time.perf_counter() - start:6.0f} s){note}", flush=True)
    return {name: done[name] for name in cases}


# -- the command line --------------------------------------------------------------------------
def quiet_libraries() -> None:
    """Only warnings from the libraries' loggers: FFCx installs a root handler
    (``logging.basicConfig``) and setuptools, which builds each JIT-compiled form, turns the
    root logger to INFO, so a cold cache printed every compiler command (128 lines for the
    default scene). The handlers keep their WARNING threshold whatever the logger's level."""
    import logging

    import ffcx  # noqa: F401  (its root handler, to be quietened)

    for handler in logging.getLogger().handlers:
        handler.setLevel(logging.WARNING)


class Parser(argparse.ArgumentParser):
    """A study's command line: a bad option is one line and exit status 2 (``fail``). With
    ``quiet_jit`` (a study that compiles forms in its own process) the JIT's compiler lines
    are quietened once parsed, unless ``--verbose``."""

    quiet_jit = False

    def error(self, message: str) -> NoReturn:       # one line, exit 2, no usage dump
        fail(self.prog, message)

    def parse_known_args(self, args=None, namespace=None):
        parsed, rest = super().parse_known_args(args, namespace)
        if self.quiet_jit and not getattr(parsed, "verbose", False):
            quiet_libraries()
        return parsed, rest


def in_process(parser: Parser) -> Parser:
    """``parser`` of a study that solves in its own process: ``--verbose`` shows the JIT's
    compiler lines, which it otherwise quietens."""
    parser.quiet_jit = True
    parser.add_argument("--verbose", action="store_true",
                        help="show the libraries' messages (the JIT compiler's lines)")
    return parser


def fail(prog: str, message: str) -> NoReturn:
    """End the study: ``prog: message`` as one line on stderr, exit status 2 (bad input)."""
    print(f"{prog}: {message}", file=sys.stderr)
    raise SystemExit(2)


def arguments(prog: str, description: str, *, out: str, ranks: int | None = 1,
              timeout: float | None = None) -> argparse.ArgumentParser:
    """The parser of the options every study has; a study adds its own to it.

    ``--quick`` and ``--smoke`` choose the study's size (``args.mode`` after ``parse``: "smoke",
    "quick" or "full"); ``--set`` (repeatable, ``args.overrides``) adds overrides to every
    case. ``out``, ``ranks`` and ``timeout`` are the defaults of ``--out``, ``--ranks`` (None:
    2, or 1 with ``--smoke``) and ``--timeout`` (s per case; None: no limit).
    """
    parser = Parser(prog=prog, description=description)
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a few minutes on 2 cores")
    size.add_argument("--smoke", action="store_true", help="a tiny run, for the tests")
    parser.add_argument("--out", default=out, help=f"output folder (default {out})")
    parser.add_argument("--force", action="store_true",
                        help="write into a non-empty --out (its earlier run folders are removed)")
    parser.add_argument("--ranks", type=int, default=ranks,
                        help="MPI processes per case (default "
                             + ("2, 1 with --smoke)" if ranks is None else f"{ranks})"))
    parser.add_argument("--timeout", type=float, default=timeout,
                        help="seconds after which a case is stopped"
                             + (" (default: none)" if timeout is None else f" ({timeout:g})"))
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="SECTION.KEY=VALUE",
                        help="an override for every case, e.g. solver.snes_type=newtontr "
                             "(repeatable; the study's own keys win)")
    return parser


def serial_arguments(prog: str, description: str, *, out: str,
                     quick: str) -> argparse.ArgumentParser:
    """The parser of a study that solves in its own process (no cases, no ranks): ``--out``,
    ``--force``, ``--quick`` (its help ``quick``) and ``--set`` (``args.overrides``)."""
    parser = Parser(prog=prog, description=description)
    parser.add_argument("--out", default=out, help=f"output folder (default {out})")
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument("--quick", action="store_true", help=quick)
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="SECTION.KEY=VALUE", help="an override for every case")
    return in_process(parser)


def parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse and check the common options; ``fail`` on a bad one (``--set`` is checked by
    ``check_scenes``, once the cases are known)."""
    args = parser.parse_args(argv)
    args.mode = "smoke" if args.smoke else "quick" if args.quick else "full"
    if args.ranks is None:
        args.ranks = 1 if args.smoke else 2
    if args.ranks < 1:
        parser.error(f"--ranks {args.ranks}: must be >= 1")
    if args.timeout is not None and not args.timeout > 0:
        parser.error(f"--timeout {args.timeout:g}: must be > 0")
    return args


def check_scenes(prog: str, overrides: Sequence[str],
                 cases: Mapping[str, Sequence[str]]) -> dict:
    """Validate the ``--set`` overrides, then every case's, as its run will load them; returns
    ``{name: Scene}`` of the cases.

    A scene the scene module rejects ends the study before any case runs: ``fail`` with
    ``scene error: <message>`` (with ``case <name>: `` before the message when only a case's
    own overrides make it invalid), the message naming the key, the value and what is allowed.
    """
    scenes = {}
    for name, items in [(None, overrides), *cases.items()]:
        try:
            scene = load_scene(None, case_overrides(items))
        except SceneError as err:
            fail(prog, "scene error: " + (f"case {name}: " if name else "") + str(err))
        if name is not None:
            scenes[name] = scene
    return scenes


def prepare_out(prog: str, out: str | os.PathLike, force: bool,
                owned: Sequence[str] = ("cases",)) -> pathlib.Path:
    """Create the study's output folder; ``fail`` if it holds files and not ``force``.

    With ``force`` the study's own sub-folders ``owned`` (earlier case folders) are removed,
    other files are kept and the study's files are overwritten.
    """
    try:
        return prepare_folder(out, force, owned)
    except run_folder.FolderError as err:
        fail(prog, str(err))


def prepare_folder(out: str | os.PathLike, force: bool,
                   owned: Sequence[str] = ("cases",)) -> pathlib.Path:
    """``prepare_out`` without ending the process: raises ``run_folder.FolderError``."""
    out = pathlib.Path(out)
    if not (force and out.is_dir()):
        return run_folder.prepare(out, force=False)
    for sub in owned:
        shutil.rmtree(out / sub, ignore_errors=True)
    return out


def pyplot():
    """matplotlib.pyplot with the Agg backend (imported when a study draws its charts)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finite(value):
    """``value`` with every nan or inf float replaced by None, through dicts and lists: data
    for strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def fmt(value, spec: str = ".2e") -> str:
    """A number for a printed table by the format ``spec``; 'nan' (or '-' when not a number)
    right-aligned to the spec's width."""
    width = int("".join(itertools.takewhile(str.isdigit, spec)) or 0)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "-".rjust(width)
    return format(value, spec) if math.isfinite(value) else "nan".rjust(width)
