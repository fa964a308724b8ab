"""Step control: the step the physics allows, besides convergence.

Besides convergence, the physics limits the step (``StepLimit``): a tread point must not pass
more than one tread element (``mesh.tread_size``), nor a quarter of the contact length, in one
step, or the patch is not resolved in time (a fast-spinning wheel turned 10 degrees a step at
2 ms, and its contact forces were a multiple of the weight at one instant and zero the next).
The step is time.dt / 2^k for the smallest k that meets this at the rotation rate at the start
of the step; the run warns once where it cuts time.dt, and run.json's ``step_control`` says
how many steps it cut and to what. The tread nodes' element-passing frequency
|omega| R degree / tread_size is to stay below the Nyquist frequency 1 / (2 dt), so that the
method's line does not alias into the spectra (the travel limit alone allows it up to 1 / dt;
for P2 nodes, at twice the elements' frequency, it is the tighter limit). With
``PASSING_LIMIT`` (the default) the step is cut for it down to time.dt_min: the step control
doing its job, so the run prints one line (``passing_note``) but is not warned; where
time.dt_min cannot keep the line out (or without ``PASSING_LIMIT``), run.json's
``step_control`` records the steps where it lies above and warns (``aliasing_warning``).
"""

from __future__ import annotations

import logging
import math

logger = logging.getLogger(__name__)

#: A tread point travels at most this many tread elements (mesh.tread_size) in one step ...
TREAD_ELEMENTS_PER_STEP = 1.0
#: ... and at most this part of the contact length.
CONTACT_LENGTH_PER_STEP = 0.25
#: The tread's nodes pass the patch at |omega| R / (tread_size / degree): that element-passing
#: frequency is to stay at most this fraction of the Nyquist frequency 1 / (2 dt) ...
PASSING_NYQUIST_FRACTION = 1.0
#: ... which the step control enforces (cutting the step, down to time.dt_min) where this is
#: True; else it only records in run.json's step_control where the line lies above the Nyquist
#: frequency, and warns there.
PASSING_LIMIT = True


