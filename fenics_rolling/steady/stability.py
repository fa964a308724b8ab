"""Stability of a steady rolling state: the modes of the motion linearised about it.

In the frame of the axle, u = u_s + e^(lambda t) phi with u_s the steady state
(``steady.solver``) gives (lambda^2 M + lambda C + K) phi = 0 with the derivatives of the one
residual of ``steady.forms`` at the steady state: K = dR/du (the SVK and geometric tangent,
the centrifugal -Omega^2 int rho D phi . D du, the convective Kelvin-Voigt part, the bedding and
the friction's tangent, which is not symmetric: the source of mode-coupling flutter), C = dR/du_t
(Kelvin-Voigt, the friction's dashpot 2 kappa p_n / (pi nu (1 + (s/nu)^2)) on the tread and the
gyroscopic G = Omega int rho [(D phi) . du - phi . D du], skew by construction) and
M = dR/du_tt. The axle loads stay at their steady values (dead F_G, F_Z; the follower moment M
at its value): the perturbation of a wheel under given loads, as the transient model has it.
The auxiliary field Z = D u has no time derivative: its rows of M and C are zero, which adds
infinite eigenvalues, harmless under shift-and-invert.

The free wheel has zero eigenvalues: the horizontal shift and the relabelling rotation of the
steady state (``steady.solver``). Those at round-off are reported as ``rigid`` (|lambda|
below ``RIGID_RATE``); the others in their span are neutral modes (``rigid_shares``), judged
like every mode against their error bar (``mode_errors``), which for them holds the discrete
relabelling's defect. The verdict (``verdict``) is stable, unstable or marginal, Re lambda
against each mode's error bar, over the ``band`` that the computed modes cover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dolfinx import fem

from fenics_rolling import compat
from fenics_rolling.steady import mode_errors
from fenics_rolling.steady.eigen import EigenPair, quadratic_eigenpairs

#: |lambda| below this (1/s) is a rigid-body (zero) eigenvalue of the free wheel.
RIGID_RATE = 1e-6
#: A mode whose ``rigid_shares`` is at least this is the discretised neutral motion.
NEUTRAL_SHARE = 0.99
#: ``spectrum`` with a band: at most this many eigen-solves, of at most this many pairs, each
#: asking for this factor more pairs than the disc's area predicts, and at most ``BAND_GROWTH``
#: times as many as the last (``band_pairs``: the slowest pairs, the neutral motions and the
#: bounce, are no sample of the count's growth).
MAX_SOLVES, MAX_PAIRS, BAND_MARGIN, BAND_GROWTH = 6, 600, 1.25, 4.0
#: ``stabilisation_spread``: a mode at half the upwinding is the same mode if its shape is at
#: least this alike (the modal assurance criterion)
MATCH = 0.8
#: ... and reaches half the upwinding in these steps (3 to 4 Newton iterations each on the
#: coarse default wheel at 1 % slip, where one step of 1/2 did not converge in 25)
HALVING = (0.75, 0.5)


@dataclass(frozen=True)
class Band:
    """What one ``spectrum`` covers: the disc |lambda - target| <= radius (1/s), which reaches
    the imaginary axis up to ``reach_hz``; the band asked for (``wanted_hz``, 0: none), the
    eigen-solves and the pairs of the last."""

    target: float
    radius: float
    reach_hz: float
    wanted_hz: float
    solves: int
    pairs: int

    @property
    def reached(self) -> bool:
        return self.reach_hz >= self.wanted_hz


def matrices(solver):
    """(K, C, M) of the linearised motion about the solver's current steady state."""
    solver.update_fields()      # sets the steady loads too
    if solver.linearised_forms is None:     # compiled once per solver (K is Newton's J)
        f = solver.forms
        solver.linearised_forms = (solver.jacobian_form, compat.create_form(f.damping_form()),
                                   compat.create_form(f.mass_form()))
    out = []
    # constrained dofs (plane-strain sides, 3D): a unit diagonal in K alone, so that they are
    # zero in every mode and add no finite eigenvalue
    for compiled, diagonal in zip(solver.linearised_forms, (1.0, 0.0, 0.0)):
        A = compat.create_matrix(compiled)
        compat.assemble_matrix_into(A, compiled, solver.bcs, diagonal)
        out.append(A)
    return tuple(out)


