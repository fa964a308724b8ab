"""Run one scene into an output folder, with clean shutdown on divergence and interruption.

The data flow of a run: scene -> mesh and problem (``models.create_problem``) -> solver
(``solvers.select``) -> output files and recorder (``output``) -> time loop (``simulation``) ->
run.json (``summary``). The exit statuses of ``fenics-rolling`` live here (``cli`` imports this
module, never the reverse).
"""

from __future__ import annotations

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
        state, fields = checkpoint.load(folder)
        scene = load_scene(None, overrides, data=meta.get("scene", {}))
        checkpoint.check_scene(state, scene, folder)
    except (run_folder.FolderError, checkpoint.CheckpointError) as err:
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        return EXIT_BAD_INPUT
    except SceneError as err:
        _say(comm, f"fenics-rolling: scene error: {err}", sys.stderr)
        return EXIT_BAD_INPUT
    return run(scene, folder, progress=progress, comm=comm,
               scene_source=meta.get("scene_source", ""), resume_from=(state, fields, meta))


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
            "scene": scene_to_dict(scene), "versions": versions(), "processes": comm.size}
    if resume_from is not None:
        meta["started"] = resume_from[2].get("started", started)
    files = sim = summary = None
    code = 0
    try:
        profile = profiling.Profile(comm)
        if progress:
            _say(comm, "fenics-rolling: meshing and compiling the forms (once per scene; with "
                       "an empty JIT cache this takes 10 to 30 s)")
        problem = models.create_problem(scene, comm)
        if resume_from is not None:
            checkpoint.check(resume_from[0], scene, problem.num_dofs, folder)
        solver = select.create_solver(problem)
        probes = output.ProbeSet(problem.msh, scene.output.probes, scene.reference_centre,
                                 scene.wheel.outer_radius)
        with profiling.timer("output"):
            files = output.RunOutput(folder, comm, problem.msh, scene.output.fields,
                                     None if resume_from is None else resume_from[0]["lines"])
        recorder = output.Recorder(files, probes, scene.output.every, progress, comm)
        sim = Simulation(scene, problem, solver, recorder, stop, profile,
                         checkpoint.Checkpointer(folder, comm, scene.output.checkpoint_every))
        if resume_from is not None:
            checkpoint.restore(sim, *resume_from[:2])
            _say(comm, f"fenics-rolling: resuming {folder}/ at t = {sim.t:.6g} s "
                       f"(step {sim.stats['steps']}, {sim.phase})")
        meta["dofs"] = problem.num_dofs
        files.write_json(meta)
        _say(comm, f"fenics-rolling: {scene_source} -> {folder}/ on {comm.size} process(es), "
                   f"{problem.num_dofs} dofs, SNES {solver.type}")
        sim.run()
    except output.ProbeOutside as err:
        _say(comm, f"fenics-rolling: scene error: {err}", sys.stderr)
        code = EXIT_BAD_INPUT
    except checkpoint.CheckpointError as err:
        _say(comm, f"fenics-rolling: {err}", sys.stderr)
        code = EXIT_BAD_INPUT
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
                files.write_json(meta)
        stop.restore()
    if summary is not None:
        _say(comm, profiling.format_profile(summary["profile"], summary["newton"]["steps"]))
    if code == 0 and summary is not None:
        s = summary
        n = s["newton"]
        _say(comm, f"fenics-rolling: completed {n['steps']} steps in {s['timings']['total']:.1f} s "
                   f"({1e3 * s['timings']['per_step']:.1f} ms/step, "
                   f"{n['mean_iterations_per_step']:.2f} Newton it/step, "
                   f"{n['retried_steps']} retried); final speed {s['final']['speed']:.4f} m/s, "
                   f"slip {s['final']['slip_velocity']:.3e} m/s; results in {folder}/")
    return code
