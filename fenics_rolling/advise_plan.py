"""The advisor's targets, measures and calibration plan (``fenics_rolling.advise``).

``Target`` (a quantity and its tolerance), ``measure`` (a run's quantities: time means over
the drive's window, the axle's travel), ``run_cost`` (a run's cost, scaled to the full scene),
``Config`` (a model configuration: dimension, kind, degree, level) and ``Plan`` (the
calibration cases of a scene and their scenes). No dolfinx.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fenics_rolling import study
from fenics_rolling.advise_ladder import SLOWEST_MODE_HZ, window_start
from fenics_rolling.scene import MODEL_KINDS, Scene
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
