"""Sensor models: motor encoder and mass-angle sensors (strain gauges / Selspot).

Each measured angle is ``quantise(true + noise)``: Gaussian white noise of standard
deviation ``*_noise`` [rad], drawn from the simulator's seeded
``numpy.random.Generator``, then rounding to the resolution ``*_resolution`` [rad]
(0 = analog). The paper gives neither level (PAPER-NOTES §6); the defaults are a
10 000-count-per-turn encoder on the motor and 0.1 mrad of noise on the mass angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe

__all__ = ["Sensors"]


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
    """Noise and quantisation of the measured angles [rad]."""

    motor_resolution: float = 2 * math.pi / 10000
    motor_noise: float = 0.0
    mass_resolution: float = 0.0
    mass_noise: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("motor_resolution", "motor_noise", "mass_resolution", "mass_noise"):
            object.__setattr__(self, name, _non_negative(f"sensors.{name}", getattr(self, name)))

    @classmethod
    def ideal(cls) -> "Sensors":
        """Exact measurements: no noise, no quantisation."""
        return cls(motor_resolution=0.0, motor_noise=0.0, mass_resolution=0.0, mass_noise=0.0)

    @staticmethod
    def _quantise(value, resolution: float):
        return value if resolution == 0.0 else resolution * np.round(np.asarray(value) / resolution)

    def measure(self, rng: np.random.Generator, motor_angle: float,
                mass_angles: np.ndarray) -> tuple[float, np.ndarray]:
        """Measured ``(θm, Θ)`` for the true angles."""
        motor = motor_angle
        if self.motor_noise:
            motor = motor + self.motor_noise * rng.standard_normal()
        masses = np.array(mass_angles, dtype=float)
        if self.mass_noise:
            masses = masses + self.mass_noise * rng.standard_normal(masses.shape)
        return float(self._quantise(motor, self.motor_resolution)), self._quantise(masses, self.mass_resolution)
