"""Is a vibration the wheel's or the method's? A verdict per spectral peak under refinement.

A peak of the reference run (``post.vibrations.find_peaks``) is followed through families of
runs that each change one discretisation parameter (the time step dt, the mesh size h, the
friction's regularisation nu, the integrator's numerical damping, the model kind). In a family
it can

- **stay**: a peak within ``tolerance`` of its frequency at every level;
- **follow** the parameter: at a level where the parameter is p instead of p_ref, a peak near
  f p_ref / p (a multiple of the step's frequency 1/dt, or the element-passing frequency
  |omega| R / h_t, both proportional to 1/p) and none near f;
- **vanish**: at some level no local maximum of the spectrum near f stands out
  (``LEVEL_PROMINENCE``) at a tenth (``PRESENT``) of the reference's peak or more. A coarser
  step's level where f is in the top fifth of its band or beyond its Nyquist frequency is no
  evidence either way (the integrator damps the line there, or cannot show it).

The verdict:

- ``numerical (follows dt)``, ``numerical (follows h)``: it followed dt or h at every other
  level of its family, or it lies in the top fifth of the band below the step's Nyquist
  frequency (``TOP_BAND``) and does not stay when dt is refined;
- ``numerical (vanishes with <family>)``: it is gone at a level of a family, and it is not a
  forced line or a mode of the wheel (a physical mode may lose amplitude as nu or the
  damping change, but not vanish);
- ``physical``: it stays in every family (its frequency converging: the change between the
  two finest levels of dt and of h is reported, with the observed order where three levels
  allow it), and it lies on a mode of the wheel (``modes``) or on a forcing frequency
  (``forcing``, or its harmonics 2f, 3f, 4f: the contact is nonlinear), named in
  ``match``; ``physical (amplitude depends on <family>)`` if it matches but vanishes in a
  family (a mode that the integrator's damping or a smaller nu damps out), where the match
  bands cover less than ``COVERAGE_LIMIT`` of the band (else it is ``numerical (vanishes
  ...)``: a match there is no evidence, and only staying under refinement is);
- ``converged, unexplained``: it stays, but no mode or forcing frequency is near it.

The model kind (``INFORMATIONAL``) is a change of the model, not of the method: whether a peak
is also in the linearised kinds is reported, and it does not decide the verdict.

Tolerances follow the window's resolution 1/T: a peak is tracked through a family within
``max(resolution, 5 %)`` (the interpolated maximum of a single line lies within a fraction of
a resolution, and a physical line may drift by a few per cent as h or dt change), and never
beyond half the distance to the reference's nearest other peak, so that a neighbouring line is
not taken for this one (with 4 Hz resolution the old ``max(2 resolution, 5 %)`` = 8 Hz at
8 Hz let the 16 Hz line "stay" as the 8 Hz peak after that peak had vanished). A peak is
matched to a mode or a forcing frequency within ``max(resolution, 3 %)`` (a mode of the wheel
at rest or in steady rolling is not exactly the mode of the accelerating wheel: the default
scene's bounce is 8.8 Hz at rest, 8.6 Hz in its drive).

**Coverage** (``coverage``): the modes' and forcing lines' match bands may cover much of the
band analysed (24 modes of three sources at +-max(resolution, 3 %)), and a match is then
nearly automatic. The fraction covered is reported, and where it is ``COVERAGE_LIMIT`` or more
a match is no evidence: a peak is physical there only if it stays under refinement.

**Refusal** (``refusal``): a window whose resolution cannot put the slowest mode that the
verdicts need above the low cut (``LOW_CUT`` resolutions: the trend's and the DC lobe's
leakage, ``post.vibrations.find_peaks``) plus one resolution is refused with one line.
Nothing here imports dolfinx.
"""

from __future__ import annotations

import math

import numpy as np

from fenics_rolling.post.vibrations import find_peaks

#: Relative part of the frequency tolerance of tracking a peak (see the module doc) ...
RELATIVE_TOLERANCE = 0.05
#: ... and of matching it to a mode of the wheel or a forcing frequency.
MODE_TOLERANCE = 0.03
#: A peak counts as present at a level if it is at least this fraction of the reference's ...
PRESENT = 0.1
#: ... and a local maximum of that level's spectrum standing this much above its saddles.
LEVEL_PROMINENCE = 1.5
#: A peak in this top part of the band (of the Nyquist frequency) that does not stay when dt
#: is refined is the step's (generalised-alpha damps it, and the next finer step moves it).
TOP_BAND = 0.8
#: A match is evidence only where the match bands cover less than this fraction of the band.
COVERAGE_LIMIT = 0.3
#: The low cut of the peaks (resolutions), as ``post.vibrations.find_peaks``.
LOW_CUT = 2.0
#: Families that change the model, not the method: reported, not judged by.
INFORMATIONAL = ("kind",)
#: Families whose parameter sets a frequency of the method, proportional to 1 / parameter.
SCALING = ("dt", "h")


