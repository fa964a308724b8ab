"""Vibration analysis of a run: spectra, peaks, a spectrogram, and the lines they are read against.

The paper sees the driven wheel "vibrate in a complex manner" in the contact zone. Whether a
vibration is the wheel's or the method's is told by its spectrum under refinement
(``studies/vibrations.py``); this module is the analysis of one run.

- **Signals** (``signals``). F_N, F_T, mu = F_T / F_N and the rigid-body slip s (Eq. (6)) from
  timeseries.csv, on its ``force_time`` (the level n+1-alpha_f at which the residual evaluated
  the forces), and the probes' velocities from probes.csv relative to the rigid-body motion
  at their place (their elastic part), at the end of each step (t). Both files hold a row per
  time step whatever ``output.every`` is (that key thins only the XDMF fields), so the
  spectrum reaches the step's Nyquist frequency 1/(2 dt). Where the step varies (a failed
  step is halved) the signal is resampled linearly onto its median step, the step the run
  mostly took (``reference_lines`` reports it, and ``time.dt``).
- **Window.** By default the drive after its load ramp: the drive phase from
  ``drive start + loads.ramp_time`` to its end. A window is stated in every result.
- **Spectrum** (``welch``). Welch's average: segments of ``segment`` seconds (default half
  the window, so three segments) with half overlap, their count set by the window's length
  (so that runs at other steps average the same stretches of time), each detrended (its
  least-squares line removed, which takes out a trend such as a slowly growing speed) and
  Hann-windowed, zero-padded eight-fold. The amplitude spectrum is scaled so that a sine of
  amplitude A reads A at its frequency: A_k = 2 |X_k| / sum(w), averaged over the segments in
  power. (Within two resolutions of the Nyquist frequency a line's lobe overlaps its mirror
  image, so the spectrum there reads up to twice the amplitude; a peak found at the Nyquist
  bin itself, the step-to-step alternation, is reported at its true amplitude.) Its
  resolution is the segment's 1/T: two lines closer than about 2/T merge (the Hann main lobe
  is 4/T wide).
- **Peaks** (``find_peaks``). Local maxima whose topographic prominence (the ratio of the
  peak to the higher of the two saddles that separate it from higher ground) is at least
  ``PROMINENCE``, and at least ``RELATIVE`` of the largest amplitude, not a Hann side lobe of
  a larger peak (``SIDE_LOBE_LEVEL``); frequency and amplitude from
  the zero-padded maximum refined by a parabola in log amplitude (a fraction of a percent of
  the resolution), width the full width at half power.
- **Spectrogram** (``spectrogram``): the same amplitude spectrum on short sliding segments;
  ``decay_rate`` fits a line's growth or decay rate on it (a free vibration of a mode decays
  at the mode's Re lambda).
- **Lines** (``reference_lines``): the step's Nyquist frequency 1/(2 dt) (its frequency 1/dt
  aliases to 0) and the tread's element-passing frequency |omega| R / h_t (the rate at which
  tread nodes enter the patch); a peak at one of these, or one that moves with dt or h_t, is
  the method's.

Nothing here imports dolfinx: it reads run folders (``fenics_rolling.run_folder``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fenics_rolling.run_folder import Run

#: A peak stands this many times above the saddles that separate it from higher ground.
PROMINENCE = 2.0
#: ... and above this fraction of the spectrum's largest amplitude.
RELATIVE = 0.005
#: A peak below this fraction of a larger one within ``SIDE_LOBES`` resolutions of it is that
#: one's Hann side lobe (the first is at -31.5 dB = 0.027, the second at -41 dB).
SIDE_LOBE_LEVEL = 0.04
SIDE_LOBES = 4.5
#: Zero-padding factor of each segment (finer frequency grid; not finer resolution).
PADDING = 8
#: The signals of the time series analysed by default: column and unit.
SERIES_SIGNALS = {"normal_force": "N/m", "tangential_force": "N/m", "friction_ratio": "-",
                  "slip_velocity": "m/s"}


@dataclasses.dataclass
class Spectrum:
    """One-sided amplitude spectrum (a sine of amplitude A reads A)."""

    frequency: np.ndarray          # Hz
    amplitude: np.ndarray          # the signal's unit
    segment: float                 # s, length of one Welch segment
    segments: int                  # how many were averaged
    sample_step: float             # s

    @property
    def resolution(self) -> float:
        """Hz: the frequency spacing of the unpadded segment, 1/T."""
        return 1.0 / self.segment


@dataclasses.dataclass
class Peak:
    frequency: float               # Hz
    amplitude: float               # the signal's unit (a sine's amplitude)
    width: float                   # Hz, full width at half power
    prominence: float              # amplitude over its saddle (topographic, as a ratio)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def uniform(t, y, step: float | None = None):
    """(t, y) on a uniform grid of ``step`` (default the median spacing), by linear
    interpolation where the spacing varies (halved steps); duplicate times are dropped."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = np.concatenate(([True], np.diff(t) > 0))
    t, y = t[keep], y[keep]
    step = float(np.median(np.diff(t))) if step is None else step
    if np.allclose(np.diff(t), step, rtol=1e-6, atol=0.0):
        return t, y, step
    grid = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    return grid, np.interp(grid, t, y), step


