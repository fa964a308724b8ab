"""Run outputs: timeseries.csv, probes.csv, patch.csv, the fields (``field_parts``), run.json.

``RunOutput`` writes the files of one run, ``Recorder`` decides what goes into them per step
(and prints the progress), ``ProbeSet`` evaluates the probe points; ``run_folder`` reads a run
back.

Rank 0 writes the CSV files and run.json, flushing every row, so a run that stops early leaves
readable files; XDMF writes are collective, in parts closed at every checkpoint
(``field_parts``), so that a hard kill leaves the fields up to the last checkpoint readable. A
full device stops the run (``DiskFull``) with its files readable and no temporary files left.
``RunOutput.close`` is safe to call more than once and is called on every exit path
(completed, diverged, interrupted, disk full).
"""

from __future__ import annotations

import csv
import errno
import json
import math
import os
import pathlib
import shutil

import numpy as np
from mpi4py import MPI

from fenics_rolling import compat, field_parts, profiling

#: Columns of timeseries.csv, in order (units in docs/guide.md).
TIMESERIES_COLUMNS = (
    "t", "phase", "z1", "z2", "alpha", "v1", "v2", "omega", "slip_velocity", "slip_ratio",
    "patch_slip_velocity", "force_time", "normal_force", "tangential_force", "friction_ratio",
    "contact_length", "stick_fraction", "moment", "kinetic_energy", "strain_energy",
    "bedding_energy", "gravity_energy", "external_work", "bedding_work", "viscous_dissipation",
    "friction_dissipation", "settle_dissipation", "energy_residual", "newton_iterations", "dt",
    "retries",
)
#: ... and the 3D scene's extra columns: the centre's z and v_z, the lateral contact force (N),
#: the lateral slip (m/s) and the axle's tilt angles camber and yaw (rad).
TIMESERIES_COLUMNS_3D = ("z3", "v3", "lateral_force", "lateral_slip", "camber", "yaw")
PROBE_COLUMNS = ("t", "probe", "x", "y", "vx", "vy")
#: Columns of patch.csv: per step, every tread node below the support line (in contact).
#: node: global node number; theta: its reference angle from the lowest tread point (rad,
#: positive counter-clockwise); x_rel: current x minus the centre z1 (m, positive ahead of the
#: centre); y (m); slip: its velocity against the rigid support, v_x (m/s); pressure p_n and
#: traction p_t of the friction law (Pa; ``physics.friction``); stick: 1 where the node sticks,
#: else 0: for the regularised laws |slip| < the stick velocity (p_t below 90 % of kappa p_n),
#: for the exact laws |p_t| below kappa p_n (the stick branch of the return mapping).
PATCH_COLUMNS = ("t", "node", "theta", "x_rel", "y", "slip", "pressure", "traction", "stick")
#: In 3D also z (m), the lateral slip v_z (m/s) and the lateral traction p_tz (Pa).
PATCH_COLUMNS_3D = ("z", "slip_z", "traction_z")


def timeseries_columns(gdim: int) -> tuple[str, ...]:
    """The columns of timeseries.csv of a scene of dimension ``gdim``."""
    return TIMESERIES_COLUMNS + (TIMESERIES_COLUMNS_3D if gdim == 3 else ())


def patch_columns(gdim: int) -> tuple[str, ...]:
    """The columns of patch.csv of a scene of dimension ``gdim``."""
    return PATCH_COLUMNS + (PATCH_COLUMNS_3D if gdim == 3 else ())


class ProbeOutside(ValueError):
    """A probe point lies outside the mesh (bad input)."""


