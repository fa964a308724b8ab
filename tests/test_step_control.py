"""Results that do not depend on the method: the reported forces are those the steps applied
(their impulse is the change of momentum), and the step follows the rotation."""

import numpy as np
import pytest

from conftest import simulation

#: A wheel driven far above kappa F_N R (the issue's fast-spinning case, shortened): the moment
#: spins it up at ~350 rad/s^2 to ~70 rad/s in 0.2 s, where its tread, at 2 ms a step, would
#: travel 4 cm a step, twice the coarse mesh's tread element.
FAST = ["material.young_modulus=60e6", "friction.coefficient=0.45", "loads.moment=5000",
        "loads.axle_force=0", "time.settle_time=0.1", "loads.ramp_time=0.03",
        "time.drive_time=0.2"]
#: The default scene's drive, shortened: slow rolling with stick and slip.
SLOW = ["time.settle_time=0.1", "loads.ramp_time=0.03", "time.drive_time=0.2"]


@pytest.fixture(scope="module")
def runs():
    """The fast and the slow wheel, run once for the tests of this module."""
    out = {}
    for name, scene in (("fast", FAST), ("slow", SLOW)):
        sim = simulation(*scene)
        sim.run()
        out[name] = sim
    return out


def _impulse_error(sim):
    """(vertical, horizontal) difference of the impulse of the reported forces over the drive
    after the load ramp, sum of (F_N - W) dt and (F_T + F_Z) dt, to the change of momentum
    m dv of the rigid body, relative to W T."""
    ramp = sim.scene.loads.ramp_time
    rows = [r for r in sim.rows if r["phase"] == "drive"]
    start = next(i for i, r in enumerate(rows) if r["t"] >= sim.settle_end + ramp)
    rows = rows[start - 1:]
    dt = np.array([r["dt"] for r in rows[1:]])
    F_N = np.array([r["normal_force"] for r in rows[1:]])
    F_T = np.array([r["tangential_force"] for r in rows[1:]])
    m = sim.problem.wheel_mass + sim.scene.loads.axle_mass
    W, T = sim.weight, float(np.sum(dt))
    vertical = np.sum((F_N - W) * dt) - m * (rows[-1]["v2"] - rows[0]["v2"])
    horizontal = np.sum((F_T + sim.scene.loads.axle_force) * dt) \
        - m * (rows[-1]["v1"] - rows[0]["v1"])
    return vertical / (W * T), horizontal / (W * T)


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["fast", "slow"])
def test_reported_forces_integrate_to_the_change_of_momentum(runs, case):
    """The discrete momentum balance of generalised-alpha: M a_{n+1-alpha_m} equals the forces
    at n+1-alpha_f, and sum dt a_{n+1-alpha_m} = dv up to the boundary term
    (1/2 - alpha_f) dt (a_N - a_0). So the impulse of the reported F_N, F_T (evaluated at that
    level) is m dv to the solver tolerance (1e-6 of the force scale a step) and that term,
    which does not telescope where dt changes (the fast wheel's steps halve as it spins up).
    Tolerance 1e-3 W T (the issue asked for 2 %; measured 1.5e-4 / 7e-5 fast, 3e-5 / 5e-5
    slow). Evaluated at the end of the step instead, the default scene's horizontal impulse
    missed by 8e-3 W T, and a tyre spinning up to 330 rad/s at 2 ms steps by 6 W T."""
    vertical, horizontal = _impulse_error(runs[case])
    assert abs(vertical) < 1e-3
    assert abs(horizontal) < 1e-3


def test_the_step_follows_the_rotation(runs):
    """A tread point travels at most one tread element a step (|omega| R dt <= tread_size, with
    10 % for omega's growth within the step, which the limit takes at the step's start); the
    run says where it cut time.dt; the slow wheel is never cut."""
    fast = runs["fast"]
    sc = fast.scene
    drive = [r for r in fast.rows if r["phase"] == "drive" and r["dt"] > 0]
    travel = np.array([abs(r["omega"]) * sc.wheel.outer_radius * r["dt"] for r in drive])
    assert np.max([abs(r["omega"]) for r in drive]) > 50.0
    assert np.max(travel) <= 1.1 * sc.mesh.tread_size
    control = fast.step_limit.summary()
    assert control["limited_steps"] > 0 and control["smallest_dt"] <= sc.time.dt / 4
    assert any("is too long for the rotation" in w for w in fast.warnings)
    slow = runs["slow"]
    assert slow.step_limit.summary()["limited_steps"] == 0 and slow.warnings == []


