"""What the advisor's calibration ladder can vouch for: Richardson's estimate, its doubts, the
averaging window and the growth of accumulated quantities (``fenics_rolling.advise``).

**Richardson's estimate** (``extrapolate``): Q_k = Q* + C h_k^p on the nonlinear ladder, p
solved from three levels where their differences have one sign and shrink as h^p does for a p
in (``ORDER_FLOOR``, 8), held to at most ``ORDER_MAX``; else ``ORDER_ASSUMED`` (``observed``
False). An observed order below ``ORDER_MIN`` is kept as it is (not raised to the bound): a
slow convergence raised to p = 0.5 makes Q* too close to the finest level and its error too
small (the order 0.1 ladder at h = 2, 1, 0.5: 0.32 estimated, 0.93 true).

**Doubts** (``doubt``): the estimate bounds the error only where the ladder is asymptotic and
its levels are far enough apart. The advice marks no target as met, and says why, where

- the order is not observed (differences that do not shrink or change sign: a stagnant ladder
  0.30, 0.29, 0.28 is estimated 0.02 off where it is 0.28 off; a crossing one, e = h - 0.6 h^2,
  0.10 where it is 0.35);
- the observed order is below ``ORDER_MIN`` (convergence too slow to extrapolate);
- the ladder has two levels (no order can be checked);
- a level is less than ``MIN_FACTOR`` coarser than the next (the difference is noise);
- the averaging window spans fewer than ``PERIODS`` periods of the slowest mode that the
  drive excites, or starts inside the load ramp (level-to-level differences can then be the
  oscillation's phase or the ramp, not the discretisation).

**The window** (``window_start``): the time mean runs over the drive's last ``WINDOW``, made
longer where needed to span ``PERIODS`` periods of ``SLOWEST_MODE_HZ`` (the default scene's
settled wheel pitches at about 16 Hz, ``steady.rest_modes``; its bounce, 9 Hz, is hardly
excited by the drive's moment and axle force), and never starting before
``loads.ramp_time`` (the drive's loads are ramped in over it, ``physics.loads``).

**Accumulated quantities** (``ACCUMULATED``: the axle's travel z1 and the speed) grow with
the drive, and their discretisation errors with them: a calibration drive of T_c estimates
them on a run of T. The advisor scales their estimated errors by T / T_c (``growth``), which
assumes that the error grows at most linearly with the drive's time (an error in a rate,
accumulated); the table says so. A relative tolerance is taken about the calibration's Q*.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

#: The bounds of the observed order, and the order taken where it cannot be observed.
ORDER_MIN, ORDER_MAX, ORDER_ASSUMED = 0.5, 2.0, 1.0
#: The lowest order the bisection looks for.
ORDER_FLOOR = 0.05
#: A level must be this many times coarser than the next for its difference to count.
MIN_FACTOR = 1.5
#: The quantities that accumulate over the drive (their errors grow with it).
ACCUMULATED = ("speed", "z1")
#: The averaging window's default share of the drive (its end).
WINDOW = 0.25
#: The slowest mode a drive excites (Hz): the default scene's settled pitch, ~16 Hz.
SLOWEST_MODE_HZ = 16.0
#: Periods of that mode the averaging window must span.
PERIODS = 3


def extrapolate(h: Sequence[float], q: Sequence[float]) -> tuple[float, float, float, bool]:
    """(Q*, p, u*, observed) from values q on levels h (coarse to fine, 2 or 3 of them); see
    the module's docstring. Q* and u* = |Q* - Q_finest| from the finest two with that p."""
    h, q = [float(x) for x in h], [float(x) for x in q]
    if not all(math.isfinite(x) for x in q):
        return math.nan, math.nan, math.nan, False
    p, observed = ORDER_ASSUMED, False
    if len(q) == 3:
        d01, d12 = q[1] - q[0], q[2] - q[1]
        if d12 == 0.0:
            return q[2], ORDER_MAX, 0.0, True
        ratio = d01 / d12
        if ratio > 0.0:                     # same sign: solve for p by bisection
            def excess(p):
                return (h[0]**p - h[1]**p) / (h[1]**p - h[2]**p) - ratio
            lo, hi = ORDER_FLOOR, 8.0
            if excess(lo) < 0.0 < excess(hi):
                for _ in range(80):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if excess(mid) < 0.0 else (lo, mid)
                p, observed = min(0.5 * (lo + hi), ORDER_MAX), True
    (ha, hb), (qa, qb) = h[-2:], q[-2:]
    c = (qa - qb) / (ha**p - hb**p)
    star = qb - c * hb**p
    return star, p, abs(star - qb), observed


