"""Scene description of a rolling-wheel simulation: TOML file -> validated frozen dataclasses.

A scene is a TOML file with the sections ``wheel``, ``mesh``, ``material``, ``bedding``,
``friction``, ``loads``, ``time``, ``model``, ``output``, ``solver`` and ``steady`` (the steady
rolling solver's; the transient run ignores it): one frozen dataclass each
(`SECTIONS`), one field per key. Any key missing from a user's file takes the value of the
embedded default scene (``fenics_rolling/scenes/default.toml``). SI units are used everywhere.
The y axis points up, the wheel rolls in the x direction and its axle is the z axis. With
``mesh.dim = 2`` the model is plane strain; with ``mesh.dim = 3`` the wheel is a tyre of
``wheel.width`` (from z = -w/2 to w/2). A scene means the same wheel in both: its loads and the
axle's mass are per metre of width (``loads.basis = "per-width"``, the default) or totals
(``"total"``) whatever ``mesh.dim`` is, and `Scene` converts them to what its model applies
(per metre of width in 2D, totals in 3D: ``Scene.width``). A scene *file* that says
``mesh.dim = 3`` and gives loads without a basis was written when 3D loads were totals: it is
read so, with a one-line note (`load_scene`).

The keys, with their units, allowed values, defaults and meanings, are in docs/keys.md
(``fenics-rolling keys``), generated from their declarations (`scene_sections`, one frozen
dataclass per section) and the default scene's comments.

Each key is declared (`scene_sections`) with its unit and what it allows by a helper of
`scene_toml`, e.g.
``outer_radius: float = quantity("m", gt=0.0)`` (a finite float; ints are accepted, bools are
not), ``degree: int = integer("-", choices=(1, 2))``, ``law: str = choice(("arctan", "none"))``;
the field's ``metadata["unit"]`` is the unit `scene_to_toml` writes as a comment. A section's
``__post_init__`` checks its keys by their declarations (`validate`) and writes out only the
checks across keys; `Scene` those across sections. An invalid value raises `SceneError` with a
one-line message naming the full key, the offending value and what is allowed, e.g.
``material.poisson_ratio = 0.5: must be in (-1, 0.5)``. `load_scene` reads a scene (its TOML
reading and writing are in `scene_toml`).

Example:
    >>> scene = load_scene(None, ["time.dt=1e-3", "model.kind=nonlinear"])
    >>> scene.time.dt
    0.001
"""

from __future__ import annotations

import dataclasses

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

from fenics_rolling.physics import friction as friction_laws
from fenics_rolling.scene_sections import (
    LOAD_BASES,
    MODEL_KINDS,
    PATCH_GROWTH,
    PATCH_REACH,
    PROBE_TOLERANCE,
    SECTIONS,
    STEADY_MODES,
    TREAD_SIZE_FRACTION,
    WIDTH_LOADS,
    Bedding,
    Friction,
    Loads,
    Material,
    Mesh,
    Model,
    Output,
    Solver,
    Steady,
    Time,
    Wheel,
)
from fenics_rolling.scene_toml import (
    SceneError,
    fail,
    fmt,
    noting_defaults,
    num,
    read_sections,
    scene_to_dict,
    scene_to_toml,
)

