"""The transient model driven by a steady state's balanced loads tends to that state
(``fenics_rolling.steady.crosscheck``; the full study is ``studies/steady_crosscheck.py``).

The steady state of a driven wheel on the suite's coarse mesh gives M and F_Z = -F_T; the
transient model, pushed to the same speed and driven by them, oscillates about a rolling
state that decays (the 16 Hz fore-aft/rotation mode of the wheel on its tyre and the sticking
contact) and carries the steady F_T: F_T can equal
-F_Z on average only if the wheel does not accelerate, which needs the moment M - F_T h that
the steady solver computed (the rolling resistance) to hold in the transient model as well.
Measured (the study, mesh 0.02/0.01, 1 s at 1 ms, rho_inf = 1): F_T to 4e-4, the rolling
resistance moment to 7 %, the slip to 25 % (11 % at tread 0.005: the two models' creep curves
converge toward each other), the 16 Hz rate to 1.5 % of the eigenvalue. This test:
the suite's coarser tread (0.02 m), 0.3 s at 2 ms; ~45 s with a cold JIT, ~20 s warm.
The sliding wheel under a falling law: its slip mode, a real eigenvalue, against the
transient started on the steady state (``test_the_slip_mode_grows_in_the_transient_...``).
"""

import numpy as np
import pytest
from mpi4py import MPI

from conftest import COARSE, simulation
from fenics_rolling.scene import load_scene
from fenics_rolling.steady import crosscheck as xc
from fenics_rolling.steady.solver import SteadySolver

SPEED, OVERSPIN = 1.0, 0.005
#: The transient's settle, drive and step (the drive: ~4 periods of the 16 Hz mode after the
#: loads' 0.05 s ramp).
RUN = ["time.settle_time=0.1", "time.drive_time=0.3", "time.dt=2e-3", "time.rho_inf=1.0",
       "solver.max_iterations=40"]

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial (the study: 2 ranks)")


def test_transient_tends_to_the_steady_state():
    solver = SteadySolver(load_scene(None, COARSE), MPI.COMM_WORLD)
    solver.static()
    height = solver.summary()["centre_height"]
    solver.at(-SPEED / height * (1.0 + OVERSPIN), SPEED)
    st = solver.summary()
    assert 0.2 < st["friction_ratio"] < 0.6          # driven, far from saturation
    sim = simulation(*RUN, f"loads.moment={st['moment']!r}",
                     f"loads.axle_force={st['axle_force']!r}", f"time.initial_speed={SPEED}")
    sim.run()
    series = {k: np.array([r[k] for r in sim.rows]) for k in ("t", "tangential_force",
                                                               "slip_velocity", "v1", "z2")}
    series["phase"] = np.array([r["phase"] for r in sim.rows])
    for column in ("normal_force", "omega", "contact_length", "stick_fraction",
                   "slip_ratio", "friction_ratio"):
        series[column] = np.array([r[column] for r in sim.rows])
    mean, std, drift, window = xc.late_means(series, 0.5)
    rel = xc.relative(st, mean)
    # measured: F_T -2.0e-3, F_N -7e-5, v1 -1.9e-3, slip ratio 0.52, std 29 vs 40 N/m
    assert abs(rel["tangential_force"]) < 5e-3
    assert abs(rel["normal_force"]) < 2e-3
    assert abs(rel["v1"]) < 5e-3
    # the transient creeps less than the steady solver on a coarse tread (the gap about
    # halves with the tread's element size: ratio 0.52 here at 0.02 m, 0.75 at 0.01, 0.89 at
    # 0.005 in the study)
    assert 0.3 < mean["slip_velocity"] / st["slip_velocity"] < 1.0
    # the oscillation about the state decays: the late half's F_T fluctuation below the
    # fluctuation just after the loads' ramp
    t, f = xc.drive(series, "tangential_force")
    early = (t > t[0] + 0.06) & (t < window[0])
    assert std["tangential_force"] < 0.9 * np.std(f[early])


