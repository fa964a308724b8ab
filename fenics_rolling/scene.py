"""Scene description of a rolling-wheel simulation: TOML file -> validated frozen dataclasses.

A scene is a TOML file with the sections ``wheel``, ``mesh``, ``material``, ``bedding``,
``friction``, ``loads``, ``time``, ``model``, ``output`` and ``solver``. Any key missing from a
user's file takes the value of the embedded default scene (``fenics_rolling/scenes/default.toml``).
SI units are used everywhere. The y axis points up, the wheel rolls in the x direction and its axle
is the z axis. With ``mesh.dim = 2`` the model is plane strain and forces, masses and moments are
per metre of width; with ``mesh.dim = 3`` the wheel is a tyre of ``wheel.width`` (from z = -w/2 to
w/2) and they are totals (N, kg, N m).

Every value is checked when the dataclasses are built; an invalid value raises `SceneError` with a
one-line message naming the full key, the offending value and what is allowed, e.g.
``material.poisson_ratio = 0.5: must be in (-1, 0.5)``.

Example:
    >>> scene = load_scene(None, ["time.dt=1e-3", "model.kind=nonlinear"])
    >>> scene.time.dt
    0.001
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib.resources
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "SceneError",
    "Wheel",
    "Mesh",
    "Material",
    "Bedding",
    "Friction",
    "Loads",
    "Time",
    "Model",
    "Output",
    "Solver",
    "Scene",
    "load_scene",
    "scene_to_dict",
    "scene_to_toml",
]

#: Tolerance (m) on the annulus test of the output probes.
PROBE_TOLERANCE = 1e-9


class SceneError(ValueError):
    """Invalid scene: a one-line message naming the key, the value and what is allowed."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split("\n")))


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _unit(unit: str) -> Any:
    """A required dataclass field carrying its SI unit in the metadata (``"-"``: dimensionless)."""
    return field(metadata={"unit": unit})


def _fmt(value: object) -> str:
    """Format an offending value for a message (``repr``; tuples shown as TOML-like lists)."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(item) for item in value) + "]"
    return repr(value)


def _num(value: float) -> str:
    """Format a derived number (a bound, a centre, ...) compactly for a message."""
    return format(value, ".10g")


def _fail(name: str, value: object, allowed: str) -> NoReturn:
    """Raise `SceneError` as ``name = value: allowed``."""
    raise SceneError(f"{name} = {_fmt(value)}: {allowed}")


def _to_float(name: str, value: object) -> float:
    """Return ``value`` as a finite float; ints are accepted, bools and everything else are not."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(name, value, "must be a number")
    try:
        result = float(value)
    except OverflowError:
        _fail(name, value, "must be a finite number")
    if not math.isfinite(result):
        _fail(name, value, "must be a finite number")
    return result


def _bounds_text(
    gt: float | None, ge: float | None, lt: float | None, le: float | None
) -> str:
    """Describe the allowed range, e.g. ``must be > 0`` or ``must be in (-1, 0.5)``."""
    low = gt if gt is not None else ge
    high = lt if lt is not None else le
    if low is not None and high is not None:
        left = "(" if gt is not None else "["
        right = ")" if lt is not None else "]"
        return f"must be in {left}{_num(low)}, {_num(high)}{right}"
    if gt is not None:
        return f"must be > {_num(gt)}"
    if ge is not None:
        return f"must be >= {_num(ge)}"
    if lt is not None:
        return f"must be < {_num(lt)}"
    assert le is not None
    return f"must be <= {_num(le)}"