__all__ = [
    "SceneError", "Wheel", "Mesh", "Material", "Bedding", "Friction", "Loads", "Time", "Model",
    "Output", "Solver", "Steady", "Scene", "load_scene", "scene_to_dict", "scene_to_toml",
    "SECTIONS", "LOAD_BASES", "MODEL_KINDS", "STEADY_MODES", "TREAD_SIZE_FRACTION",
    "PATCH_REACH", "PATCH_GROWTH", "WIDTH_LOADS",
]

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
        steady: Steady rolling (``fenics-rolling steady`` and ``stability``).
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
    steady: Steady

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise SceneError(f"section '{name}' must be a {cls.__name__}, not {fmt(value)}")
        self._resolve_basis()
        wheel, mesh, loads = self.wheel, self.mesh, self.loads
        max_size = 0.5 * (wheel.outer_radius - wheel.hub_radius)
        if mesh.size > max_size:
            fail("mesh.size", mesh.size,
                 f"must be <= (wheel.outer_radius - wheel.hub_radius)/2 = {num(max_size)}")
        if self.time.settle_time < loads.ramp_time:
            fail("time.settle_time", self.time.settle_time,
                 f"must be >= loads.ramp_time ({num(loads.ramp_time)})")
        nyquist = 0.5 / self.time.dt
        if loads.axle_force_amplitude != 0.0 and not loads.axle_force_frequency < nyquist:
            fail("loads.axle_force_frequency", loads.axle_force_frequency,
                 f"must be below the step's Nyquist frequency 1/(2 time.dt) = {num(nyquist)} Hz"
                 " (or set loads.axle_force_amplitude = 0)")
        if mesh.dim == 2 and loads.lateral_force != 0.0:
            fail("loads.lateral_force", loads.lateral_force,
                 "must be 0 in 2D (mesh.dim = 2); set mesh.dim = 3")
        for key in ("slip_angle", "camber"):
            if getattr(self.steady, key) != 0.0 and (mesh.dim == 2 or self.model.sides != "free"):
                fail(f"steady.{key}", getattr(self.steady, key),
                     "must be 0 in 2D and with model.sides = 'plane-strain' (the tyre cannot "
                     "move sideways); set mesh.dim = 3 and model.sides = 'free'")
        if mesh.dim == 2 and mesh.mirrored:
            fail("mesh.mirrored", mesh.mirrored, "must be false in 2D (mesh.dim = 2)")
        if mesh.dim == 2 and self.model.sides != "free":
            fail("model.sides", self.model.sides,
                 "must be 'free' in 2D (mesh.dim = 2), which is plane strain already")
        self._resolve_friction()
        self._resolve_patch()
        cx, cy = self.reference_centre
        if self.output.probes == "auto":
            object.__setattr__(self, "output", dataclasses.replace(
                self.output, probes=default_probes(wheel, (cx, cy))))
        low, high = wheel.hub_radius - PROBE_TOLERANCE, wheel.outer_radius + PROBE_TOLERANCE
        for i, (x, y) in enumerate(self.output.probes):
            if not low <= math.hypot(x - cx, y - cy) <= high:
                fail(f"output.probes[{i}]", (x, y),
                     f"must lie in the wheel (distance from the centre ({num(cx)}, {num(cy)}) "
                     f"between hub_radius {num(wheel.hub_radius)} "
                     f"and outer_radius {num(wheel.outer_radius)})")

    def _resolve_basis(self) -> None:
        """The loads on the model's own basis: per metre of width in 2D, totals in 3D
        (``loads.basis`` then says which). The same scene in 2D and 3D is the same wheel."""
        native = "total" if self.mesh.dim == 3 else "per-width"
        loads = self.loads
        if loads.basis != native:
            factor = self.wheel.width if native == "total" else 1.0 / self.wheel.width
            object.__setattr__(self, "loads", dataclasses.replace(
                loads, basis=native, **{key: getattr(loads, key) * factor
                                        for key in WIDTH_LOADS}))

    def contact_half_width(self) -> float:
        """The static contact's half-width (m), estimated as the larger of the Winkler bed's,
        (3 W R / (2 k))^(1/3), and Hertz's for the wheel on a rigid flat,
        (4 W R (1 - nu^2) / (pi E))^(1/2) (in series, the patch is at least either), with W
        the axle load and the wheel's weight per width (the tyre's mass: an annulus)."""
        w, ma, lo = self.wheel, self.material, self.loads
        mass = (ma.density * math.pi * (w.outer_radius**2 - w.hub_radius**2)
                * (w.width if self.mesh.dim == 3 else 1.0) + lo.axle_mass)
        load = abs(lo.axle_load + lo.gravity * mass) / self.width
        winkler = (1.5 * load * w.outer_radius / self.bedding.modulus) ** (1.0 / 3.0)
        hertz = math.sqrt(4.0 * load * w.outer_radius * (1.0 - ma.poisson_ratio**2)
                          / (math.pi * ma.young_modulus))
        return max(winkler, hertz)

    def _resolve_patch(self) -> None:
        """mesh.patch_distance = "auto", and the fine zone's room: it and its grading must end
        short of the hub (the gauges and the axle loads are there)."""
        me, w = self.mesh, self.wheel
        if not me.patch:
            return
        distance = me.patch_distance
        if distance == "auto":
            distance = PATCH_REACH * self.contact_half_width()
            object.__setattr__(self, "mesh", dataclasses.replace(me, patch_distance=distance))
        reach = distance + (me.tread_size - me.patch_size) / PATCH_GROWTH
        room = w.outer_radius - w.hub_radius
        if reach >= room:
            fail("mesh.patch_distance", distance,
                 f"with its grading to mesh.tread_size ({num(reach)} m in all) must end short "
                 f"of the hub, wheel.outer_radius - wheel.hub_radius = {num(room)} m; give a "
                 "smaller mesh.patch_distance or a mesh.patch_size nearer mesh.tread_size")

    def _resolve_friction(self) -> None:
        """friction.stick_stiffness = "auto" and solver.contact_quadrature = "auto", and the
        exact laws' need of the nodal rule."""
        fr, solver = self.friction, self.solver
        if fr.stick_stiffness == "auto":
            fr = dataclasses.replace(fr, stick_stiffness=friction_laws.STICK_STIFFNESS_FACTOR
                                     * self.bedding.modulus)
            object.__setattr__(self, "friction", fr)
        exact = fr.law in friction_laws.EXACT
        if solver.contact_quadrature == "auto":
            object.__setattr__(self, "solver", dataclasses.replace(
                solver, contact_quadrature="nodal" if exact else "gauss"))
        elif exact and solver.contact_quadrature != "nodal":
            fail("solver.contact_quadrature", solver.contact_quadrature,
                 f"must be 'nodal' or 'auto' with friction.law = '{fr.law}' (its stick anchor "
                 "is held at the tread's nodes)")

    @property
    def width(self) -> float:
        """The width that the model's forces and masses are counted over (m): 1 in 2D, where
        they are per metre of width, and ``wheel.width`` in 3D, where they are totals (what
        a built scene's ``loads`` hold: ``loads.basis``)."""
        return self.wheel.width if self.mesh.dim == 3 else 1.0

    @property
    def reference_centre(self) -> tuple[float, float]:
        """Centre of the undeformed wheel at t = 0 (m): ``(0, level + outer_radius + gap)``."""
        return (
            0.0,
            self.bedding.level + self.wheel.outer_radius + self.wheel.initial_gap,
        )


