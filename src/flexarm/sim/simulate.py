"""The sampled-data simulator.

The plant is continuous (``Plant``); the controller is a discrete object driven only
through its interface (``period``, ``reset()``, ``step(t, motor_angle, mass_angles)``).
At every sample instant ``t_k = k·T``:

1. the sensors read the plant (noise and quantisation from a seeded generator);
2. ``controller.step(t_k, θm, Θ)`` returns a current;
3. that current is applied from ``t_{k+1}`` — the one-sample computational delay of
   Fig. 3 — and held (zero-order hold) until ``t_{k+2}``; the amplifier saturates it.

Multi-rate controllers (an outer loop slower than the inner one) keep their own clocks
inside ``step()``; the simulator calls ``step()`` once per ``period``.

The simulator records every signal at the sample instants in a
:class:`SimulationResult`; plotting and metrics live in :mod:`flexarm.report` and
:mod:`flexarm.analysis`.

Faults (:mod:`flexarm.sim.faults`) are injected with ``faults=[...]``: sensor faults
change what ``step()`` is given, plant faults change the actual arm mid-run, jitter
moves the sample instants. Without faults the loop computes exactly what it computes
with ``faults=()`` — the same random draws in the same order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError, describe
from ..model.arm import Arm
from .faults import FaultInjector, check_faults
from .plant import STICK, Plant
from .sensors import Sensors

__all__ = ["SimulationResult", "simulate", "run_length"]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Every signal of one run, sampled at the controller's instants ``t``.

    Attributes
    ----------
    t
        Sample instants [s], shape ``(N,)`` (``k·T``; the true, jittered instants with a
        :class:`~flexarm.sim.faults.SampleJitter` fault).
    motor_angle, mass_angles
        True plant angles [rad], shapes ``(N,)`` and ``(N, n)``.
    measured_motor_angle, measured_mass_angles
        What the sensors delivered to the controller [rad].
    motor_velocity
        True motor velocity [rad/s].
    current
        Current the amplifier applied during ``[t_k, t_{k+1})`` [A] (after saturation).
    current_command
        Current the controller returned at ``t_k`` (applied from ``t_{k+1}``) [A].
    stuck
        True where the motor was stuck by friction at ``t_k``.
    signals
        The controller's own signals (``controller.signals()``), e.g. ``tip_reference``,
        ``motor_reference``, ``payload_estimate``; each an array of shape ``(N,)``.
    events
        Friction transitions ``(time, "stick" | "slip+" | "slip-")``.
    payload_estimate
        The controller's ``payload_estimate`` at the end of the run [kg], or ``None``.
    controller_events
        The controller's fail-safe events ``(time, kind, detail)`` (its ``events``
        attribute at the end of the run; see :mod:`flexarm.control.guard`), e.g.
        ``"bad-sample"``, ``"fallback"``, ``"estimate-rejected"``.
    faults
        The faults injected (:mod:`flexarm.sim.faults`).
    """

    arm: Arm
    period: float
    seed: int | None
    t: np.ndarray
    motor_angle: np.ndarray
    motor_velocity: np.ndarray
    mass_angles: np.ndarray
    measured_motor_angle: np.ndarray
    measured_mass_angles: np.ndarray
    current: np.ndarray
    current_command: np.ndarray
    stuck: np.ndarray
    signals: dict = field(default_factory=dict)
    events: tuple = ()
    payload_estimate: float | None = None
    controller_events: tuple = ()
    faults: tuple = ()

    @property
    def bad_samples(self) -> int:
        """Samples the controller screened out (its ``"bad-sample"`` events)."""
        return sum(1 for event in self.controller_events if event[1] == "bad-sample")

    @property
    def tip_angle(self) -> np.ndarray:
        """True tip angle ``θn`` [rad]."""
        return self.mass_angles[:, -1]

    @property
    def tip_reference(self) -> np.ndarray:
        """The tip reference actually commanded (``θnr``) [rad]."""
        if "tip_reference" not in self.signals:
            raise SimulationError("result: the controller reported no 'tip_reference' signal")
        return self.signals["tip_reference"]

    @property
    def tip_error(self) -> np.ndarray:
        """``θnr − θn`` [rad]."""
        return self.tip_reference - self.tip_angle


def run_length(controller, duration: float | None) -> tuple[float, float]:
    """``(period, duration)`` of a run: the controller's period and ``duration`` (default
    ``controller.horizon``), both checked to be positive times [s]."""
    period = float(getattr(controller, "period", float("nan")))
    if not (math.isfinite(period) and period > 0):
        raise SimulationError(f"controller.period: expected a positive time in s, got {describe(period)}")
    if duration is None:
        duration = getattr(controller, "horizon", None)
        if duration is None:
            raise SimulationError("duration: not given and the controller has no 'horizon'")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration: expected a positive time in s, got {describe(duration)}")
    return period, duration


