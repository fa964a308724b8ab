"""Command line: ``fenics-rolling run|check|keys|compare|plot|steady|stability|advise``.

    fenics-rolling run [SCENE.toml] [--out DIR] [--set section.key=value ...] [--force]
                       [PETSc options, e.g. -rolling_snes_monitor]
    fenics-rolling run --resume DIR [--set time.drive_time=...]
    fenics-rolling steady [SCENE.toml] [--out DIR] [--set steady.moment=...] [--force]
    fenics-rolling stability [SCENE.toml] [--out DIR] [--set steady.modes=...] [--force]
    fenics-rolling check SCENE.toml [--set ...]
    fenics-rolling keys [--out FILE]
    fenics-rolling advise [SCENE.toml] --target QUANTITY=TOLERANCE [...] [--out DIR]
    fenics-rolling compare DIR [DIR ...] --out FOLDER [--force]
    fenics-rolling plot DIR [--exaggeration F] [--no-pictures]

``steady`` solves for the steady rolling state of the scene's ``[steady]`` section and
``stability`` for its eigenpairs (``fenics_rolling.steady.commands``); both take ``--quiet`` and
PETSc options as ``run`` does. ``advise`` recommends the cheapest model that meets accuracy
targets on the scene (``fenics_rolling.advise``, its own exit statuses).

Exit status: 0 completed, 2 bad input (one line on stderr, no traceback), 3 diverged,
4 no space left on the device, 130 interrupted (Ctrl-C / SIGTERM). Works under
``mpirun -n N``; only rank 0 prints.
"""

from __future__ import annotations

import argparse
import faulthandler
import math
import os
import signal
import sys

from fenics_rolling.runner import EXIT_BAD_INPUT


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise BadInput(message)


class BadInput(Exception):
    """Invalid command line or scene: reported as one line, exit status 2."""


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fenics-rolling",
                     description="Transient rolling contact of a visco-elastic wheel.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scene (the embedded default without SCENE)")
    run.add_argument("scene", nargs="?", help="scene TOML file")
    run.add_argument("--out", default=None,
                     help="output folder (default: results/<scene name>)")
    run.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                     help="override one scene value (repeatable)")
    run.add_argument("--force", action="store_true", help="overwrite an existing output folder")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument("--verbose", action="store_true",
                     help="also the libraries' own messages (the JIT compiler's commands)")
    run.add_argument("--resume", metavar="DIR", default=None,
                     help="continue the run in DIR from its checkpoint, in place (--set may "
                          "change time.drive_time, time.dt, solver and output keys)")
    for command, what in (("steady", "solve for the steady rolling state of [steady]"),
                          ("stability", "the eigenpairs of the steady rolling state")):
        steady = sub.add_parser(command, help=f"{what} (the embedded default without SCENE)")
        steady.add_argument("scene", nargs="?", help="scene TOML file")
        steady.add_argument("--out", default=None,
                            help=f"output folder (default: results/<scene name>-{command})")
        steady.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                            help="override one scene value (repeatable)")
        steady.add_argument("--force", action="store_true",
                            help="overwrite an existing output folder")
        steady.add_argument("--quiet", action="store_true", help="no progress lines")
        steady.add_argument("--verbose", action="store_true",
                            help="also the libraries' own messages (the JIT compiler's commands)")
    check = sub.add_parser("check", help="validate a scene and print it resolved")
    check.add_argument("scene", nargs="?", help="scene TOML file")
    check.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    keys = sub.add_parser("keys", help="the scene keys' reference (docs/keys.md), generated "
                                       "from their declarations")
    keys.add_argument("--out", default=None, metavar="FILE",
                      help="write it to FILE (default: print it)")
    compare = sub.add_parser("compare", help="compare finished runs with the first (reference)")
    compare.add_argument("dirs", nargs="+", metavar="DIR",
                         help="run folders; the first is the reference")
    compare.add_argument("--out", required=True, metavar="FOLDER",
                         help="folder for the comparison files")
    compare.add_argument("--force", action="store_true",
                         help="overwrite an existing output folder")
    plot = sub.add_parser("plot", help="figures, wheel pictures and report.md of a run folder")
    plot.add_argument("dir", metavar="DIR", help="run folder (also a diverged or stopped run)")
    plot.add_argument("--exaggeration", type=float, default=20.0, metavar="F",
                      help="factor on z1's deviation from a straight line in Fig. 2 (20)")
    plot.add_argument("--no-pictures", action="store_true",
                      help="skip the pyvista pictures and the animation")
    return parser


def _split_petsc(argv: list[str]) -> tuple[list[str], list[str]]:
    """Separate PETSc options (single dash + name, e.g. -rolling_snes_monitor) from ours.

    The word after a PETSc option is its value unless it starts with '-', is a .toml file name
    or an existing path (then it is our scene argument: ``-rolling_snes_monitor my.toml``).
    """
    ours, petsc = [], []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg.startswith("-") and not arg.startswith("--") and len(arg) > 2:
            petsc.append(arg)
            following = argv[i + 1] if i + 1 < len(argv) else None
            if following is not None and not following.startswith("-") \
                    and not following.endswith(".toml") and not os.path.exists(following):
                petsc.append(following)
                i += 1
        else:
            ours.append(arg)
        i += 1
    return ours, petsc


