"""Sensor models: motor encoder and mass-angle sensors (strain gauges / Selspot).

Each measured angle is ``quantise(true + offset + noise)``: a constant calibration
offset (mass angles only, ``mass_offset`` [rad]: one value for every mass or one per
mass — a sensor zeroed on a slightly bent beam, a camera's misalignment), Gaussian white
noise of standard deviation ``*_noise`` [rad], drawn from the simulator's seeded
``numpy.random.Generator``, then rounding to the resolution ``*_resolution`` [rad]
(0 = analog). The paper gives neither level (docs/simulator.md); the defaults are a
10 000-count-per-turn encoder on the motor and 0.1 mrad of noise on the mass angles.

The compiled block :func:`measure` reads the plant's state with the draws of one sample
(motor first, then the masses); :meth:`Sensors.draws` takes every sample's draws from
the seeded generator at once, in the same order as one ``measure`` per sample would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe
from ..jit import jit

__all__ = ["Sensors", "measure"]


def _non_negative(name: str, value: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise SimulationError(f"{name}: expected a number in rad, got {describe(value)}") from None
    if not math.isfinite(number) or number < 0:
        raise SimulationError(f"{name}: expected a finite angle >= 0 rad, got {describe(value)}")
    return number


@dataclass(frozen=True)
class Sensors:
    """Noise, quantisation and calibration offsets of the measured angles [rad]."""

    motor_resolution: float = 2 * math.pi / 10000
    motor_noise: float = 0.0
    mass_resolution: float = 0.0
    mass_noise: float = 1e-4
    mass_offset: float | tuple = 0.0

    def __post_init__(self) -> None:
        for name in ("motor_resolution", "motor_noise", "mass_resolution", "mass_noise"):
            object.__setattr__(self, name, _non_negative(f"sensors.{name}", getattr(self, name)))
        offsets = np.atleast_1d(np.asarray(self.mass_offset, dtype=object))
        try:
            values = tuple(float(v) for v in offsets)
        except (TypeError, ValueError):
            values = ()
        if (offsets.ndim != 1 or not values or any(isinstance(v, (bool, str)) for v in offsets)
                or not all(math.isfinite(v) for v in values)):
            raise SimulationError(f"sensors.mass_offset: expected a finite angle in rad, or one "
                                  f"per mass, got {describe(self.mass_offset)}")
        object.__setattr__(self, "mass_offset", values[0] if np.ndim(self.mass_offset) == 0 else values)

    @classmethod
    def ideal(cls) -> "Sensors":
        """Exact measurements: no noise, no quantisation."""
        return cls(motor_resolution=0.0, motor_noise=0.0, mass_resolution=0.0, mass_noise=0.0)

    def parameters(self, n: int, indices=None) -> np.ndarray:
        """``(motor_resolution, motor_noise, mass_resolution, mass_noise, offset_1 …
        offset_n, index_1 … index_n)`` for :func:`measure` reading ``n`` mass angles:
        those of the plant's masses ``indices`` (0-based; default ``0 … n−1``)."""
        offsets = np.broadcast_to(np.asarray(self.mass_offset, dtype=float), (n,)) \
            if np.ndim(self.mass_offset) == 0 or len(self.mass_offset) == n else None
        if offsets is None:
            raise SimulationError(f"sensors.mass_offset: expected one offset, or {n} (one per "
                                  f"mass), got {len(self.mass_offset)}")
        indices = np.arange(n) if indices is None else np.asarray(indices)
        return np.concatenate([[self.motor_resolution, self.motor_noise, self.mass_resolution,
                                self.mass_noise], offsets, indices.astype(float)])

    def draws(self, rng: np.random.Generator, samples: int, n: int) -> np.ndarray:
        """The standard normal draws of ``samples`` samples, shape ``(samples, columns)``:
        one column for the motor if it is noisy, then ``n`` for the masses if they are."""
        columns = (1 if self.motor_noise else 0) + (n if self.mass_noise else 0)
        if columns == 0:
            return np.zeros((samples, 1))
        return rng.standard_normal((samples, columns))

    def measure(self, rng: np.random.Generator, motor_angle: float,
                mass_angles: np.ndarray) -> tuple[float, np.ndarray]:
        """Measured ``(θm, Θ)`` for the true angles, drawing from ``rng``."""
        masses = np.array(mass_angles, dtype=float)
        x = np.concatenate([[motor_angle, 0.0], masses])
        out = np.empty(masses.size)
        motor = measure(self.parameters(masses.size), x, self.draws(rng, 1, masses.size)[0], out)
        return motor, out


@jit
def _quantise(value, resolution):
    return value if resolution == 0.0 else resolution * np.rint(value / resolution)


@jit
def measure(parameters, x, draws, masses):
    """Sensors reading the plant state ``x = (θm, ωm, Θ, …)`` with one sample's standard
    normal ``draws`` (motor first if it is noisy, then the masses): writes the measured
    mass angles into ``masses`` and returns the measured motor angle [rad].

    ``parameters = (motor_resolution, motor_noise, mass_resolution, mass_noise, offsets…,
    indices…)`` (:meth:`Sensors.parameters`): ``masses[i]`` reads the plant's mass
    ``indices[i]``."""
    motor_resolution, motor_noise = parameters[0], parameters[1]
    mass_resolution, mass_noise = parameters[2], parameters[3]
    column = 0
    motor = x[0]
    count = masses.size
    if motor_noise != 0.0:
        motor = motor + motor_noise * draws[0]
        column = 1
    for i in range(count):
        value = x[2 + int(parameters[4 + count + i])] + parameters[4 + i]
        if mass_noise != 0.0:
            value = value + mass_noise * draws[column + i]
        masses[i] = _quantise(value, mass_resolution)
    return _quantise(motor, motor_resolution)
