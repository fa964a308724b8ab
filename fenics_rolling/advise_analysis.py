"""The advisor's analysis: error estimates of every candidate configuration from the
calibration runs, the rules that reject some, and the choice (``fenics_rolling.advise``'s
docstring says what each step does). No dolfinx.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from fenics_rolling import study
from fenics_rolling.advise_ladder import doubt, extrapolate, growth, window_doubt, window_start
from fenics_rolling.advise_plan import (COST_NOISE, KIND_WORK, QUANTITIES, STEPS_PER_PERIOD,
                                        TIMING_JITTER, Config, Plan, Target, measure, run_cost)
from fenics_rolling.scene import MODEL_KINDS, Scene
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