#: The unstable state (docs/steady.md, "Where it moves, and where it grows"): 8 m/s, 3 % overspin, the
#: patch in full sliding; the pitch mode grows (+2.35 + 99.9i on the 0.02/0.01 mesh; on this
#: coarse tread 0.02 m: +2.265 + 99.87i). The step 2 ms: the run's step control halves it to
#: 1 ms at ~0.2 s (a quarter of the contact length a step, 13 mm; the fit interpolates onto
#: the 2 ms grid).
UNSTABLE_SPEED, UNSTABLE_OVERSPIN = 8.0, 0.03
#: The drive: the growth from the push (~0.15 s to full sliding) up to just before the contact
#: is first lost at its troughs (~0.65 s after the drive's start in the study).
UNSTABLE_RUN = ["time.settle_time=0.1", "time.drive_time=0.6", "time.dt=2e-3",
                "time.rho_inf=1.0", "solver.max_iterations=40"]


def test_sliding_pitch_mode_grows_in_the_transient():
    """Measured in the study (studies/unstable_growth.py on a steady_crosscheck run, mesh
    0.02/0.01, 1 ms and 0.5 ms): the pencil's pitch term on [0.15, 0.6] s of the drive
    +2.09 ... +2.59 (six signals, both steps), 99.9 ... 100.2 rad/s, against the eigenvalue
    +2.347 + 99.92i; after the contact is lost (0.66 s) the growth slows to ~+0.5 ... +1.
    This test (tread 0.02 m, its steps cut to 0.5 ms by the passing limit and fitted at that
    step): z2 +2.245 + 100.09i, F_T +2.241 + 100.06i against +2.265 + 99.87i (at 2 ms steps,
    before the limit: +2.19 + 99.72i, +2.22 + 99.72i); ~35 s warm."""
    from fenics_rolling.steady import crosscheck_fits as fits_
    from fenics_rolling.steady import stability

    solver = SteadySolver(load_scene(None, COARSE), MPI.COMM_WORLD)
    solver.static()
    height = solver.summary()["centre_height"]
    solver.at(-UNSTABLE_SPEED / height * (1.0 + UNSTABLE_OVERSPIN), UNSTABLE_SPEED)
    st = solver.summary()
    assert st["friction_ratio"] > 0.999 and st["stick_fraction"] == 0.0   # full sliding
    modal, _, _ = stability.spectrum(solver, 6)
    pitch = min((e.value for e in modal if e.value.imag > 0),
                key=lambda z: abs(z.imag - 100.0))
    assert 2.0 < pitch.real < 2.6 and abs(pitch.imag - 99.87) < 0.5     # measured +2.265+99.87i
    sim = simulation(*UNSTABLE_RUN, f"loads.moment={st['moment']!r}",
                     f"loads.axle_force={st['axle_force']!r}",
                     f"time.initial_speed={UNSTABLE_SPEED}")
    sim.run()
    drive = [r for r in sim.rows if r["phase"] == "drive"]
    t = np.array([r["t"] for r in drive])
    assert np.all(np.array([r["normal_force"] for r in drive]) > 0.0)   # still in contact
    stick = np.array([r["stick_fraction"] for r in drive])
    late = t > t[0] + 0.15
    assert np.nanmean(stick[late]) < 0.1                                 # (almost) fully sliding
    # the step control cuts 2 ms to 0.5 ms (the coarse tread's nodes pass the patch at ~800 Hz):
    # the fit samples at the step taken (at 2 ms the resampling would fold that line in)
    step = float(np.median([r["dt"] for r in drive[1:]]))
    for name in ("z2", "tangential_force"):
        y = np.array([r[name] for r in drive])
        tu, yu = fits_.uniform(t, y, step)
        fit = fits_.fit_decay(tu, yu, t[0] + 0.15, tu[-1], windows=3)
        terms = [m for m in fit["main_terms"] if m["share"] >= 0.05]
        near = min(terms, key=lambda m: abs(m["im"] - pitch.imag))
        print(f"{name}: {near['re']:+.3f} {near['im']:+.2f}i against {pitch:.4g}")
        # the oscillation grows at the eigenvalue's rate: within 25 % of Re, 2 % of Im
        assert abs(near["im"] - pitch.imag) < 0.02 * pitch.imag
        assert abs(near["re"] - pitch.real) < 0.25 * pitch.real


