"""The profile's sections are disjoint parts of the wall time, at sub-millisecond resolution.

A section opened inside another pauses it (a form compiled lazily inside an assembly is booked
once), and the clock resolves a millisecond: on Debian 13 dolfinx's Timer counted whole clock
ticks, and a short run's sections added up to more than the run.
"""

import time

from mpi4py import MPI

from fenics_rolling import profiling


def test_nested_sections_are_exclusive_and_add_up_to_the_wall_time():
    profile = profiling.Profile(MPI.COMM_SELF)
    start = time.perf_counter()
    with profiling.timer("output"):
        time.sleep(0.01)
        with profiling.timer("jit"):
            time.sleep(0.03)
        time.sleep(0.01)
    elapsed = time.perf_counter() - start
    out, jit = profile.seconds("output"), profile.seconds("jit")
    assert jit >= 0.03 and out >= 0.02
    # disjoint: together they are the block's wall time (to the few microseconds of the calls),
    # whereas a nested count would book the inner 0.03 s twice
    assert abs(out + jit - elapsed) < 1e-3
    report = profile.report(1)
    assert report["output"]["calls"] == 1 and report["jit"]["calls"] == 1
    timed = sum(v["seconds"] for k, v in report.items() if k not in ("python", "total"))
    assert timed <= report["total"]["seconds"]


def test_short_sections_are_resolved():
    """Fifty 1 ms sections: a clock counting 10 ms ticks would book most of them as zero."""
    profile = profiling.Profile(MPI.COMM_SELF)
    for _ in range(50):
        with profiling.timer("residual assembly"):
            time.sleep(0.001)
    assert profile.seconds("residual assembly") >= 0.05


def test_a_stopped_outer_section_closes_what_was_left_open_inside():
    profile = profiling.Profile(MPI.COMM_SELF)
    outer = profiling.timer("factorisation")
    profiling.timer("jit")          # never stopped (an exception between start and stop)
    time.sleep(0.005)
    outer.stop()
    assert not profiling._OPEN
    assert profile.seconds("jit") >= 0.005


def test_the_first_runs_line_counts_the_modules_the_jit_added(tmp_path, monkeypatch):
    """``CompileCount``: the modules added to the JIT cache during the set-up (its *.so files),
    or "from the JIT cache" where none were; a cache folder that does not exist yet counts 0."""
    from mpi4py import MPI

    from fenics_rolling import compat, profiling

    cache = tmp_path / "fenics"
    monkeypatch.setattr(compat, "jit_cache_dir", lambda: cache)
    count = profiling.CompileCount(MPI.COMM_SELF)
    assert "from the JIT cache" in count.line()
    cache.mkdir()
    for name in ("libffcx_forms_a.cpython.so", "libffcx_elements_b.cpython.so", "x.c"):
        (cache / name).write_text("")
    assert "2 modules compiled by the JIT" in count.line()
    assert "from the JIT cache" in profiling.CompileCount(MPI.COMM_SELF).line()
