"""Input shaping on the motor loop: the practitioner's baseline (issue 15).

The motor loop of Fig. 3 with the compensation (4) servoes the motor angle; the tip
profile ``Pp`` of the move, convolved with an input shaper
(:mod:`~flexarm.control.input_shaping`) designed for the *nominal* arm's first clamped
mode, is its reference:

    θmr(t) = Σ A_i Pp(t − t_i).

The compensation (4) decouples the motor from the beam, so the beam is driven by the
motor angle as by a base motion and vibrates in its clamped modes
(:meth:`~flexarm.model.arm.Arm.natural_frequencies`); the motor loop is linear, so
shaping its reference shapes the motor's motion. There is no tip feedback and no
estimation: the beam angles are used only by the compensation (4). When the payload
moves the clamped mode away from the design frequency the shaper leaves the residual
vibration ``V(ω)`` of :func:`~flexarm.control.input_shaping.residual_vibration`, which
nothing damps (the paper arms' beams are undamped).

The shaped reference is tabulated at the controller's sample instants ``k·T`` when the
controller is built (``Σ A_i Pp(kT − t_i)``, exact there; linear between samples for a
``step()`` at another time) and held at the final angle after the table. The signal
``tip_reference`` is the *unshaped* profile — the move the user asked for — so the
tracking error of a shaped run includes the shaper's delay (``shaper.duration``).

The whole step — the guard, the table, the motor loop — is the compiled block
:func:`shaped_step` that ``step()`` and the simulator both call.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import FINAL_WINDOW
from ..errors import DesignError, describe
from ..jit import Layout, jit, part
from ..model.arm import Arm
from .controller import (D_MOTOR, D_OWN, DESIGN_PREFIX, GUARD_REST, GUARD_WAIT, S_MOTOR, S_OWN,
                         Controller, guard_entry, output_ok, rest_current)
from .guard import MeasurementGuard, SafetySettings, log_status
from .input_shaping import InputShaper
from .measurement_filter import MeasurementFilter
from .motor_loop import MotorLoop, motor_loop_step

__all__ = ["ShapedMotorController", "shaped_step"]

# own design scalars; parts after the common ones
OWN_DESIGN = Layout("PERIOD")
PERIOD, = OWN_DESIGN
DESIGN = Layout("D_MOTOR_TABLE D_TIP_TABLE", after=DESIGN_PREFIX)
D_MOTOR_TABLE, D_TIP_TABLE = DESIGN
# own state (the signals)
OWN_STATE = Layout("TIP_REFERENCE MOTOR_REFERENCE")
TIP_REFERENCE, MOTOR_REFERENCE = OWN_STATE


class ShapedMotorController(Controller):
    """The motor loop following the shaped profile (module notes).

    Implements the controller interface: ``period``, ``reset()``,
    ``step(t, motor_angle, mass_angles) -> current``; ``signals()``, ``horizon``.

    Parameters
    ----------
    arm
        The nominal arm (the shaper's design; the motor loop's constants).
    profile
        Tip profile ``Pp`` (a :class:`~flexarm.control.profiles.ParabolicProfile` or
        :class:`~flexarm.control.profiles.QuasiParabolicProfile`).
    motor_loop
        The inner loop (its period is the controller's).
    shaper
        The input shaper of the reference.
    settle_time
        Added after the shaped move's end in ``horizon`` [s].
    safety
        Measurement screening and fallback; ``None``: the defaults.
    """

    SIGNALS = ("tip_reference", "motor_reference")

    def __init__(self, arm: Arm, profile, motor_loop: MotorLoop, shaper: InputShaper, *,
                 settle_time: float = 1.0, safety: SafetySettings | None = None) -> None:
        if not isinstance(shaper, InputShaper):
            raise DesignError(f"shaper: expected an InputShaper, got {describe(shaper)}")
        self.arm = arm
        self.profile = profile
        self.shaper = shaper
        self.motor_loop = motor_loop
        self.period = motor_loop.period
        self.adaptive = False
        self.estimator = None
        end = profile.end + shaper.duration
        self.horizon = end + settle_time
        #: Shortest run whose final stability window (FINAL_WINDOW) follows the shaped move [s].
        self.minimum_duration = end + FINAL_WINDOW
        samples = np.arange(int(math.ceil(end / self.period)) + 2) * self.period
        motor_table = shaper.apply(profile.evaluate, samples)
        tip_table = np.asarray(profile.evaluate(samples), dtype=float)
        self.safety = SafetySettings() if safety is None else safety
        self.guard = MeasurementGuard(self.safety, period=self.period, n=arm.n)
        self.measurement_filter = MeasurementFilter(None, period=self.period, n=arm.n)
        own = OWN_DESIGN.zeros()
        own[PERIOD] = self.period
        self._assemble(own, OWN_STATE.zeros(),
                       design_parts={D_MOTOR_TABLE: motor_table, D_TIP_TABLE: tip_table},
                       signal_indices=(TIP_REFERENCE, MOTOR_REFERENCE))
        self.reset()

    def reset(self) -> None:
        self.motor_loop.reset()
        self.measurement_filter.reset()
        self.guard.reset()
        own = self._own
        own[TIP_REFERENCE] = self.profile.initial
        own[MOTOR_REFERENCE] = self.profile.initial

    def service(self) -> None:
        """Nothing needs Python: the kernel never asks."""

    def estimate_event(self, estimate, rejected, uncertainty=math.nan):
        raise DesignError("shaped controller: it has no payload estimator")


@jit
def _table_at(table, t, period):
    """The table of samples ``k·period`` at ``t``: linear between samples, held at the
    ends."""
    x = t / period
    if not x > 0.0:
        return table[0]
    last = table.size - 1
    if x >= last:
        return table[last]
    k = int(math.floor(x))
    fraction = x - k
    if fraction == 0.0:
        return table[k]
    return table[k] + fraction * (table[k + 1] - table[k])


@jit
def _rest(d, s, own, motor_angle, masses):
    return rest_current(d, s, own, motor_angle, masses, TIP_REFERENCE, MOTOR_REFERENCE)


@jit
def shaped_step(d, s, log, t, motor_angle, masses):
    """One sample: ``(current [A], status)``.

    1. the guard screens ``(θm, Θ)`` (held values, or the rest mode, on bad samples);
    2. ``θmr`` = the shaped profile at ``t`` (the table);
    3. the motor loop (4) turns ``θmr`` into the current."""
    own = part(s, S_OWN)
    action, clean, motor_angle, masses = guard_entry(d, s, log, t, motor_angle, masses)
    if action == GUARD_REST:
        return _rest(d, s, own, motor_angle, masses), log_status(log)
    if action == GUARD_WAIT:
        return 0.0, log_status(log)
    period = part(d, D_OWN)[PERIOD]
    motor_reference = _table_at(part(d, D_MOTOR_TABLE), t, period)
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), motor_reference, motor_angle,
                              masses)
    own[TIP_REFERENCE] = _table_at(part(d, D_TIP_TABLE), t, period)
    own[MOTOR_REFERENCE] = motor_reference
    if not output_ok(d, s, log, t, 1, current, clean):
        current = _rest(d, s, own, motor_angle, masses)
    return current, log_status(log)


ShapedMotorController.kernel = staticmethod(shaped_step)