# -- the element-passing line below the Nyquist frequency (issue 28) ---------------------------
def _limit(*overrides):
    from mpi4py import MPI

    from fenics_rolling.scene import load_scene
    from fenics_rolling.step_control import StepLimit
    return StepLimit(load_scene(None, list(overrides)), MPI.COMM_SELF)


def test_the_passing_line_above_nyquist_is_recorded_in_step_control(monkeypatch):
    """The default wheel (R = 0.3 m, P2, tread 9 mm) rolling at 4 m/s (13.3 rad/s): its tread
    travels 8 mm a 2 ms step, within one tread element, but its nodes (4.5 mm apart) pass the
    patch at 4 / 0.0045 = 889 Hz, above the Nyquist frequency 250 Hz. Without
    ``PASSING_LIMIT`` the step stays 2 ms, and step_control records the aliased step, the
    ratio 889 / 250 = 3.6 and the warning, which names both frequencies; the run's own
    warnings (the advisor rejects warned runs) do not carry it."""
    from fenics_rolling import step_control
    monkeypatch.setattr(step_control, "PASSING_LIMIT", False)
    omega = 4.0 / 0.3
    limit = _limit()
    assert limit.passing_frequency(omega) == pytest.approx(4.0 * 2 / 0.009)
    assert limit(omega, 0.05, 1.0) == 2e-3
    control = limit.summary()
    assert control["aliased_steps"] == 1 and control["limited_steps"] == 0
    assert control["largest_passing_over_nyquist"] == pytest.approx(889.0 / 250.0, rel=1e-3)
    assert "888.9 Hz" in control["aliasing_warning"] and "250 Hz" in control["aliasing_warning"]
    assert limit.warning is None and limit.warnings() == []
    assert limit(0.5 / 0.3, 0.05, 1.1) == 2e-3              # 111 Hz: below, nothing new
    assert limit.summary()["aliased_steps"] == 1


def test_with_the_passing_limit_the_step_keeps_the_line_below_nyquist():
    """``PASSING_LIMIT`` (the default): the 4 m/s wheel's step is cut to dt / 4 = 0.5 ms
    (Nyquist 1000 Hz above 889 Hz), counted as a passing cut, with a note naming the passing
    frequency and no aliasing. The travel limit did not cut, so the run is not warned (the
    advisor would reject it). At 0.5 m/s (111 Hz) the step is time.dt. P1 nodes pass at half
    the frequency: dt / 2."""
    omega = 4.0 / 0.3
    limit = _limit()
    assert limit(omega, 0.05, 1.0) == pytest.approx(0.5e-3)
    control = limit.summary()
    assert control["passing_limited_steps"] == 1 and control["aliased_steps"] == 0
    assert 0.5 < control["largest_passing_over_nyquist"] <= 1.0
    assert "888.9 Hz" in limit.passing_note and "250 Hz" in limit.passing_note
    assert control["passing_note"] == limit.passing_note
    assert limit.warning is None and limit.warnings() == [] and limit.passing_warning is None
    assert limit(0.5 / 0.3, 0.05, 1.0) == 2e-3
    assert _limit("mesh.degree=1")(omega, 0.05, 1.0) == pytest.approx(1e-3)


def test_the_run_warns_where_dt_min_cannot_keep_the_line_out():
    """time.dt_min = 1 ms: the 889 Hz line cannot be brought below the 500 Hz Nyquist
    frequency of the smallest step; the step is dt_min, the run warns once naming the
    frequencies (one of the run's warnings), and step_control counts the aliased steps."""
    limit = _limit("time.dt_min=1e-3")
    omega = 4.0 / 0.3
    assert limit(omega, 0.05, 1.0) == pytest.approx(1e-3)
    assert limit(omega, 0.05, 1.1) == pytest.approx(1e-3)
    assert "888.9 Hz" in limit.passing_warning and "500 Hz" in limit.passing_warning
    control = limit.summary()
    assert control["aliased_steps"] == 2 and control["aliasing_warning"] == limit.passing_warning
    assert control["largest_passing_over_nyquist"] == pytest.approx(2 * 889 * 1e-3, rel=1e-3)
    assert limit.warnings() == [limit.passing_warning]