def tolerance(frequency: float, resolution: float, others=()) -> float:
    """How far (Hz) a peak at ``frequency`` may move and still be itself: ``max(resolution,
    5 %)``, at most half the distance to the nearest of ``others`` (the reference's other
    peaks)."""
    tol = max(resolution, RELATIVE_TOLERANCE * frequency)
    gaps = [abs(o - frequency) for o in others if abs(o - frequency) > 0.0]
    return min([tol, *(0.5 * g for g in gaps)])


def match_tolerance(frequency: float, resolution: float) -> float:
    """How near (Hz) a mode or forcing line must be to a peak to explain it."""
    return max(resolution, MODE_TOLERANCE * frequency)


def coverage(lines, resolution: float, band: tuple[float, float]) -> float:
    """The fraction of ``band`` (Hz) that the match bands of ``lines`` (the modes' and the
    forcing harmonics' frequencies, Hz) cover: the measure of the union of
    [g - tol(g), g + tol(g)] in the band, over its width."""
    lo, hi = float(band[0]), float(band[1])
    if not hi > lo:
        return math.nan
    spans = sorted((max(lo, g - match_tolerance(g, resolution)),
                    min(hi, g + match_tolerance(g, resolution))) for g in lines)
    covered, end = 0.0, lo
    for a, b in spans:
        if b <= max(a, end):          # outside the band, or inside what is counted
            continue
        covered += b - max(a, end)
        end = b
    return covered / (hi - lo)


def refusal(resolution: float, needed=()) -> str | None:
    """One line refusing a window of ``resolution`` (Hz) that cannot show the slowest of the
    ``needed`` frequencies (Hz) clear of the low cut (``LOW_CUT`` + 1 resolutions), or None."""
    needed = [g for g in needed if g > 0.0]
    if not needed:
        return None
    slowest = min(needed)
    if slowest < (LOW_CUT + 1.0) * resolution:
        return (f"resolution {resolution:.3g} Hz: the slowest mode the verdicts need, "
                f"{slowest:.3g} Hz, is within {LOW_CUT + 1:g} resolutions of 0 (the low cut and "
                f"its lobe); spectral segments (1 / resolution) of at least "
                f"{(LOW_CUT + 1.0) / slowest:.3g} s resolve it")
    return None


def forced_lines(forcing) -> list[float]:
    """The forcing frequencies and their harmonics 2f, 3f, 4f (Hz)."""
    return [k * g for g in forcing for k in (1, 2, 3, 4)]


def nearest(peaks: list[dict], frequency: float, tol: float) -> dict | None:
    """The largest peak within ``tol`` of ``frequency`` (None if none)."""
    near = [p for p in peaks if abs(p["frequency"] - frequency) <= tol]
    return max(near, key=lambda p: p["amplitude"]) if near else None


def level_peaks(spec) -> list[dict]:
    """A level's peaks as ``follow`` reads them: every local maximum of its spectrum that
    stands out (``LEVEL_PROMINENCE``), however small (found once per level and signal)."""
    return [p.as_dict() for p in find_peaks(spec, max_peaks=10**6, fmin=0.0,
                                            prominence=LEVEL_PROMINENCE, relative=0.0)]


def follow(peak: dict, family: dict, resolution: float, others=()) -> dict:
    """The peak through one family: ``family`` = {"parameter", "reference", "levels":
    [(value, that level's peaks of the same signal, ``level_peaks``)]}; ``others``: the
    frequencies of the reference's other peaks (a scaled match on one of them is that line,
    not this one following). Returns {"levels": [(value, frequency or nan, amplitude near f,
    scaled frequency or nan)], "stays", "follows", "vanishes"}."""
    f, amp = peak["frequency"], peak["amplitude"]
    ref = family["reference"]
    tol = tolerance(f, resolution, others)
    rows, stays, follows, vanishes = [], True, [], False
    for value, peaks in family["levels"]:
        if value == ref:
            rows.append((value, f, amp, math.nan))
            continue
        if family["parameter"] == "dt" and isinstance(value, float) \
                and f >= TOP_BAND * 0.5 / value:
            # in the top of a coarser step's band (damped by the integrator) or beyond its
            # Nyquist frequency: no evidence either way
            rows.append((value, math.nan, math.nan, math.nan))
            continue
        same = nearest(peaks, f, tol)
        level = same["amplitude"] if same else 0.0
        present = level >= PRESENT * amp
        scaled = None
        if family["parameter"] in SCALING and isinstance(value, float) and value > 0 \
                and isinstance(ref, float):
            g = f * ref / value
            if abs(g - f) > tol and all(abs(g - o) > tolerance(o, resolution) for o in others):
                scaled = nearest(peaks, g, tolerance(g, resolution))
                if scaled is not None and scaled["amplitude"] < PRESENT * amp:
                    scaled = None
        rows.append((value, same["frequency"] if (same and present) else math.nan, level,
                     scaled["frequency"] if scaled else math.nan))
        if not present:
            stays = False
            vanishes = True
        follows.append(scaled is not None and not (same and present))
    return {"levels": rows, "stays": stays, "follows": bool(follows) and all(follows),
            "vanishes": vanishes and not (bool(follows) and all(follows))}