def _format(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "nan"
    return repr(float(value))


class ProbeSet:
    """Material points, given by reference coordinates, evaluated on the rank that owns them.

    A probe on the curved boundary (the tread's lowest point, say) may miss every cell: point
    location tests the convex hull of a quadratic cell's nodes, which lies inside the arc, and a
    degree-1 mesh's tread is a polygon inside the circle, by up to h^2 / (8 R) between its
    nodes. Such a probe is moved towards the wheel centre by 1e-7, then 1e-5, 1e-3 and 1e-2 of
    the outer radius (at most 3 mm on the default wheel, the sagitta of a 0.1 m facet).
    """

    def __init__(self, msh, points, centre=(0.0, 0.0), radius=1.0):
        self.comm = msh.comm
        self.points = np.zeros((len(points), 3))
        if len(points):
            self.points[:, :2] = np.asarray(points, dtype=float)
        owner, cells = self._locate(msh)
        original = self.points.copy()
        for nudge in (1e-7, 1e-5, 1e-3, 1e-2):
            lost = owner >= self.comm.size
            if not np.any(lost):
                break
            inward = np.asarray(centre, dtype=float) - original[lost, :2]
            norm = np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-300)
            self.points[lost, :2] = original[lost, :2] + nudge * radius * inward / norm
            owner, cells = self._locate(msh)
        if np.any(owner >= self.comm.size):
            missing = int(np.argmax(owner >= self.comm.size))
            raise ProbeOutside(f"output.probes[{missing}] = {list(points[missing])}: "
                               "is not inside the meshed wheel")
        self.mine = np.flatnonzero(owner == self.comm.rank)
        self.cells = cells[self.mine]

    def _locate(self, msh):
        if not len(self.points):
            return np.zeros(0, np.int32), np.zeros(0, np.int32)
        cells = compat.locate_points(msh, self.points)
        found = np.where(cells >= 0, self.comm.rank, self.comm.size).astype(np.int32)
        owner = np.zeros_like(found)
        self.comm.Allreduce(found, owner, op=MPI.MIN)
        return owner, cells

    def evaluate(self, u, v):
        """On rank 0: array (n, 4) of current x, y, vx, vy of every probe; None elsewhere."""
        local = np.zeros((len(self.mine), 5))
        if len(self.mine):
            pts = self.points[self.mine]
            local[:, 0] = self.mine
            local[:, 1:3] = pts[:, :2] + u.eval(pts, self.cells).reshape(len(pts), -1)[:, :2]
            local[:, 3:5] = v.eval(pts, self.cells).reshape(len(pts), -1)[:, :2]
        gathered = self.comm.gather(local, root=0)
        if self.comm.rank != 0:
            return None
        allrows = np.vstack(gathered) if gathered else np.zeros((0, 5))
        result = np.zeros((len(self.points), 4))
        result[allrows[:, 0].astype(int)] = allrows[:, 1:]
        return result