def _rank() -> int:
    for name in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if name in os.environ:
            return int(os.environ[name])
    return 0


def _say(message: str, stream=sys.stdout) -> None:
    if _rank() == 0:
        print(message, file=stream, flush=True)


def _compare(args: argparse.Namespace, petsc_args: list[str]) -> int:
    """``fenics-rolling compare``: raises BadInput, else prints where the files are."""
    from mpi4py import MPI

    from fenics_rolling.post.compare import FILES, CompareError, compare_runs

    if petsc_args:
        raise BadInput(f"compare takes no PETSc options: {' '.join(petsc_args)}")
    try:
        result = compare_runs(args.dirs, args.out, force=args.force, comm=MPI.COMM_WORLD)
    except CompareError as err:
        raise BadInput(err) from None
    first, last = result["window"]
    _say(f"fenics-rolling: compared {len(result['rows'])} run(s) with {result['reference']} "
         f"over t = {first:.4g}-{last:.4g} s; {', '.join(FILES)} in "
         f"{os.path.normpath(args.out)}/", sys.stdout)  # the current stdout (pytest's capsys)
    return 0


def _plot(args: argparse.Namespace) -> int:
    """``fenics-rolling plot``: raises BadInput, else prints where the files are (rank 0)."""
    from fenics_rolling.post.plotting import PlotError, plot_folder

    if not math.isfinite(args.exaggeration):
        raise BadInput(f"--exaggeration {args.exaggeration}: must be a finite number")
    if _rank() != 0:
        return 0
    try:
        files, note = plot_folder(args.dir, args.exaggeration, not args.no_pictures)
    except PlotError as err:
        raise BadInput(err) from None
    _say(f"fenics-rolling: {len(files)} figures and pictures in "
         f"{os.path.normpath(args.dir)}/figures/, report in "
         f"{os.path.normpath(args.dir)}/report.md" + (f" ({note})" if note else ""), sys.stdout)
    return 0


def _keys(args: argparse.Namespace, petsc_args: list[str]) -> int:
    """``fenics-rolling keys``: the keys' reference, printed or written to --out."""
    from fenics_rolling.keys import markdown

    if petsc_args:
        raise BadInput(f"keys takes no PETSc options: {' '.join(petsc_args)}")
    text = markdown()
    if args.out is None:
        _say(text.rstrip())
        return 0
    if _rank() == 0:
        try:
            with open(args.out, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as err:
            raise BadInput(f"keys --out {args.out}: cannot write it ({err.strerror})") from None
        _say(f"fenics-rolling: the keys' reference in {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["advise"]:           # its own command line; it runs scenes as processes
        from fenics_rolling import advise

        return advise.main(argv[1:])
    ours, petsc_args = _split_petsc(argv)
    try:
        args = _parser().parse_args(ours)
        if args.command == "compare":
            return _compare(args, petsc_args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "keys":
            return _keys(args, petsc_args)
        from fenics_rolling.scene import SceneError, load_scene

        resume = getattr(args, "resume", None)
        if resume is not None and (args.scene or args.out or args.force):
            raise BadInput(f"run --resume {resume}: takes no SCENE, --out or --force (it "
                           "continues that run in place; change keys with --set)")
        notes: list[str] = []
        try:
            scene = None if resume is not None else load_scene(args.scene, args.set,
                                                              notes=notes)
        except SceneError as err:
            raise BadInput(f"scene error: {err}") from None
        for note in notes:
            _say(f"fenics-rolling: note: {note}", sys.stderr)
    except BadInput as err:
        _say(f"fenics-rolling: {err}", sys.stderr)
        return EXIT_BAD_INPUT
    if args.command == "check":
        from fenics_rolling.scene import scene_to_toml

        _say(scene_to_toml(scene).rstrip())
        return 0
    if not args.verbose:
        from fenics_rolling.study import quiet_libraries

        quiet_libraries()
    import petsc4py

    petsc4py.init([sys.argv[0]] + petsc_args)
    name = os.path.splitext(os.path.basename(args.scene))[0] if args.scene else "default"
    source = args.scene or "<embedded default>"
    if args.command in ("steady", "stability"):
        # imported here: the steady solver is not needed to parse a command line or a scene
        from fenics_rolling.steady import commands

        out = args.out or os.path.join("results", f"{name}-{args.command}")
        command = commands.steady if args.command == "steady" else commands.stability
        return command(scene, out, force=args.force, progress=not args.quiet,
                       scene_source=source)
    from fenics_rolling import runner

    if resume is not None:
        return runner.resume(resume, args.set, progress=not args.quiet)
    out = args.out or os.path.join("results", name)
    return runner.run(scene, out, force=args.force, progress=not args.quiet,
                      scene_source=source)


def entry_point() -> None:
    """Console script ``fenics-rolling``. SIGUSR1 prints every thread's Python stack to stderr
    (a run that seems stuck can be asked where it is: ``kill -USR1 PID``)."""
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    sys.exit(main())