def _segment_spectra(y, n: int, hop: int, step: float, count: int | None = None):
    """Detrended, Hann-windowed, zero-padded amplitude spectra of segments of n samples
    (rows): every ``hop`` samples, or ``count`` segments spread evenly from the first sample to
    the last (so that the same window is covered whatever the step)."""
    w = np.hanning(n + 2)[1:-1]                 # no zero end points
    x = np.arange(n)
    starts = (range(0, len(y) - n + 1, hop) if count is None else
              np.unique(np.round(np.linspace(0, len(y) - n, count)).astype(int)))
    rows = []
    for s in starts:
        seg = y[s:s + n]
        seg = seg - np.polyval(np.polyfit(x, seg, 1), x)
        rows.append(2.0 * np.abs(np.fft.rfft(seg * w, PADDING * n)) / w.sum())
    rows = np.array(rows)
    freq = np.fft.rfftfreq(PADDING * n, step)
    return freq, rows, list(starts)


def welch(t, y, segment: float | None = None, overlap: float = 0.5) -> Spectrum:
    """The averaged amplitude spectrum of y(t) over its whole span (see the module doc)."""
    t, y, step = uniform(t, y)
    span = t[-1] - t[0] + step
    segment = span / 2.0 if segment is None else min(segment, span)
    n = max(8, int(round(segment / step)))
    if n > len(y):
        raise ValueError(f"the window ({span:.3g} s) is shorter than one segment")
    # the segments' count from the span, not from a rounded hop: a run at another step then
    # averages the same stretches of time (a decaying oscillation weighs differently in each)
    count = 1 + int(round((len(y) - n) / max(1.0, n * (1.0 - overlap))))
    freq, rows, _ = _segment_spectra(y, n, 0, step, count)
    amplitude = np.sqrt(np.mean(rows**2, axis=0))
    return Spectrum(freq, amplitude, n * step, len(rows), step)


def spectrogram(t, y, segment: float, overlap: float = 0.75):
    """(segment mid-times, frequencies, amplitude[time, frequency]) on sliding segments."""
    t, y, step = uniform(t, y)
    n = max(8, int(round(segment / step)))
    hop = max(1, int(round(n * (1.0 - overlap))))
    freq, rows, starts = _segment_spectra(y, n, hop, step)
    mid = np.array([t[s] + 0.5 * (n - 1) * step for s in starts])
    return mid, freq, rows


def decay_rate(t, y, frequency: float, segment: float, tol: float | None = None) -> float:
    """The rate (1/s) at which the line at ``frequency`` grows (> 0) or decays (< 0) over the
    signal: the least-squares slope of the log of its amplitude on half-overlapping segments
    of ``segment`` seconds (the largest within ``tol``, default one resolution, of the
    frequency). A free vibration of a mode decays at its Re lambda; a forced line holds."""
    mid, freq, amp = spectrogram(t, y, segment, overlap=0.5)
    tol = 1.0 / segment if tol is None else tol
    near = np.abs(freq - frequency) <= tol
    if len(mid) < 3 or not np.any(near):
        return math.nan
    level = amp[:, near].max(axis=1)
    return float(np.polyfit(mid, np.log(np.maximum(level, 1e-300)), 1)[0])


