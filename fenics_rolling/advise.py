"""The model advisor: the cheapest model that answers a scene's question to the accuracy asked.

    fenics-rolling advise SCENE.toml --target QUANTITY=TOLERANCE [--target ...] [--out DIR]
        [--force] [--reuse] [--set section.key=value ...] [--calibration-time S] [--jobs N]
        [--fix dim|kind|degree|level ...]

A target is a quantity of the drive (``QUANTITIES``) and a tolerance, relative with a ``%``
(``friction_ratio=1%``) or absolute in the quantity's SI unit (``slip_velocity=1e-3``, m/s).
Each quantity is a number of a run's drive: the time mean over its last quarter (the paper's
F_T, F_N, μ̄ = F_T/F_N, s̄ and the speed; in 3D the lateral force and slip; forces per metre
of width, like the scene's loads), or the axle's travel z̄₁(end) - z̄₁(start of the drive).

**Calibration.** The advisor runs the scene itself, shortened to a calibration drive
(``--calibration-time``, default min(drive, max(0.2 s, the ramp plus three periods of the
slowest mode))) after its full settle, as separate
``fenics-rolling run`` processes (``study.run_case``, serial, one at a time unless ``--jobs``
says more: the costs are compared, so they are best measured alone):

- the nonlinear model, Eq. (5) with the full F (7), on three levels of one joint refinement of
  mesh and step, h and dt times 2, 1 and 1/2 (the scene's own in the middle; the coarse level
  is capped at the largest mesh size the wheel allows, and Richardson's estimate below takes
  the levels' actual ratios);
- the linearised kinds, Eq. (8) (``linear-corotational`` and ``linear``), and the other
  polynomial degree, on the scene's own level;
- for a 3D scene with free sides, the 3D model on the coarse level (the 2D model's error
  against it is the cost of the plane-strain assumption), and for a scene that needs 3D (a
  lateral axle force, which 2D cannot carry) only the 3D model: the coarse and the scene's
  own level, and the co-rotational kind on the coarse one.

**Error estimates.** For each quantity, the nonlinear ladder gives Richardson's extrapolation
Q* and the observed order p (Q_k = Q* + C h_k^p, p solved from the three levels, at most
``ORDER_MAX``; with two levels, or where the differences do not shrink (not yet asymptotic),
p = ``ORDER_ASSUMED``, the order the work-precision and regularisation studies measured for the
friction-dominated quantities, and Q* is that of the two finest levels; ``advise_ladder``). Its
uncertainty u* = |Q* - Q_finest|; a run's estimated error is |Q - Q*| + u*, which bounds the
true error when the extrapolation is at least as close as the finest run. The quantities are
time means over a window of at least three periods of the slowest mode the drive excites
(``--slowest-mode``, default 16 Hz, the default scene's pitch) after the load ramp; the default
calibration drive is lengthened to give it. The errors of the accumulated quantities (z1, the
speed) are scaled by drive / calibration time, to the full drive.

**Cannot tell.** The estimate bounds nothing where the order is not observed, is below
``ORDER_MIN``, the ladder has two levels, a level is less than 1.5 times coarser than the next,
or the window is too short (``advise_ladder.doubt``). A target on such a quantity is marked
met by no candidate: the table says "within, but cannot tell", its notes why, and the
advice is the finest
nonlinear level, with exit status 1. A candidate that was
not run (a linearised kind on another level, 3D on a finer one) adds the model's difference
measured on a level where both ran to the nonlinear level's estimate, and has its cost scaled
from the runs (``predicted`` in advice.json).

**Choice.** Among the candidates that no rule rejects, the cheapest (its predicted wall time
for the scene's full settle and drive, serially: the mesh plus the calibration's time per
simulated second, the JIT compile left out as the calibration did it) whose every estimated
error is within its target; costs within ``COST_NOISE`` of the cheapest (or a calibration
run's ``TIMING_JITTER`` scaled to the full run, if more) count as equal, and
of those the one that is cheaper by construction is taken (``_by_construction``), so that the
choice does not flip with the timing noise. The rules, each a reason in the table: a run that diverged or was warned (a step too
large for the contact, the linear kind's validity angle); the linear kind when the full drive
turns the wheel past its validity angle (``models.validity``); a step that resolves a forced
vibration of the axle (``loads.axle_force_frequency``) with fewer than ``STEPS_PER_PERIOD``
steps; 2D where the scene has a lateral force; 3D where the scene is 2D or its sides are
plane strain (the 2D model is then the same model, ``test_wheel_3d``); an aspect the user holds
with ``--fix`` (the degree, say, for P2 fields in ParaView). The integrator and the solver are
the scene's.

**Outputs** in ``--out`` (default ``results/<scene>-advice``): ``advice.json`` (targets,
calibration cases with their values and costs, Q*, p, u* per quantity, every candidate with
its errors, cost, verdict and reasons, the advice's own wall time), ``advised.toml`` (the scene
with the advised configuration, ready for ``fenics-rolling run``) and ``calibration/<case>/``
(the runs' folders, reused by ``--reuse``). A table goes to the terminal.

Exit status: 0 advised (a candidate meets every target), 1 no candidate meets them, or the
calibration cannot tell (the most accurate one is written, marked so), 2 bad input (one line
on stderr), 3 a calibration run that the estimates need failed. It imports no dolfinx.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import sys
import time
from collections.abc import Sequence

import numpy as np

from fenics_rolling import run_folder, study
from fenics_rolling.advise_ladder import (  # noqa: F401 (the advisor's names)
    ACCUMULATED, ORDER_ASSUMED, ORDER_MAX, ORDER_MIN, SLOWEST_MODE_HZ, WINDOW, doubt,
    extrapolate, growth, window_doubt, window_start)
from fenics_rolling.advise_ladder import calibration_time as default_calibration_time
from fenics_rolling.scene import MODEL_KINDS, Scene, SceneError, load_scene, scene_to_toml
from fenics_rolling.study_measures import time_mean

#: The quantities of a target: unit, and the time-series column (None: the axle's travel).
QUANTITIES = {
    "slip_velocity": ("m/s", "slip_velocity"),
    "tangential_force": ("N/m", "tangential_force"),
    "normal_force": ("N/m", "normal_force"),
    "friction_ratio": ("-", "friction_ratio"),
    "speed": ("m/s", "v1"),
    "z1": ("m", None),
    "lateral_force": ("N/m", "lateral_force"),
    "lateral_slip": ("m/s", "lateral_slip"),
}
#: Forces are reported per metre of width (3D runs write totals: divided by the width).
FORCES = ("tangential_force", "normal_force", "lateral_force")
#: The quantities that only a 3D run has (a scene with a lateral force).
LATERAL = ("lateral_force", "lateral_slip")
#: Mesh and step factors of the calibration ladder, coarse to fine (the scene's is 1).
LADDER = (2.0, 1.0, 0.5)
#: Steps per period of a forced vibration that a step must give.
STEPS_PER_PERIOD = 20
#: The calibration drive when --calibration-time is not given: min(drive_time, this) (s).
CALIBRATION_TIME = 0.2
#: Predicted costs within this fraction of the cheapest are equal: two calibrations of the
#: default scene on a 2-core machine with other work running predicted its own level's run at
#: 15.1 and 18.3 s (21 %). Among them the advisor takes the cheapest by construction.
COST_NOISE = 0.25
#: A calibration run's timing can also jump by a fixed amount (s), whatever its length: five
#: repeats of one 0.5 s run spread by 0.07 s, and one run in fourteen was more than 0.15 s
#: slower. Scaled to the full run, it widens the band where calibration runs are short.
TIMING_JITTER = 0.25
#: The kinds by their work per step, least first.
KIND_WORK = ("linear", "linear-corotational", "nonlinear")
#: Exit statuses.
ADVISED, NOT_MET, BAD_INPUT, FAILED = 0, 1, 2, 3


class AdviceError(ValueError):
    """Bad input to the advisor: one line, exit status 2."""


@dataclasses.dataclass(frozen=True)
class Target:
    """A quantity and its tolerance, relative (a fraction of |Q*|) or absolute (SI)."""

    quantity: str
    tolerance: float
    relative: bool

    @classmethod
    def parse(cls, text: str) -> "Target":
        """``quantity=2%`` (relative) or ``quantity=1e-3`` (absolute, the quantity's unit)."""
        name, sep, value = text.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or name not in QUANTITIES:
            raise AdviceError(f"--target {text!r}: the quantity must be one of "
                              f"{', '.join(QUANTITIES)}, as quantity=tolerance")
        relative = value.endswith("%")
        try:
            number = float(value[:-1] if relative else value)
        except ValueError:
            number = math.nan
        if not (math.isfinite(number) and number > 0.0):
            raise AdviceError(f"--target {text!r}: the tolerance must be a number > 0, "
                              "relative with % (2%) or absolute in "
                              f"{QUANTITIES[name][0]} (1e-3)")
        return cls(name, number / 100.0 if relative else number, relative)

    def allowed(self, reference: float) -> float:
        """The allowed error (the quantity's unit) about the reference value."""
        return self.tolerance * abs(reference) if self.relative else self.tolerance

    def __str__(self) -> str:
        return (f"{self.quantity}={self.tolerance * 100:g}%" if self.relative
                else f"{self.quantity}={self.tolerance:g} {QUANTITIES[self.quantity][0]}")


# -- measuring a run ---------------------------------------------------------------------------
def measure(case: study.Case, width: float, ramp: float = 0.0,
            slowest_hz: float = SLOWEST_MODE_HZ) -> dict[str, float]:
    """The quantities of a finished run (nan where it did not finish): time means over the
    drive's last ``WINDOW``, or its last periods of the slowest mode, after the ramp
    (``advise_ladder.window_start``), forces divided by ``width`` (the run's own basis: 1 in
    2D)."""
    values = {}
    tau, _ = case.drive("t") if case.completed else (np.zeros(0), None)
    if len(tau) < 2:
        return dict.fromkeys(QUANTITIES, math.nan)
    end = float(tau[-1])
    for name, (_, column) in QUANTITIES.items():
        if column is None:
            z1 = case.drive("z1")[1]
            values[name] = float(z1[-1] - z1[0])
            continue
        if column not in case.series:            # a 2D run's lateral quantities
            values[name] = math.nan
            continue
        start = window_start(end, ramp, slowest_hz)
        value = time_mean(tau, case.drive(column)[1], start, end)
        values[name] = value / width if name in FORCES else value
    return values


def run_cost(case: study.Case, simulated: float, target: float) -> tuple[float, float]:
    """(seconds per simulated second, predicted wall time of ``target`` simulated seconds) of
    a run that simulated ``simulated`` s: its mesh, plus its time stepping scaled by the
    simulated time (JIT and set-up left out: the calibration compiled the forms)."""
    total = case.timing("total")
    mesh = case.timing("mesh")
    rate = (total - mesh - case.timing("jit_and_setup")) / simulated
    return rate, mesh + rate * target


# -- the plan ----------------------------------------------------------------------------------
@dataclasses.dataclass
class Config:
    """One configuration: dimension, model kind, degree and level (mesh and step factor)."""

    dim: int
    kind: str
    degree: int
    factor: float

    @property
    def name(self) -> str:
        return f"{self.dim}d-{self.kind}-p{self.degree}-x{self.factor:g}"


class Plan:
    """The calibration cases of a scene and the overrides of every configuration."""

    def __init__(self, scene: Scene, calibration_time: float,
                 slowest_hz: float = SLOWEST_MODE_HZ):
        self.scene, self.calibration_time = scene, calibration_time
        self.slowest_hz = slowest_hz
        w, mesh, loads = scene.wheel, scene.mesh, scene.loads
        self.max_size = 0.5 * (w.outer_radius - w.hub_radius)
        self.lateral = loads.lateral_force != 0.0
        self.free_3d = mesh.dim == 3 and scene.model.sides == "free"
        # the nonlinear ladder's factors, the coarse one capped at the largest mesh allowed
        # (none coarser where the scene's mesh is that already); 3D (a lateral force): the
        # two coarsest
        coarse = min(LADDER[0], self.max_size / mesh.size)
        self.factors = [coarse, *LADDER[1:]] if coarse > 1.0 + 1e-9 else list(LADDER[1:])
        if self.lateral:
            self.factors = self.factors[:2]
        self.dim = 3 if self.lateral else 2
        self.other_degree = 1 if mesh.degree == 2 else 2

    def overrides(self, config: Config, calibration: bool = True) -> list[str]:
        """The --set overrides of a configuration (the calibration drive's or the full)."""
        sc = self.scene
        f = config.factor
        # Python floats: numpy 2's repr of its scalars ("np.float64(...)") is no --set value
        size = float(min(sc.mesh.size * f, self.max_size))  # the cap, to the last digit
        dt = float(sc.time.dt * f)
        items = [f"mesh.dim={config.dim}", f"model.kind={config.kind}",
                 f"mesh.degree={config.degree}", f"mesh.size={size!r}", f"time.dt={dt!r}",
                 f"time.dt_min={float(min(sc.time.dt_min, dt))!r}"]
        if sc.mesh.tread_size != "auto":
            items.append(f"mesh.tread_size={float(min(sc.mesh.tread_size * f, size))!r}")
        if config.dim == 2 and sc.mesh.dim == 3:
            items.append("model.sides=free")
        if config.dim == 3 and sc.mesh.dim == 3:
            items.append(f"model.sides={sc.model.sides}")
        if calibration:
            items += [f"time.drive_time={float(self.calibration_time)!r}", "output.probes=[]",
                      "output.checkpoint_every=0"]
        return items

    def cases(self) -> dict[str, Config]:
        """The calibration cases by name."""
        d0 = self.scene.mesh.degree
        own = 1.0
        cases = {}
        if self.lateral:
            for f in self.factors:
                cases[Config(3, "nonlinear", d0, f).name] = Config(3, "nonlinear", d0, f)
            c = Config(3, "linear-corotational", d0, self.factors[0])
            cases[c.name] = c
            return cases
        for f in self.factors:
            c = Config(2, "nonlinear", d0, f)
            cases[c.name] = c
        for kind in MODEL_KINDS[1:]:
            c = Config(2, kind, d0, own)
            cases[c.name] = c
        c = Config(2, "nonlinear", self.other_degree, own)
        cases[c.name] = c
        if self.free_3d:
            c = Config(3, "nonlinear", d0, self.factors[0])
            cases[c.name] = c
        return cases


# -- the advice --------------------------------------------------------------------------------
#: How the linear kind's validity warning begins (``models.validity``).
VALIDITY_WARNING = "model.kind = 'linear':"
#: What ``--fix`` can hold at the scene's own value.
FIXABLE = ("dim", "kind", "degree", "level")


def analyse(plan: Plan, cases: dict[str, study.Case], targets: Sequence[Target],
            fixed: Sequence[str] = ()) -> dict:
    """The estimates, candidates and choice from the calibration ``cases`` (see the module's
    docstring), the aspects ``fixed`` (of ``FIXABLE``) held at the scene's own; raises
    RuntimeError where a run the estimates need failed."""
    sc = plan.scene
    configs = plan.cases()
    simulated = sc.time.settle_time + plan.calibration_time
    full = sc.time.settle_time + sc.time.drive_time
    runs = {}
    for name, config in configs.items():
        case = cases[name]
        width = sc.wheel.width if config.dim == 3 else 1.0
        rate, wall = (run_cost(case, simulated, full) if case.completed
                      else (math.nan, math.nan))
        runs[name] = dict(config=dataclasses.asdict(config), status=case.status,
                          values=measure(case, width, sc.loads.ramp_time, plan.slowest_hz),
                          seconds_per_simulated_second=rate,
                          predicted_wall_time=wall, calibration_wall_time=case.timing("total"),
                          warnings=list(case.summary.get("warnings", [])),
                          validity_angle=case.summary.get("validity_angle"),
                          error=None if case.completed else case.last_error)
    dim, d0 = plan.dim, sc.mesh.degree
    ladder = [Config(dim, "nonlinear", d0, f).name for f in plan.factors]
    failed = [n for n in ladder if runs[n]["status"] != "completed"]
    if failed:
        raise RuntimeError(f"calibration case {failed[0]} {runs[failed[0]]['status']}: "
                           f"{runs[failed[0]]['error']}")
    h = [configs[n].factor for n in ladder]
    reference = {}
    short = window_doubt(plan.calibration_time, sc.loads.ramp_time, plan.slowest_hz)
    for q in QUANTITIES:
        values = [runs[n]["values"][q] for n in ladder]
        star, p, u, observed = extrapolate(h, values)
        reference[q] = dict(value=star, order=p, observed=observed, uncertainty=u,
                            doubt=doubt(h, values, short),
                            growth=growth(q, sc.time.drive_time, plan.calibration_time))

    def estimate(values: dict) -> dict:
        return {q: abs(values[q] - reference[q]["value"]) + reference[q]["uncertainty"]
                for q in QUANTITIES}

    candidates = []

    def add(config: Config, errors: dict, wall: float, measured: bool, reasons: list[str]):
        candidates.append(_candidate(config, errors, wall, measured, reasons))

    nonlinear = {configs[n].factor: runs[n] for n in ladder}
    ladder_errors = {f: estimate(run["values"]) for f, run in nonlinear.items()}
    own = nonlinear[1.0]
    rotation = _full_rotation(cases[Config(dim, "nonlinear", d0, 1.0).name], sc,
                              plan.calibration_time)
    for factor, run in nonlinear.items():
        config = Config(dim, "nonlinear", d0, factor)
        add(config, ladder_errors[factor], run["predicted_wall_time"], True,
            _rules(plan, config, run))
    # the other kinds: measured on one level, predicted on the others
    kinds = ([("linear-corotational", plan.factors[0])] if plan.lateral else
             [(kind, 1.0) for kind in MODEL_KINDS[1:]])
    for kind, at in kinds:
        run = runs[Config(dim, kind, d0, at).name]
        if run["status"] != "completed":
            add(Config(dim, kind, d0, at), dict.fromkeys(QUANTITIES, math.nan), math.nan, True,
                [f"its calibration run {run['status']}: {run['error']}"])
            continue
        shift = {q: abs(run["values"][q] - nonlinear[at]["values"][q]) for q in QUANTITIES}
        ratio = run["seconds_per_simulated_second"] / nonlinear[at]["seconds_per_simulated_second"]
        for factor, nl in nonlinear.items():
            config = Config(dim, kind, d0, factor)
            measured = factor == at
            errors = (estimate(run["values"]) if measured else
                      {q: ladder_errors[factor][q] + shift[q] for q in QUANTITIES})
            wall = (run["predicted_wall_time"] if measured
                    else nl["predicted_wall_time"] * ratio)
            reasons = _rules(plan, config, run if measured else nl)
            if kind == "linear":
                reasons += _validity(run, rotation)
            add(config, errors, wall, measured, reasons)
    if not plan.lateral:
        run = runs[Config(2, "nonlinear", plan.other_degree, 1.0).name]
        config = Config(2, "nonlinear", plan.other_degree, 1.0)
        if run["status"] == "completed":
            add(config, estimate(run["values"]), run["predicted_wall_time"], True,
                _rules(plan, config, run))
        else:
            add(config, dict.fromkeys(QUANTITIES, math.nan), math.nan, True,
                [f"its calibration run {run['status']}: {run['error']}"])
    _dimension(plan, runs, candidates, nonlinear, ladder_errors)
    own_config = dict(dim=sc.mesh.dim, kind=sc.model.kind, degree=d0, level=1.0)
    for c in candidates:
        config = dict(c["config"], level=c["config"]["factor"])
        for aspect in fixed:
            if config[aspect] not in ("any", own_config[aspect]):
                c["reasons"].append(f"the scene's {aspect} is held (--fix {aspect})")
    for c in candidates:           # accumulated quantities: to the full drive
        c["errors"] = {q: e * reference[q]["growth"] for q, e in c["errors"].items()}
        c["allowed"] = {t.quantity: t.allowed(reference[t.quantity]["value"]) for t in targets}
        c["within"] = all(c["errors"][t.quantity] <= c["allowed"][t.quantity] for t in targets)
        c["cannot_tell"] = sorted({reference[t.quantity]["doubt"] for t in targets
                                   if reference[t.quantity]["doubt"]})
        c["meets"] = c["within"] and not c["cannot_tell"]
    eligible = [c for c in candidates if not c["reasons"] and math.isfinite(
        c["predicted_wall_time"])]
    meeting = [c for c in eligible if c["meets"]]
    if meeting:
        cheapest = min(c["predicted_wall_time"] for c in meeting)
        band = max(COST_NOISE * cheapest, TIMING_JITTER * full / simulated)
        near = [c for c in meeting if c["predicted_wall_time"] <= cheapest + band]
        chosen, met = min(near, key=_by_construction), True
    else:
        def worst(c):
            return max(c["errors"][t.quantity] / c["allowed"][t.quantity] for t in targets)
        pool = eligible or [c for c in candidates if c["config"]["kind"] != "any"
                            and all(math.isfinite(c["errors"][t.quantity]) for t in targets)]
        if not pool:
            raise RuntimeError("no calibration run of a candidate completed")
        # where the ladder cannot vouch for its estimates, the most accurate by construction:
        # the finest nonlinear level (of the scene's degree and dimension) that no rule rejects
        finest_ladder = [c for c in pool if c["config"]["kind"] == "nonlinear"
                         and c["config"]["degree"] == d0 and c["config"]["dim"] == dim]
        doubtful = any(reference[t.quantity]["doubt"] for t in targets)
        chosen = (min(finest_ladder, key=lambda c: c["config"]["factor"])
                  if doubtful and finest_ladder else min(pool, key=worst))
        met = False
    finest = max(r["predicted_wall_time"] for r in nonlinear.values())
    untold = {str(t): reference[t.quantity]["doubt"] for t in targets
              if reference[t.quantity]["doubt"]}
    notes = [f"{t}: cannot tell whether any candidate meets it: {why}"
             for t, why in untold.items()]
    notes += [f"{q}: accumulates over the drive; its estimated errors are scaled by "
              f"drive / calibration = {reference[q]['growth']:.3g} (assumed: the error grows "
              "at most linearly with the drive's time)"
              for q in sorted({t.quantity for t in targets}) if reference[q]["growth"] > 1.0]
    notes += [f"{t}: the quantity's value {reference[t.quantity]['value']:.3g} is not resolved "
             f"by the calibration (its uncertainty {reference[t.quantity]['uncertainty']:.3g} "
             "is as large); give an absolute tolerance"
             for t in targets if t.relative and not abs(reference[t.quantity]["value"])
             > reference[t.quantity]["uncertainty"]]
    return dict(targets=[dict(quantity=t.quantity, tolerance=t.tolerance, relative=t.relative,
                              text=str(t)) for t in targets],
                calibration=dict(time=plan.calibration_time, cases=runs,
                                 wall_time=sum(r["calibration_wall_time"] for r in runs.values()
                                               if math.isfinite(r["calibration_wall_time"]))),
                reference=reference, candidates=candidates, advised=chosen["name"], met=met,
                cannot_tell=untold, slowest_mode_hz=plan.slowest_hz,
                window=[window_start(plan.calibration_time, sc.loads.ramp_time,
                                     plan.slowest_hz), plan.calibration_time],
                notes=notes,
                full_rotation=rotation, own_level_wall_time=own["predicted_wall_time"],
                finest_wall_time=finest)


def _by_construction(c: dict) -> tuple:
    """The order of candidates whose measured costs are within ``COST_NOISE``: the one that
    does less work a step by construction first (a coarser level, a lower degree, a
    linearised kind: Eq. (8)'s stored matrices, 2D), then the measured cost."""
    config = c["config"]
    return (-config["factor"], config["degree"], KIND_WORK.index(config["kind"]),
            config["dim"], c["predicted_wall_time"])


def _full_rotation(case: study.Case, scene: Scene, calibration_time: float) -> float:
    """The wheel's rotation over the full drive (rad), extrapolated from a calibration run:
    its rotation so far plus its last rate of turning over the rest of the drive."""
    tau, alpha = case.drive("alpha")
    omega = case.drive("omega")[1]
    if len(tau) < 2:
        return math.nan
    rest = max(scene.time.drive_time - calibration_time, 0.0)
    return float(abs(alpha[-1] - alpha[0]) + abs(omega[-1]) * rest)


def _rules(plan: Plan, config: Config, run: dict) -> list[str]:
    """The reasons that rule a configuration out whatever its errors."""
    sc = plan.scene
    reasons = []
    if run["status"] != "completed":
        reasons.append(f"its calibration run {run['status']}: {run['error']}")
    for warning in run["warnings"]:
        if not warning.startswith(VALIDITY_WARNING):     # the linear kind's: _validity
            reasons.append(f"warned: {warning}")
    f = sc.loads.axle_force_frequency
    if sc.loads.axle_force_amplitude != 0.0 and f > 0.0:
        dt = sc.time.dt * config.factor
        if dt > 1.0 / (STEPS_PER_PERIOD * f):
            reasons.append(f"dt = {dt:.3g} s resolves the axle's forced vibration at {f:g} Hz "
                           f"with fewer than {STEPS_PER_PERIOD} steps a period")
    return reasons


def _validity(run: dict, rotation: float) -> list[str]:
    """The linear kind's validity angle against the full drive's rotation."""
    angle = run.get("validity_angle")
    if angle is not None and math.isfinite(rotation) and rotation > angle:
        return [f"the full drive turns the wheel by {rotation:.3g} rad, past the linear kind's "
                f"validity angle {angle:.3g} rad (models.validity)"]
    return [f"warned: {w}" for w in run["warnings"] if w.startswith(VALIDITY_WARNING)]


def _candidate(config: Config | dict, errors: dict, wall: float, measured: bool,
               reasons: list[str], name: str | None = None) -> dict:
    """A candidate of the advice: its configuration, estimated errors, predicted wall time,
    whether it was run (else ``predicted``), and the reasons that rule it out."""
    return dict(config=config if isinstance(config, dict) else dataclasses.asdict(config),
                name=name or config.name, errors=errors, predicted_wall_time=wall,
                measured=measured, reasons=reasons)


def _dimension(plan: Plan, runs: dict, candidates: list, nonlinear: dict,
               ladder_errors: dict) -> None:
    """The other dimension's candidates and their reasons (see the module's docstring);
    ``ladder_errors``: the nonlinear ladder's estimates by level."""
    sc = plan.scene
    d0 = sc.mesh.degree

    def ruled_out(dim: int, why: str) -> None:       # a dimension, at every level and kind
        candidates.append(_candidate(dict(dim=dim, kind="any", degree="any", factor="any"),
                                     dict.fromkeys(QUANTITIES, math.nan), math.nan, False,
                                     [why], name=f"{dim}d-any"))

    if plan.lateral:
        force = sc.loads.lateral_force / sc.width            # per metre of width
        ruled_out(2, f"the scene has a lateral axle force ({force:g} N/m), which 2D cannot "
                     "carry")
        return
    if not plan.free_3d:
        ruled_out(3, "3D not needed: " + (
            "the scene is 2D, with no lateral force; plane strain is its model"
            if sc.mesh.dim == 2 else "the scene's sides are plane strain, and the 2D model "
            "is then the same model (test_plane_strain_slice_reproduces_the_2d_model)"))
        return
    # free sides: the 2D model's cost of plane strain, measured on the coarse level
    coarse = plan.factors[0]
    solid = runs[Config(3, "nonlinear", d0, coarse).name]
    if solid["status"] != "completed":
        shift = dict.fromkeys(QUANTITIES, math.inf)
    else:
        shift = {q: abs(solid["values"][q] - nonlinear[coarse]["values"][q]) for q in QUANTITIES}
    for c in candidates:
        if c["config"]["dim"] == 2:
            c["errors"] = {q: c["errors"][q] + shift[q] for q in QUANTITIES}
            c["plane_strain_error"] = shift
    ratio = solid["seconds_per_simulated_second"] / nonlinear[coarse][
        "seconds_per_simulated_second"]
    for factor, nl in nonlinear.items():
        # the in-plane discretisation error taken as the 2D ladder's; the cost grows with the
        # third dimension's refinement as well (one more factor of 1/factor per level)
        wall = nl["predicted_wall_time"] * ratio * (coarse / factor)
        candidates.append(_candidate(Config(3, "nonlinear", d0, factor), ladder_errors[factor],
                                     wall, factor == coarse, []))


# -- the command -------------------------------------------------------------------------------
class _Parser(study.Parser):
    def error(self, message: str):        # one line, exit 2, no usage dump
        raise AdviceError(message)


def _parser() -> _Parser:
    parser = _Parser(prog="fenics-rolling advise",
                     description="The cheapest model that meets accuracy targets on a scene.")
    parser.add_argument("scene", nargs="?", help="scene file (the embedded default without)")
    parser.add_argument("--target", action="append", default=[], metavar="QUANTITY=TOL",
                        help=f"quantity ({', '.join(QUANTITIES)}) and tolerance: 2%% relative "
                             "or 1e-3 absolute (SI); repeatable, at least one")
    parser.add_argument("--out", help="output folder (default results/<scene>-advice)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument("--reuse", action="store_true",
                        help="reuse the calibration runs in --out that match their scene")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="an override of the scene (repeatable)")
    parser.add_argument("--calibration-time", type=float, default=None,
                        help=f"the calibration runs' drive (s; default min(drive, "
                             f"{CALIBRATION_TIME:g}))")
    parser.add_argument("--slowest-mode", type=float, default=SLOWEST_MODE_HZ,
                        help="the slowest mode the drive excites (Hz; default "
                             f"{SLOWEST_MODE_HZ:g}, the default scene's pitch): the averaging "
                             "window spans 3 of its periods")
    parser.add_argument("--jobs", type=int, default=1,
                        help="calibration runs at a time (serial each; default 1: more share "
                             "the cores, and the costs compared are then measured under "
                             "contention)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per run")
    parser.add_argument("--fix", action="append", default=[], choices=FIXABLE,
                        help="hold the scene's own dim, kind, degree or level (mesh and step); "
                             "repeatable")
    return parser


