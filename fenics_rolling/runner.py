"""Run one scene into an output folder, with clean shutdown on divergence and interruption.

The data flow of a run: scene -> mesh and problem (``models.create_problem``) -> solver
(``solvers.select``) -> output files and recorder (``output``) -> time loop (``simulation``) ->
run.json (``summary``). The exit statuses of ``fenics-rolling`` live here (``cli`` imports this
module, never the reverse).
"""

from __future__ import annotations

import os
import pathlib
import platform
import signal
import sys
import time

from fenics_rolling import __version__

# The statuses of ``fenics-rolling``. This module imports dolfinx (and so initialises PETSc)
# only inside ``run``: the CLI reads these before it hands its PETSc options to petsc4py.init.
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_DISK_FULL = 4
EXIT_INTERRUPTED = 130


class _StopFlag:
    """SIGINT/SIGTERM set a flag; the time loop agrees on it across ranks once per step.

    A second signal restores the default handler behaviour (immediate stop).
    """

    def __init__(self):
        self.raised = False
        self._previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        if self.raised:
            signal.signal(signum, signal.SIG_DFL)
            raise KeyboardInterrupt
        self.raised = True

    def __call__(self) -> bool:
        return self.raised

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def versions() -> dict:
    import basix
    import dolfinx
    import ffcx
    import mpi4py
    import petsc4py
    import ufl
    from mpi4py import MPI
    from petsc4py import PETSc

    return {"fenics_rolling": __version__, "dolfinx": dolfinx.__version__,
            "ufl": ufl.__version__, "basix": basix.__version__, "ffcx": ffcx.__version__,
            "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
            "petsc4py": petsc4py.__version__, "mpi4py": mpi4py.__version__,
            "mpi": MPI.Get_library_version().splitlines()[0].strip(),
            "python": platform.python_version()}


def _say(comm, message: str, stream=sys.stdout) -> None:
    if comm.rank == 0:
        print(message, file=stream, flush=True)


def resume(folder: str, overrides=(), *, progress: bool = True, comm=None) -> int:
    """Continue the run in ``folder`` from its checkpoint, in place, with the ``--set``
    ``overrides`` (``checkpoint.RESUMABLE`` keys only); returns the exit status."""
    from mpi4py import MPI

    from fenics_rolling import checkpoint, run_folder
    from fenics_rolling.scene import SceneError, load_scene

    comm = MPI.COMM_WORLD if comm is None else comm
    try:
        if not pathlib.Path(folder).is_dir():
            raise checkpoint.CheckpointError(f"--resume {folder}: no such run folder")
        meta = run_folder.read_json(pathlib.Path(folder) / run_folder.SUMMARY, missing_ok=False)
        running = comm.bcast(_still_running(meta) if comm.rank == 0 else None, root=0)
        if running:
            raise run_folder.FolderError(f"--resume {folder}: the run there is still going "
                                         f"(process {running}); stop it first")
        state, fields = checkpoint.load(folder)
        scene = load_scene(None, overrides, data=meta.get("scene", {}))
        checkpoint.check_scene(state, scene, folder)
        run_folder.check_resume(pathlib.Path(folder), state["lines"],
                                state.get("field_parts", []))
    except (run_folder.FolderError, checkpoint.CheckpointError) as err:
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        return EXIT_BAD_INPUT
    except SceneError as err:
        _say(comm, f"fenics-rolling: scene error: {err}", sys.stderr)
        return EXIT_BAD_INPUT
    return run(scene, folder, progress=progress, comm=comm,
               scene_source=meta.get("scene_source", ""), resume_from=(state, fields, meta))


def _still_running(meta: dict) -> int | None:
    """The process id of run.json's run if it is still alive on this host (a fenics-rolling
    process of that id), else None."""
    pid = meta.get("pid")
    if meta.get("status") != "running" or meta.get("host") != platform.node() or not pid \
            or pid == os.getpid():
        return None
    try:
        command = pathlib.Path(f"/proc/{int(pid)}/cmdline").read_bytes()
    except (OSError, ValueError):
        return None
    return int(pid) if b"fenics_rolling" in command or b"fenics-rolling" in command else None


