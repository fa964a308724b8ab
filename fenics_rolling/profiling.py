"""Where a run's time goes: named sections and a per-run profile.

Every costly part of a run is timed with ``timer(section)`` (a context manager, or ``.stop()``).
The sections are exclusive: a section opened inside another pauses the outer one until it
closes, so that the sections are disjoint parts of the wall time by construction (a form
compiled lazily inside an assembly is booked to "jit" once, not to both). The clock is
``time.perf_counter``, not ``dolfinx.common.Timer``: Debian 13's dolfinx 0.9 reports a Timer's
wall time in whole clock ticks (five 1.3 ms sleeps timed 0.0 s there), and the sections of a
short run then added up to more than the run. The sections:

- ``mesh``: gmsh meshing and the distribution of the mesh;
- ``jit``: form compilation (or loading from the cache) and the one-off matrix assemblies;
- ``residual assembly``: the residual vector, in every Newton iteration and line-search trial;
- ``jacobian assembly``: the Jacobian matrix (nonlinear Newton) or the contact block (condensed);
- ``factorisation``: LU factorisations, and the tread compliance columns of the condensed solver;
- ``solve``: the rest of the nonlinear solver (triangular solves, SNES and Woodbury updates,
  line search): the solver's time less the sections it opens;
- ``rigid-body integrals``: the averages of Eq. (6) and the forces and energies of each step;
- ``output``: CSV rows, patch rows, probes and XDMF fields;
- ``python``: what is left of the run's wall time (the time loop, predictor, bookkeeping).

The numbers are per rank; the profile reports the largest over the ranks (the slowest rank is
what the run waits for), so on several ranks the sections may add up to a little more than the
total.
"""

from __future__ import annotations

import time
from pathlib import Path

from mpi4py import MPI

SECTIONS = ("mesh", "jit", "residual assembly", "jacobian assembly", "factorisation", "solve",
            "rigid-body integrals", "output")

#: (calls, exclusive seconds) of each section in this process so far
_TOTALS: dict[str, list] = {section: [0, 0.0] for section in SECTIONS}
#: the open sections, innermost last
_OPEN: list[_Section] = []


class _Section:
    """One open section: books its exclusive wall time into ``_TOTALS`` when stopped."""

    def __init__(self, section: str):
        self.section = section
        self._since = time.perf_counter()
        if _OPEN:
            _OPEN[-1]._pause(self._since)
        _OPEN.append(self)
        _TOTALS[section][0] += 1

    def _pause(self, now: float) -> None:
        _TOTALS[self.section][1] += now - self._since

    def __enter__(self) -> _Section:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        """Close the section (and whatever was left open inside it); resume the outer one."""
        if self not in _OPEN:
            return
        now = time.perf_counter()
        while _OPEN:
            inner = _OPEN.pop()
            inner._pause(now)
            if inner is self:
                break
        if _OPEN:
            _OPEN[-1]._since = now


def timer(section: str) -> _Section:
    """An open profile section (use as a context manager or .stop())."""
    if section not in SECTIONS:
        raise ValueError(f"unknown profile section {section!r}; known: {', '.join(SECTIONS)}")
    return _Section(section)


def _totals() -> dict[str, tuple[int, float]]:
    """(calls, exclusive seconds) of every section in this process so far, the open ones
    included up to now."""
    now = time.perf_counter()
    out = {section: tuple(entry) for section, entry in _TOTALS.items()}
    if _OPEN:
        top = _OPEN[-1]
        calls, seconds = out[top.section]
        out[top.section] = (calls, seconds + now - top._since)
    return out


class Profile:
    """The sections' time and call counts of one run, from its creation to ``report``."""

    def __init__(self, comm: MPI.Comm):
        self.comm = comm
        self.start = time.perf_counter()
        self._base = _totals()

    def seconds(self, section: str) -> float:
        """This rank's time in one section since the profile started."""
        return _totals()[section][1] - self._base[section][1]

    def report(self, steps: int) -> dict:
        """{section: {"seconds", "calls", "ms_per_step", "share"}} with "python" and "total".

        Collective: the seconds are the maximum over the ranks.
        """
        now = _totals()
        total = self.comm.allreduce(time.perf_counter() - self.start, op=MPI.MAX)
        steps = max(steps, 1)
        out = {}
        for section in SECTIONS:
            count = now[section][0] - self._base[section][0]
            mine = now[section][1] - self._base[section][1]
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


class CompileCount:
    """How many compiled modules a set-up added to the JIT cache (its ``*.so`` files, counted
    on rank 0, which compiles for all under MPI), and how long the set-up took: the one line
    a first run prints instead of the compiler's commands."""

    def __init__(self, comm):
        self.comm = comm
        self.start = time.perf_counter()
        self.before = self._count()

    def _count(self) -> int:
        if self.comm.rank != 0:
            return 0
        from fenics_rolling import compat

        try:           # a status line: never the reason a run fails
            return sum(1 for _ in Path(compat.jit_cache_dir()).expanduser().glob("*.so"))
        except Exception:
            return 0

    def line(self) -> str:
        """E.g. "set up in 7.2 s (22 modules compiled by the JIT: a first run of this scene
        on this machine)" or "set up in 0.3 s (the forms from the JIT cache)"."""
        new = self._count() - self.before
        took = time.perf_counter() - self.start
        what = (f"{new} module{'s' * (new != 1)} compiled by the JIT: a first run of this scene "
                "on this machine" if new > 0 else "the forms from the JIT cache")
        return f"set up in {took:.1f} s ({what})"
