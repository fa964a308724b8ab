"""Checkpoint and restart: the full state of a run, so that it continues where it stopped.

``Checkpointer`` writes ``checkpoint.npz`` into the run folder every ``output.checkpoint_every``
steps and whenever the run stops (completed, diverged, interrupted), atomically (a temporary
file renamed), so a hard kill leaves the previous one readable. It holds:

- the fields u_n, v_n, a_n (the integrator's whole history: generalised-alpha and Newmark need no
  more) and the last step's force-level state (u_force, v_force, du), by global dof number;
- the time loop's state: t, the step size and its growth counter, the phase and the settle's end,
  the settle damping, the statistics, the step limit's record, the validity angle of the linear
  kind, the time-series rows so far, the energy audit's sums and the unwrapped angle;
- the condensed solver's cache of factorised tangents (their coefficients, in cache order), so
  that the resumed run factorises what the uninterrupted one would have reused;
- how many lines each CSV file held, the closed field parts (``field_parts``: every field up
  to the checkpoint is in them), and the scene and the dofs it belongs to.

The fields are stored node by node with the nodes' coordinates, and ``restore`` finds each local
node of the new run's mesh by its coordinates (a k-d tree, to 1e-9 of the wheel's radius): the
dof numbering of a distributed mesh depends on its partition, the coordinates do not, so a
checkpoint resumes on any number of processes. ``restore`` puts it into a new ``Simulation`` of
the same scene and mesh; a checkpoint of another scene (a key other than ``RESUMABLE``) or
another mesh is refused with one line (``CheckpointError``). A checkpoint's scene lacking keys
(one written before the ``[steady]`` section) is compared on the keys it has.
"""

from __future__ import annotations

import dataclasses
import io
import json
import pathlib

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from fenics_rolling.scene import Steady, scene_to_dict

FILE = "checkpoint.npz"
#: The scene keys a resumed run may change: how long it runs, its steps and solver, its output,
#: and the steady solver's keys (the transient run ignores them).
RESUMABLE = ("time.drive_time", "time.dt", "time.dt_min", "output.every", "output.fields",
             "output.checkpoint_every", "solver.max_iterations", "solver.max_retries",
             "solver.force_tolerance", "solver.snes_type", "solver.linear_solver") + tuple(
                 f"steady.{f.name}" for f in dataclasses.fields(Steady))
#: the state's fields: the integrator's, the last step's force level, and the exact friction
#: laws' history (``problem.stick_anchor``)
FIELDS = ("u_n", "v_n", "a_n", "u_force", "v_force", "du", "stick_anchor")


class CheckpointError(ValueError):
    """A checkpoint that does not belong to the run: one line, exit status 2."""


def _fingerprint(scene) -> dict:
    """The scene's keys that the state depends on (all but ``RESUMABLE``)."""
    data = scene_to_dict(scene)
    return {f"{section}.{key}": value for section, table in data.items()
            for key, value in table.items() if f"{section}.{key}" not in RESUMABLE}


def _nodes(problem) -> np.ndarray:
    """Coordinates (n, gdim) of this rank's local nodes, owned first, then the ghosts."""
    return problem.V.tabulate_dof_coordinates()[:, :problem.gdim]


class Checkpointer:
    """Writes the checkpoints of one run into ``folder`` (rank 0 writes, all ranks gather).
    ``on_write(sim)``: called (on every rank) after each checkpoint is in place; the runner
    records it in run.json."""

    def __init__(self, folder, comm, every: int, on_write=None):
        self.folder, self.comm, self.every = pathlib.Path(folder), comm, every
        self.on_write = on_write
        self.written = 0

    def step(self, sim) -> None:
        """After an accepted step: write if ``every`` steps have passed."""
        if self.every > 0 and sim.stats["steps"] % self.every == 0:
            self.write(sim)

    def write(self, sim) -> None:
        """Write the state of ``sim`` (collective): first close the open field part, so that
        the checkpoint holds every field part up to it (``field_parts``). A full device leaves
        the previous checkpoint and raises ``output.DiskFull`` on every rank."""
        sim.recorder.seal()
        p = sim.problem
        owned = p.V.dofmap.index_map.size_local
        bs = p.V.dofmap.index_map_bs
        parts = self.comm.gather((_nodes(p)[:owned], [getattr(p, name).x.array[:owned * bs]
                                                      for name in FIELDS]), root=0)
        state = sim_state(sim)
        if self.comm.rank == 0:
            arrays = {"nodes": np.concatenate([where for where, _ in parts])}
            for i, name in enumerate(FIELDS):
                arrays[name] = np.concatenate([values[i] for _, values in parts])
            tmp = self.folder / (FILE + ".tmp.npz")

            def save():
                # built in memory: numpy's zip writer, failing on a full disk, complains
                # from its destructor
                data = io.BytesIO()
                np.savez(data, state=np.array(json.dumps(state)), **arrays)
                tmp.write_bytes(data.getbuffer())
                tmp.replace(self.folder / FILE)

            if sim.recorder.output is None:
                save()
            else:
                sim.recorder.output.guard(self.folder / FILE, save, tmp)
        if sim.recorder.output is not None:
            sim.recorder.output.agree()
        self.written += 1
        if self.on_write is not None:
            self.on_write(sim)