def _prepare_resume(folder, state, meta, comm) -> str:
    """Cut ``folder`` back to the checkpoint ``state`` (rank 0; ``run_folder.prepare_resume``)
    and say what was dropped; ``run_folder.FolderError`` on every rank if it cannot."""
    from fenics_rolling import field_parts, run_folder

    answer = None
    if comm.rank == 0:
        try:
            parts = state.get("field_parts")
            notes = []
            if parts is None and (folder / field_parts.INDEX).exists():
                # a folder of a version that wrote one fields.xdmf + fields.h5: kept aside
                (folder / field_parts.INDEX).replace(folder / "fields_until_resume.xdmf")
                notes.append("the fields written before, in one file of an older layout, are "
                             "in fields_until_resume.xdmf; the new ones go to fields/")
            dropped = run_folder.prepare_resume(folder, state["lines"], parts or [])
            answer = ("", "; ".join(([f"dropped what the run wrote after it: {dropped}"]
                                     if dropped else []) + notes))
        except (run_folder.FolderError, OSError) as err:
            answer = (f"--resume {folder}: cannot cut the folder back to its checkpoint: "
                      f"{getattr(err, 'strerror', None) or err}", "")
    error, dropped = comm.bcast(answer, root=0)
    if error:
        raise run_folder.FolderError(error)
    step = state["stats"]["steps"]
    if dropped:
        _say(comm, f"fenics-rolling: resume from the checkpoint at step {step} "
                   f"(t = {state['t']:.6g} s): {dropped}")
    return dropped