class DiskFull(OSError):
    """No space left on the device (or quota) while writing ``path``; raised on every rank at
    the same point of the run (``RunOutput.agree``)."""

    def __init__(self, path):
        super().__init__(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        self.path = str(path)


#: The errors of a full device or quota: the run stops with DiskFull, its files readable.
_FULL = (errno.ENOSPC, errno.EDQUOT)


class RunOutput:
    """The files of one run in ``folder``. ``lines``: how many data lines each CSV file holds,
    ``parts``: the closed field parts (``field_parts``); given (a resumed run,
    ``prepare_resume`` having cut the files to them), the files are appended to.

    A write that finds the device full (ENOSPC, EDQUOT) is remembered, not raised: the writes
    after it are skipped on that rank, and ``agree`` (collective, at fixed points of every step)
    raises ``DiskFull`` on all ranks. A temporary file is removed when its write fails."""

    def __init__(self, folder: pathlib.Path, comm: MPI.Comm, msh, write_fields: bool,
                 lines: dict | None = None, parts=()):
        self.folder = folder
        self.comm = comm
        self._closed = False
        self.full: str | None = None
        self._files: dict = {}
        self.columns = timeseries_columns(msh.geometry.dim)
        self.lines = dict(lines or {"timeseries": 0, "probes": 0, "patch": 0})
        headers = {"timeseries": self.columns, "probes": PROBE_COLUMNS,
                   "patch": patch_columns(msh.geometry.dim)}
        if comm.rank == 0:
            for name, header in headers.items():
                path = folder / f"{name}.csv"
                self._files[name] = f = open(path, "w" if lines is None else "a", newline="")
                if lines is None:
                    self.guard(path, lambda f=f, h=header: _write_rows(f, [h]))
        self.fields = field_parts.FieldParts(folder, comm, msh, parts) if write_fields \
            else None
        self.parts = list(parts)     # the closed parts when no fields are written
        self.agree()

    def guard(self, path, write, tmp=None, retry: bool = False) -> None:
        """Call ``write()``, remembering a full device as a failed write of ``path`` (and
        removing ``tmp``); once the device was found full, skip it unless ``retry``."""
        if self.full is not None and not retry:
            return
        try:
            write()
        except OSError as err:
            if err.errno not in _FULL:
                raise
            self.full = self.full or str(path)
            if tmp is not None:
                pathlib.Path(tmp).unlink(missing_ok=True)

    def agree(self) -> None:
        """Collective: ``DiskFull`` on every rank if a write found the device full on any."""
        where = self.comm.allgather(self.full)
        full = next((w for w in where if w is not None), None)
        if full is not None:
            self.full = full
            raise DiskFull(full)

    def _write(self, name: str, rows) -> None:
        def write():
            _write_rows(self._files[name], rows)
            self.lines[name] += len(rows)

        self.guard(self.folder / f"{name}.csv", write)

    def write_row(self, row: dict) -> None:
        if self._files:
            self._write("timeseries", [[_format(row.get(c, float("nan"))) for c in self.columns]])
        else:
            self.lines["timeseries"] += 1

    def write_probes(self, t: float, values) -> None:
        if self._files and values is not None:
            self._write("probes",
                        [[_format(t), i, _format(x), _format(y), _format(vx), _format(vy)]
                         for i, (x, y, vx, vy) in enumerate(values)])

    def write_patch(self, t: float, rows) -> None:
        """Rows (n, 8) of node, theta, x_rel, y, slip, pressure, traction, stick, and in 3D
        (n, 11) with z, slip_z, traction_z (rank 0)."""
        if self._files and rows is not None:
            self._write("patch",
                        [[_format(t), int(r[0])] + [_format(x) for x in r[1:7]] + [int(r[7])]
                         + [_format(x) for x in r[8:]] for r in rows])

    def write_fields(self, t: float, functions) -> None:
        """Collective; a full device found by HDF5 (a RuntimeError of dolfinx's) is DiskFull."""
        if self.fields is not None and self.full is None:
            try:
                self.fields.write(t, functions)
            except RuntimeError:
                # a write needs at most the fields' global size (vectors padded to 3D)
                size = 2 * self.comm.size * sum(f.x.array.nbytes for f in functions)
                if not _device_full(self.folder, size):
                    raise
                self.full = str(self.folder / field_parts.DIRECTORY
                                / f"{self.fields.open_part}.h5")
        self.agree()

    def seal_fields(self) -> None:
        """Close the open field part and list it in the index (collective; at a checkpoint);
        ``DiskFull`` on every rank if the device is full."""
        self._seal()
        self.agree()

    def _seal(self) -> None:
        if self.fields is not None and self.full is None:
            try:
                self.fields.seal()
            except RuntimeError:
                if not _device_full(self.folder):
                    raise
                self.full = str(self.folder / field_parts.DIRECTORY
                                / f"{self.fields.open_part}.h5")
            except OSError as err:       # the index, on rank 0
                if err.errno not in _FULL:
                    raise
                self.full = str(self.folder / field_parts.INDEX)
            self.parts = list(self.fields.parts)

    def write_json(self, meta: dict, agree: bool = True) -> None:
        """run.json, atomically (a temporary file renamed): a full device leaves the previous
        one. ``agree``: collective, raising DiskFull; without (at the run's end) it is tried
        also after a full device (a failed write may have freed space)."""
        if self.comm.rank == 0:
            tmp = self.folder / "run.json.tmp"
            text = json.dumps(meta, indent=2, default=_json_default) + "\n"

            def write():
                tmp.write_text(text)
                tmp.replace(self.folder / "run.json")

            self.guard(self.folder / "run.json", write, tmp, retry=not agree)
        if agree:
            self.agree()

    def close(self) -> None:
        """Close every file (every exit path); after a full device the open field part is
        deleted (``FieldParts.abandon``)."""
        if self._closed:
            return
        self._closed = True
        self._seal()
        if self.fields is not None and self.full is not None:
            self.fields.abandon()
        if self.comm.rank == 0:
            for f in self._files.values():
                try:
                    f.close()
                except OSError as err:     # the last flush on a full device
                    if err.errno not in _FULL:
                        raise


def _write_rows(file, rows) -> None:
    """CSV rows, flushed whole (a kill leaves at most a cut last line)."""
    csv.writer(file).writerows(rows)
    file.flush()


def _device_full(folder: pathlib.Path, size: int = 0) -> bool:
    """Whether the device of ``folder`` has less than ``size`` bytes (at least 1 MB) left: what
    a failed HDF5 write means then (dolfinx raises a RuntimeError without the errno)."""
    return shutil.disk_usage(folder).free < max(size, 1 << 20)


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"not JSON-serialisable: {type(value)}")