def find_peaks(spec: Spectrum, max_peaks: int = 8, fmin: float | None = None,
               prominence: float = PROMINENCE, relative: float = RELATIVE) -> list[Peak]:
    """The spectrum's peaks, largest first (see the module doc). ``fmin`` (default two
    resolutions) leaves out what the detrending and the window's length cannot resolve."""
    f, a = spec.frequency, spec.amplitude
    df = f[1] - f[0]
    fmin = 2.0 * spec.resolution if fmin is None else fmin
    top = a[f >= fmin].max() if np.any(f >= fmin) else 0.0
    peaks = []
    for i in range(1, len(a)):
        last = i == len(a) - 1          # the Nyquist bin: a maximum there is a peak too
        if not (a[i] >= a[i - 1] and (last or a[i] > a[i + 1])) or f[i] < fmin:
            continue
        if a[i] < relative * top:
            continue
        saddle = _saddle(a, i)
        if a[i] < prominence * saddle:
            continue
        la, lb, lc = np.log(a[i - 1:i + 2] + 1e-300) if not last else (0.0, 0.0, 0.0)
        denom = la - 2.0 * lb + lc
        shift = 0.5 * (la - lc) / denom if denom < 0 else 0.0
        freq = f[i] + shift * df
        # at the Nyquist bin a line and its mirror image coincide: 2|X|/sum(w) reads it twice
        amp = math.exp(lb - 0.25 * (la - lc) * shift) if not last else 0.5 * float(a[i])
        peaks.append(Peak(float(freq), float(amp), _half_power_width(f, a, i),
                          float(a[i] / saddle)))
    peaks.sort(key=lambda p: -p.amplitude)
    # one peak per main lobe: drop a smaller one within two resolutions of a larger one, and
    # a Hann side lobe (-31 dB, at 2.5 and 3.5 resolutions) of a larger one
    kept: list[Peak] = []
    for p in peaks:
        if all(abs(p.frequency - q.frequency) > 2.0 * spec.resolution and not (
                abs(p.frequency - q.frequency) < SIDE_LOBES * spec.resolution
                and p.amplitude < SIDE_LOBE_LEVEL * q.amplitude) for q in kept):
            kept.append(p)
    return kept[:max_peaks]


def _saddle(a, i) -> float:
    """The level the sample i stands above: the higher of the lowest values between it and the
    nearest higher sample on either side. A side that reaches no higher sample (it runs to the
    end of the spectrum) sets no col; the highest sample of all stands above the lowest of
    either side. a[i] / this is its topographic prominence as a ratio."""
    cols, ends = [], []
    for side in (a[:i][::-1], a[i + 1:]):
        if not len(side):
            continue
        higher = np.flatnonzero(side > a[i])
        if len(higher):
            cols.append(side[:higher[0]].min() if higher[0] > 0 else a[i])
        else:
            ends.append(side.min())
    level = max(cols) if cols else min(ends, default=a[i])
    return max(level, 1e-300)


def _half_power_width(f, a, i) -> float:
    """Full width at half power of the peak at i; where a side runs to an end of the spectrum
    (DC or Nyquist) still above half power, the lobe is taken as symmetric about the peak."""
    level = a[i] / math.sqrt(2.0)
    lo = i
    while lo > 0 and a[lo] > level:
        lo -= 1
    hi = i
    while hi < len(a) - 1 and a[hi] > level:
        hi += 1

    def cross(j, k):        # between j (below) and k (above)
        if a[k] == a[j]:
            return f[j]
        return f[j] + (level - a[j]) * (f[k] - f[j]) / (a[k] - a[j])
    low_ok, high_ok = a[lo] <= level, a[hi] <= level
    if low_ok and high_ok:
        return float(cross(hi, hi - 1) - cross(lo, lo + 1))
    if low_ok:
        return float(2.0 * (f[i] - cross(lo, lo + 1)))
    if high_ok:
        return float(2.0 * (cross(hi, hi - 1) - f[i]))
    return math.nan


# -- a run's signals ----------------------------------------------------------------------------
def default_window(run: Run) -> tuple[float, float]:
    """The drive after its load ramp: (start + loads.ramp_time, end) (s)."""
    s = run.series
    drive = run.drive_mask()
    if not np.any(drive):
        raise ValueError("the run has no drive phase to analyse")
    ramp = float(run.scene.get("loads", {}).get("ramp_time", 0.0))
    return run.settle_end + ramp, float(s["t"][drive][-1])


def signals(run: Run, window: tuple[float, float] | None = None,
            probes: bool = True) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    """{name: (t, values, unit)} over the window: the forces, mu and s on their force level,
    and each probe's velocity relative to the rigid-body motion (Eq. (6)) at its place,
    ``probe<i>_dvx``, ``probe<i>_dvy``, at the end of the step (the rigid motion's own share,
    a rotating point's velocity, would swamp a fast wheel's spectrum)."""
    t0, t1 = default_window(run) if window is None else window
    s = run.series
    mask = run.drive_mask()
    time = s["force_time"] if "force_time" in s else s["t"]
    mask &= (time >= t0) & (time <= t1)
    out = {name: (time[mask], s[name][mask], unit) for name, unit in SERIES_SIGNALS.items()
           if name in s}
    p = run.probes
    if probes and p and len(p.get("t", ())):
        # the rigid-body motion of Eq. (6) at the probe's place, end of step like the probes:
        # (v1 + omega (y - z2), v2 - omega (x - z1)), omega clockwise
        ts = s["t"]
        for i in np.unique(p["probe"]).astype(int):
            rows = (p["probe"] == i) & (p["t"] >= t0) & (p["t"] <= t1)
            t = p["t"][rows]
            at = {k: np.interp(t, ts, s[k]) for k in ("v1", "v2", "omega", "z1", "z2")}
            rigid = {"vx": at["v1"] + at["omega"] * (p["y"][rows] - at["z2"]),
                     "vy": at["v2"] - at["omega"] * (p["x"][rows] - at["z1"])}
            for comp in ("vx", "vy"):
                out[f"probe{i}_d{comp}"] = (t, p[comp][rows] - rigid[comp], "m/s")
    return out


