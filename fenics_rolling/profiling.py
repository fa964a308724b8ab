"""Where a run's time goes: named ``dolfinx.common.Timer`` sections and a per-run profile.

Every costly part of a run is timed with ``timer(section)`` (a ``dolfinx.common.Timer`` named
``"~Rolling: <section>"``); dolfinx accumulates them process-wide, so ``Profile`` takes a
snapshot when a run starts and reports the difference when it ends. The sections:

- ``mesh``: gmsh meshing and the distribution of the mesh;
- ``jit``: form compilation (or loading from the cache) and the one-off matrix assemblies;
- ``residual assembly``: the residual vector, in every Newton iteration and line-search trial;
- ``jacobian assembly``: the Jacobian matrix (nonlinear Newton) or the contact block (condensed);
- ``factorisation``: LU factorisations, and the tread compliance columns of the condensed solver;
- ``solve``: the rest of the nonlinear solver (triangular solves, SNES and Woodbury updates,
  line search), booked by ``Profile.remainder`` as the solver's time less the sections above;
- ``rigid-body integrals``: the averages of Eq. (6) and the forces and energies of each step;
- ``output``: CSV rows, patch rows, probes and XDMF fields;
- ``python``: what is left of the run's wall time (the time loop, predictor, bookkeeping).

The numbers are per rank; the profile reports the largest over the ranks (the slowest rank is
what the run waits for), so the sections may add up to a little more than the total.
"""

from __future__ import annotations

import contextlib
import time

from dolfinx import common
from mpi4py import MPI

from fenics_rolling import compat

SECTIONS = ("mesh", "jit", "residual assembly", "jacobian assembly", "factorisation", "solve",
            "rigid-body integrals", "output")
#: The sections a nonlinear solve calls; what it spends beyond them is its "solve". "jit": the
#: exact Jacobian of the nonlinear kind is compiled when the fallback Newton first needs it,
#: inside a solve (left out here, a cold JIT cache booked its compile twice, and the sections
#: added up to more than the run).
SOLVER_SECTIONS = ("residual assembly", "jacobian assembly", "factorisation", "jit")
PREFIX = "~Rolling: "


def timer(section: str) -> common.Timer:
    """A started dolfinx Timer of one profile section (use as a context manager or .stop())."""
    if section not in SECTIONS:
        raise ValueError(f"unknown profile section {section!r}; known: {', '.join(SECTIONS)}")
    return common.Timer(PREFIX + section)


def _total(section: str) -> tuple[int, float]:
    """(calls, wall seconds) of one section in this process so far."""
    try:
        return compat.timing(PREFIX + section)
    except RuntimeError:        # never started in this process
        return 0, 0.0


def _totals() -> dict[str, tuple[int, float]]:
    return {section: _total(section) for section in SECTIONS}


class Profile:
    """The sections' time and call counts of one run, from its creation to ``report``."""

    def __init__(self, comm: MPI.Comm):
        self.comm = comm
        self.start = time.perf_counter()
        self._base = _totals()
        self._booked = dict.fromkeys(SECTIONS, 0.0)
        self._booked_calls = dict.fromkeys(SECTIONS, 0)

    def seconds(self, section: str) -> float:
        """This rank's time in one section since the profile started."""
        return _total(section)[1] - self._base[section][1] + self._booked[section]

    @contextlib.contextmanager
    def remainder(self, section: str = "solve", inner: tuple[str, ...] = SOLVER_SECTIONS):
        """Book the time of the block less its time in the ``inner`` sections to ``section``."""
        before = sum(self.seconds(name) for name in inner)
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            spent = sum(self.seconds(name) for name in inner) - before
            self._booked[section] += max(elapsed - spent, 0.0)
            self._booked_calls[section] += 1

    def report(self, steps: int) -> dict:
        """{section: {"seconds", "calls", "ms_per_step", "share"}} with "python" and "total".

        Collective: the seconds are the maximum over the ranks.
        """
        now = _totals()
        total = self.comm.allreduce(time.perf_counter() - self.start, op=MPI.MAX)
        steps = max(steps, 1)
        out = {}
        for section in SECTIONS:
            count = now[section][0] - self._base[section][0] + self._booked_calls[section]
            mine = now[section][1] - self._base[section][1] + self._booked[section]
            seconds = self.comm.allreduce(mine, op=MPI.MAX)
            out[section] = {"seconds": seconds, "calls": count}
        out["python"] = {"seconds": max(total - sum(v["seconds"] for v in out.values()), 0.0),
                         "calls": 0}
        out["total"] = {"seconds": total, "calls": 0}
        for entry in out.values():
            entry["ms_per_step"] = 1e3 * entry["seconds"] / steps
            entry["share"] = entry["seconds"] / total if total > 0 else 0.0
        return out


def format_profile(profile: dict, steps: int) -> str:
    """The profile as a small table, one line per section, for the end of a run."""
    lines = [f"profile of {steps} steps (largest rank):",
             f"  {'section':22s} {'s':>8s} {'ms/step':>9s} {'share':>6s} {'calls':>8s}"]
    for name, entry in profile.items():
        calls = str(entry["calls"]) if entry["calls"] else ""
        lines.append(f"  {name:22s} {entry['seconds']:8.2f} {entry['ms_per_step']:9.2f} "
                     f"{100 * entry['share']:5.1f}% {calls:>8s}")
    return "\n".join(lines)
