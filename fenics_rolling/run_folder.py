"""A run folder on disk: creating it without losing earlier results, and reading it back.

``prepare_resume`` cuts a folder back to its checkpoint for ``run --resume``. This is the one
reader of what ``fenics-rolling run`` writes (``output.RunOutput``):
``timeseries.csv``, ``probes.csv``, ``patch.csv`` and ``run.json``. The post-processing
(``post/``) and the parameter studies (``study.py``) read runs through it, so a change of a file
format is made here once. It imports neither dolfinx nor PETSc.

Rows are written and flushed whole, so a last line without its newline is one that an
interrupted write cut short: the readers leave it out, and a run that stopped early (diverged,
Ctrl-C) reads like a shorter one.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import pathlib
import shutil

import numpy as np

from fenics_rolling import field_parts

#: The files of a run folder, by role.
TIMESERIES, PROBES, PATCH, SUMMARY = "timeseries.csv", "probes.csv", "patch.csv", "run.json"


class FolderError(ValueError):
    """A folder that cannot be used or read: one line naming it and what to do."""


# -- creating ---------------------------------------------------------------------------------
def _prepare_here(folder: pathlib.Path, force: bool, protect) -> str | None:
    """Create ``folder`` (one process); the error text, or None."""
    for kept in map(pathlib.Path, protect):
        if folder.resolve() in (kept.resolve(), *kept.resolve().parents):
            return (f"output folder '{folder}' holds the run folder '{kept}'; "
                    "choose another --out")
    try:
        if folder.exists() and not folder.is_dir():
            return f"output path '{folder}' exists and is not a folder"
        if folder.exists() and any(folder.iterdir()):
            if not force:
                return (f"output folder '{folder}' already holds files; "
                        "pass --force to overwrite it or choose another --out")
            for child in folder.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return f"cannot create the output folder '{folder}': {err.strerror or err}"
    return None


def prepare(path: str | os.PathLike, force: bool, comm=None, protect=()) -> pathlib.Path:
    """Create an output folder; refuse a non-empty one unless ``force`` (then empty it), and
    refuse one that is or holds a folder of ``protect`` (the runs a comparison reads).

    With an MPI ``comm`` rank 0 does it and every rank gets the same answer (collective).
    Raises ``FolderError``.
    """
    folder = pathlib.Path(path)
    error = None
    if comm is None or comm.rank == 0:
        error = _prepare_here(folder, force, protect)
    if comm is not None:
        error = comm.bcast(error, root=0)
    if error:
        raise FolderError(error)
    return folder


# -- resuming -------------------------------------------------------------------------------
def _line_end(path: pathlib.Path, keep: int) -> tuple[int | None, int]:
    """(byte offset after the first ``keep`` lines, or None if there are fewer; how many lines,
    a cut last one included, follow them), reading the file in blocks."""
    offset, count, after, tail = 0, 0, 0, b""
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            start = 0
            while count < keep:
                end = block.find(b"\n", start)
                if end < 0:
                    start = len(block)
                    break
                count, start = count + 1, end + 1
            if count < keep:
                offset += len(block)
                continue
            if not after and not tail:
                offset += start
                block = block[start:]
            after += block.count(b"\n")
            tail = block[-1:] or tail
    if count < keep:
        return None, 0
    return offset, after + (1 if tail and tail != b"\n" else 0)


def _cut(path: pathlib.Path, keep: int) -> int:
    """Keep the first ``keep`` lines of a file (the lines a checkpoint knew of), truncating it
    in place (no copy a kill could break); returns how many lines were dropped."""
    offset, dropped = _line_end(path, keep)
    if offset is None:
        raise FolderError(f"{path} holds fewer lines than its checkpoint knew of ({keep}); the "
                          "run cannot be resumed")
    if dropped:
        os.truncate(path, offset)
    return dropped


def check_resume(folder: pathlib.Path, lines: dict, parts) -> None:
    """``FolderError`` (one line) unless the folder holds what its checkpoint knew of: the
    CSV files with at least their lines, and the closed field parts."""
    for name, keep in lines.items():
        path = folder / f"{name}.csv"
        if not path.is_file():
            raise FolderError(f"--resume {folder}: {path.name} is missing; the run cannot be "
                              "resumed")
        if _line_end(path, keep + 1)[0] is None:
            raise FolderError(f"--resume {folder}: {path.name} holds fewer rows than its "
                              f"checkpoint knew of ({keep}); the run cannot be resumed")
    try:
        field_parts.check(folder, parts)
    except field_parts.PartError as err:
        raise FolderError(f"--resume {folder}: {err}; the run cannot be resumed") from None


def prepare_resume(folder: pathlib.Path, lines: dict, parts) -> str:
    """Cut the folder back to its checkpoint (one process): the CSV files to its lines, the
    field parts to its closed ones (the others deleted, the index rewritten), left-over
    temporary files deleted. Returns what was dropped, in words ("" if nothing)."""
    dropped = []
    for name, keep in lines.items():
        n = _cut(folder / f"{name}.csv", 1 + keep)
        if n:
            dropped.append(f"{n} row(s) of {name}.csv")
    strays = field_parts.strays(folder, parts)
    strays += [f for f in (folder / "run.json.tmp", folder / "checkpoint.npz.tmp.npz")
               if f.exists()]
    for path in strays:
        path.unlink()
    dropped += [str(p.relative_to(folder)) for p in strays]
    field_parts.write_index(folder, parts)
    return ", ".join(dropped)


# -- reading ----------------------------------------------------------------------------------
def read_csv(path: str | os.PathLike, text_columns=("phase",)) -> dict[str, np.ndarray]:
    """Columns of a CSV file as arrays (floats; ``text_columns`` as strings); {} if absent.

    A cut last line is left out. A cell that is not a number raises ``FolderError`` naming the
    file, the line and the column.
    """
    path = pathlib.Path(path)
    if not path.exists():
        return {}
    try:
        lines = path.read_text().splitlines(keepends=True)
    except (OSError, UnicodeDecodeError) as err:
        raise FolderError(f"cannot read '{path}': {err}") from None
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    try:
        rows = [r for r in csv.DictReader(lines) if None not in r.values()]
    except csv.Error as err:
        raise FolderError(f"cannot read '{path}': {err}") from None
    if not rows:
        return {}
    columns = {}
    for key in rows[0]:
        if key in text_columns:
            columns[key] = np.array([r[key] for r in rows], dtype=str)
            continue
        values = np.empty(len(rows))
        for i, row in enumerate(rows):
            try:
                values[i] = float(row[key])
            except (TypeError, ValueError):
                raise FolderError(f"'{path}', line {i + 2}: {key} = {row[key]!r} is not a "
                                  "number") from None
        columns[key] = values
    return columns


def read_json(path: str | os.PathLike, missing_ok: bool = True) -> dict:
    """A JSON object file; {} if absent (or, with ``missing_ok``, unreadable: a run killed
    while writing it). Otherwise an unreadable file raises ``FolderError``."""
    path = pathlib.Path(path)
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        if missing_ok:
            return {}
        raise FolderError(f"'{path}' does not exist") from None
    except (OSError, ValueError) as err:
        if missing_ok:
            return {}
        raise FolderError(f"cannot read '{path}': {err}") from None
    if not isinstance(meta, dict):
        raise FolderError(f"'{path}' does not hold a JSON object")
    return meta


def write_csv(path: str | os.PathLike, rows: list[dict], columns=None) -> None:
    """Rows of dicts as a CSV file, columns in the given order (default: the first row's keys).

    Cells as ``csv.DictWriter`` writes them: ``str`` of the value (floats at full precision,
    nan as 'nan'), missing or None cells empty, keys not in ``columns`` left out.
    """
    columns = list(columns or (rows[0].keys() if rows else ()))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


@dataclasses.dataclass
class Run:
    """What a run folder holds: run.json as ``meta``, the CSV files as column arrays."""

    folder: pathlib.Path
    meta: dict
    series: dict[str, np.ndarray]
    probes: dict[str, np.ndarray]
    patch: dict[str, np.ndarray]

    @property
    def scene(self) -> dict:
        """The resolved scene the run was made with ({section: {key: value}})."""
        return self.meta.get("scene", {})

    @property
    def status(self) -> str:
        return str(self.meta.get("status", "unknown"))

    @property
    def settle_end(self) -> float:
        """Time at which the drive phase began: the last settle row's (nan without a drive)."""
        phase = self.series.get("phase")
        if phase is None:
            return math.nan
        drive = np.flatnonzero(phase == "drive")
        return float(self.series["t"][max(drive[0] - 1, 0)]) if len(drive) else math.nan

    def drive_mask(self) -> np.ndarray:
        """Mask of the drive-phase rows of the time series (the initial dt = 0 row excluded)."""
        s = self.series
        return (s["phase"] == "drive") & (s["dt"] > 0) if s else np.zeros(0, bool)


def check(folder: str | os.PathLike) -> pathlib.Path:
    """``folder`` as a path if it is a run folder (it holds the time series and run.json);
    else ``FolderError``. Reads nothing."""
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise FolderError(f"run folder '{folder}' "
                          + ("is not a folder" if folder.exists() else "does not exist"))
    missing = [name for name in (TIMESERIES, SUMMARY) if not (folder / name).is_file()]
    if missing:
        raise FolderError(f"'{folder}' is not a run folder (no {' or '.join(missing)})")
    return folder


def load(folder: str | os.PathLike, need_series: bool = True) -> Run:
    """Read a run folder (also one that diverged or was interrupted). ``FolderError`` if it is
    not one, or (``need_series``) if it holds no time step yet."""
    folder = check(folder)
    meta = read_json(folder / SUMMARY, missing_ok=False)
    series = read_csv(folder / TIMESERIES)
    if need_series and not series:
        raise FolderError(f"'{folder}/{TIMESERIES}' holds no time step yet")
    return Run(folder, meta, series, read_csv(folder / PROBES), read_csv(folder / PATCH))