#: A stiff wheel sliding under a falling law whose slope barely changes over the slip's
#: excursion (kappa(s) = 0.6 + 0.5 exp(-|s| / 1 m/s): over the 0.03 m/s that the slip moves
#: in the window, the slope changes by 3 %): the slip mode is a real eigenvalue.
SLIDING = ["mesh.tread_size=0.02", "output.probes=[]", "output.fields=false",
           "wheel.outer_radius=0.25", "wheel.hub_radius=0.16", "material.young_modulus=6e7",
           "friction.law=stribeck-arctan", "friction.coefficient=0.6",
           "friction.static_coefficient=1.1", "friction.stribeck_velocity=1.0"]


@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_the_slip_mode_grows_in_the_transient_at_its_eigenvalue(dt):
    """Item 7's real mode against the transient model: the sliding wheel (slip ratio -5 %,
    no facet sticking) has a growing real eigenvalue, the slip mode (translation and spin;
    ``test_steady``: its rate is the creep slope's (dF_T/ds)(1/m + h^2/I)). The transient
    model, started on the steady state itself (``Simulation.start_drive_from``: its
    displacement and velocity, the loads M and F_Z = -F_T on at once, no settle), leaves it at
    that rate: the slip s(t) = s_inf + A exp(lambda t) + small oscillations, the matrix
    pencil's real term over 0.12 s. The steady state is solved without the friction's
    upwinding (Galerkin: nothing sticks, and the upwinded tread forces, O(h) off the
    transient's, start a 24 Hz oscillation of 8e-3 m/s in s, against 2e-3 without; the
    eigenvalue moves by 1e-3). Measured 35.93 (dt 1 ms) and 35.82 (0.5 ms) against 36.58 1/s
    (-1.8 %, -2.1 %); within 5 % (the transient's own discretisation of the sliding patch,
    the slope's 3 % change over the excursion, the pencil's fit beside the oscillations)."""
    from fenics_rolling.post.exponentials import matrix_pencil
    from fenics_rolling.steady import stability

    scene = load_scene(None, COARSE[:1] + SLIDING + ["steady.speed=1",
                                                     "steady.slip_ratio=-0.05"])
    solver = SteadySolver(scene, MPI.COMM_WORLD)
    solver.solve(scene.steady)
    solver.forms.upwind.value = 0.0
    solver.newton()
    state = solver.find_slip_ratio(-0.05)
    assert state["stick_fraction"] == 0.0
    modal, _, _ = stability.spectrum(solver, 4)
    slip = max((e for e in modal if e.neutral), key=lambda e: e.value.real)
    assert slip.value.imag == 0.0 and slip.value.real > 20.0
    solver.update_fields()
    sim = simulation(*SLIDING, f"loads.moment={state['moment']!r}",
                     f"loads.axle_force={state['axle_force']!r}", "loads.ramp_time=0",
                     "time.settle_time=1e-9", "time.drive_time=0.12", f"time.dt={dt}",
                     "time.rho_inf=1.0", "output.every=100000")
    sp = solver.problem
    assert np.array_equal(sim.problem.V.tabulate_dof_coordinates(),
                          sp.V.tabulate_dof_coordinates())
    sim.start_drive_from(sp.u_n.x.array, sp.v_n.x.array)
    first = sim.rows[0]
    weight = sim.weight
    # it starts on the state: the forces to 1e-4 of the weight
    assert abs(first["tangential_force"] - state["tangential_force"]) < 1e-4 * weight
    assert abs(first["normal_force"] - state["normal_force"]) < 1e-4 * weight
    sim.drive()
    s = np.array([r["slip_velocity"] for r in sim.rows])
    assert len(s) == round(0.12 / dt) + 1          # uniform steps: the pencil's sampling
    fit = matrix_pencil(s, dt, detrend="none")
    # the growing real terms (an oscillation's |Im| is ~150 rad/s; 1 rad/s allows round-off)
    real = [(share, r.real) for r, share in zip(fit.rates, fit.shares)
            if abs(r.imag) < 1.0 and r.real > 5.0 and share > 0.05]
    assert fit.residual < 0.01 and real          # measured 7e-4 and 9e-4 of the signal
    rate = max(real)[1]
    print(f"slip mode in the transient {rate:.4g} 1/s against the eigenvalue "
          f"{slip.value.real:.4g}")
    assert rate == pytest.approx(slip.value.real, rel=0.05)