def default_target(solver) -> float:
    """A real shift near the slow end of the spectrum: a tenth of the wheel's bounce rate on the
    bedding, sqrt(k_b / m) with k_b = k times the contact length (1/s)."""
    p = solver.problem
    s = solver.summary()
    k = solver.scene.bedding.modulus * max(s["contact_length"], 1e-3)
    return 0.1 * math.sqrt(k / (p.wheel_mass + solver.scene.loads.axle_mass))


def displacement_part(solver, vec, out):
    """The displacement part of a mixed-space vector into the problem's Function ``out``."""
    full = fem.Function(solver.forms.W)
    full.x.array[:len(vec.array_r)] = vec.array_r
    full.x.scatter_forward()
    part = fem.Function(solver.forms.displacement_space)
    part.x.array[:] = full.x.array[solver.forms.displacement_dofs]
    out.interpolate(part)


def rigid_shares(solver, pairs) -> list[float]:
    """Each mode's share in the motions that leave the steady state unchanged, the
    horizontal shift e_1 (and e_3, a 3D tyre free sideways) and the relabelling rotation F w: |P phi|^2 / |phi|^2 in the mass
    norm, P the mass-orthogonal projection on their span. On the mesh the relabelling is not
    exactly free (the discrete annulus is not rotationally invariant), so it appears as a slow
    mode whose frequency and growth fall with h: a share near 1 marks it as that artefact."""
    p = solver.problem
    M = p.mass_matrix
    motions = []
    # the shifts along e_1 and, for a 3D tyre free sideways, e_3
    for k in (0, 2) if solver.forms.sideways else (0,):
        shift = fem.Function(p.V)
        shift.x.array.reshape(-1, p.gdim)[:, k] = 1.0
        motions.append(shift)
    turn = fem.Function(p.V)
    turn.interpolate(compat.expression(solver.forms.relabelling, p.V))
    basis = [compat.petsc_vector(f) for f in (*motions, turn)]
    work = M.createVecRight()

    def inner(a, b):
        M.mult(b, work)
        return a.dot(work)

    gram = np.array([[inner(a, b) for b in basis] for a in basis])
    re, im = fem.Function(p.V), fem.Function(p.V)
    shares = []
    for e in pairs:
        displacement_part(solver, e.real, re)
        displacement_part(solver, e.imag, im)
        total, projected = 0.0, 0.0
        for f in (re, im):
            x = compat.petsc_vector(f)
            c = np.array([inner(b, x) for b in basis])
            total += inner(x, x)
            projected += c @ np.linalg.solve(gram, c)
        shares.append(projected / total if total > 0 else 0.0)
    return shares


def wave_numbers(solver, pairs) -> list[float]:
    """Each mode's circumferential wave number n about the wheel's centre: for the mode
    a + i b, n = int rho [(L b) . a - (L a) . b] / int rho (a . a + b . b), L phi = (grad phi) w
    - A phi the rotation generator (w the rotation field about the centre, A the quarter turn).
    A travelling wave cos(n theta - omega t) gives n; in the axle frame a mode of wave number n
    is the co-rotating one shifted by -i n Omega."""
    import ufl

    p = solver.problem
    rho, dx = p.params.density, p.measures.dx
    phi, du = ufl.TrialFunction(p.V), ufl.TestFunction(p.V)
    quarter = ufl.as_matrix(((0.0, -1.0), (1.0, 0.0)))
    y = ufl.SpatialCoordinate(p.msh) - p.params.centre
    w = ufl.as_vector((-y[1], y[0]))
    L = p.matrix(rho * ufl.inner(ufl.grad(phi) * w - quarter * phi, du) * dx)
    a, b = fem.Function(p.V), fem.Function(p.V)
    work = p.mass_matrix.createVecRight()
    orders = []
    for e in pairs:
        displacement_part(solver, e.real, a)
        displacement_part(solver, e.imag, b)
        va, vb = compat.petsc_vector(a), compat.petsc_vector(b)
        L.mult(vb, work)
        lba = work.dot(va)
        L.mult(va, work)
        lab = work.dot(vb)
        norm = p.body.quadratic(p.mass_matrix, a, a) + p.body.quadratic(p.mass_matrix, b, b)
        orders.append(float((lba - lab) / norm))
    L.destroy()
    return orders


