"""Observed order of the time integrators on the full model (contact, friction, drive).

Generalised-alpha (Chung–Hulbert, gamma = 1/2 - alpha_m + alpha_f) is second-order accurate;
the dissipative Newmark rule of ``time.integrator = "newmark"`` (gamma = (3 - rho)/(2 (1 + rho))
> 1/2 for rho_inf < 1) is first order. Each series halves dt twice on one coarse mesh; with no
reference solution the order comes from Richardson's ratio of successive differences,
p = log2(|q(dt) - q(dt/2)| / |q(dt/2) - q(dt/4)|), each difference the RMS over the drive of
the quantity's values at the coarsest run's times (which every finer run also steps to); the
contact force F_T at the coarsest run's force times (the level n+1-alpha_f where the steps
apply it, ``force_time``).

The scene is chosen to be in the asymptotic range at dt = 2 ms: a regularisation velocity
nu = 1e-2 m/s (at the default 1e-4 m/s the sticking patch is ~100x stiffer and needs much
smaller steps before the order shows; the work-precision study measures that case); the
settle phase ends at exactly ``time.settle_time`` for every dt (``at_rest`` is taken as met)
with a fixed settle damping, so that every run integrates the same equations.
"""

import math

import numpy as np

from conftest import simulation

SCENE = ["time.settle_time=0.06", "loads.ramp_time=0.03", "time.drive_time=0.04",
         "time.settle_damping=50.0", "friction.regularisation_velocity=1e-2"]
STEPS = (2e-3, 1e-3, 5e-4)
QUANTITIES = ("slip_velocity", "tangential_force", "z2")


def drive_series(integrator: str, dt: float) -> dict[str, np.ndarray]:
    sim = simulation(f"time.dt={dt}", f"time.dt_min={dt / 16}", f"time.integrator={integrator}",
                     *SCENE)
    sim.at_rest = lambda: True          # the same settle duration for every dt
    sim.run()
    assert sim.stats["retries"] == 0    # every run keeps its own fixed step
    drive = [r for r in sim.rows if r["phase"] == "drive"]
    return {name: np.array([r[name] for r in drive])
            for name in ("t", "force_time") + QUANTITIES}


def cubic(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """y(at) by the Lagrange cubic through the four samples around each point (x increasing,
    ``at`` inside x[1], x[-2])."""
    i = np.clip(np.searchsorted(x, at) - 2, 0, len(x) - 4)
    nodes = np.stack([x[i + k] for k in range(4)])
    out = np.zeros_like(at)
    for k in range(4):
        basis = np.ones_like(at)
        for m in range(4):
            if m != k:
                basis *= (at - nodes[m]) / (nodes[k] - nodes[m])
        out += basis * y[i + k]
    return out


def observed_orders(integrator: str) -> dict[str, float]:
    runs = [drive_series(integrator, dt) for dt in STEPS]
    coarse_t = runs[0]["t"]
    on_coarse = []
    for run in runs:
        index = np.searchsorted(run["t"], coarse_t - 1e-9 * STEPS[-1])
        assert np.allclose(run["t"][index], coarse_t, rtol=0, atol=1e-9)
        values = {name: run[name][index] for name in QUANTITIES}
        # F_T is the force of the step, at its force level t_n + (1 - alpha_f) dt, which moves
        # with dt: compared at the coarsest run's force times by cubic interpolation (a linear
        # one's O(dt^2) error on the patch's fast transients is as large as the integrator's)
        values["tangential_force"] = cubic(run["force_time"], run["tangential_force"],
                                           runs[0]["force_time"][2:-2])
        on_coarse.append(values)
    orders = {}
    for name in QUANTITIES:
        d1, d2 = (math.sqrt(np.mean((a[name] - b[name]) ** 2))
                  for a, b in zip(on_coarse, on_coarse[1:]))
        orders[name] = math.log2(d1 / d2)
    return orders


def test_generalised_alpha_is_second_order_in_time():
    """Measured 1.98 (slip), 1.98 (F_T at its force level), 1.99 (z2). Tolerance +-0.3: the pair (2, 1 ms) is
    still slightly pre-asymptotic (1.6-1.7 from 4 and 2 ms), and a first-order error, such as an
    inconsistent acceleration carried over the end of the settle damping (measured 1.5), is
    outside it."""
    orders = observed_orders("generalized-alpha")
    for name, order in orders.items():
        assert 1.7 <= order <= 2.3, (name, orders)


def test_dissipative_newmark_is_first_order_in_time():
    """Newmark with gamma = 0.61 (rho_inf = 0.8): measured 0.96 for the height z2, whose
    error is the integrator's alone; the slip and F_T mix first- and second-order terms at
    these steps (0.8 and 1.4), so only the height is held to first order, +-0.3."""
    orders = observed_orders("newmark")
    assert 0.7 <= orders["z2"] <= 1.3, orders