def simulate(arm: Arm, controller, *, duration: float | None = None, seed: int | None = 0,
             sensors: Sensors | None = None, max_step: float = 2.5e-4,
             initial_motor_angle: float = 0.0, faults=()) -> SimulationResult:
    """Run ``controller`` on the nonlinear plant of ``arm``.

    Parameters
    ----------
    arm
        The actual arm (true payload). The controller was designed from its own
        (nominal) model and never sees this one.
    controller
        Any object with ``period``, ``reset()`` and ``step(t, motor_angle,
        mass_angles) -> current``. Optional: ``signals() -> dict`` of floats recorded
        each sample, ``payload_estimate``, and ``horizon`` (default duration [s]).
    duration
        Simulated time [s]; defaults to ``controller.horizon``.
    seed
        Seed of the ``numpy.random.Generator`` behind the sensor noise.
    sensors
        Sensor model; ``Sensors()`` (the documented defaults) if omitted.
    max_step
        Largest integration step of the plant [s].
    initial_motor_angle
        The arm starts at rest, undeflected, at this angle [rad].
    faults
        Faults to inject (:mod:`flexarm.sim.faults`), applied in the order given; their
        random draws come from generators of their own, seeded from ``seed``.
    """
    period, duration = run_length(controller, duration)
    sensors = Sensors() if sensors is None else sensors
    faults = check_faults(faults)
    rng = np.random.default_rng(seed)
    plant = Plant(arm, max_step=max_step)
    state = plant.initial_state(initial_motor_angle)
    steps = int(round(duration / period))
    n = arm.n

    t = np.arange(steps + 1) * period
    injector = None
    clock = t  # the instants the controller believes it samples at
    if faults:
        injector = FaultInjector(faults, n=n, period=period, steps=steps, seed=seed)
        t = injector.times
        jitter = injector.jitter is not None
        sensor_faults = injector.has_sensor_faults
        actual = arm
    motor = np.empty(steps + 1)
    velocity = np.empty(steps + 1)
    masses = np.empty((steps + 1, n))
    measured_motor = np.empty(steps + 1)
    measured_masses = np.empty((steps + 1, n))
    applied = np.empty(steps + 1)
    command = np.empty(steps + 1)
    stuck = np.empty(steps + 1, dtype=bool)
    signals: dict[str, list[float]] = {}
    events: list = []
    report = getattr(controller, "signals", None)

    controller.reset()
    held = 0.0  # nothing computed yet: the amplifier starts at zero
    for k in range(steps + 1):
        if injector is not None:
            changed = injector.plant_change(float(t[k]), actual)
            if changed is not None:  # the state carries over to the changed arm
                actual = changed
                plant = Plant(actual, max_step=max_step)
        x = state.x
        motor[k], velocity[k] = x[0], x[1]
        masses[k] = x[2:2 + n]
        stuck[k] = state.mode == STICK
        m_motor, m_masses = sensors.measure(rng, x[0], x[2:2 + n])
        if injector is not None and sensor_faults:
            m_motor, m_masses = injector.measure(float(t[k]), m_motor, m_masses)
        measured_motor[k], measured_masses[k] = m_motor, m_masses
        current = float(controller.step(float(clock[k]), m_motor, m_masses.copy()))
        if not math.isfinite(current):
            raise SimulationError(
                f"controller.step returned {describe(current)} at t={t[k]:.4f} s; expected a finite current in A"
            )
        command[k] = current
        applied[k] = plant.saturate(held)
        if report is not None:
            for name, value in report().items():
                signals.setdefault(name, []).append(value)
        if k < steps:
            if injector is not None and jitter:
                plant.advance(state, held, float(t[k + 1] - t[k]), events, float(t[k]))
            else:
                plant.advance(state, held, period, events, float(t[k]))
        held = current

    return SimulationResult(
        arm=arm, period=period, seed=seed, t=t, motor_angle=motor, motor_velocity=velocity,
        mass_angles=masses, measured_motor_angle=measured_motor,
        measured_mass_angles=measured_masses, current=applied, current_command=command,
        stuck=stuck,
        signals={name: np.asarray(values, dtype=float) for name, values in signals.items()},
        events=tuple(events), payload_estimate=getattr(controller, "payload_estimate", None),
        controller_events=tuple(tuple(event) for event in getattr(controller, "events", ())),
        faults=faults,
    )