def ladder_doubt(h: Sequence[float]) -> str | None:
    """Why a ladder of levels h (coarse to fine) cannot vouch for any estimate, or None."""
    if len(h) < 3:
        return (f"a ladder of {len(h)} levels cannot check its order (Richardson's estimate "
                "needs three)")
    for coarse, fine in zip(h[:-1], h[1:]):
        if coarse / fine < MIN_FACTOR:
            return (f"levels x{coarse:g} and x{fine:g} are {coarse / fine:.2f} apart, under "
                    f"{MIN_FACTOR:g}: their difference is noise")
    return None


def doubt(h: Sequence[float], q: Sequence[float], window_doubt: str | None = None
          ) -> str | None:
    """Why the estimate of one quantity on the ladder (h, q) is not to be trusted, or None."""
    found = ladder_doubt(h) or window_doubt
    if found:
        return found
    if not all(math.isfinite(float(x)) for x in q):
        return "a level's value is not finite"
    _, p, _, observed = extrapolate(h, q)
    if not observed:
        values = ", ".join(f"{float(x):.6g}" for x in q)
        return (f"no order observed: the levels' values {values} do not differ by one "
                "sign and shrinking steps (not asymptotic)")
    if p < ORDER_MIN:
        return f"observed order {p:.2g} below {ORDER_MIN:g}: convergence too slow to extrapolate"
    return None


def window_start(drive: float, ramp: float, slowest_hz: float = SLOWEST_MODE_HZ) -> float:
    """The averaging window's start (s of the drive) on a drive of ``drive`` s: its last
    ``WINDOW``, or the last ``PERIODS`` periods of the slowest mode if longer, not before the
    ramp's end."""
    return max(ramp, min((1.0 - WINDOW) * drive, drive - PERIODS / slowest_hz), 0.0)


def window_doubt(drive: float, ramp: float, slowest_hz: float = SLOWEST_MODE_HZ) -> str | None:
    """Why a drive of ``drive`` s cannot give a window of ``PERIODS`` periods after the ramp."""
    span = drive - window_start(drive, ramp, slowest_hz)
    need = PERIODS / slowest_hz
    if span < need * (1.0 - 1e-9):
        return (f"the averaging window ({span:.3g} s after the {ramp:g} s load ramp) spans "
                f"fewer than {PERIODS} periods of the {slowest_hz:g} Hz mode ({need:.3g} s): "
                f"give a calibration drive of at least {ramp + need:.3g} s")
    return None


def calibration_time(drive: float, ramp: float, default: float,
                     slowest_hz: float = SLOWEST_MODE_HZ) -> float:
    """The calibration drive when none is given: ``default``, lengthened to the ramp plus
    ``PERIODS`` periods of the slowest mode, at most the full drive."""
    return min(drive, max(default, ramp + PERIODS / slowest_hz))


def growth(quantity: str, drive: float, calibration: float) -> float:
    """The factor on a quantity's estimated error from the calibration drive to the full one:
    drive / calibration for the accumulated quantities, else 1."""
    if quantity in ACCUMULATED and calibration > 0.0:
        return max(drive / calibration, 1.0)
    return 1.0