@dataclass(frozen=True)
class Mode(EigenPair):
    """An eigenpair of ``spectrum`` with what the verdict needs to judge it."""

    share: float = 0.0
    """Its ``rigid_shares``: at least ``NEUTRAL_SHARE`` for a neutral motion."""
    tolerance: float = 0.0
    """The error bar on Re lambda (1/s, ``mode_errors.error_bar``)."""
    target: float = 0.0
    """The real shift of the eigen-solve that found it (1/s)."""
    band: Band | None = None
    """What the eigen-solve that found it covers."""
    stabilisation: float | None = None
    """The upwinding's share of the error bar (1/s, ``stabilisation_spread``): None when not
    asked for, nan when it could not be measured."""

    @property
    def neutral(self) -> bool:
        return self.share >= NEUTRAL_SHARE

    @property
    def status(self) -> str:
        """"growing" or "decaying" beyond the error bar, else "marginal" (an elastic mode) or
        "neutral" (a neutral motion, as the continuum has it: Re lambda = 0)."""
        if self.value.real > self.tolerance:
            return "growing"
        if self.value.real < -self.tolerance:
            return "decaying"
        return "neutral" if self.neutral else "marginal"


def spectrum(solver, modes: int, target: float | None = None,
             max_frequency: float | None = None, stabilisation: bool = False):
    """The modes about the steady state, most unstable first, each of a conjugate pair once
    (Im lambda >= 0), as ``Mode``s with their shares (``rigid_shares``) and error bars; their
    shares; and the rigid ones (|lambda| < ``RIGID_RATE``). Every converged mode is kept.

    The shift-and-invert solve about the real ``target`` finds the eigenvalues nearest it: a
    disc |lambda - sigma| <= r, r the distance of the farthest of the ``nev`` wanted ones, at
    least ``2 modes + 4`` of them (the neutral motions' two real pairs and the conjugates).
    With ``max_frequency`` (Hz) the solve is repeated with more of them (``band_pairs``) until
    the disc reaches i 2 pi max_frequency (r^2 >= sigma^2 + (2 pi f)^2), or for at most
    ``MAX_SOLVES`` solves and ``MAX_PAIRS`` pairs: the disc then holds every eigenvalue with
    |Im lambda| / 2 pi <= max_frequency and 0 <= Re lambda <= 2 sigma (those of a band, the
    growing and the marginal ones; PETSc's real scalars allow only a real shift). ``band``
    says how far it reached. ``stabilisation``: each bar adds the friction upwinding's
    sensitivity (``stabilisation_spread``)."""
    K, C, M = matrices(solver)
    sigma = default_target(solver) if target is None else target
    want, solves = 2 * modes + 4, 0
    reach_wanted = 2.0 * math.pi * max_frequency if max_frequency else 0.0
    while True:
        pairs = quadratic_eigenpairs(K, C, M, nev=want, target=sigma, comm=solver.comm)
        solves += 1
        distances = sorted(abs(e.value - sigma) for e in pairs)
        radius = distances[want - 1]
        reach = math.sqrt(max(radius**2 - sigma**2, 0.0))
        if reach >= reach_wanted or solves == MAX_SOLVES or want >= MAX_PAIRS:
            break
        want = band_pairs(want, radius, math.hypot(sigma, reach_wanted))
    rigid = [e for e in pairs if abs(e.value) < RIGID_RATE]
    modal = [e for e in pairs if abs(e.value) >= RIGID_RATE and e.value.imag >= 0.0]
    shares = rigid_shares(solver, modal)
    covered = Band(sigma, radius, reach / (2.0 * math.pi), max_frequency or 0.0, solves, want)
    bars = [mode_errors.error_bar(e.value, mode_errors.coefficients(K, C, M, e),
                                  share >= NEUTRAL_SHARE) for e, share in zip(modal, shares)]
    for A in (K, C, M):
        A.destroy()
    spreads = [None] * len(modal)
    if stabilisation:
        spreads = (stabilisation_spread(solver, modal, modes, sigma, max_frequency)
                   or [math.nan] * len(modal))
    kept = [Mode(e.value, e.error, e.real, e.imag, share=share,
                 tolerance=bar + (spread if spread is not None and math.isfinite(spread)
                                  else 0.0),
                 target=sigma, band=covered, stabilisation=spread)
            for e, share, bar, spread in zip(modal, shares, bars, spreads)]
    kept.sort(key=lambda e: -e.value.real)
    return kept, [e.share for e in kept], rigid