def _say(message: str = "") -> None:
    print(message, flush=True)


def reusable(folder: pathlib.Path, scene: Scene) -> bool:
    """Whether a calibration folder holds a completed run of exactly ``scene``."""
    meta = run_folder.read_json(folder / run_folder.SUMMARY)
    if meta.get("status") != "completed" or "scene" not in meta:
        return False
    try:
        return load_scene(None, data=meta["scene"]) == scene
    except SceneError:
        return False


def main(argv: Sequence[str] | None = None) -> int:
    start = time.perf_counter()
    try:
        args = _parser().parse_args(argv)
        if not args.target:
            raise AdviceError("give at least one --target QUANTITY=TOLERANCE, e.g. "
                              "--target friction_ratio=1%")
        targets = [Target.parse(text) for text in args.target]
        if len({t.quantity for t in targets}) < len(targets):
            raise AdviceError(f"--target: each quantity once ({', '.join(args.target)})")
        if args.jobs < 1:
            raise AdviceError(f"--jobs {args.jobs}: must be >= 1")
        if args.timeout is not None and not args.timeout > 0:
            raise AdviceError(f"--timeout {args.timeout:g}: must be > 0")
        try:
            scene = load_scene(args.scene, args.set, notes=[])
        except SceneError as err:
            raise AdviceError(f"scene error: {err}") from None
        drive = scene.time.drive_time
        if not (math.isfinite(args.slowest_mode) and args.slowest_mode > 0.0):
            raise AdviceError(f"--slowest-mode {args.slowest_mode:g}: must be a frequency "
                              "> 0 (Hz)")
        ct = (default_calibration_time(drive, scene.loads.ramp_time, CALIBRATION_TIME,
                                       args.slowest_mode)
              if args.calibration_time is None else args.calibration_time)
        if not (math.isfinite(ct) and 0.0 < ct <= drive):
            raise AdviceError(f"--calibration-time {ct:g}: must be > 0 and <= time.drive_time "
                              f"({drive:g} s)" if args.calibration_time is not None else
                              "time.drive_time = 0: the advice needs a drive to measure")
        plan = Plan(scene, ct, args.slowest_mode)
        for t in targets:
            if t.quantity in LATERAL and not plan.lateral:
                raise AdviceError(f"--target {t}: {t.quantity} is the lateral motion's, and "
                                  "the scene has no lateral force (loads.lateral_force = 0)")
        configs = plan.cases()
        scenes = {}
        for name, config in configs.items():
            try:
                scenes[name] = load_scene(args.scene, study.case_overrides(
                    [*args.set, *plan.overrides(config)]), notes=[])
            except SceneError as err:
                raise AdviceError(f"scene error: calibration case {name}: {err}") from None
        stem = os.path.splitext(os.path.basename(args.scene))[0] if args.scene else "default"
        out = pathlib.Path(args.out or os.path.join("results", f"{stem}-advice"))
        if not args.reuse:
            try:
                study.prepare_folder(out, args.force, owned=("calibration",))
            except run_folder.FolderError as err:
                raise AdviceError(f"{err} (or --reuse to reuse its runs)") from None
    except AdviceError as err:
        print(f"fenics-rolling advise: {err}", file=sys.stderr)
        return BAD_INPUT
    root = out / "calibration"
    reused = {n for n in configs if args.reuse and reusable(root / n, scenes[n])}
    todo = {n: [*args.set, *plan.overrides(c)] for n, c in configs.items() if n not in reused}
    _say(f"fenics-rolling advise: {len(configs)} calibration runs of "
         f"{args.scene or 'the default scene'} (settle {scene.time.settle_time:g} s, drive "
         f"{ct:g} s of {drive:g} s), {len(reused)} reused, {args.jobs} at a time")
    cases = {n: study.read_case([], root / n) for n in reused}
    # the most expensive first (the finest level), so that the pool ends together
    order = sorted(todo, key=lambda n: configs[n].factor)
    ran = study.run_all({n: todo[n] for n in order}, root, jobs=args.jobs,
                        timeout=args.timeout, scene=args.scene, width=34)
    cases.update(ran)
    try:
        advice = analyse(plan, cases, targets, args.fix)
    except RuntimeError as err:
        print(f"fenics-rolling advise: {err}", file=sys.stderr)
        return FAILED
    advice["advice_wall_time"] = time.perf_counter() - start
    advice["reused"] = len(reused)
    advice["scene"] = args.scene or "<embedded default>"
    advice["overrides"] = list(args.set)
    chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
    config = Config(**chosen["config"])
    advice["advised_overrides"] = plan.overrides(config, calibration=False)
    advised = load_scene(args.scene, [*args.set, *advice["advised_overrides"]], notes=[])
    (out / "advice.json").write_text(json.dumps(study.finite(advice), indent=1) + "\n")
    header = (f"# advised by fenics-rolling advise for {', '.join(map(str, targets))} on "
              f"{advice['scene']}: {config.name}\n# ({_status(advice)}"
              f"; predicted {chosen['predicted_wall_time']:.3g} s serially; advice.json)\n")
    (out / "advised.toml").write_text(header + scene_to_toml(advised))
    _table(advice, targets)
    _say(f"fenics-rolling advise: advice.json and advised.toml in {out}/")
    return ADVISED if advice["met"] else NOT_MET