class StepLimit:
    """The largest step time.dt / 2^k over which the tread travels at most
    ``TREAD_ELEMENTS_PER_STEP`` tread elements and ``CONTACT_LENGTH_PER_STEP`` of the contact
    length, at the wheel's rotation rate omega (tread speed |omega| R relative to the centre),
    and, with ``PASSING_LIMIT``, down to time.dt_min, whose Nyquist frequency 1 / (2 dt) is at
    least the tread nodes' element-passing frequency |omega| R degree / tread_size over
    ``PASSING_NYQUIST_FRACTION`` (the travel limit alone lets that line lie between 1 / (2 dt)
    and 1 / dt, where it aliases into the spectra). Where the step taken does not keep it out,
    it counts the steps and warns once (``summary``: run.json's step_control). A cut for the
    travel is a run's warning (time.dt is too long for the physics: the advisor rejects such
    a run); a cut for the passing line alone is a note (the run's result is the same).

    The travel limit guards the patch against being skipped; the passing limit keeps the
    method's own line out of the band the spectra show. Neither is an accuracy criterion."""

    def __init__(self, scene, comm):
        self.scene, self.comm = scene, comm
        self.limited_steps = 0
        self.passing_steps = 0          # steps cut by the passing limit alone
        self.aliased_steps = 0          # steps where time.dt_min could not keep it out
        self.passing_ratio = 0.0        # the largest passing frequency / Nyquist frequency
        self.smallest = scene.time.dt
        self.warning: str | None = None         # the travel limit cut the step (a warning)
        self.passing_note: str | None = None    # the passing limit cut it (step control)
        self.passing_warning: str | None = None  # the line above the Nyquist frequency

    def passing_frequency(self, omega: float) -> float:
        """The tread nodes' element-passing frequency (Hz) at the rotation rate omega."""
        sc = self.scene
        return abs(omega) * sc.wheel.outer_radius * sc.mesh.degree / sc.mesh.tread_size

    def __call__(self, omega: float, contact_length: float, t: float) -> float:
        sc = self.scene
        travel = TREAD_ELEMENTS_PER_STEP * sc.mesh.tread_size
        if contact_length > 0.0:
            travel = min(travel, CONTACT_LENGTH_PER_STEP * contact_length)
        speed = abs(omega) * sc.wheel.outer_radius
        dt = sc.time.dt
        # the passing limit: dt <= fraction / (2 f_pass), down to dt_min
        passing = self.passing_frequency(omega)
        k_pass = (max(math.ceil(math.log2(2.0 * passing * dt / PASSING_NYQUIST_FRACTION)), 0)
                  if passing > 0.0 else 0)
        k_floor = max(math.floor(math.log2(dt / sc.time.dt_min) + 1e-12), 0)
        k_travel = math.ceil(math.log2(speed * dt / travel)) if speed * dt > travel else 0
        k = max(k_travel, min(k_pass, k_floor) if PASSING_LIMIT else 0)
        limit = dt / 2**k
        self.passing_ratio = max(self.passing_ratio, 2.0 * passing * limit)
        if k_pass > k:                  # the line above the step's Nyquist frequency
            self._aliasing(t, omega, passing, limit)
        if k == 0:
            return dt
        self.limited_steps += 1
        self.smallest = min(self.smallest, limit)
        if k_travel > 0 and self.warning is None:
            self.warning = (
                f"time.dt = {dt:.3g} s is too long for the rotation: at t = {t:.4g} s the wheel "
                f"turns at {abs(omega):.3g} rad/s and its tread would travel "
                f"{1e3 * speed * dt:.3g} mm a step, more than {1e3 * travel:.3g} mm (one tread "
                "element, mesh.tread_size, or a quarter of the contact length); the steps are "
                "cut to time.dt / 2^k from here on (run.json: step_control)")
            self._say(self.warning)
        if k > k_travel:                # cut by the passing limit
            self.passing_steps += 1
            if self.passing_note is None:
                self.passing_note = (
                    f"the step is cut to {limit:.3g} s from t = {t:.4g} s: the tread's nodes "
                    f"pass the patch at {passing:.4g} Hz ({abs(omega):.3g} rad/s), above the "
                    f"Nyquist frequency {0.5 / dt:.4g} Hz of time.dt = {dt:.3g} s, where the "
                    "line would alias into the spectra (run.json: step_control)")
                self._say(self.passing_note)
        return limit

    def _say(self, message: str) -> None:
        if self.comm.rank == 0:
            logger.warning(message)

    def _aliasing(self, t: float, omega: float, passing: float, limit: float) -> None:
        """Count, and warn once: the passing line above the Nyquist frequency of the step."""
        self.aliased_steps += 1
        if self.passing_warning is None:
            why = ("the smallest step time.dt_min allows" if PASSING_LIMIT else
                   "the step (the step control does not cut for it: PASSING_LIMIT)")
            self.passing_warning = (
                f"the tread's nodes pass the patch at {passing:.4g} Hz at t = {t:.4g} s "
                f"({abs(omega):.3g} rad/s), above the Nyquist frequency {0.5 / limit:.4g} Hz "
                f"of {why} ({limit:.3g} s): the element-passing line aliases into the spectra "
                "(run.json: step_control)")
            self._say(self.passing_warning)

    def summary(self) -> dict:
        return {"limited_steps": self.limited_steps, "smallest_dt": self.smallest,
                "tread_elements_per_step": TREAD_ELEMENTS_PER_STEP,
                "contact_length_per_step": CONTACT_LENGTH_PER_STEP,
                "passing_nyquist_fraction": PASSING_NYQUIST_FRACTION,
                "passing_limited_steps": self.passing_steps,
                "aliased_steps": self.aliased_steps,
                "largest_passing_over_nyquist": self.passing_ratio,
                "passing_note": self.passing_note,
                "aliasing_warning": self.passing_warning}

    def warnings(self) -> list[str]:
        """The run's warnings of the step control: a step cut for the travel, and (with
        ``PASSING_LIMIT``) the passing line that time.dt_min could not keep out."""
        aliasing = [self.passing_warning] if self.passing_warning and PASSING_LIMIT else []
        return ([self.warning] if self.warning else []) + aliasing

    #: What a checkpoint keeps of the step control (``state``, ``restore``).
    _STATE = ("limited_steps", "passing_steps", "aliased_steps", "passing_ratio", "smallest",
              "warning", "passing_note", "passing_warning")

    def state(self) -> dict:
        return {name: getattr(self, name) for name in self._STATE}

    def restore(self, state: dict) -> None:
        """A resumed run's step control as the checkpoint left it (an older checkpoint holds
        the first counters only: the others start anew)."""
        for name in self._STATE:
            if name in state:
                setattr(self, name, state[name])