def stabilisation_spread(solver, modes: list, count: int, target: float,
                         max_frequency) -> list[float] | None:
    """The friction upwinding's share of each mode's error (``mode_errors``, item 4; 1/s): the
    steady state again at half the upwinding (``forms.UPWIND``; Newton from the current state
    in the steps ``HALVING``),
    its spectrum (``count`` modes, the same band and shift ``target``), each mode matched to the one whose
    eigenvector is most alike (the modal assurance criterion in the mass norm, at least
    ``MATCH``), and |Re(lambda_1/2 - lambda)|: how far Re lambda moves when the upwinding,
    an O(h) term (``forms``), halves, the discretisation's own spread. (Not extrapolated to no
    upwinding: Galerkin has no steady state in a stick zone, ``studies/upwind_convergence.py``;
    and a first-order estimate from the eigenvectors alone was tried and was off by factors of
    3 to 300.) nan for a mode without a match; None if that Newton does not
    converge; zeros where the upwinding does nothing (no friction, or at rest). The solver's
    state, loads and upwinding are put back."""
    from fenics_rolling.steady.solver import SteadyDiverged

    f = solver.forms
    upwind = float(f.upwind.value)
    if (upwind == 0.0 or float(f.omega.value) == 0.0 or solver.scene.friction.law == "none"
            or not modes):
        return [0.0] * len(modes)
    saved = (f.x.x.array.copy(), solver.loads.copy(), solver.iterations)
    try:
        for factor in HALVING:      # in steps: a Newton from 1 to 1/2 at once can fail
            f.upwind.value = factor * upwind
            solver.newton()
        half, _, _ = spectrum(solver, count, target=target, max_frequency=max_frequency)
    except SteadyDiverged:
        return None
    finally:
        f.upwind.value = upwind
        f.x.x.array[:], solver.loads[:], solver.iterations = saved
        solver.update_fields()
    alike = modal_assurance(solver, modes, half)
    spreads = []
    for k, e in enumerate(modes):
        best = int(np.argmax(alike[k])) if half else -1
        spreads.append(abs(half[best].value.real - e.value.real)
                       if best >= 0 and alike[k, best] >= MATCH else math.nan)
    return spreads


def modal_assurance(solver, first, second) -> np.ndarray:
    """|a^H M b|^2 / (a^H M a b^H M b) for every mode a of ``first`` and b of ``second``
    (their displacement parts, M the problem's mass matrix): 1 for the same shape."""
    p = solver.problem
    M = p.mass_matrix
    re, im = fem.Function(p.V), fem.Function(p.V)
    work = M.createVecRight()

    def local(e):
        displacement_part(solver, e.real, re)
        displacement_part(solver, e.imag, im)
        x = compat.petsc_vector(re).array_r + 1j * compat.petsc_vector(im).array_r
        M.mult(compat.petsc_vector(re), work)
        mx = work.array_r.copy()
        M.mult(compat.petsc_vector(im), work)
        return x.copy(), mx + 1j * work.array_r
    a = [local(e) for e in first]
    b = [local(e) for e in second]
    work.destroy()
    cross = np.array([[np.vdot(x, mb) for _, mb in b] for x, _ in a], dtype=complex)
    norms_a = np.array([np.vdot(x, mx).real for x, mx in a])
    norms_b = np.array([np.vdot(x, mx).real for x, mx in b])
    cross = solver.comm.allreduce(cross)
    norms_a, norms_b = solver.comm.allreduce(norms_a), solver.comm.allreduce(norms_b)
    return np.abs(cross) ** 2 / np.outer(norms_a, norms_b)


def band_pairs(found: int, radius: float, wanted: float) -> int:
    """How many pairs a disc of radius ``wanted`` holds, from ``found`` in one of ``radius``:
    a 2D body's eigenvalue count grows with the frequency squared (Weyl), so with the disc's
    area, by ``BAND_MARGIN`` more; at most ``BAND_GROWTH`` times ``found`` and ``MAX_PAIRS``."""
    area = min((wanted / max(radius, 1e-300)) ** 2, BAND_GROWTH)
    grown = math.ceil(BAND_MARGIN * found * area)
    return min(MAX_PAIRS, max(grown, found + 2))