def observed_order(values, frequencies) -> float:
    """The observed order of convergence of a frequency over three levels of a parameter
    refined by a constant ratio (the three smallest values): log(|f1 - f2| / |f2 - f3|) /
    log(ratio); nan if not computable or not monotone."""
    pairs = sorted((v, f) for v, f in zip(values, frequencies) if np.isfinite(f))[:3]
    if len(pairs) < 3:
        return math.nan
    (v3, f3), (v2, f2), (v1, f1) = pairs
    r1, r2 = v1 / v2, v2 / v3
    if abs(r1 - r2) > 0.05 * r1 or (f1 - f2) * (f2 - f3) <= 0.0:     # not monotone
        return math.nan
    return math.log(abs(f1 - f2) / abs(f2 - f3)) / math.log(r1)


def finest_change(values, frequencies) -> float:
    """Relative change of the frequency between the two smallest parameter values."""
    pairs = sorted((v, f) for v, f in zip(values, frequencies) if np.isfinite(f))[:2]
    if len(pairs) < 2:
        return math.nan
    return abs(pairs[0][1] - pairs[1][1]) / abs(pairs[0][1])


def verdict(peak: dict, families: dict[str, dict], resolution: float, *,
            modes: dict[str, list[float]] | None = None, forcing=(), nyquist: float | None = None,
            others=(), band: tuple[float, float] | None = None) -> dict:
    """The verdict on one reference peak (see the module doc). ``families``: {name: family}
    as ``follow`` takes it; ``modes``: {source: frequencies (Hz)} of the wheel's modes;
    ``forcing``: forced frequencies (Hz; their harmonics 2f, 3f, 4f count too);
    ``nyquist``: the reference run's 1/(2 dt); ``others``: the reference's other peaks (Hz);
    ``band``: the band analysed (Hz; default from the low cut to ``nyquist``), for the
    coverage of the match bands."""
    f = peak["frequency"]
    tracks = {name: follow(peak, fam, resolution, others) for name, fam in families.items()}
    tol = match_tolerance(f, resolution)
    if band is None and nyquist:
        band = (LOW_CUT * resolution, nyquist)
    lines = [g for freqs in (modes or {}).values() for g in freqs] + forced_lines(forcing)
    covered = coverage(lines, resolution, band) if band and lines else 0.0
    telling = not covered >= COVERAGE_LIMIT        # a match is evidence (nan: no band)
    match = [f"forced at {g:.4g} Hz" if k == 1 else f"forced, {k} x {g:.4g} Hz"
             for g in forcing for k in (1, 2, 3, 4) if abs(k * g - f) <= tol]
    for source, freqs in (modes or {}).items():
        near = [g for g in freqs if abs(g - f) <= tol]
        if near:
            g = min(near, key=lambda g: abs(g - f))
            match.append(f"{source} mode {g:.4g} Hz")
    evidence = {}
    for name, tr in tracks.items():
        values = [row[0] for row in tr["levels"]]
        freqs = [row[1] for row in tr["levels"]]
        numeric = all(isinstance(v, float) for v in values)
        evidence[name] = {"stays": tr["stays"], "follows": tr["follows"],
                          "vanishes": tr["vanishes"], "levels": tr["levels"],
                          "finest_change": finest_change(values, freqs) if numeric else
                          math.nan,
                          "observed_order": observed_order(values, freqs) if numeric else
                          math.nan}
    label = None
    for name in SCALING:
        if name in tracks and tracks[name]["follows"]:
            label = f"numerical (follows {name})"
            break
    if label is None and nyquist and f >= TOP_BAND * nyquist and "dt" in tracks \
            and not tracks["dt"]["stays"]:
        label = "numerical (follows dt)"
    if label is None:
        gone = [name for name, tr in tracks.items()
                if tr["vanishes"] and name not in INFORMATIONAL]
        if gone and not (match and telling):
            label = f"numerical (vanishes with {', '.join(gone)})"
        elif gone:
            label = f"physical (amplitude depends on {', '.join(gone)})"
        elif match:
            label = "physical"
        else:
            label = "converged, unexplained"
    return {"frequency": f, "amplitude": peak["amplitude"], "signal": peak.get("signal"),
            "verdict": label, "match": match, "coverage": covered,
            "match_is_evidence": telling, "evidence": evidence}
