"""The vibration analysis (``post.vibrations``, ``post.peak_verdicts``), the settled wheel's modes
(``steady.rest_modes``) and ``studies/vibrations.py --smoke``.

- A synthetic signal (a sine on a trend, with noise): the peak's frequency and amplitude, and a
  resolution that is what the window allows.
- The smoke study runs the forced scene (a harmonic axle force of 50 Hz on the default wheel at
  rest, coarse mesh, rho_inf = 1, a 0.22 s drive) at dt = 2, 1 and 0.5 ms on 2 ranks (~30 s):
  F_T carries the forcing's line, converged under dt halving, judged physical; the probes'
  end-of-step velocities carry the step's alternation at the Nyquist frequency 1/(2 dt),
  judged numerical (it follows dt). The module shares that one run of the study.
- A stiff wheel on the Winkler bedding: its lowest mode is the rigid wheel's bounce,
  f = sqrt(k / m) / (2 pi), k = dF_N/d(sink) = 2 k_b a with a the half-width of the patch.
"""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from conftest import ROOT, SUBPROCESS_ENV
from fenics_rolling import compat
from fenics_rolling.post import peak_verdicts, vibrations

SCRIPT = ROOT / "studies" / "vibrations.py"


# -- the analysis on a synthetic signal ----------------------------------------------------------
def _synthetic(freqs, amps, T=2.0, fs=1000.0, noise=0.5, seed=3):
    t = np.arange(0.0, T, 1.0 / fs)
    rng = np.random.default_rng(seed)
    y = 5.0 + 40.0 * t + noise * rng.standard_normal(len(t))
    for f, a in zip(freqs, amps):
        y += a * np.sin(2 * np.pi * f * t + 0.4)
    return t, y


def test_synthetic_peak_frequency_and_amplitude():
    """A sine of 3.0 at 37.3 Hz on a steep trend (40 units/s) with white noise of RMS 0.5:
    Welch's average of three 1 s segments (resolution 1 Hz). The frequency is found to 1/20
    of the resolution (the log-parabola on the 8-fold padded Hann lobe is exact to ~1/100 for
    a clean sine) and the amplitude to 3 % (the noise's amplitude per bin, 2 sigma sqrt(ENBW /
    fs) = 0.04, is 1.3 % of it)."""
    t, y = _synthetic([37.3], [3.0])
    spec = vibrations.welch(t, y, segment=1.0)
    assert spec.resolution == pytest.approx(1.0)
    assert spec.segments == 3
    peaks = vibrations.find_peaks(spec)
    top = peaks[0]
    assert top.frequency == pytest.approx(37.3, abs=0.05)
    assert top.amplitude == pytest.approx(3.0, rel=0.03)
    # the trend is gone: nothing below the line stands above a tenth of it
    low = spec.frequency < 30.0
    assert spec.amplitude[low & (spec.frequency > 2.0)].max() < 0.1 * top.amplitude
    # half-power width of a Hann main lobe: 1.44 resolutions
    assert top.width == pytest.approx(1.44, rel=0.1)


def test_step_alternation_reads_its_amplitude_at_nyquist():
    """The step-to-step alternation 3 (-1)^n on a trend is a line of amplitude 3 at the Nyquist
    frequency (the last bin has no mirror half), and it is found there."""
    t = np.arange(0.0, 1.0, 1e-3)
    y = 3.0 * (-1.0) ** np.arange(len(t)) + 10.0 * t
    spec = vibrations.welch(t, y, segment=0.5)
    top = vibrations.find_peaks(spec)[0]
    assert top.frequency == pytest.approx(500.0)
    assert top.amplitude == pytest.approx(3.0, rel=1e-3)
    assert top.width > 0.0


def test_resolution_is_what_the_window_allows():
    """Two lines 3 resolutions apart are two peaks; 1 resolution apart, one (the Hann main lobe
    is 4 resolutions wide). A segment twice as long separates the latter."""
    t, y = _synthetic([40.0, 43.0], [2.0, 2.0], noise=0.05)
    found = [p.frequency for p in vibrations.find_peaks(vibrations.welch(t, y, 1.0))]
    assert sum(abs(f - 40.0) < 0.5 for f in found) == 1
    assert sum(abs(f - 43.0) < 0.5 for f in found) == 1
    t, y = _synthetic([40.0, 41.0], [2.0, 2.0], noise=0.05)
    merged = [p for p in vibrations.find_peaks(vibrations.welch(t, y, 1.0))
              if 38.0 < p.frequency < 43.0]
    assert len(merged) == 1
    t, y = _synthetic([40.0, 41.0], [2.0, 2.0], T=6.0, noise=0.05)
    split = [p for p in vibrations.find_peaks(vibrations.welch(t, y, 3.0))
             if 38.0 < p.frequency < 43.0]
    assert len(split) == 2