def describe(e, share: float | None = None) -> dict:
    """One mode as stability.json and eigenvalues.csv have it."""
    share = e.share if share is None else share
    tolerance = getattr(e, "tolerance", mode_errors.MARGINAL_DAMPING * abs(e.value))
    covered = getattr(e, "band", None)
    inside = covered is not None and abs(e.value - covered.target) <= covered.radius
    return {"real": e.value.real, "imag": e.value.imag, "frequency_hz": e.frequency_hz,
            "damping_ratio": e.damping_ratio, "error": e.error, "rigid_share": share,
            "tolerance": tolerance, "status": getattr(e, "status", ""),
            "stabilisation": _number(getattr(e, "stabilisation", None)),
            "in_band": int(inside),
            "band_max_frequency_hz": covered.reach_hz if covered else math.nan,
            "band_reached": int(covered.reached) if covered else 0}


def _number(value) -> float:
    return math.nan if value is None else float(value)


def stabilisation_check(modal) -> str:
    """"included" (every bar holds the upwinding's sensitivity), "partial" (not those of the
    modes without a match at half the upwinding: typically the neutral motions, whose discrete
    pair changes its kind, and modes at the disc's edge), "failed" (none: Newton at half the
    upwinding did not converge) or "off"."""
    values = [getattr(e, "stabilisation", None) for e in modal]
    if not values or values[0] is None:
        return "off"
    missing = sum(math.isnan(v) for v in values)
    return "included" if missing == 0 else "failed" if missing == len(values) else "partial"


def band(modal) -> dict:
    """What the verdict covers: every eigenvalue within ``radius`` of the real shift
    ``target`` (the solve finds the nearest ones), which on the imaginary axis is the band 0 to
    ``max_frequency_hz``; the band asked for (``requested_hz``, steady.max_frequency) and
    whether it was ``reached``; the eigen-solves and pairs it took; the frequencies of the
    modes found (``frequency_range_hz``) and how many lie in the band asked for."""
    if not modal:
        return {"target": None, "radius": 0.0, "max_frequency_hz": 0.0, "requested_hz": 0.0,
                "reached": False, "solves": 0, "pairs": 0, "frequency_range_hz": [0.0, 0.0],
                "modes_in_band": 0}
    covered = getattr(modal[0], "band", None)
    if covered is None:      # EigenPairs of another solve: the farthest sets the radius
        sigma = getattr(modal[0], "target", 0.0)
        radius = max(abs(e.value - sigma) for e in modal)
        covered = Band(sigma, radius, math.sqrt(max(radius**2 - sigma**2, 0.0))
                       / (2.0 * math.pi), 0.0, 1, len(modal))
    f = [e.frequency_hz for e in modal]
    limit = covered.wanted_hz or covered.reach_hz
    return {"target": covered.target, "radius": covered.radius,
            "max_frequency_hz": covered.reach_hz, "requested_hz": covered.wanted_hz,
            "reached": covered.reached, "solves": covered.solves, "pairs": covered.pairs,
            "frequency_range_hz": [min(f), max(f)],
            "modes_in_band": sum(x <= limit for x in f)}


def verdict(modal, shares) -> dict:
    """"unstable" if a mode grows beyond its error bar (a neutral motion too: a growing slip
    mode under a falling friction law is physical), else "marginal" if an elastic mode's
    |Re lambda| is within its bar, else "stable"; the leading eigenvalue (the growing mode of
    largest Re lambda, else the elastic mode of largest Re lambda), the neutral modes (their
    Re lambda and bars) and the ``band`` covered. ``stable`` is verdict == "stable"."""
    modes = list(zip(modal, shares))
    tolerance = {id(e): describe(e, s)["tolerance"] for e, s in modes}
    growing = [(e, s) for e, s in modes if e.value.real > tolerance[id(e)]]
    elastic = [(e, s) for e, s in modes if s < NEUTRAL_SHARE]
    neutral = [(e, s) for e, s in modes if s >= NEUTRAL_SHARE]
    if growing:
        word, lead = "unstable", max(growing, key=lambda p: p[0].value.real)
    else:
        marginal = any(abs(e.value.real) <= tolerance[id(e)] for e, _ in elastic)
        word = "marginal" if marginal else "stable"
        lead = max(elastic, key=lambda p: p[0].value.real) if elastic else None
    return {"verdict": word if modes else "marginal", "stable": word == "stable" and bool(elastic),
            "stabilisation_check": stabilisation_check(modal),
            "leading_eigenvalue": describe(*lead) if lead else None,
            "neutral_modes": [describe(e, s) for e, s in neutral], "band": band(modal)}
