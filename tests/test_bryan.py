"""Bryan's effect (1890): a thin free ring spinning at Omega. In the co-rotating frame its n-th
in-plane flexural pair, omega_n in a ring at rest, splits into two waves travelling round it,
omega_n +- 2 n Omega / (n^2 + 1) (the standing pattern precesses at 2 Omega / (n^2 + 1)
against the ring). For the inextensional thin ring the split is exact at any Omega: the
co-rotating modal equation is (n^2 + 1) omega^2 -+ 4 n Omega omega - k_n = 0 with the
centrifugal -Omega^2 in k_n alike for both waves, so the roots' magnitudes differ by
4 n Omega / (n^2 + 1). A thick annulus approaches it as its thickness t goes to zero: its
pairs split by 2 n Omega / (n^2 + 1) (1 + O((t/R)^2)) (the extension and the rotary inertia
of the section).

The modes come from the steady machinery (``steady.stability.matrices``, the axle-frame
linearisation, about u = 0 of a free wheel: no bedding, loads, gravity, friction or damping),
in which a mode of circumferential wave number n is the co-rotating one shifted,
lambda = mu - i n Omega (``test_steady.test_spinning_annulus_is_the_corotating_spectrum_shifted``):
mu = lambda + i n Omega, n from the mode itself.
"""

from __future__ import annotations

import pytest
from mpi4py import MPI

from fenics_rolling.scene import load_scene
from fenics_rolling.steady import stability
from fenics_rolling.steady.eigen import quadratic_eigenpairs
from fenics_rolling.steady.solver import SteadySolver

RADIUS = 0.3
#: rad/s: an eighth of the thinnest ring's omega_2 (~13 rad/s at t = 2 cm)
OMEGA = 1.5


def corotating_pairs(thickness: float, omega: float):
    """{n: (omega_low, omega_high)} of the co-rotating frequencies (rad/s) of the flexural pairs
    n = 2, 3 of a free annulus of outer radius RADIUS and the given thickness spinning at
    omega, from the axle-frame eigenvalues lambda and each mode's n."""
    size = 0.49 * thickness        # two elements across (P2), <= t/2
    scene = load_scene(None, [f"wheel.outer_radius={RADIUS}",
                              f"wheel.hub_radius={RADIUS - thickness}", f"mesh.size={size}",
                              f"mesh.tread_size={size}", "material.retardation_time=0",
                              "friction.law=none", "loads.axle_load=0", "loads.gravity=0",
                              "loads.moment=0", "loads.axle_force=0", "output.probes=[]",
                              "output.fields=false"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    p = solver.problem
    p.params.level.value = -100.0                    # the bedding far below
    solver.forms.omega.value = omega
    K, C, M = stability.matrices(solver)             # about u = 0
    pairs = quadratic_eigenpairs(K, C, M, nev=16, target=0.5 * omega, comm=MPI.COMM_WORLD)
    found: dict[int, list[float]] = {}
    upper = [e for e in pairs if e.value.imag > 0.0]
    for e, n in zip(upper, stability.wave_numbers(solver, upper)):
        assert abs(n - round(n)) < 0.02, n
        n = round(n)
        if abs(n) in (2, 3):
            found.setdefault(abs(n), []).append(abs((e.value + 1j * n * omega).imag))
    for A_ in (K, C, M):
        A_.destroy()
    return {n: tuple(sorted(v)) for n, v in found.items()}


@pytest.fixture(scope="module")
def splits():
    """{thickness: {n: split / Bryan's 2 n Omega / (n^2 + 1)}} for t = 4 and 2 cm."""
    out = {}
    for t in (0.04, 0.02):
        pairs = corotating_pairs(t, OMEGA)
        out[t] = {}
        for n, freqs in pairs.items():
            assert len(freqs) == 2, (t, n, freqs)
            low, high = freqs
            out[t][n] = 0.5 * (high - low) / (2.0 * n * OMEGA / (n * n + 1))
        print(f"Bryan: t = {t} m: pairs {pairs}, split / Bryan's {out[t]}")
    return out


def test_a_spinning_thin_annulus_splits_its_flexural_pairs_by_bryans_factor(splits):
    """The n = 2 and 3 pairs of a free annulus (R 0.3 m) spinning at 1.5 rad/s, in the
    co-rotating frame: each split by Bryan's 2 n Omega / (n^2 + 1) to 1 % at t = 2 cm (t/R =
    0.067; measured 0.9987 and 0.9959 of it; 0.9946 and 0.9838 at t = 4 cm), and the thick
    annulus approaches the thin ring as t^2: halving t divides the defect by 3 to 5.5
    (measured 4.1 and 4.0)."""
    for n in (2, 3):
        thin, thick = splits[0.02][n], splits[0.04][n]
        assert thin == pytest.approx(1.0, abs=0.01), (n, thin)
        assert 3.0 < abs(thick - 1.0) / abs(thin - 1.0) < 5.5, (n, thin, thick)