def test_verdict_follows_the_step_and_stays():
    """``peak_verdicts`` on made-up families: a line that moves with 1/dt is the step's, one
    that stays and lies on a mode is physical, one that is gone at a finer step is not."""
    def peaks(*fs):
        return [{"frequency": f, "amplitude": 1.0} for f in fs]
    fam = {"dt": {"parameter": "dt", "reference": 2e-3,
                  "levels": [(2e-3, peaks(16.0, 200.0, 90.0)),
                             (1e-3, peaks(16.08, 400.0)),
                             (5e-4, peaks(16.1, 800.0))]}}
    v = peak_verdicts.verdict({"frequency": 200.0, "amplitude": 1.0}, fam, 1.0,
                              others=[16.0, 90.0])
    assert v["verdict"] == "numerical (follows dt)"
    v = peak_verdicts.verdict({"frequency": 16.0, "amplitude": 1.0}, fam, 1.0,
                              modes={"rest": [16.2]}, others=[200.0, 90.0])
    assert v["verdict"] == "physical" and v["match"] == ["rest mode 16.2 Hz"]
    assert v["evidence"]["dt"]["observed_order"] == pytest.approx(2.0)
    v = peak_verdicts.verdict({"frequency": 90.0, "amplitude": 1.0}, fam, 1.0,
                              others=[16.0, 200.0])
    assert v["verdict"] == "numerical (vanishes with dt)"


# -- the smoke study: a forced line and the step's alternation ----------------------------------
@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("starts its own processes")
    out = tmp_path_factory.mktemp("vibrations")
    proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke", "--ranks", "2", "--out",
                           str(out), "--force"], cwd=ROOT, env=SUBPROCESS_ENV,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "verdicts.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return out, rows, json.loads((out / "vibrations.json").read_text())


@pytest.mark.slow
def test_forced_line_in_tangential_force_converges_under_dt(smoke):
    """F_T's line at the forcing frequency: at 50 Hz to a tenth of the resolution (11 Hz on
    the 0.18 s window) at every step, its amplitude converging (measured 147.9, 156.1, 158.2
    N/m: changes of 5.5 % and 1.3 %), judged physical and matched to the forcing."""
    _, _, report = smoke
    scene = report["scenes"]["forced"]
    res = scene["resolution"]
    v = [v for v in scene["verdicts"] if v["signal"] == "tangential_force"
         and abs(v["frequency"] - 50.0) < res]
    assert len(v) == 1, [x["frequency"] for x in scene["verdicts"]]
    v = v[0]
    assert v["verdict"] == "physical" and "forced at 50 Hz" in v["match"]
    levels = sorted(v["evidence"]["dt"]["levels"], reverse=True)      # 2, 1, 0.5 ms
    assert [lv[0] for lv in levels] == [2e-3, 1e-3, 5e-4]
    for _, f, _, _ in levels:
        assert f == pytest.approx(50.0, abs=0.1 * res)
    a = [lv[2] for lv in levels]
    assert abs(a[2] - a[1]) < abs(a[1] - a[0])
    assert abs(a[2] - a[1]) < 0.03 * a[2]


@pytest.mark.slow
def test_smoke_study_tells_the_step_from_the_wheel(smoke):
    """The probes' end-of-step velocities alternate from step to step (the sticking tread
    points at rho_inf = 1): a line at the Nyquist frequency 250 Hz of dt = 2 ms that is gone
    at 1 ms, judged to follow dt; the forcing's line is physical. The table and figures are
    written."""
    out, rows, report = smoke
    nyquist = report["scenes"]["forced"]["lines"]["nyquist"]
    assert nyquist == pytest.approx(250.0)
    top = [r for r in rows if float(r["frequency_hz"]) >= peak_verdicts.TOP_BAND * nyquist]
    at_nyquist = [r for r in top if abs(float(r["frequency_hz"]) - nyquist) < 1.0]
    assert len(at_nyquist) == 1 and at_nyquist[0]["verdict"] == "numerical (follows dt)"
    # the rest of the top band: the forcing's harmonics (4 x 50 Hz stays) or the step's
    for r in top:
        assert r["verdict"] == "numerical (follows dt)" or "forced" in r["match"], r
    forced = [r for r in rows if abs(float(r["frequency_hz"]) - 50.0) < 1.0]
    assert len(forced) == 1 and forced[0]["verdict"] == "physical"
    for name in ("spectra_forced.png", "spectrogram_forced.png"):
        assert (out / name).stat().st_size > 10_000