def default_probes(wheel: Wheel, centre: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    """The probes of ``output.probes = "auto"``, placed relative to the wheel: the lowest tread
    point (where the wheel first touches the bedding), the point a sixth of the tyre's thickness
    above it, and the foremost tread point (at the centre's height)."""
    cx, cy = centre
    R, thickness = wheel.outer_radius, wheel.outer_radius - wheel.hub_radius
    return ((cx, cy - R), (cx, cy - R + thickness / 6.0), (cx + R, cy))


def load_scene(
    path: str | os.PathLike[str] | None = None, overrides: Sequence[str] = (), data=None,
    notes: list[str] | None = None,
) -> Scene:
    """Load and validate a scene.

    Args:
        path: TOML scene file; ``None`` loads the embedded default scene (or ``data``). Keys
            missing from the file take their default values.
        overrides: ``--set`` strings ``section.key=value``, applied in order after the file. The
            value is parsed as a TOML value; if that fails it is taken as a bare string (so
            ``model.kind=nonlinear`` and ``output.probes=[[0.0,0.0]]`` both work).
        data: instead of a file, the tables ``{section: {key: value}}`` (a run.json's "scene").
        notes: where to append the notes on how the scene was read (one line each; without
            it they are issued as `SceneNote` warnings). One is written: a file (or ``data``)
            that says ``mesh.dim = 3`` and gives width-dependent loads (`WIDTH_LOADS`, in the
            file or by ``--set``) without ``loads.basis`` dates from when 3D loads were totals,
            and its loads are read as totals (the keys it does not give keep their per-width
            defaults, times the width).

    Returns:
        The validated scene.

    Raises:
        SceneError: If the file cannot be read or parsed, or any value is invalid.
        TypeError: If ``overrides`` is a single string rather than a sequence of strings.
    """
    sections, given, user = read_sections(path, overrides, SECTIONS, data)
    note = _legacy_totals(path, user, sections, given)
    if note:
        if notes is None:
            warnings.warn(note, SceneNote, stacklevel=2)
        else:
            notes.append(note)
    try:
        return Scene(**sections)
    except SceneError as err:
        raise noting_defaults(err, given) from None


class SceneNote(UserWarning):
    """How a scene was read where that is not what a reader of the file might assume."""


def _legacy_totals(path, user: dict, sections: dict, given: set[str]) -> str | None:
    """Read an old 3D scene's loads as the totals they were written as (`load_scene`; ``user``:
    the file's tables, or the data given): updates ``sections["loads"]`` and returns the note,
    or None where the scene is not one."""
    if user.get("mesh", {}).get("dim") != 3 or "loads.basis" in given:
        return None
    keys = [key for key in WIDTH_LOADS if f"loads.{key}" in given]
    if not keys:
        return None
    loads, width = sections["loads"], sections["wheel"].width
    sections["loads"] = dataclasses.replace(loads, basis="total", **{
        key: getattr(loads, key) * width for key in WIDTH_LOADS if key not in keys})
    where = f"'{path}'" if path is not None else "the scene given"
    return (f"{where} says mesh.dim = 3 and gives {', '.join('loads.' + k for k in keys)} "
            "without loads.basis: read as totals (N, kg, N m), what 3D loads were before "
            "loads became per metre of width in 2D and 3D alike; add loads.basis = \"total\" "
            "to keep this meaning without this note, or give them per metre of width with "
            "loads.basis = \"per-width\"")
