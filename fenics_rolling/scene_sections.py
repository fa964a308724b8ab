"""The sections of a scene: one frozen dataclass per TOML table, one declared field per key.

``Wheel`` is ``[wheel]``, ``Mesh`` ``[mesh]``, and so on (`SECTIONS`). Each key is declared with
its unit and what it allows by a helper of `scene_toml` (``quantity``, ``integer``, ``choice``,
``flag``, ``points``); a section's ``__post_init__`` checks its keys by their declarations and
adds the checks across its keys. `fenics_rolling.scene` assembles them into a `Scene` (and
re-exports them); the keys' reference, with each key's meaning, is generated from these
declarations (``fenics-rolling keys``, docs/keys.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fenics_rolling.physics import friction as friction_laws
from fenics_rolling.scene_toml import (
    SceneError,
    Section,
    choice,
    fail,
    flag,
    fmt,
    integer,
    num,
    points,
    quantity,
    validate,
)


#: Tolerance (m) on the annulus test of the output probes.
PROBE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Wheel(Section):
    """Geometry of the wheel: an annulus around a rigid hub.

    Attributes:
        outer_radius: Radius of the tread (m), > 0.
        hub_radius: Radius of the rigid hub (m), > 0 and < ``outer_radius``.
        initial_gap: Gap between the lowest tread point and the bedding level at t = 0 (m), >= 0.
        width: Width of the tyre along the axle (m), > 0; used by 3D scenes (``mesh.dim = 3``).
    """

    outer_radius: float = quantity("m", gt=0.0)
    hub_radius: float = quantity("m", gt=0.0)
    initial_gap: float = quantity("m", ge=0.0)
    width: float = quantity("m", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.hub_radius >= self.outer_radius:
            fail("wheel.hub_radius", self.hub_radius,
                 f"must be < wheel.outer_radius ({num(self.outer_radius)})")


#: mesh.tread_size = "auto" is this fraction of mesh.size.
TREAD_SIZE_FRACTION = 0.5
#: mesh.patch_distance = "auto" is this many times the static contact's half-width estimate
#: (the patch itself, its shift under rolling resistance and the surface's near field, ~a).
PATCH_REACH = 3.0
#: The rate at which the element size grows away from the patch zone (m per m).
PATCH_GROWTH = 0.3


@dataclass(frozen=True)
class Mesh(Section):
    """Discretisation of the wheel.

    Attributes:
        size: Target element size (m), > 0 and <= (outer_radius - hub_radius)/2.
        degree: Polynomial degree of both the geometry and the displacement (-), 1 or 2.
        dim: Spatial dimension (-): 2 (plane strain, per metre of width) or 3 (a tyre of
            ``wheel.width``, totals).
        tread_size: Element size at the tread (m), > 0 and <= size; the size grows from it to
            ``size`` over half the tyre's thickness (resolves the contact patch). "auto" (the
            default): ``TREAD_SIZE_FRACTION`` of ``size``.
        patch_size: ``steady`` and ``stability`` only: element size (m), <= tread_size, near
            the bottom of the wheel, where the contact patch of steady rolling stays (the
            axle frame does not turn); "none" (the default): the tread is uniform. ``run``
            refuses it (the transient wheel turns the fine zone out of the contact).
        patch_distance: the fine zone's reach from the lowest tread point (m); beyond it the
            size grows to tread_size at a rate 0.3. "auto": ``PATCH_REACH`` times the larger of
            the Winkler and the Hertz half-widths of the static contact.
        mirrored: 3D only: mesh the half z >= 0 and reflect it, so that the mesh is symmetric
            about the mid-plane (``geometry.mirror_mesh``: no lateral force from the mesh).
    """

    size: float = quantity("m", gt=0.0)
    degree: int = integer("-", choices=(1, 2))
    dim: int = integer("-", choices=(2, 3))
    tread_size: float = quantity("m", gt=0.0, auto=True)
    patch_size: float | str = quantity("m", gt=0.0, none=True)
    patch_distance: float | str = quantity("m", gt=0.0, auto=True)
    mirrored: bool = flag()

    def __post_init__(self) -> None:
        # the sizes and their relation before degree and dim: the order errors are reported in
        validate(self, "size", "tread_size")
        if self.tread_size == "auto":
            object.__setattr__(self, "tread_size", TREAD_SIZE_FRACTION * self.size)
        if self.tread_size > self.size:
            fail("mesh.tread_size", self.tread_size, f"must be <= mesh.size ({num(self.size)})")
        validate(self, "patch_size", "patch_distance")
        if self.patch_size != "none" and self.patch_size > self.tread_size:
            fail("mesh.patch_size", self.patch_size,
                 f"must be 'none' or <= mesh.tread_size ({num(self.tread_size)})")
        validate(self, "degree", "dim")

    @property
    def patch(self) -> bool:
        """Whether the mesh is refined at the contact patch (``patch_size``)."""
        return self.patch_size != "none"


@dataclass(frozen=True)
class Material(Section):
    """Isotropic Kelvin-Voigt visco-elastic material (plane strain).

    Attributes:
        young_modulus: Young's modulus E (Pa), > 0.
        poisson_ratio: Poisson's ratio nu (-), in the open interval (-1, 0.5).
        density: Mass density (kg/m^3), > 0.
        retardation_time: Kelvin-Voigt retardation time (s), >= 0; 0 is purely elastic.
    """

    young_modulus: float = quantity("Pa", gt=0.0)
    poisson_ratio: float = quantity("-", gt=-1.0, lt=0.5)
    density: float = quantity("kg/m^3", gt=0.0)
    retardation_time: float = quantity("s", ge=0.0)

    @property
    def lame_lambda(self) -> float:
        """First Lamé constant lambda = E nu / ((1 + nu)(1 - 2 nu)) (Pa), the 3D value."""
        return self._lame_constants()[0]

    @property
    def lame_mu(self) -> float:
        """Shear modulus mu = E / (2 (1 + nu)) (Pa)."""
        return self._lame_constants()[1]

    def _lame_constants(self) -> tuple[float, float]:
        # imported here: the physics needs ufl and numpy, reading a scene does not
        from fenics_rolling.physics.materials import lame_constants

        return lame_constants(self.young_modulus, self.poisson_ratio)


@dataclass(frozen=True)
class Bedding(Section):
    """Winkler bedding under the wheel.

    Attributes:
        modulus: Winkler modulus (Pa/m = N/m^3), > 0; also the contact penalty.
        level: Height of the undeformed support line (m), any finite value (y axis up).
        counted_per: ``"support"`` (the default: k g is the pressure per unit length of
            support, Winkler's springs standing on it) or ``"reference"`` (per unit reference
            length of tread, one spring per material point); see ``physics.contact``.
    """

    modulus: float = quantity("Pa/m", gt=0.0)
    level: float = quantity("m")
    counted_per: str = choice(("support", "reference"))


@dataclass(frozen=True)
class Friction(Section):
    """Tangential contact law (``physics.friction``).

    Attributes:
        law: ``"arctan"`` (Eq. (9), regularised Coulomb), ``"coulomb"`` (exact Coulomb: stick
            spring and return mapping), ``"stribeck"`` (exact, with a velocity-dependent
            coefficient), ``"stribeck-arctan"`` (Eq. (9) with that coefficient) or ``"none"``
            (frictionless).
        coefficient: Friction coefficient kappa (-), >= 0; the kinetic one kappa_k of the
            Stribeck laws.
        static_coefficient: Static coefficient kappa_s of the Stribeck laws (-), >= 0, in
            kappa(s) = kappa_k + (kappa_s - kappa_k) exp(-|s| / v_s); "auto": ``coefficient``
            (no Stribeck effect).
        stribeck_velocity: Stribeck velocity v_s (m/s), > 0.
        regularisation_velocity: Regularisation velocity nu of the arctan laws (m/s), > 0.
        stick_stiffness: Tangential stick spring k_t of the exact laws (N/m^3 = Pa/m), > 0; a
            sticking point moves by at most 2 kappa p_n / k_t a step (its elastic slip). "auto":
            ``physics.friction.STICK_STIFFNESS_FACTOR`` times bedding.modulus (resolved by
            `Scene`).
    """

    law: str = choice(friction_laws.LAWS)
    coefficient: float = quantity("-", ge=0.0)
    static_coefficient: float = quantity("-", ge=0.0, auto=True)
    stribeck_velocity: float = quantity("m/s", gt=0.0)
    regularisation_velocity: float = quantity("m/s", gt=0.0)
    stick_stiffness: float = quantity("Pa/m", gt=0.0, auto=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.static_coefficient == "auto":
            object.__setattr__(self, "static_coefficient", self.coefficient)


#: What loads can be counted over (``loads.basis``).
LOAD_BASES = ("per-width", "total")
#: The keys of ``[loads]`` that are counted over a width (the others are not: gravity, the
#: frequency, the ramp).
WIDTH_LOADS = ("axle_load", "axle_mass", "moment", "braking_moment", "axle_force",
               "lateral_force", "axle_force_amplitude")


@dataclass(frozen=True)
class Loads(Section):
    """Loads on the wheel, per metre of width (units below) or totals (N, kg, N m) as ``basis``
    says, in 2D and 3D alike.

    Attributes:
        basis: ``"per-width"`` (the default) or ``"total"``: what the width-dependent keys
            (`WIDTH_LOADS`) are counted over. `Scene` converts them to its model's own basis,
            per width in 2D and totals in 3D (x or / ``wheel.width``), and says which in this
            key: a built 3D scene has ``basis = "total"``.
        gravity: Gravitational acceleration (m/s^2), >= 0, acting in -y.
        axle_load: Axle load F_G, downward on the hub (N/m), >= 0.
        axle_mass: Extra mass lumped on the axle (kg/m), >= 0.
        moment: Driving moment (N m/m), any finite value; positive drives the wheel in +x.
        braking_moment: Braking moment B (N m/m), >= 0; opposes the rotation:
            -B (2/pi) arctan(omega R / nu), nu = friction.regularisation_velocity, at the
            rotation rate of the step's unknown end state (implicit; ``braking``).
        axle_force: Horizontal force F_Z on the axle (N/m), any finite value; + is +x.
        lateral_force: Lateral force on the axle along +z (N/m), 3D only (must be 0 in 2D);
            ramped in with the drive loads.
        axle_force_amplitude: Amplitude A of a harmonic part of F_Z (N/m), any finite value:
            F_Z + A sin(2 pi f (t - t_drive)) in the drive, ramped in with it (a forced
            vibration of known frequency, ``post.vibrations``).
        axle_force_frequency: Its frequency f (Hz), >= 0, and below the step's Nyquist
            frequency 1 / (2 time.dt) when A is not 0.
        ramp_time: Time over which the loads are ramped up (s), >= 0.
    """

    gravity: float = quantity("m/s^2", ge=0.0)
    axle_load: float = quantity("N/m", ge=0.0)
    axle_mass: float = quantity("kg/m", ge=0.0)
    moment: float = quantity("N m/m")
    braking_moment: float = quantity("N m/m", ge=0.0)
    axle_force: float = quantity("N/m")
    lateral_force: float = quantity("N/m")
    axle_force_amplitude: float = quantity("N/m")
    axle_force_frequency: float = quantity("Hz", ge=0.0)
    ramp_time: float = quantity("s", ge=0.0)
    basis: str = choice(LOAD_BASES)



@dataclass(frozen=True)
class Time(Section):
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

    dt: float = quantity("s", gt=0.0)
    dt_min: float = quantity("s", gt=0.0)
    settle_time: float = quantity("s", gt=0.0)
    drive_time: float = quantity("s", ge=0.0)
    integrator: str = choice(("generalized-alpha", "newmark"))
    rho_inf: float = quantity("-", ge=0.0, le=1.0)
    settle_damping: float | str = quantity("1/s", ge=0.0, auto=True)
    initial_speed: float = quantity("m/s")

    def __post_init__(self) -> None:
        # initial_speed, the steps and their relation first: the order errors are reported in
        validate(self, "initial_speed", "dt", "dt_min")
        if self.dt_min > self.dt:
            fail("time.dt_min", self.dt_min, f"must be <= time.dt ({num(self.dt)})")
        validate(self, "settle_time", "drive_time", "integrator", "rho_inf", "settle_damping")


#: The model kinds, see `Model`.
MODEL_KINDS = ("nonlinear", "linear", "linear-corotational")


@dataclass(frozen=True)
class Model(Section):
    """Model selection.

    Attributes:
        kind: ``"nonlinear"`` (finite strain, the full F of Eq. (7)), ``"linear"`` (Eq. (8)
            literally: small strain in the global frame, F ~ I) or ``"linear-corotational"``
            (Eq. (8) in the frame of the rigid motion eta of Eq. (6), sigma(eta X, u)).
        sides: 3D only: ``"free"`` (traction-free sides) or ``"plane-strain"`` (u_z = 0 on both
            sides: lateral symmetry constraints under which a 3D slice is the 2D plane-strain
            model).
    """

    kind: str = choice(MODEL_KINDS)
    sides: str = choice(("free", "plane-strain"))


@dataclass(frozen=True)
class Output(Section):
    """What to write.

    Attributes:
        every: Write output every this many time steps (-), >= 1.
        probes: Reference points ``(x, y)`` (m) whose motion is recorded; each must lie in the
            reference annulus of the wheel (checked by `Scene`). May be empty. "auto" (the
            default): ``default_probes`` of the wheel.
        fields: Whether to write XDMF fields.
        checkpoint_every: Write the full state (``checkpoint.npz``, for ``run --resume``) every
            this many steps (-), >= 0; it is written whenever the run stops as well, and 0
            writes it only then.
    """

    every: int = integer("-", ge=1)
    probes: tuple[tuple[float, float], ...] = points("m")
    fields: bool = flag()
    checkpoint_every: int = integer("-", ge=0)


@dataclass(frozen=True)
class Solver(Section):
    """Nonlinear solver settings.

    Attributes:
        snes_type: The nonlinear kind's solver: ``"auto"`` (the default: ``"condensed"`` in 2D
            and for 3D meshes below ``solvers.select.GAMG_FROM_DOFS`` dofs, else ``"newtonls"``; docs/3d.md
            "Solvers for 3D"), ``"condensed"`` (the linear kinds' condensed Newton on the
            nonlinear residual, ``solvers.condensed.CondensedNewton``, with exact Newton for a step it
            does not solve, ``solvers.fallback.FallbackSolver``), or the PETSc SNES types
            ``"newtontr"`` or ``"newtonls"`` (Newton, Jacobian assembled and factorised every
            iteration). The linear kinds always use the condensed one.
        linear_solver: Linear solver of Newton's steps (``newtontr``, ``newtonls`` and the
            condensed solver's fallback): ``"auto"`` (the default: ``"gamg"`` for a 3D mesh of
            at least ``solvers.select.GAMG_FROM_DOFS`` dofs, else ``"lu"``), ``"lu"`` (MUMPS) or ``"gamg"``
            (GMRES with PETSc's algebraic multigrid and the rigid-body near-nullspace).
            PETSc options ``-rolling_ksp_*``, ``-rolling_pc_*`` override either.
        max_iterations: Maximum Newton iterations per step (-), >= 1.
        force_tolerance: Residual tolerance relative to the total weight (-), > 0.
        max_retries: Time-step halvings per step before giving up (-), >= 0.
        quadrature_degree: Quadrature degree of the volume integrals (-), >= 1.
        contact_quadrature_degree: Quadrature degree of the contact integrals (-), >= 1
            (the Gauss rule's).
        contact_quadrature: The rule of the contact integrals: ``"gauss"`` (of
            ``contact_quadrature_degree``), ``"nodal"`` (the tread's nodes: Simpson's rule on a
            P2 facet, ``compat.nodal_facet_metadata``; required by the exact friction laws,
            whose stick anchor is nodal) or ``"auto"`` (the default: nodal for the exact laws,
            Gauss otherwise).
    """

    snes_type: str = choice(("auto", "newtontr", "newtonls", "condensed"))
    linear_solver: str = choice(("auto", "lu", "gamg"))
    max_iterations: int = integer("-", ge=1)
    force_tolerance: float = quantity("-", gt=0.0)
    max_retries: int = integer("-", ge=0)
    quadrature_degree: int = integer("-", ge=1)
    contact_quadrature_degree: int = integer("-", ge=1)
    contact_quadrature: str = choice(("auto", "gauss", "nodal"))


#: The keys of `Steady` that set the rolling state, one of them a number: its ``mode``.
STEADY_MODES = ("angular_velocity", "slip_ratio", "moment")


@dataclass(frozen=True)
class Steady(Section):
    """Steady (quasi-stationary) rolling and its stability: ``fenics-rolling steady`` and
    ``fenics-rolling stability`` (``fenics_rolling.steady``); the transient run ignores them.
    Per metre of width in 2D, totals in 3D (N m).

    Exactly one of ``angular_velocity``, ``slip_ratio`` and ``moment`` is a number, the rolling
    state's given quantity (`mode`, `value`); the other two are the string "none". Where a
    scene file or the ``--set`` overrides name one of them, those of them not named there
    become "none" (``--set steady.moment=1450`` replaces the default's slip ratio).

    Attributes:
        speed: The axle's speed v along +x (m/s), any finite value.
        angular_velocity: The wheel's angular velocity omega (rad/s), any finite value, positive
            rolling forward (clockwise with y up), or "none".
        slip_ratio: (v - omega h)/max(|v|, |omega h|), h the centre's height above the bedding,
            as the time series defines it (-), in (-1, 1), or "none".
        moment: The axle moment (N m/m), any finite value; the slip is an output. Or "none".
        slip_angle: 3D only: the angle alpha (rad) of the axle's velocity to the wheel's
            heading, v (cos alpha e_x + sin alpha e_z), in (-pi/2, pi/2); > 0 moves the centre
            toward +z (``steady.forms``).
        camber: 3D only: the wheel's tilt gamma (rad) about its heading, the top toward +z, in
            (-pi/2, pi/2): the support's normal (0, cos gamma, -sin gamma) (``steady.ground``).
        modes: How many eigenpairs ``stability`` computes at least (-), >= 1.
        max_frequency: The band that the stability verdict covers (Hz), > 0 and <= 1e5: every
            eigenvalue lambda with Re lambda >= 0 and |Im lambda| / (2 pi) up to it
            (``steady.stability.spectrum`` grows its eigen-solve until it does; the default 100
            Hz takes in the tread modes).
        continuation_steps: Steps of the continuation from the static solution
            (omega = v = 0) to the requested state (-), >= 1.
        stabilisation_check: Whether ``stability`` adds the friction upwinding's sensitivity
            to each mode's error bar (``steady.mode_errors.stabilisation_spread``: the steady
            state and its matrices again at half the upwinding, one Newton solve more).
    """

    one_of = STEADY_MODES

    speed: float = quantity("m/s")
    angular_velocity: float | str = quantity("rad/s", none=True)
    slip_ratio: float | str = quantity("-", gt=-1.0, lt=1.0, none=True)
    moment: float | str = quantity("N m/m", none=True)
    slip_angle: float = quantity("rad", gt=-0.5 * math.pi, lt=0.5 * math.pi)
    camber: float = quantity("rad", gt=-0.5 * math.pi, lt=0.5 * math.pi)
    modes: int = integer("-", ge=1)
    max_frequency: float = quantity("Hz", gt=0.0, le=1e5)
    continuation_steps: int = integer("-", ge=1)
    stabilisation_check: bool = flag()

    def __post_init__(self) -> None:
        validate(self)
        numbers = [key for key in STEADY_MODES if getattr(self, key) != "none"]
        if len(numbers) == 1:
            if numbers == ["slip_ratio"] and self.speed == 0.0 and self.slip_ratio != 0.0:
                # standing, (0 - omega h)/|omega h| is -sign(omega): only 0 is a ratio at v = 0
                fail("steady.slip_ratio", self.slip_ratio,
                     "at steady.speed = 0 the slip ratio is 0 (no spin) or -1/+1 (any spin); "
                     "give steady.slip_ratio = 0, or steady.angular_velocity or steady.moment")
            return
        keys = ", ".join(f"steady.{key}" for key in STEADY_MODES)
        if not numbers:
            raise SceneError(f"{' = '.join(f'steady.{key}' for key in STEADY_MODES)} = 'none': "
                             f"give exactly one of {keys} as a number")
        *others, last = numbers
        too = ", ".join(f"steady.{key} = {fmt(getattr(self, key))}" for key in others)
        fail(f"steady.{last}", getattr(self, last),
             f"give exactly one of {keys} ({too} {'is' if len(others) == 1 else 'are'} given too)")

    @property
    def mode(self) -> str:
        """Which key sets the rolling state: "angular_velocity", "slip_ratio" or "moment"."""
        return next(key for key in STEADY_MODES if getattr(self, key) != "none")

    @property
    def value(self) -> float:
        """The value of the `mode` key (rad/s, -, or N m/m)."""
        return float(getattr(self, self.mode))


#: Section name (its TOML table: the class name in lower case) -> dataclass, in file order.
SECTIONS: dict[str, type] = {
    cls.__name__.lower(): cls
    for cls in (Wheel, Mesh, Material, Bedding, Friction, Loads, Time, Model, Output, Solver,
                Steady)
}