def sim_state(sim) -> dict:
    """The time loop's state of ``sim`` as plain JSON data (see the module docstring)."""
    series, audit, solver = sim.series, sim.series.audit, sim.solver
    condensed = getattr(solver, "primary", solver)
    return {
        "scene": _fingerprint(sim.scene), "dofs": sim.problem.num_dofs,
        "processes": sim.comm.size,   # for the record: it resumes on any number
        "t": sim.t, "dt": sim.dt, "easy": sim._easy, "phase": sim.phase,
        "settle_end": sim.settle_end, "settle_imbalance": sim.settle_imbalance,
        "message": sim.message, "stats": dict(sim.stats), "rows": sim.rows,
        "settle_damping": sim.damping.value,
        "integrator_settle_damping": float(sim.problem.integrator.settle_damping.value),
        "audit": {k: getattr(audit, k) for k in ("energy0", "external_work", "viscous",
                                                   "friction", "settle", "bedding", "ramp",
                                                   "gravity_potential")},
        "alpha": [series.alpha_unwrapped, series._alpha_wrapped],
        "validity": {"angle": sim.validity.angle, "angles": sim.validity.angles,
                     "stiffness": sim.validity.spurious_stiffness,
                     "warnings": sim.validity.warnings},
        "step_limit": sim.step_limit.state(),
        "factors": condensed.cached_coefficients() if hasattr(condensed, "cached_coefficients")
        else [],
        "factorisations": getattr(solver, "factorisations", 0),
        "fallbacks": getattr(solver, "fallbacks", 0),
        "lines": sim.recorder.lines(),
        "field_parts": sim.recorder.field_parts(),
        "recorder": sim.recorder.state(),
        "resumes": getattr(sim, "resumes", []),
    }


def load(folder) -> tuple[dict, dict]:
    """(state, fields) of the checkpoint in ``folder``; ``CheckpointError`` if there is none."""
    path = pathlib.Path(folder) / FILE
    try:
        with np.load(path) as data:
            state = json.loads(str(data["state"]))
            fields = {name: data[name] for name in FIELDS + ("nodes",)}
    except FileNotFoundError:
        raise CheckpointError(f"--resume {folder}: no {FILE} there (the run wrote none: it "
                              "stopped before its first checkpoint, or is not a run folder)"
                              ) from None
    except (OSError, ValueError, KeyError) as err:
        raise CheckpointError(f"--resume {folder}: cannot read {path}: {err}") from None
    return state, fields


def check_scene(state: dict, scene, folder) -> None:
    """Refuse a checkpoint of another scene (one line)."""
    mine = _fingerprint(scene)
    for key, value in state["scene"].items():
        if mine.get(key) != value:
            raise CheckpointError(
                f"--resume {folder}: the checkpoint was made with {key} = {value!r}, this run "
                f"has {mine.get(key)!r}; a resumed run may change only "
                f"{', '.join(RESUMABLE)}")


def check(state: dict, scene, dofs: int, folder) -> None:
    """Refuse a checkpoint of another scene or mesh (one line)."""
    check_scene(state, scene, folder)
    if state["dofs"] != dofs:
        raise CheckpointError(f"--resume {folder}: the checkpoint's mesh has {state['dofs']} "
                              f"dofs, this one {dofs}")


def restore(sim, state: dict, fields: dict) -> None:
    """Put a checkpoint's state into a new ``Simulation`` of the same scene and mesh."""
    p = sim.problem
    nodes, bs = _nodes(p), p.V.dofmap.index_map_bs
    distance, where = cKDTree(fields["nodes"]).query(nodes)
    tolerance = 1e-9 * sim.scene.wheel.outer_radius
    if p.comm.allreduce(float(np.max(distance, initial=0.0)), op=MPI.MAX) > tolerance:
        raise CheckpointError("the checkpoint's mesh nodes are not this mesh's")
    for name in FIELDS:
        getattr(p, name).x.array[:] = fields[name].reshape(-1, bs)[where].ravel()
    sim.t, sim.dt, sim._easy, sim.phase = state["t"], state["dt"], state["easy"], state["phase"]
    sim.settle_end, sim.settle_imbalance = state["settle_end"], state["settle_imbalance"]
    sim.message = state["message"]
    sim.stats.update(state["stats"])
    sim.rows[:] = state["rows"]
    sim.damping.value = state["settle_damping"]
    p.integrator.settle_damping.value = state["integrator_settle_damping"]
    audit = sim.series.audit
    for key, value in state["audit"].items():
        setattr(audit, key, value)
    sim.series.alpha_unwrapped, sim.series._alpha_wrapped = state["alpha"]
    v = state["validity"]
    sim.validity.angle, sim.validity.angles = v["angle"], v["angles"]
    sim.validity.spurious_stiffness, sim.validity.warnings = v["stiffness"], v["warnings"]
    sim.step_limit.restore(state["step_limit"])
    condensed = getattr(sim.solver, "primary", sim.solver)
    if hasattr(condensed, "warm"):
        condensed.warm(state["factors"])
    if hasattr(sim.solver, "fallbacks"):
        sim.solver.fallbacks = state["fallbacks"]
    if hasattr(condensed, "factorisations"):
        condensed.factorisations = state["factorisations"]
    sim.recorder.restore(state["recorder"])
    sim.resumes = state["resumes"] + [{"t": sim.t, "step": sim.stats["steps"]}]