def test_smoke_study_bad_input_is_one_line():
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("starts its own processes")
    proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke", "--set",
                           "loads.axle_force_frequency=-1"], cwd=ROOT, env=SUBPROCESS_ENV,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "loads.axle_force_frequency" in proc.stderr


# -- the settled wheel's modes ---------------------------------------------------------------
def test_stiff_wheel_bounces_at_the_rigid_winkler_frequency():
    """A wheel 10^4 times stiffer than the default (E = 5e10 Pa, no damping) on the default
    bedding: its lowest mode is the rigid bounce on the Winkler springs, k = 2 k_b a (a the
    exact half-width of a circle sunk so far that k_b times the overlap's area carries the
    weight and F_G) and m the annulus's mass: 26.75 Hz. Measured 26.676 Hz on a 1 cm tread and
    26.738 on 5 mm (0.28 % and 0.05 %: the patch's edges on the discrete tread), so 0.5 %. The
    bounce involves no slip, so the friction holding the patch leaves it (1e-6)."""
    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady.rest_modes import rest_modes, settled

    scene = load_scene(None, ["mesh.size=0.02", "mesh.tread_size=0.01",
                              "material.young_modulus=5e10", "material.retardation_time=0"])
    R, r = scene.wheel.outer_radius, scene.wheel.hub_radius
    m = scene.material.density * math.pi * (R * R - r * r)
    weight = scene.loads.axle_load + m * scene.loads.gravity
    kb = scene.bedding.modulus

    def carried(sink):
        a = math.sqrt(R * R - (R - sink) ** 2)
        x = np.linspace(-a, a, 20001)
        return kb * compat.trapezoid(sink - R + np.sqrt(R * R - x * x), x), a

    lo, hi = 1e-7, 0.05
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if carried(mid)[0] < weight else (lo, mid)
    a = carried(lo)[1]
    expected = math.sqrt(2.0 * kb * a / m) / (2.0 * math.pi)
    solver = settled(scene, MPI.COMM_WORLD)
    stuck = [x["frequency_hz"] for x in rest_modes(solver, 3, friction=True)]
    free = [x["frequency_hz"] for x in rest_modes(solver, 3, friction=False)
            if x["frequency_hz"] > 1.0]      # the free patch's near-zero turn is left out
    assert stuck[0] == pytest.approx(expected, rel=5e-3)
    assert free[0] == pytest.approx(stuck[0], rel=1e-6)


# -- verdicts with honest resolution (issue 28) ------------------------------------------------
def _lines(*fs):
    return [{"frequency": f, "amplitude": 1.0} for f in fs]


#: A 0.25 s window (resolution 4 Hz): the reference shows an 8 Hz and a 16 Hz peak; at the
#: finer steps only the 16 Hz line is left (the 8 Hz one vanishes).
ONLY_16 = {"dt": {"parameter": "dt", "reference": 4e-3,
                  "levels": [(4e-3, _lines(8.0, 16.0)), (2e-3, _lines(15.9)),
                             (1e-3, _lines(15.95))]}}


def test_a_vanished_peak_is_not_tracked_as_its_neighbour():
    """The 8 Hz peak is gone at 2 and 1 ms: it vanishes (with dt), and the 16 Hz line, 2
    resolutions away, is not taken for it (the old tolerance, max(2 x 4 Hz, 5 %) = 8 Hz,
    tracked it); the 16 Hz line stays, and on the pitch mode at 16.3 Hz it is physical."""
    res = 4.0
    assert peak_verdicts.tolerance(8.0, res, [16.0]) == pytest.approx(4.0)
    v = peak_verdicts.verdict({"frequency": 8.0, "amplitude": 1.0}, ONLY_16, res,
                              modes={"rest": [16.3]}, nyquist=125.0, others=[16.0])
    assert v["verdict"] == "numerical (vanishes with dt)"
    levels = v["evidence"]["dt"]["levels"]
    assert all(math.isnan(f) for value, f, _, _ in levels if value != 4e-3)
    v = peak_verdicts.verdict({"frequency": 16.0, "amplitude": 1.0}, ONLY_16, res,
                              modes={"rest": [16.3]}, nyquist=125.0, others=[8.0])
    assert v["verdict"] == "physical" and v["evidence"]["dt"]["stays"]


