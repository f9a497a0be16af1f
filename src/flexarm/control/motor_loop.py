"""The inner (motor-position) loop of Fig. 3, with the compensation (4).

At each sample ``k`` (period ``T``, 3 ms in the paper)::

    w[k] = θmr[k] − B(z)·θm[k]                      B(z) = b0 + b1 z⁻¹   (feedback)
    i[k] = A(z)·w[k] + i_c[k]                        A(z) = a0 + a1 z⁻¹   (forward)
    i_c  = (Ct ± CF)/K,  Ct = H Θ + h_{n+1} θm      (3), (4)

and ``i[k]`` is limited to the amplifier's current. ``A(1)`` is the loop gain [A/rad];
``B(1) = 1`` makes the motor settle on its reference. The paper's design (6.1.1):
``A(z) = 17.442 − 2.442 z⁻¹``, ``B(z) = 6.667 − 5.667 z⁻¹``.

Friction compensation: the sign of ``CF`` in (4) is the sign of the motor velocity,
estimated by the backward difference (17). At rest (no encoder motion over one sample)
the velocity has no sign; flexarm then uses the sign of the current the loop demands,
so that the compensation helps the motor break away in the direction it is asked to go
(``friction_sign="velocity-or-demand"``, the default); ``"velocity"`` applies no
Coulomb compensation at rest.

The loop is the compiled block :func:`motor_loop_step` over two arrays: the frozen
design ``d`` (layout ``A0 … USE_DEMAND``, then the ``n`` coupling coefficients ``H`` from
index ``H``) and the state ``s`` (layout ``PREVIOUS_MOTOR … COMPENSATION``).
:class:`MotorLoop` packs them and calls the block; the controllers call the same block
from their own compiled steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..errors import DesignError, SimulationError, describe
from ..jit import Block, Layout, inline, interpreted, jit
from ..model.arm import Arm

__all__ = ["MotorLoopDesign", "MotorLoop", "PAPER_MOTOR_LOOP", "motor_loop_step",
           "motor_loop_reset"]

# design array d: the compensators, the constants of (4), then H (n values)
DESIGN = Layout("A0 A1 B0 B1 K CF H_MOTOR LIMIT USE_DEMAND", tail="H")
A0, A1, B0, B1, K, CF, H_MOTOR, LIMIT, USE_DEMAND, H = DESIGN
# state array s
STATE = Layout("PREVIOUS_MOTOR HAS_PREVIOUS PREVIOUS_W COMPENSATION")
PREVIOUS_MOTOR, HAS_PREVIOUS, PREVIOUS_W, COMPENSATION = STATE

_FRICTION_SIGNS = ("velocity-or-demand", "velocity")


@dataclass(frozen=True)
class MotorLoopDesign:
    """First-order forward and feedback compensators of Fig. 3 at period ``period``."""

    a0: float
    a1: float
    b0: float
    b1: float
    period: float = 0.003

    def __post_init__(self) -> None:
        for name in ("a0", "a1", "b0", "b1", "period"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise DesignError(f"motor_loop.{name}: expected a finite number, got {describe(value)}")
        if self.period <= 0:
            raise DesignError(f"motor_loop.period: expected a time > 0 s, got {describe(self.period)}")
        if abs(self.b0 + self.b1 - 1.0) > 1e-3:
            raise DesignError(
                f"motor_loop: expected B(1) = b0 + b1 = 1 so the motor settles on its reference, "
                f"got {self.b0 + self.b1:g}"
            )

    @property
    def forward(self) -> control.TransferFunction:
        """``A(z)`` as a python-control transfer function [A/rad]."""
        return control.tf([self.a0, self.a1], [1.0, 0.0], self.period)

    @property
    def feedback(self) -> control.TransferFunction:
        """``B(z)`` as a python-control transfer function."""
        return control.tf([self.b0, self.b1], [1.0, 0.0], self.period)

    def closed_loop(self, arm: Arm) -> control.TransferFunction:
        """Linear ``θm/θmr`` of the compensated motor (5) with ZOH and one-sample delay."""
        motor = arm.motor
        plant = control.tf([motor.torque_constant / motor.inertia],
                           [1.0, motor.viscous_friction / motor.inertia, 0.0])
        delay = control.tf([1.0], [1.0, 0.0], self.period)
        loop = control.c2d(plant, self.period, method="zoh") * delay
        return control.minreal(control.feedback(self.forward * loop, self.feedback), verbose=False)


PAPER_MOTOR_LOOP = MotorLoopDesign(a0=17.442, a1=-2.442, b0=6.667, b1=-5.667, period=0.003)


@inline
def motor_loop_step(d, s, motor_reference, motor_angle, masses):
    """One sample of Fig. 3 with the compensation (4): the current [A] for this sample
    (applied at the next), limited to the amplifier's current.

    ``w[k] = θmr − B(z)·θm``, ``i = A(z)·w + (H Θ + h θm ± CF)/K``; the sign of ``CF``
    is that of the backward difference (17) of ``θm``, or at rest that of the demand
    when ``d[USE_DEMAND]``. Inputs must be finite (the callers check)."""
    previous = motor_angle if s[HAS_PREVIOUS] == 0.0 else s[PREVIOUS_MOTOR]
    w = motor_reference - (d[B0] * motor_angle + d[B1] * previous)
    demand = d[A0] * w + d[A1] * s[PREVIOUS_W]
    s[PREVIOUS_W] = w
    s[PREVIOUS_MOTOR] = motor_angle
    s[HAS_PREVIOUS] = 1.0
    velocity = motor_angle - previous  # sign of (17); T > 0 does not change it
    if velocity != 0.0:
        sign = 1.0 if velocity > 0 else -1.0
    elif d[USE_DEMAND] != 0.0 and demand != 0.0:
        sign = 1.0 if demand > 0 else -1.0
    else:
        sign = 0.0
    coupling = d[H_MOTOR] * motor_angle
    for i in range(masses.size):
        coupling += d[H + i] * masses[i]
    compensation = (coupling + sign * d[CF]) / d[K]
    s[COMPENSATION] = compensation
    current = demand + compensation
    return min(max(current, -d[LIMIT]), d[LIMIT])


@jit
def motor_loop_reset(s):
    """Forget the previous sample (the loop starts afresh)."""
    s[PREVIOUS_MOTOR] = 0.0
    s[HAS_PREVIOUS] = 0.0
    s[PREVIOUS_W] = 0.0
    s[COMPENSATION] = 0.0


class MotorLoop(Block):
    """Stateful inner loop: ``step(θmr, θm, Θ) -> current`` once per ``design.period``.

    Parameters
    ----------
    arm
        The nominal arm: supplies ``K``, ``CF``, ``H``, ``h_{n+1}`` and the current limit
        (none of which depends on the payload).
    design
        The compensators ``A(z)``, ``B(z)``.
    friction_sign
        ``"velocity-or-demand"`` (default) or ``"velocity"``; see the module docstring.
    compensate_friction, compensate_coupling
        Switch the two terms of (4) on or off.

    Attributes
    ----------
    parameters, state
        The arrays of :func:`motor_loop_step` (a controller may hold them as views into
        its own arrays: :meth:`bind`).
    """

    def __init__(self, arm: Arm, design: MotorLoopDesign = PAPER_MOTOR_LOOP, *,
                 friction_sign: str = "velocity-or-demand", compensate_friction: bool = True,
                 compensate_coupling: bool = True) -> None:
        if friction_sign not in _FRICTION_SIGNS:
            raise DesignError(
                f"friction_sign: expected one of {', '.join(_FRICTION_SIGNS)}, got {describe(friction_sign)}"
            )
        self.design = design
        self.period = design.period
        self.n = arm.n
        coupling = np.array(arm.beam.coupling) if compensate_coupling else np.zeros(arm.n)
        d = DESIGN.zeros(arm.n)
        d[A0], d[A1], d[B0], d[B1] = design.a0, design.a1, design.b0, design.b1
        d[K] = arm.motor.torque_constant
        d[CF] = arm.motor.coulomb_friction if compensate_friction else 0.0
        d[H_MOTOR] = arm.beam.coupling_motor if compensate_coupling else 0.0
        d[LIMIT] = arm.motor.current_limit
        d[USE_DEMAND] = 1.0 if friction_sign == "velocity-or-demand" else 0.0
        d[H:] = coupling
        self.parameters = d
        self.state = STATE.zeros()

    @property
    def coulomb_friction(self) -> float:
        """The Coulomb friction ``CF`` the compensation (4) cancels [N·m] (0: none)."""
        return float(self.parameters[CF])

    @property
    def current_limit(self) -> float:
        """The amplifier's current limit [A]."""
        return float(self.parameters[LIMIT])

    def reset(self) -> None:
        interpreted(motor_loop_reset)(self.state)

    def step(self, motor_reference: float, motor_angle: float, mass_angles) -> float:
        """Current [A] for this sample (to be applied at the next one).

        Raises
        ------
        SimulationError
            If an input is not finite: a non-finite current must never reach the
            amplifier (the controllers' guard holds the last good sample instead).
        """
        masses = np.asarray(mass_angles, dtype=float)
        if masses.shape != (self.n,):
            raise SimulationError(f"mass_angles: expected {self.n} angles, got shape {masses.shape}")
        if not (math.isfinite(motor_reference) and math.isfinite(motor_angle)
                and np.all(np.isfinite(masses))):
            raise SimulationError(
                f"motor loop: non-finite input (motor_reference={motor_reference!r}, "
                f"motor_angle={motor_angle!r}, mass_angles={masses.tolist()!r}); expected finite angles in rad")
        return motor_loop_step(self.parameters, self.state, float(motor_reference),
                               float(motor_angle), masses)