# -- the passing limit keeps F_T's top band free of the aliased line (issue 28) --------------------
#: The coarse default wheel (P2, 2 cm tread: nodes 1 cm apart) pushed to 4 m/s: its nodes pass
#: the patch at ~400-420 Hz, above the 250 Hz Nyquist frequency of time.dt = 2 ms.
FAST_ROLLING = ["time.initial_speed=4", "time.drive_time=0.12"]


def _top_band_power(sim, low: float, high: float, skip: float = 0.04) -> float:
    """Mean-square power (N/m)^2 of F_T in [low, high) Hz over the drive after ``skip`` s (the
    push's start), detrended by a quadratic, Hann-windowed."""
    rows = [r for r in sim.rows if r["phase"] == "drive" and r["dt"] > 0]
    t = np.array([r["t"] for r in rows])
    y = np.array([r["tangential_force"] for r in rows])
    dt = rows[-1]["dt"]
    assert np.allclose(np.diff(t), dt, rtol=1e-6)              # uniform steps
    keep = t >= t[0] + skip
    t, y = t[keep], y[keep]
    y = y - np.polyval(np.polyfit(t - t[0], y, 2), t - t[0])
    window = np.hanning(len(y))
    power = 2.0 * np.abs(np.fft.rfft(y * window)) ** 2 / (np.sum(window**2) * len(y))
    f = np.fft.rfftfreq(len(y), dt)
    return float(np.sum(power[(f >= low) & (f < high)]))


def test_the_passing_limit_keeps_the_aliased_line_out_of_f_t(monkeypatch):
    """F_T's power above 0.8 of the Nyquist frequency, at the passing limit and at a quarter
    of its step. The limit cuts time.dt = 2 ms to 1 ms (the 400 Hz line under the 500 Hz
    Nyquist frequency); at a quarter of it (0.25 ms, ``PASSING_NYQUIST_FRACTION`` 0.25) the
    same band [400, 500) Hz holds what the scene has there. The limit's run has the same power
    there, to a factor 1.5 (measured 1.17: the line sits at 0.8-0.84 of its Nyquist frequency,
    where generalised-alpha's period error is ~10 %). The travel limit alone keeps 2 ms: the
    line folds into the band below 250 Hz, and its top band [200, 250) Hz has more than twice
    the quarter run's power there (measured 3.6; on the default 9 mm tread 2.6, the limit's
    1.56). The band's power is ~1e-3 of F_T's fluctuation: the line is small on this scene,
    but it is the method's, not the wheel's."""
    from conftest import simulation

    from fenics_rolling import step_control

    def run(**patch):
        for name, value in patch.items():
            monkeypatch.setattr(step_control, name, value)
        sim = simulation(*FAST_ROLLING)
        sim.run()
        monkeypatch.undo()
        return sim

    limit, quarter = run(), run(PASSING_NYQUIST_FRACTION=0.25)
    travel = run(PASSING_LIMIT=False)
    steps = [r["dt"] for r in limit.rows if r["phase"] == "drive" and r["dt"] > 0]
    assert np.allclose(steps, 1e-3, rtol=1e-9)
    assert limit.step_limit.summary()["aliased_steps"] == 0 and limit.warnings == []
    assert quarter.rows[-1]["dt"] == pytest.approx(2.5e-4)
    assert travel.step_limit.summary()["aliased_steps"] > 0
    ratio_limit = _top_band_power(limit, 400.0, 500.0) / _top_band_power(quarter, 400.0, 500.0)
    ratio_travel = (_top_band_power(travel, 200.0, 250.0)
                    / _top_band_power(quarter, 200.0, 250.0))
    print(f"F_T's top-band power against the quarter step's: limit {ratio_limit:.3g}, "
          f"travel only {ratio_travel:.3g}")
    assert 1.0 / 1.5 < ratio_limit < 1.5
    assert ratio_travel > 2.0
