"""How far a computed mode of the linearised rolling state can be trusted: the error bar on
its Re lambda, against which ``stability.verdict`` tells growth from decay.

For an eigenpair (lambda, x) of P(lambda) = lambda^2 M + lambda C + K (``steady.eigen``) the
modal coefficients m = x^H M x, c = x^H C x, k = x^H K x satisfy m lambda^2 + c lambda + k = 0
(x^H P(lambda) x = 0). The bar is the larger of the errors 1 and 2, plus 3 for a neutral mode,
plus 4 where it is asked for:

1. **The eigen-solve.** A residual r = P(lambda) x moves lambda by |y^H r| / |y^H P'(lambda) x|
   to first order (y the left eigenvector, P' = 2 lambda M + C). With y = x, which is exact for
   the conservative gyroscopic system (P(lambda)^T = P(-lambda), so y = x for lambda = i omega)
   and close for a weakly damped one: |x| |r| / |2 lambda m + c|. Measured 1e-12 to 1e-8 |lambda|.
2. **What the discrete model resolves**, ``MARGINAL_DAMPING`` |lambda|. The frictionless,
   undamped wheel rolling at 1 m/s is conservative in the continuum but for the bedding's
   vertical springs (no horizontal force on the sloping patch: a circulatory term of the order
   of the patch's slope). Its modes came out with |Re lambda| up to 2.3e-6 |lambda| (the
   default wheel, 1 cm tread, 0 to 95 Hz; larger for the higher, less resolved modes; 1e-7 and
   below for the slow ones), with the solve's error (item 1) at 1e-9 |lambda|: the matrices'
   own small non-conservative part (the support factor, the follower moment's tangent at the
   steady state's residual moment, the discretisation), not round-off. 1e-5 |lambda| is four
   times the largest seen and below any damping the model puts in (Kelvin-Voigt's
   omega tau / 2: 1.6e-3 at 1 Hz with the default tau = 5e-4 s); a damping ratio below it
   changes an amplitude by e in no fewer than 1.6e4 periods.
3. **A neutral motion's discrete defect.** The horizontal shift and the relabelling F w leave
   a continuum steady state unchanged: K has them as null vectors, and a mode in their span
   (``stability.rigid_shares`` >= ``stability.NEUTRAL_SHARE``) obeys m lambda^2 + c lambda = 0
   in the limit, lambda = 0 or -c/m (-c/m is the slip mode's rate, physical: under a falling
   friction law it grows). On the mesh the relabelling is not exactly free (the annulus is not
   rotationally invariant), k != 0 splits the double zero into a pair +-sqrt(-k/m) that falls
   with h (a real pair +-1.78 1/s on the default mesh, +-2.7i 1/s on a 2 cm tread). The bar
   adds |lambda - mu_0|, mu_0 the root of m mu^2 + c mu = 0 nearest lambda: the part of lambda
   that the defect k makes.
4. **The stabilisation's sensitivity** (``stability.stabilisation_spread``, with
   ``steady.stabilisation_check``, the default): the friction's upwinding is an O(h)
   inconsistency (``steady.forms``); how far Re lambda moves when it halves is added to the
   bar: the discretisation's own spread of Re lambda. On the default wheel at 1 % slip: 0.033
   1/s for the bounce (Re -0.88), 0.016 for the pitch (-2.56), 6 to 73 for the friction's
   heavily damped tread modes (Re -20 to -130: their damping is the stabilisation's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: |Re lambda| below this times |lambda| is not resolved by the discrete model (item 2 above).
MARGINAL_DAMPING = 1e-5


@dataclass(frozen=True)
class ModalCoefficients:
    """x^H M x, x^H C x, x^H K x of one eigenpair, |x|^2 and |P(lambda) x|."""

    m: complex
    c: complex
    k: complex
    norm2: float
    residual: float


def coefficients(K, C, M, pair) -> ModalCoefficients:
    """The modal coefficients of ``pair`` (an ``eigen.EigenPair``), x = real + i imag."""
    xr, xi = pair.real, pair.imag
    lam = pair.value
    work = xr.duplicate()
    quad, Pr, Pi = [], xr.duplicate(), xr.duplicate()
    Pr.set(0.0)
    Pi.set(0.0)
    for A, factor in ((K, 1.0), (C, lam), (M, lam * lam)):
        A.mult(xr, work)
        ar = work.copy()
        A.mult(xi, work)
        ai = work.copy()
        quad.append(complex(xr.dot(ar) + xi.dot(ai), xr.dot(ai) - xi.dot(ar)))
        # (factor) (ar + i ai) into P(lambda) x
        Pr.axpy(factor.real if isinstance(factor, complex) else factor, ar)
        Pi.axpy(factor.real if isinstance(factor, complex) else factor, ai)
        if isinstance(factor, complex):
            Pr.axpy(-factor.imag, ai)
            Pi.axpy(factor.imag, ar)
        ar.destroy()
        ai.destroy()
    k, c, m = quad
    residual = math.hypot(Pr.norm(), Pi.norm())
    norm2 = xr.dot(xr) + xi.dot(xi)
    for v in (work, Pr, Pi):
        v.destroy()
    return ModalCoefficients(m, c, k, norm2, residual)


def solve_error(lam: complex, q: ModalCoefficients) -> float:
    """Item 1: |x| |P(lambda) x| / |2 lambda m + c| (1/s)."""
    slope = abs(2.0 * lam * q.m + q.c)
    return math.sqrt(q.norm2) * q.residual / slope if slope > 0.0 else math.inf


def neutral_defect(lam: complex, q: ModalCoefficients) -> float:
    """Item 3: |lambda - mu_0|, mu_0 = 0 or -c/m, whichever is nearer lambda (1/s)."""
    roots = (0.0, -q.c / q.m) if q.m != 0 else (0.0,)
    return min(abs(lam - mu) for mu in roots)


def error_bar(lam: complex, q: ModalCoefficients, neutral: bool) -> float:
    """The tolerance on Re lambda of one mode: the larger of items 1 and 2, plus item 3 for a
    neutral mode (1/s). A neutral
    mode is a perturbed double zero, where a residual moves lambda by its square root, not to
    first order: sqrt(|x| |r| / |m|) stands for item 1 there."""
    if not neutral:
        return max(solve_error(lam, q), MARGINAL_DAMPING * abs(lam))
    solve = math.sqrt(math.sqrt(q.norm2) * q.residual / abs(q.m)) if q.m != 0 else math.inf
    # the defect adds to the others: a real pair +-sqrt(-k/m) made by the defect alone has
    # |lambda - mu_0| = |lambda| to round-off, and must not come out growing by that round-off
    return max(solve, MARGINAL_DAMPING * abs(lam)) + neutral_defect(lam, q)