def _table(advice: dict, targets: Sequence[Target]) -> None:
    """The candidates, their estimated errors (with the share of the allowed error), predicted
    cost and verdict, then the choice and the advice's own cost."""
    # an accumulated quantity's errors are scaled to the full drive: its head says by what
    heads = [(str(t) + (f" x{g:.3g}" if (g := advice["reference"][t.quantity]["growth"]) > 1.0
                        else ""))[:26] for t in targets]
    _say()
    _say(f" {'candidate':<31s}" + "".join(f"{h:>28s}" for h in heads)
         + f"{'run (s)':>10s}  {'how':<9s}  verdict")
    for c in sorted(advice["candidates"], key=lambda c: (bool(c["reasons"]),
                                                         _nan_last(c["predicted_wall_time"]))):
        cells = []
        for t in targets:
            err, allowed = c["errors"][t.quantity], c["allowed"][t.quantity]
            cells.append(f"{err:10.3g} ({err / allowed:6.2f} x tol)" if math.isfinite(err)
                         else f"{'-':>28s}")
        verdict = ("rejected: " + "; ".join(c["reasons"]) if c["reasons"] else
                   "meets" if c["meets"] else
                   "within, but cannot tell (note)" if c["within"] else "misses")
        mark = "*" if c["name"] == advice["advised"] else " "
        how = "run" if c["measured"] else "predicted" if c["config"]["kind"] != "any" else ""
        _say(f"{mark}{c['name']:<31s}" + "".join(f"{x:>28s}" for x in cells)
             + f"{c['predicted_wall_time']:10.3g}  {how:<9s}  {verdict}")
    chosen = next(c for c in advice["candidates"] if c["name"] == advice["advised"])
    wall = chosen["predicted_wall_time"]
    _say()
    _say(f"advised: {advice['advised']}"
         + ("" if advice["met"] else f" ({_status(advice)})")
         + f"; its full run {wall:.3g} s serially (predicted), "
         f"{wall / advice['finest_wall_time']:.2g} of the finest calibration level's "
         f"{advice['finest_wall_time']:.3g} s; the scene's own configuration "
         f"{advice['own_level_wall_time']:.3g} s")
    for note in advice["notes"]:
        _say(f"note: {note}")
    calibration = advice["calibration"]["wall_time"]
    reused = advice.get("reused", 0)
    _say(f"the advice's own cost: its calibration runs took {calibration:.0f} s in all, "
         f"{calibration / wall:.1f} times the advised run"
         + (f"; {reused} of them were reused, and this advice took "
            f"{advice['advice_wall_time']:.0f} s" if reused else
            f"; the advice took {advice['advice_wall_time']:.0f} s of wall time"))


def _nan_last(value: float) -> float:
    return value if math.isfinite(value) else math.inf


def _status(advice: dict) -> str:
    """The advice's verdict in a few words."""
    if advice["met"]:
        return "meets every target"
    if advice.get("cannot_tell"):
        return ("CANNOT TELL whether a candidate meets "
                + ", ".join(advice["cannot_tell"]) + ": the most accurate candidate")
    return "MEETS NOT EVERY TARGET: the most accurate candidate"
