"""The simulator's arm, one sample at a time: what the virtual arm steps in real time.

:func:`flexarm.simulate` runs its whole loop in one compiled call; a virtual arm that
stands in for hardware must instead be stepped by a clock, one sample at a time, with
whatever current arrived over the network. :class:`VirtualArm` is that per-sample face
over **the simulator's own kernels** — the plant (:func:`flexarm.sim.plant.advance` on
:meth:`Plant.tables <flexarm.sim.plant.Plant.tables>`), the sensors
(:func:`flexarm.sim.sensors.measure`, the draws of :meth:`Sensors.draws
<flexarm.sim.sensors.Sensors.draws>`) and the faults (:class:`~flexarm.sim.faults.FaultInjector`,
:func:`~flexarm.sim.faults.sensor_faults`, its plant changes) — called in the order the
simulator's loop calls them at sample ``k``:

1. the plant faults due at ``k`` change the arm (the state carries over);
2. the sensors read the plant at ``t_k = k·T`` and the sensor faults act
   (:meth:`VirtualArm.sample`);
3. the plant is integrated over ``[t_k, t_{k+1})`` with the current the amplifier holds
   (:meth:`VirtualArm.advance`), saturated by it.

Driven in lockstep with a controller (``advance`` given the current the controller
returned one sample earlier, 0 A at ``k = 0``) it reproduces ``flexarm.simulate`` bit
for bit with the same seed, sensors and faults (tests/test_hardware_virtual_arm.py): it
is the simulator's plant, not a second one. The noise is drawn one sample at a time from
the same seeded generator, which yields the same numbers as the simulator's draw of
every sample at once.

Not supported: :class:`~flexarm.sim.faults.SampleJitter` (a virtual arm stepped by a real
clock has real jitter instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe
from ..model.arm import Arm
from ..sim.faults import FaultInjector, SampleJitter, check_faults, sensor_faults
from ..sim.plant import Plant, advance, work_arrays
from ..sim.sensors import Sensors, measure

__all__ = ["VirtualArm", "Reading"]


@dataclass(frozen=True)
class Reading:
    """One sample of a :class:`VirtualArm`.

    Attributes
    ----------
    k
        Sample index (0 at the start).
    t
        Sample instant ``k·T`` [s].
    motor_angle, mass_angles
        What the sensors delivered (noise, quantisation and sensor faults included) [rad].
    true_motor_angle, true_mass_angles, true_motor_velocity
        The plant's true values at ``t`` [rad, rad/s].
    """

    k: int
    t: float
    motor_angle: float
    mass_angles: np.ndarray
    true_motor_angle: float
    true_mass_angles: np.ndarray
    true_motor_velocity: float


class VirtualArm:
    """The nonlinear plant, sensors and faults of the simulator, stepped sample by sample.

    Parameters
    ----------
    arm
        The actual arm (true payload).
    period
        Sample period ``T`` [s] (the controller's; 3 ms for the paper's loop).
    sensors
        Sensor model; ``Sensors()`` if omitted.
    faults
        Faults of :mod:`flexarm.sim.faults` (no ``SampleJitter``), timed from sample 0;
        their random draws are seeded from ``seed`` as in the simulator.
    seed
        Seed of the sensor noise (``numpy.random.default_rng(seed)``).
    steps
        The arm serves the samples ``k = 0 … steps`` (the faults' tables are made for
        them).
    measured
        Indices (0-based) of the plant's masses whose angles the sensors read, in order;
        default all.
    max_step, initial_motor_angle
        As :func:`flexarm.simulate`.
    """

    def __init__(self, arm: Arm, *, period: float, sensors: Sensors | None = None, faults=(),
                 seed: int | None = 0, steps: int, measured=None, max_step: float = 2.5e-4,
                 initial_motor_angle: float = 0.0) -> None:
        if not isinstance(arm, Arm):
            raise SimulationError(f"arm: expected a flexarm.Arm, got {describe(arm)}")
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise SimulationError(f"period: expected a positive time in s, got {describe(period)}")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise SimulationError(f"steps: expected a whole number of samples >= 1, got {describe(steps)}")
        sensors = Sensors() if sensors is None else sensors
        if not isinstance(sensors, Sensors):
            raise SimulationError(f"sensors: expected a flexarm.sim.Sensors, got {describe(sensors)}")
        faults = check_faults(faults)
        for i, fault in enumerate(faults):
            if isinstance(fault, SampleJitter):
                raise SimulationError(f"faults[{i}]: a SampleJitter cannot be injected into a "
                                      "virtual arm stepped by a real clock (its timing jitter "
                                      "is real); expected a sensor or plant fault")
        indices = np.arange(arm.n) if measured is None else np.asarray(measured, dtype=np.int64)
        if indices.ndim != 1 or indices.size == 0 or indices.min() < 0 or indices.max() >= arm.n:
            raise SimulationError(f"measured: expected indices of the arm's {arm.n} masses, "
                                  f"got {describe(measured)}")
        self.arm = arm
        self.period = float(period)
        self.steps = int(steps)
        self.sensors = sensors
        self.faults = faults
        self._indices = indices
        self._rng = np.random.default_rng(seed)
        self._parameters = sensors.parameters(indices.size, indices)
        self._injector = injector = FaultInjector(faults, n=indices.size, period=self.period,
                                                  steps=self.steps, seed=seed)
        self._table = injector.table[:injector.sensor_count]
        # every plant the faults will switch to, made now: no design work between samples
        plant = Plant(arm, max_step=max_step)
        self._tables = plant.tables(self.period)
        self._changes = []
        changed = arm
        for k, due in injector.changes:
            for fault in due:
                changed = fault.apply(changed)
            self._changes.append((k, changed, Plant(changed, max_step=max_step).tables(self.period)))
        state = plant.initial_state(initial_motor_angle)
        self._x = state.x.copy()
        self._regime = np.array([state.mode, state.direction], dtype=np.int64)
        self._work = work_arrays(self._x.size)
        self._events = np.empty((8 * max(t.steps for t in [self._tables] +
                                         [c[2] for c in self._changes]) + 8, 2))
        self._counts = np.zeros(1, dtype=np.int64)
        self._values = np.empty(indices.size + 1)
        self.k = 0
        self._sampled = False
        #: Friction transitions (stick/slip) so far.
        self.friction_events = 0

    @property
    def n(self) -> int:
        """Number of mass angles the sensors read."""
        return int(self._indices.size)

    @property
    def current_limit(self) -> float:
        """The amplifier's limit now [A] (an AmplifierSaturation fault lowers it)."""
        return float(self._tables.limit)

    @property
    def finished(self) -> bool:
        """All ``steps + 1`` samples were taken and the last interval integrated."""
        return self.k > self.steps

    def sample(self) -> Reading:
        """Measure sample ``k`` (after the plant faults due at ``k``)."""
        if self._sampled:
            raise SimulationError(f"sample {self.k} was already taken; expected advance() first")
        if self.finished:
            raise SimulationError(f"the virtual arm served its {self.steps + 1} samples")
        k = self.k
        while self._changes and self._changes[0][0] == k:
            _, self.arm, self._tables = self._changes.pop(0)
        t = k * self.period
        x = self._x
        values = self._values
        draws = self.sensors.draws(self._rng, 1, self._indices.size)[0]
        values[0] = measure(self._parameters, x, draws, values[1:])
        if self._table.shape[0]:
            injector = self._injector
            sensor_faults(self._table, injector.channels, injector.state, injector.draws,
                          float(injector.times[k]), values)
        self._sampled = True
        n = self.arm.n
        return Reading(k=k, t=t, motor_angle=float(values[0]), mass_angles=values[1:].copy(),
                       true_motor_angle=float(x[0]), true_mass_angles=x[2:2 + n].copy(),
                       true_motor_velocity=float(x[1]))

    def advance(self, current: float) -> float:
        """Hold ``current`` [A] over ``[t_k, t_{k+1})``; returns what the amplifier applied
        (saturated). After the last sample nothing is integrated."""
        if not self._sampled:
            raise SimulationError(f"sample {self.k} not taken yet; expected sample() first")
        current = float(current)
        if not math.isfinite(current):
            raise SimulationError(f"current: expected a finite current in A, got {describe(current)}")
        applied = min(max(current, -self._tables.limit), self._tables.limit)
        if self.k < self.steps:
            self._counts[0] = 0
            if not advance(self._tables, self._x, self._regime, current, self.k * self.period,
                           self._events, self._counts, self._work):
                raise SimulationError(f"friction model: more than 8 stick/slip transitions in one "
                                      f"step near t={self.k * self.period:.6f} s; reduce max_step")
            self.friction_events += int(self._counts[0])
        self._sampled = False
        self.k += 1
        return applied