def _check_range(
    name: str,
    value: float,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> None:
    """Raise `SceneError` unless ``value`` satisfies all the given bounds."""
    ok = (
        (gt is None or value > gt)
        and (ge is None or value >= ge)
        and (lt is None or value < lt)
        and (le is None or value <= le)
    )
    if not ok:
        _fail(name, value, _bounds_text(gt, ge, lt, le))


def _choices_text(choices: Sequence[object]) -> str:
    """Describe a set of allowed values, e.g. ``must be one of 'a', 'b'``."""
    if len(choices) == 1:
        return f"must be {_fmt(choices[0])}"
    return "must be one of " + ", ".join(_fmt(choice) for choice in choices)


class _Checker:
    """Coerces and checks the fields of one frozen section dataclass in its ``__post_init__``."""

    def __init__(self, obj: object, section: str) -> None:
        self._obj = obj
        self._section = section

    def name(self, key: str) -> str:
        """Full key name ``section.key``."""
        return f"{self._section}.{key}"

    def _set(self, key: str, value: object) -> None:
        object.__setattr__(self._obj, key, value)

    def real(
        self,
        key: str,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
    ) -> float:
        """Coerce field ``key`` to a finite float in the given range and return it."""
        value = _to_float(self.name(key), getattr(self._obj, key))
        _check_range(self.name(key), value, gt, ge, lt, le)
        self._set(key, value)
        return value

    def integer(
        self, key: str, *, ge: int | None = None, choices: Sequence[int] | None = None
    ) -> int:
        """Check that field ``key`` is an int (not a bool, not a float) within range/choices."""
        value = getattr(self._obj, key)
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(self.name(key), value, "must be an integer")
        if choices is not None and value not in choices:
            _fail(self.name(key), value, _choices_text(choices))
        _check_range(self.name(key), value, ge=ge)
        return value

    def choice(self, key: str, choices: Sequence[str]) -> str:
        """Check that field ``key`` is one of the strings ``choices``."""
        value = getattr(self._obj, key)
        if not isinstance(value, str) or value not in choices:
            _fail(self.name(key), value, _choices_text(choices))
        return value

    def boolean(self, key: str) -> bool:
        """Check that field ``key`` is a bool."""
        value = getattr(self._obj, key)
        if not isinstance(value, bool):
            _fail(self.name(key), value, "must be true or false")
        return value


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Wheel:
    """Geometry of the wheel: an annulus around a rigid hub.

    Attributes:
        outer_radius: Radius of the tread (m), > 0.
        hub_radius: Radius of the rigid hub (m), > 0 and < ``outer_radius``.
        initial_gap: Gap between the lowest tread point and the bedding level at t = 0 (m), >= 0.
        width: Width of the tyre along the axle (m), > 0; used by 3D scenes (``mesh.dim = 3``).
    """

    outer_radius: float = _unit("m")
    hub_radius: float = _unit("m")
    initial_gap: float = _unit("m")
    width: float = _unit("m")

    def __post_init__(self) -> None:
        check = _Checker(self, "wheel")
        outer = check.real("outer_radius", gt=0.0)
        hub = check.real("hub_radius", gt=0.0)
        check.real("initial_gap", ge=0.0)
        check.real("width", gt=0.0)
        if hub >= outer:
            _fail("wheel.hub_radius", hub, f"must be < wheel.outer_radius ({_num(outer)})")


@dataclass(frozen=True)
class Mesh:
    """Discretisation of the wheel.

    Attributes:
        size: Target element size (m), > 0 and <= (outer_radius - hub_radius)/2.
        degree: Polynomial degree of both the geometry and the displacement (-), 1 or 2.
        dim: Spatial dimension (-): 2 (plane strain, per metre of width) or 3 (a tyre of
            ``wheel.width``, totals).
        tread_size: Element size at the tread (m), > 0 and <= size; the size grows from it to
            ``size`` over half the tyre's thickness (resolves the contact patch).
    """

    size: float = _unit("m")
    degree: int = _unit("-")
    dim: int = _unit("-")
    tread_size: float = _unit("m")

    def __post_init__(self) -> None:
        check = _Checker(self, "mesh")
        check.real("size", gt=0.0)
        tread = check.real("tread_size", gt=0.0)
        if tread > self.size:
            _fail("mesh.tread_size", tread, f"must be <= mesh.size ({_num(self.size)})")
        check.integer("degree", choices=(1, 2))
        check.integer("dim", choices=(2, 3))


@dataclass(frozen=True)
class Material:
    """Isotropic Kelvin-Voigt visco-elastic material (plane strain).

    Attributes:
        young_modulus: Young's modulus E (Pa), > 0.
        poisson_ratio: Poisson's ratio nu (-), in the open interval (-1, 0.5).
        density: Mass density (kg/m^3), > 0.
        retardation_time: Kelvin-Voigt retardation time (s), >= 0; 0 is purely elastic.
    """

    young_modulus: float = _unit("Pa")
    poisson_ratio: float = _unit("-")
    density: float = _unit("kg/m^3")
    retardation_time: float = _unit("s")

    def __post_init__(self) -> None:
        check = _Checker(self, "material")
        check.real("young_modulus", gt=0.0)
        check.real("poisson_ratio", gt=-1.0, lt=0.5)
        check.real("density", gt=0.0)
        check.real("retardation_time", ge=0.0)

    @property
    def lame_lambda(self) -> float:
        """First Lamé constant lambda = E nu / ((1 + nu)(1 - 2 nu)) (Pa), the 3D value."""
        e, nu = self.young_modulus, self.poisson_ratio
        return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @property
    def lame_mu(self) -> float:
        """Shear modulus mu = E / (2 (1 + nu)) (Pa)."""
        return self.young_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Bedding:
    """Winkler bedding under the wheel.

    Attributes:
        modulus: Winkler modulus (Pa/m = N/m^3), > 0; also the contact penalty.
        level: Height of the undeformed support line (m), any finite value (y axis up).
    """

    modulus: float = _unit("Pa/m")
    level: float = _unit("m")

    def __post_init__(self) -> None:
        check = _Checker(self, "bedding")
        check.real("modulus", gt=0.0)
        check.real("level")


@dataclass(frozen=True)
class Friction:
    """Tangential contact law.

    Attributes:
        law: ``"arctan"`` (regularised Coulomb) or ``"none"`` (frictionless).
        coefficient: Friction coefficient kappa (-), >= 0.
        regularisation_velocity: Regularisation velocity nu of the arctan law (m/s), > 0.
    """

    law: str = _unit("-")
    coefficient: float = _unit("-")
    regularisation_velocity: float = _unit("m/s")

    def __post_init__(self) -> None:
        check = _Checker(self, "friction")
        check.choice("law", ("arctan", "none"))
        check.real("coefficient", ge=0.0)
        check.real("regularisation_velocity", gt=0.0)


@dataclass(frozen=True)
class Loads:
    """Loads on the wheel: per metre of width in 2D, totals in 3D (units for 2D below; in 3D
    N, kg and N m).

    Attributes:
        gravity: Gravitational acceleration (m/s^2), >= 0, acting in -y.
        axle_load: Axle load F_G, downward on the hub (N/m), >= 0.
        axle_mass: Extra mass lumped on the axle (kg/m), >= 0.
        moment: Driving moment (N m/m), any finite value; positive drives the wheel in +x.
        braking_moment: Braking moment (N m/m), >= 0; opposes the rotation.
        axle_force: Horizontal force F_Z on the axle (N/m), any finite value; + is +x.
        lateral_force: Lateral force on the axle along +z (N), 3D only (must be 0 in 2D); ramped
            in with the drive loads.
        ramp_time: Time over which the loads are ramped up (s), >= 0.
    """

    gravity: float = _unit("m/s^2")
    axle_load: float = _unit("N/m")
    axle_mass: float = _unit("kg/m")
    moment: float = _unit("N m/m")
    braking_moment: float = _unit("N m/m")
    axle_force: float = _unit("N/m")
    lateral_force: float = _unit("N")
    ramp_time: float = _unit("s")

    def __post_init__(self) -> None:
        check = _Checker(self, "loads")
        check.real("gravity", ge=0.0)
        check.real("axle_load", ge=0.0)
        check.real("axle_mass", ge=0.0)
        check.real("moment")
        check.real("braking_moment", ge=0.0)
        check.real("axle_force")
        check.real("lateral_force")
        check.real("ramp_time", ge=0.0)


@dataclass(frozen=True)
class Time:
    """Time stepping.

    Attributes:
        dt: Time step (s), > 0.
        dt_min: Smallest time step reached by halving (s), > 0 and <= ``dt``.
        settle_time: Duration of the settling phase (s), > 0 and >= ``loads.ramp_time``.
        drive_time: Duration of the driving phase (s), >= 0.
        integrator: ``"generalized-alpha"`` or ``"newmark"``.
        rho_inf: Spectral radius at infinite frequency (-), in [0, 1].
        settle_damping: Mass-proportional damping during settling (1/s), a float >= 0, or the
            string ``"auto"``.
        initial_speed: Rolling speed given to the settled wheel at the start of the drive (a
            push; m/s, any finite value); 0 starts the drive from rest.
    """

    dt: float = _unit("s")
    dt_min: float = _unit("s")
    settle_time: float = _unit("s")
    drive_time: float = _unit("s")
    integrator: str = _unit("-")
    rho_inf: float = _unit("-")
    settle_damping: float | str = _unit("1/s")
    initial_speed: float = _unit("m/s")

    def __post_init__(self) -> None:
        check = _Checker(self, "time")
        check.real("initial_speed")
        dt = check.real("dt", gt=0.0)
        dt_min = check.real("dt_min", gt=0.0)
        if dt_min > dt:
            _fail("time.dt_min", dt_min, f"must be <= time.dt ({_num(dt)})")
        check.real("settle_time", gt=0.0)
        check.real("drive_time", ge=0.0)
        check.choice("integrator", ("generalized-alpha", "newmark"))
        check.real("rho_inf", ge=0.0, le=1.0)
        damping = self.settle_damping
        if isinstance(damping, str):
            if damping != "auto":
                _fail("time.settle_damping", damping, "must be 'auto' or a number >= 0")
        elif isinstance(damping, bool) or not isinstance(damping, (int, float)):
            _fail("time.settle_damping", damping, "must be 'auto' or a number >= 0")
        else:
            check.real("settle_damping", ge=0.0)

    def genalpha_parameters(self) -> tuple[float, float, float, float]:
        """Integration parameters ``(alpha_m, alpha_f, beta, gamma)`` for ``rho_inf``.

        For ``"generalized-alpha"`` these are the Chung-Hulbert values
        ``alpha_m = (2 rho - 1)/(rho + 1)``, ``alpha_f = rho/(rho + 1)``,
        ``gamma = 1/2 - alpha_m + alpha_f``, ``beta = (1 - alpha_m + alpha_f)^2/4``
        (balance evaluated at ``t_{n+1-alpha}``). For ``"newmark"`` ``alpha_m = alpha_f = 0`` and
        ``gamma = (3 - rho)/(2 (1 + rho))``, ``beta = 1/(1 + rho)^2``, the dissipative Newmark
        family that reduces to the average-acceleration rule (1/4, 1/2) at ``rho_inf = 1``.

        Returns:
            The tuple ``(alpha_m, alpha_f, beta, gamma)``.
        """
        rho = self.rho_inf
        if self.integrator == "generalized-alpha":
            alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
            alpha_f = rho / (rho + 1.0)
            gamma = 0.5 - alpha_m + alpha_f
            beta = 0.25 * (1.0 - alpha_m + alpha_f) ** 2
            return alpha_m, alpha_f, beta, gamma
        gamma = (3.0 - rho) / (2.0 * (1.0 + rho))
        beta = 1.0 / (1.0 + rho) ** 2
        return 0.0, 0.0, beta, gamma


#: The model kinds, see `Model`.
MODEL_KINDS = ("nonlinear", "linear", "linear-corotational")


@dataclass(frozen=True)
class Model:
    """Model selection.

    Attributes:
        kind: ``"nonlinear"`` (finite strain, the full F of Eq. (7)), ``"linear"`` (Eq. (8)
            literally: small strain in the global frame, F ~ I) or ``"linear-corotational"``
            (Eq. (8) in the frame of the rigid motion eta of Eq. (6), sigma(eta X, u)).
        sides: 3D only: ``"free"`` (traction-free sides) or ``"plane-strain"`` (u_z = 0 on both
            sides: lateral symmetry constraints under which a 3D slice is the 2D plane-strain
            model).
    """

    kind: str = _unit("-")
    sides: str = _unit("-")

    def __post_init__(self) -> None:
        check = _Checker(self, "model")
        check.choice("kind", MODEL_KINDS)
        check.choice("sides", ("free", "plane-strain"))


@dataclass(frozen=True)
class Output:
    """What to write.

    Attributes:
        every: Write output every this many time steps (-), >= 1.
        probes: Reference points ``(x, y)`` (m) whose motion is recorded; each must lie in the
            reference annulus of the wheel (checked by `Scene`). May be empty.
        fields: Whether to write XDMF fields.
    """

    every: int = _unit("-")
    probes: tuple[tuple[float, float], ...] = _unit("m")
    fields: bool = _unit("-")

    def __post_init__(self) -> None:
        check = _Checker(self, "output")
        check.integer("every", ge=1)
        probes = self.probes
        if isinstance(probes, (str, bytes, Mapping)) or not isinstance(probes, Sequence):
            _fail("output.probes", probes, "must be a list of [x, y] pairs")
        converted = []
        for i, probe in enumerate(probes):
            name = f"output.probes[{i}]"
            if (
                isinstance(probe, (str, bytes, Mapping))
                or not isinstance(probe, Sequence)
                or len(probe) != 2
            ):
                _fail(name, probe, "must be an [x, y] pair of numbers")
            x = _to_float(f"{name}[0]", probe[0])
            y = _to_float(f"{name}[1]", probe[1])
            converted.append((x, y))
        object.__setattr__(self, "probes", tuple(converted))
        check.boolean("fields")


@dataclass(frozen=True)
class Solver:
    """Nonlinear solver settings.

    Attributes:
        snes_type: The nonlinear kind's solver: ``"auto"`` (the default: ``"condensed"`` in
            2D and for 3D meshes below ``GAMG_FROM_DOFS`` dofs, ``"newtonls"`` from there on,
            where the condensed solver's stored factor and tread compliance cost more than
            Newton with AMG; README "Solvers for 3D"),
            ``"condensed"``, the linear
            kinds' condensed Newton on the nonlinear residual (its tangent is the stored
            corotational linear one plus the exact contact block; see
            ``linearised.CondensedNewton``), with exact Newton (``newtontr``) for a step it
            does not solve (``linearised.FallbackSolver``); or the PETSc SNES types
            ``"newtontr"`` or ``"newtonls"`` (Newton, Jacobian assembled and factorised every
            iteration). The linear kinds always use the condensed one.
        linear_solver: Linear solver of Newton's steps (``newtontr``, ``newtonls`` and the
            condensed solver's fallback): ``"auto"`` (the default: ``"gamg"`` for a 3D mesh of
            at least ``GAMG_FROM_DOFS`` dofs, else ``"lu"``), ``"lu"`` (MUMPS) or ``"gamg"``
            (GMRES with PETSc's algebraic multigrid and the rigid-body near-nullspace, for
            large 3D meshes; README "Solvers for 3D"). PETSc options ``-rolling_ksp_*``,
            ``-rolling_pc_*`` override either.
        max_iterations: Maximum Newton iterations per step (-), >= 1.
        force_tolerance: Residual tolerance relative to the total weight (-), > 0.
        max_retries: Time-step halvings per step before giving up (-), >= 0.
        quadrature_degree: Quadrature degree of the volume integrals (-), >= 1.
        contact_quadrature_degree: Quadrature degree of the contact integrals (-), >= 1.
    """

    snes_type: str = _unit("-")
    linear_solver: str = _unit("-")
    max_iterations: int = _unit("-")
    force_tolerance: float = _unit("-")
    max_retries: int = _unit("-")
    quadrature_degree: int = _unit("-")
    contact_quadrature_degree: int = _unit("-")

    def __post_init__(self) -> None:
        check = _Checker(self, "solver")
        check.choice("snes_type", ("auto", "newtontr", "newtonls", "condensed"))
        check.choice("linear_solver", ("auto", "lu", "gamg"))
        check.integer("max_iterations", ge=1)
        check.real("force_tolerance", gt=0.0)
        check.integer("max_retries", ge=0)
        check.integer("quadrature_degree", ge=1)
        check.integer("contact_quadrature_degree", ge=1)


#: "auto" (solver.snes_type, solver.linear_solver) switches a 3D mesh from the condensed solver
#: to Newton (newtonls) with GMRES + GAMG at this many dofs. Per step of the 3D tyre's impact
#: (benchmarks/bench_3d_scaling.py, serially): at 12k dofs condensed 0.90 s, Newton with GAMG
#: 1.44 s, with MUMPS 1.66 s; at 32k 3.3, 2.8 and 4.6 s.
GAMG_FROM_DOFS = 20_000


def nonlinear_solver(scene: "Scene", dofs: int) -> str:
    """The nonlinear kind's solver with "auto" resolved for a mesh of ``dofs`` dofs: the
    condensed one in 2D and below ``GAMG_FROM_DOFS`` in 3D, else newtonls: with a
    Krylov solver PETSc's newtontr cuts each GMRES solve at its trust radius, and on the
    3D wheel's first impact it then stalled for 25 iterations where newtonls took 4."""
    kind = scene.solver.snes_type
    if kind != "auto":
        return kind
    return "condensed" if scene.mesh.dim == 2 or dofs < GAMG_FROM_DOFS else "newtonls"


def linear_solver(scene: "Scene", dofs: int) -> str:
    """Newton's linear solver with "auto" resolved for a mesh of ``dofs`` dofs."""
    kind = scene.solver.linear_solver
    if kind != "auto":
        return kind
    return "gamg" if scene.mesh.dim == 3 and dofs >= GAMG_FROM_DOFS else "lu"


#: Section name -> dataclass, in file order.
SECTIONS: dict[str, type] = {
    "wheel": Wheel,
    "mesh": Mesh,
    "material": Material,
    "bedding": Bedding,
    "friction": Friction,
    "loads": Loads,
    "time": Time,
    "model": Model,
    "output": Output,
    "solver": Solver,
}


@dataclass(frozen=True)
class Scene:
    """A complete, validated scene.

    Attributes:
        wheel: Wheel geometry.
        mesh: Discretisation.
        material: Material parameters.
        bedding: Winkler bedding.
        friction: Friction law.
        loads: Loads.
        time: Time stepping.
        model: Model selection.
        output: Output settings.
        solver: Solver settings.
    """

    wheel: Wheel
    mesh: Mesh
    material: Material
    bedding: Bedding
    friction: Friction
    loads: Loads
    time: Time
    model: Model
    output: Output
    solver: Solver

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise SceneError(f"section '{name}' must be a {cls.__name__}, not {_fmt(value)}")
        wheel = self.wheel
        max_size = 0.5 * (wheel.outer_radius - wheel.hub_radius)
        if self.mesh.size > max_size:
            _fail(
                "mesh.size",
                self.mesh.size,
                f"must be <= (wheel.outer_radius - wheel.hub_radius)/2 = {_num(max_size)}",
            )
        if self.time.settle_time < self.loads.ramp_time:
            _fail(
                "time.settle_time",
                self.time.settle_time,
                f"must be >= loads.ramp_time ({_num(self.loads.ramp_time)})",
            )
        if self.mesh.dim == 2:
            if self.loads.lateral_force != 0.0:
                _fail("loads.lateral_force", self.loads.lateral_force,
                      "must be 0 in 2D (mesh.dim = 2); set mesh.dim = 3")
            if self.model.sides != "free":
                _fail("model.sides", self.model.sides,
                      "must be 'free' in 2D (mesh.dim = 2), which is plane strain already")
        cx, cy = self.reference_centre
        for i, (x, y) in enumerate(self.output.probes):
            distance = math.hypot(x - cx, y - cy)
            inside = (
                wheel.hub_radius - PROBE_TOLERANCE
                <= distance
                <= wheel.outer_radius + PROBE_TOLERANCE
            )
            if not inside:
                _fail(
                    f"output.probes[{i}]",
                    (x, y),
                    f"must lie in the wheel (distance from the centre ({_num(cx)}, {_num(cy)}) "
                    f"between hub_radius {_num(wheel.hub_radius)} "
                    f"and outer_radius {_num(wheel.outer_radius)})",
                )

    @property
    def width(self) -> float:
        """The width that forces and masses are counted over (m): 1 in 2D, where they are per
        metre of width, and ``wheel.width`` in 3D, where they are totals."""
        return self.wheel.width if self.mesh.dim == 3 else 1.0

    @property
    def reference_centre(self) -> tuple[float, float]:
        """Centre of the undeformed wheel at t = 0 (m): ``(0, level + outer_radius + gap)``."""
        return (
            0.0,
            self.bedding.level + self.wheel.outer_radius + self.wheel.initial_gap,
        )


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _parsed_defaults() -> dict[str, dict[str, Any]]:
    """The embedded default scene, parsed once (never mutate: use `_default_data`)."""
    resource = importlib.resources.files("fenics_rolling") / "scenes" / "default.toml"
    data = tomllib.loads(resource.read_text(encoding="utf-8"))
    _check_structure(data)
    return data


def _default_data() -> dict[str, dict[str, Any]]:
    """Fresh, mutable copy of the parsed embedded default scene."""
    return copy.deepcopy(_parsed_defaults())


def _read_toml(path: Path) -> dict[str, Any]:
    """Read and parse a TOML file, turning every failure into a one-line `SceneError`."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise SceneError(f"cannot read scene file '{path}': {err.strerror or err}") from err
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise SceneError(f"invalid TOML in '{path}': not UTF-8 ({err.reason})") from err
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"invalid TOML in '{path}': {err}") from err


def _allowed_keys(section: str) -> list[str]:
    return sorted(f.name for f in dataclasses.fields(SECTIONS[section]))


def _check_section(section: str) -> None:
    if section not in SECTIONS:
        allowed = ", ".join(sorted(SECTIONS))
        raise SceneError(f"unknown section '{section}' (allowed: {allowed})")


def _check_key(section: str, key: str) -> None:
    allowed = _allowed_keys(section)
    if key not in allowed:
        raise SceneError(f"unknown key '{section}.{key}' (allowed: {', '.join(allowed)})")


def _check_structure(data: Mapping[str, Any]) -> None:
    """Check that ``data`` has only known sections, each a table with only known keys."""
    for section, table in data.items():
        _check_section(section)
        if not isinstance(table, Mapping):
            _fail(section, table, f"must be a table (section [{section}])")
        for key in table:
            _check_key(section, key)


def _parse_override(item: str) -> tuple[str, str, Any]:
    """Split a ``--set`` string ``section.key=value`` into its parts, parsing the value."""
    if not isinstance(item, str):
        raise SceneError(f"--set {_fmt(item)}: expected section.key=value")
    name, sep, text = item.partition("=")
    parts = name.strip().split(".")
    if not sep or len(parts) != 2 or not all(parts):
        raise SceneError(f"--set {item!r}: expected section.key=value")
    section, key = parts
    _check_section(section)
    _check_key(section, key)
    try:
        parsed = tomllib.loads("v = " + text)
    except tomllib.TOMLDecodeError:
        parsed = {}
    value = parsed["v"] if list(parsed) == ["v"] else text.strip()
    return section, key, value


def load_scene(
    path: str | os.PathLike[str] | None = None, overrides: Sequence[str] = ()
) -> Scene:
    """Load and validate a scene.

    Args:
        path: TOML scene file; ``None`` loads the embedded default scene. Keys missing from the
            file take their default values.
        overrides: ``--set`` strings ``section.key=value``, applied in order after the file. The
            value is parsed as a TOML value; if that fails it is taken as a bare string (so
            ``model.kind=nonlinear`` and ``output.probes=[[0.0,0.0]]`` both work).

    Returns:
        The validated scene.

    Raises:
        SceneError: If the file cannot be read or parsed, or any value is invalid.
        TypeError: If ``overrides`` is a single string rather than a sequence of strings.
    """
    if isinstance(overrides, str):
        raise TypeError("overrides must be a sequence of strings, not a single string")
    user: dict[str, Any] = {} if path is None else _read_toml(Path(path))
    _check_structure(user)
    user = {section: dict(table) for section, table in user.items()}
    for item in overrides:
        section, key, value = _parse_override(item)
        user.setdefault(section, {})[key] = value
    data = _default_data()
    for section, table in user.items():
        data[section].update(table)
    return _build(data)


def _build(data: Mapping[str, Mapping[str, Any]]) -> Scene:
    """Build a `Scene` from a complete nested dict of sections."""
    sections = {}
    for name, cls in SECTIONS.items():
        table = data[name]
        missing = sorted(set(_allowed_keys(name)) - set(table))
        if missing:
            raise SceneError(f"section '{name}' is missing keys: {', '.join(missing)}")
        sections[name] = cls(**table)
    return Scene(**sections)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """Tuples -> lists, recursively."""
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def scene_to_dict(scene: Scene) -> dict[str, dict[str, Any]]:
    """Plain nested dict ``{section: {key: value}}`` of a scene (JSON-serialisable, lists only)."""
    result: dict[str, dict[str, Any]] = {}
    for name, cls in SECTIONS.items():
        section = getattr(scene, name)
        result[name] = {f.name: _plain(getattr(section, f.name)) for f in dataclasses.fields(cls)}
    return result


_TOML_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _toml_string(text: str) -> str:
    out = []
    for char in text:
        if char in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            out.append(f"\\u{ord(char):04x}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    """TOML literal of a bool, int, float, string or (nested) list of those."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write non-finite float {value!r}")
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} value {value!r} as TOML")


def scene_to_toml(scene: Scene) -> str:
    """TOML text of a scene, with a unit comment per key; ``load_scene`` of it equals ``scene``.

    Floats are written with ``repr`` so that they round-trip exactly.
    """
    lines = ["# fenics_rolling scene (SI units)"]
    for name, cls in SECTIONS.items():
        lines += ["", f"[{name}]"]
        section = getattr(scene, name)
        for f in dataclasses.fields(cls):
            entry = f"{f.name} = {_toml_value(getattr(section, f.name))}"
            unit = f.metadata.get("unit")
            lines.append(f"{entry:<39} # {unit}" if unit else entry)
    return "\n".join(lines) + "\n"