def reference_lines(run: Run, window: tuple[float, float] | None = None) -> dict[str, float]:
    """Frequencies (Hz) of the method that a peak is read against: ``step`` 1/dt,
    ``nyquist`` 1/(2 dt) (dt the median step taken over the window, ``dt`` in the result;
    ``nominal_dt`` is time.dt) and ``element_passing`` |omega| R / h_t
    (omega the rigid-body rotation rate's mean over the window, h_t the tread's element size
    along the arc), and ``element_passing_range`` its [min, max] over the window (it sweeps
    as the wheel speeds up); ``node_passing_range`` that of the tread's nodes (degree times
    the elements'), and ``node_passing_band`` where it shows in the spectrum (``folded``)."""
    sc = run.scene
    t0, t1 = default_window(run) if window is None else window
    s = run.series
    mask = run.drive_mask() & (s["t"] >= t0) & (s["t"] <= t1)
    # the steps taken, not time.dt: a step that failed is halved, and the run may go on at
    # the shorter step (the spectrum's Nyquist frequency is then the shorter step's)
    dt = float(np.median(s["dt"][mask])) if np.any(mask) else float(sc["time"]["dt"])
    rate = np.abs(s["omega"][mask]) if np.any(mask) else np.zeros(1)
    # run.json holds the resolved scene: mesh.tread_size is a number there
    scale = float(sc["wheel"]["outer_radius"]) / float(sc["mesh"]["tread_size"])
    nodes = [float(rate.min()) * scale * int(sc["mesh"].get("degree", 1)),
             float(rate.max()) * scale * int(sc["mesh"].get("degree", 1))]
    return {"dt": dt, "nominal_dt": float(sc["time"]["dt"]), "step": 1.0 / dt,
            "nyquist": 0.5 / dt,
            "element_passing": float(np.mean(rate)) * scale,
            "element_passing_range": [float(rate.min()) * scale, float(rate.max()) * scale],
            "node_passing_range": nodes, "node_passing_band": folded(nodes, 0.5 / dt)}


def folded(band, nyquist: float) -> list[float]:
    """Where lines of frequencies in ``band`` = [lo, hi] (Hz) show in a spectrum sampled at
    2 ``nyquist``: each folded into [0, nyquist] (f -> |f - k 2 nyquist|), the band the
    folded range spans ([0, nyquist] where it crosses a fold)."""
    lo, hi = float(band[0]), float(band[1])
    if not nyquist > 0.0:
        return [math.nan, math.nan]
    if math.floor(lo / nyquist) != math.floor(hi / nyquist) and hi > lo:
        if hi - lo >= nyquist or math.floor(hi / nyquist) - math.floor(lo / nyquist) > 1:
            return [0.0, nyquist]
        edge = 0.0 if math.floor(hi / nyquist) % 2 == 0 else nyquist    # the fold crossed
        ends = [abs((f + nyquist) % (2.0 * nyquist) - nyquist) for f in (lo, hi)]
        return [min(*ends, edge), max(*ends, edge)]
    ends = sorted(abs((f + nyquist) % (2.0 * nyquist) - nyquist) for f in (lo, hi))
    return ends


def analyse(run: Run, window: tuple[float, float] | None = None, segment: float | None = None,
            max_peaks: int = 8, probes: bool = True) -> dict:
    """The spectra and peaks of a run's signals over a window: {"window", "segment",
    "resolution", "lines", "signals": {name: {"unit", "rms", "peaks", "spectrum"}}}, each
    spectrum a ``Spectrum``."""
    window = default_window(run) if window is None else window
    if not window[1] > window[0]:      # a drive that ends with its load ramp
        raise ValueError(f"an empty window [{window[0]:.6g}, {window[1]:.6g}] s after the "
                         "load ramp")
    segment = (window[1] - window[0]) / 2.0 if segment is None else segment
    result = {"window": list(window), "segment": segment, "resolution": 1.0 / segment,
              "lines": reference_lines(run, window), "signals": {}}
    for name, (t, y, unit) in signals(run, window, probes).items():
        if len(t) < 16:
            continue
        spec = welch(t, y, segment)
        detrended = y - np.polyval(np.polyfit(t, y, 1), t)
        result["signals"][name] = {
            "unit": unit, "rms": float(np.sqrt(np.mean(detrended**2))),
            "peaks": [p.as_dict() for p in find_peaks(spec, max_peaks)],
            "spectrum": spec}
        result["resolution"] = spec.resolution
    return result