def test_a_match_in_a_crowded_band_is_no_evidence():
    """The vanishing 8 Hz peak on a mode at 8.7 Hz: with three modes (bands of +-4 Hz, the
    8.7 Hz one cut at the low cut, 8 Hz: 4.7 + 8 + 8 Hz of the 8-125 Hz band, 18 %) the match
    counts and it is physical with an amplitude that depends on dt; with 24 modes 5 Hz
    apart, whose bands cover the whole band, the match is no evidence and it is numerical.
    The coverage is reported."""
    res, band = 4.0, (8.0, 125.0)
    sparse = {"rest": [8.7, 40.0, 90.0]}
    assert peak_verdicts.coverage(sparse["rest"], res, band) == pytest.approx(20.7 / 117.0)
    v = peak_verdicts.verdict({"frequency": 8.0, "amplitude": 1.0}, ONLY_16, res,
                              modes=sparse, nyquist=125.0, others=[16.0])
    assert v["verdict"] == "physical (amplitude depends on dt)"
    assert v["coverage"] == pytest.approx(20.7 / 117.0) and v["match_is_evidence"]
    crowded = {"rest": [8.7 + 5.0 * k for k in range(24)]}
    v = peak_verdicts.verdict({"frequency": 8.0, "amplitude": 1.0}, ONLY_16, res,
                              modes=crowded, nyquist=125.0, others=[16.0])
    assert v["coverage"] >= peak_verdicts.COVERAGE_LIMIT and not v["match_is_evidence"]
    assert v["verdict"] == "numerical (vanishes with dt)"


def test_coverage_counts_overlapping_bands_once():
    """Two lines at 10 and 11 Hz, bands +-1 Hz (resolution 1 Hz): the union 9-12 Hz, 3 Hz of
    a 0-30 Hz band (10 %); a line outside the band adds nothing."""
    assert peak_verdicts.coverage([10.0, 11.0, 50.0], 1.0, (0.0, 30.0)) == pytest.approx(0.1)


def test_a_window_too_short_for_the_slowest_mode_is_refused():
    """Segments of 0.25 s (4 Hz) cannot show the 8.7 Hz bounce clear of the low cut (8 Hz)
    and its lobe: refused, naming the segment it needs (3 / 8.7 Hz = 0.345 s); 0.5 s (2 Hz)
    is enough."""
    why = peak_verdicts.refusal(4.0, [16.0, 8.7])
    assert why and "8.7 Hz" in why and "0.345 s" in why and "\n" not in why
    assert peak_verdicts.refusal(2.0, [16.0, 8.7]) is None


def test_the_default_scenes_modes_cover_much_of_its_band():
    """The settled default wheel's modes (stuck and free patch, 24 each, as the study takes
    them; the suite's coarse mesh), matched within max(resolution, 3 %) at the study's
    resolution (segments of half the 0.95 s window: 2.1 Hz) cover more than COVERAGE_LIMIT of
    the band from the low cut to the 250 Hz Nyquist frequency of dt = 2 ms (measured 0.48 on
    the default mesh): a match there is no evidence of its own, and a peak that vanishes is
    not called physical for it. The bounce (~9 Hz) is above three resolutions, so the window
    is not refused; segments of 0.25 s (4 Hz) are."""
    from conftest import COARSE
    from fenics_rolling.scene import load_scene
    from fenics_rolling.steady.rest_modes import rest_modes, settled

    solver = settled(load_scene(None, COARSE), MPI.COMM_WORLD)
    lines = [m["frequency_hz"] for friction in (True, False)
             for m in rest_modes(solver, 24, friction=friction) if m["frequency_hz"] >= 1.0]
    res = 2.0 / 0.95
    covered = peak_verdicts.coverage(lines, res, (peak_verdicts.LOW_CUT * res, 250.0))
    assert peak_verdicts.COVERAGE_LIMIT < covered < 1.0, covered
    assert peak_verdicts.refusal(res, lines) is None
    assert peak_verdicts.refusal(4.0, lines) is not None


def test_the_passing_band_folds_below_nyquist():
    """Lines at 100-200 Hz under a 250 Hz Nyquist frequency show where they are; at 300-400 Hz
    they fold to 100-200 Hz (f -> 500 - f); 200-300 Hz crosses the fold at 250 Hz and shows
    at 200-250 Hz; 450-550 Hz crosses 500 Hz and shows at 0-50 Hz; a range wider than the
    Nyquist frequency covers all of it."""
    fold = vibrations.folded
    assert fold([100.0, 200.0], 250.0) == pytest.approx([100.0, 200.0])
    assert fold([300.0, 400.0], 250.0) == pytest.approx([100.0, 200.0])
    assert fold([200.0, 300.0], 250.0) == pytest.approx([200.0, 250.0])
    assert fold([450.0, 550.0], 250.0) == pytest.approx([0.0, 50.0])
    assert fold([100.0, 700.0], 250.0) == pytest.approx([0.0, 250.0])