class Recorder:
    """What a run writes per step: its time-series row, patch rows, probes, and the fields every
    ``every`` steps (once per time value); and the progress lines. ``output`` (a ``RunOutput``)
    and ``probes`` (a ``ProbeSet``) may be None: a run in memory (tests)."""

    def __init__(self, output: "RunOutput | None" = None, probes: "ProbeSet | None" = None,
                 every: int = 1, progress: bool = False, comm: MPI.Comm = MPI.COMM_WORLD):
        self.output, self.probes, self.every = output, probes, every
        self.progress = progress and comm.rank == 0
        self._steps_since_fields = 0
        self._last_field_time = None
        self._next_progress = 0.0

    def record(self, problem, row: dict, end_time: float) -> None:
        """Write the row of the stored state (and what belongs to it); print progress."""
        t, dt = row["t"], row["dt"]
        if self.output is not None:
            with profiling.timer("output"):
                self.output.write_row(row)
                self.output.write_patch(t, problem.patch_rows())
                if self.probes is not None:
                    self.output.write_probes(t, self.probes.evaluate(problem.u_n, problem.v_n))
                self.output.agree()
            self._steps_since_fields += 1
            if self._steps_since_fields >= self.every or dt == 0.0:
                self.write_fields(problem, t)
        if self.progress and t >= self._next_progress:
            self._next_progress = t + 0.02 * max(end_time, 1e-12)
            print(f"  t = {t:8.4f} s  {row['phase']:6s}  dt = {dt:.2e}  "
                  f"newton = {row['newton_iterations']:2d}  v = {row['v1']:+.4f} m/s  "
                  f"slip = {row['slip_velocity']:+.3e} m/s  "
                  f"F_T/F_N = {row['friction_ratio']:+.3f}", flush=True)

    def write_fields(self, problem, t: float) -> None:
        """Write u, v and the contact pressure at t (once per time value)."""
        if self.output is None or t == self._last_field_time:
            return
        self._last_field_time = t
        self._steps_since_fields = 0
        with profiling.timer("output"):
            problem.update_pressure()
            self.output.write_fields(t, (problem.u_n, problem.v_n, problem.pressure))

    def seal(self) -> None:
        """Close the open field part (at a checkpoint; collective)."""
        if self.output is not None:
            with profiling.timer("output"):
                self.output.seal_fields()

    def field_parts(self) -> list:
        """The closed field parts ({"name", "times"} each) the checkpoint records."""
        return list(self.output.parts) if self.output is not None else []

    def lines(self) -> dict:
        """How many data lines each CSV file holds (rank 0's count, broadcast)."""
        counts = self.output.lines if self.output is not None else {}
        return self.output.comm.bcast(counts, root=0) if self.output is not None else counts

    def state(self) -> dict:
        return {"steps_since_fields": self._steps_since_fields,
                "last_field_time": self._last_field_time, "next_progress": self._next_progress}

    def restore(self, state: dict) -> None:
        self._steps_since_fields = state["steps_since_fields"]
        self._last_field_time = state["last_field_time"]
        self._next_progress = state["next_progress"]

    def finish(self, problem, t: float) -> None:
        """The fields of the last state, if not written yet (every exit path)."""
        if self.output is not None and self.output.full is None \
                and self._steps_since_fields > 0:
            self.write_fields(problem, t)