def run(scene, out: str, *, force: bool = False, progress: bool = True,
        scene_source: str = "", comm=None, resume_from=None) -> int:
    """Run ``scene`` into folder ``out`` (on ``comm``, default MPI.COMM_WORLD); returns the
    process exit status. ``resume_from``: (state, fields, run.json) of a checkpoint in ``out``,
    which the run continues in place."""
    from mpi4py import MPI

    from fenics_rolling import checkpoint, models, output, profiling, run_folder
    from fenics_rolling.scene import scene_to_dict
    from fenics_rolling.simulation import RunDiverged, RunInterrupted, Simulation
    from fenics_rolling.solvers import select
    from fenics_rolling.summary import summarise

    comm = MPI.COMM_WORLD if comm is None else comm
    if scene.mesh.patch:
        _say(comm, f"fenics-rolling: scene error: mesh.patch_size = {scene.mesh.patch_size!r}: "
                   "only steady and stability take it (the transient wheel turns the fine "
                   "zone out of the contact); set mesh.patch_size = 'none' and refine the whole "
                   "tread with mesh.tread_size", sys.stderr)
        return EXIT_BAD_INPUT
    if resume_from is None:
        try:
            folder = run_folder.prepare(out, force, comm)
        except run_folder.FolderError as err:
            _say(comm, f"fenics-rolling: {err}", sys.stderr)
            return EXIT_BAD_INPUT
    else:
        folder = pathlib.Path(out)
    stop = _StopFlag()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    meta = {"status": "running", "scene_source": scene_source, "started": started,
            "scene": scene_to_dict(scene), "versions": versions(), "processes": comm.size,
            "host": platform.node(), "pid": os.getpid()}
    if resume_from is not None:
        meta["started"] = resume_from[2].get("started", started)

    def record_checkpoint(sim):
        """run.json at a checkpoint: still running, resumable from this step."""
        meta["checkpoint"] = {"step": sim.stats["steps"], "t": sim.t, "phase": sim.phase}
        files.write_json(dict(meta, resumed=list(sim.resumes)))
    files = sim = summary = None
    code = 0
    try:
        profile = profiling.Profile(comm)
        if progress:
            _say(comm, "fenics-rolling: meshing and compiling the forms (once per scene; with "
                       "an empty JIT cache this takes 10 to 30 s)")
        compiled = profiling.CompileCount(comm)
        problem = models.create_problem(scene, comm)
        state = None if resume_from is None else resume_from[0]
        dropped = ""
        if state is not None:
            checkpoint.check(state, scene, problem.num_dofs, folder)
            dropped = _prepare_resume(folder, state, resume_from[2], comm)
        solver = select.create_solver(problem)
        probes = output.ProbeSet(problem.msh, scene.output.probes, scene.reference_centre,
                                 scene.wheel.outer_radius)
        with profiling.timer("output"):
            files = output.RunOutput(folder, comm, problem.msh, scene.output.fields,
                                     None if state is None else state["lines"],
                                     [] if state is None else state.get("field_parts") or [])
        recorder = output.Recorder(files, probes, scene.output.every, progress, comm)
        sim = Simulation(scene, problem, solver, recorder, stop, profile,
                         checkpoint.Checkpointer(folder, comm, scene.output.checkpoint_every,
                                                 record_checkpoint))
        if state is not None:
            checkpoint.restore(sim, *resume_from[:2])
            # run.json knows also the resumes killed before their first checkpoint
            earlier = resume_from[2].get("resumed") or []
            if len(earlier) >= len(sim.resumes) - 1:
                sim.resumes[:-1] = earlier
            sim.resumes[-1].update(previous_status=resume_from[2].get("status", "unknown"),
                                   dropped=dropped)
            # until its first checkpoint, a resumed run resumes from the same one
            meta["checkpoint"] = {"step": sim.stats["steps"], "t": sim.t, "phase": sim.phase}
            meta["resumed"] = list(sim.resumes)
            _say(comm, f"fenics-rolling: resuming {folder}/ at t = {sim.t:.6g} s "
                       f"(step {sim.stats['steps']}, {sim.phase})")
        meta["dofs"] = problem.num_dofs
        files.write_json(meta)
        line = compiled.line()
        if progress:
            _say(comm, f"fenics-rolling: {line}")
        _say(comm, f"fenics-rolling: {scene_source} -> {folder}/ on {comm.size} process(es), "
                   f"{problem.num_dofs} dofs, SNES {solver.type}")
        sim.run()
    except output.ProbeOutside as err:
        _say(comm, f"fenics-rolling: scene error: {err}", sys.stderr)
        code = EXIT_BAD_INPUT
    except (checkpoint.CheckpointError, run_folder.FolderError) as err:
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        code = EXIT_BAD_INPUT
    except output.DiskFull as err:
        step = sim.stats["steps"] if sim is not None else 0
        then = (f"resume with `run --resume {folder}`"
                if (folder / checkpoint.FILE).exists() else
                "run it again (it wrote no checkpoint to resume from)")
        message = (f"no space left on device while writing {err.path}; the run stopped at "
                   f"step {step}; the files written so far are readable; free space and "
                   f"{then}")
        _say(comm, f"fenics-rolling: {message}", sys.stderr)
        if sim is not None:
            sim.status, sim.message = "disk full", message
        code = EXIT_DISK_FULL
    except RunDiverged as err:
        _say(comm, f"fenics-rolling: diverged: {err}", sys.stderr)
        code = EXIT_DIVERGED
    except (RunInterrupted, KeyboardInterrupt):
        _say(comm, "fenics-rolling: interrupted; the files written so far are kept",
             sys.stderr)
        if sim is not None:
            sim.status = "interrupted"
        code = EXIT_INTERRUPTED
    finally:
        if files is not None:
            with profiling.timer("output"):
                files.close()
        if sim is not None:
            summary = summarise(sim)
            meta.update(summary)
            meta["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
            if files is not None:
                files.write_json(meta, agree=False)
        stop.restore()
    if summary is not None:
        _say(comm, profiling.format_profile(summary["profile"], summary["timings"]["timed_steps"]))
    if code == 0 and summary is not None:
        s = summary
        n = s["newton"]
        timed = s["timings"]["timed_steps"]
        since = f" ({timed} since the resume)" if timed != n["steps"] else ""
        _say(comm, f"fenics-rolling: completed {n['steps']} steps{since} in "
                   f"{s['timings']['total']:.1f} s "
                   f"({1e3 * s['timings']['per_step']:.1f} ms/step, "
                   f"{n['mean_iterations_per_step']:.2f} Newton it/step, "
                   f"{n['retried_steps']} retried); final speed {s['final']['speed']:.4f} m/s, "
                   f"slip {s['final']['slip_velocity']:.3e} m/s; results in {folder}/")
    return code
