"""Reference profiles for the tip, ``Pp(t)`` (section 4, Fig. 6).

A *parabolic* profile (order 2) is bang–bang acceleration: ``+a`` for the first half of
the move, ``−a`` for the second, with ``a = 4·distance/duration²``. Every derivative is
exact (no numerical differentiation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, describe

__all__ = ["ParabolicProfile"]


@dataclass(frozen=True)
class ParabolicProfile:
    """Rest-to-rest parabolic profile.

    Parameters
    ----------
    distance
        Tip displacement [rad] (may be negative).
    duration
        Time of the move [s].
    start
        Time at which the move begins [s].
    initial
        Tip angle before the move [rad].
    """

    distance: float
    duration: float
    start: float = 0.0
    initial: float = 0.0

    def __post_init__(self) -> None:
        for name in ("distance", "duration", "start", "initial"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise DesignError(f"profile.{name}: expected a finite number, got {describe(value)}")
        if self.duration <= 0:
            raise DesignError(f"profile.duration: expected a time > 0 s, got {describe(self.duration)}")
        if self.distance == 0:
            raise DesignError("profile.distance: expected a non-zero angle in rad, got 0")

    @property
    def acceleration_level(self) -> float:
        """``a = 4·distance/duration²`` [rad/s²]."""
        return 4.0 * self.distance / self.duration**2

    @property
    def end(self) -> float:
        """Time at which the move ends [s]."""
        return self.start + self.duration

    @property
    def final(self) -> float:
        """Tip angle after the move [rad]."""
        return self.initial + self.distance

    def evaluate(self, t, order: int = 0):
        """``d^order Pp / dt^order`` at ``t`` (scalar or array); orders 0–4."""
        if order not in (0, 1, 2, 3, 4):
            raise DesignError(f"profile derivative order: expected 0..4, got {describe(order)}")
        tau = np.clip(np.asarray(t, dtype=float) - self.start, 0.0, self.duration)
        half = 0.5 * self.duration
        a = self.acceleration_level
        first = tau <= half
        late = tau - half
        if order == 0:
            out = np.where(first, 0.5 * a * tau**2,
                           0.5 * a * half**2 + a * half * late - 0.5 * a * late**2)
            out = self.initial + out
        elif order == 1:
            out = np.where(first, a * tau, a * half - a * late)
        elif order == 2:
            raw = np.asarray(t, dtype=float) - self.start
            out = np.where((raw < 0) | (raw >= self.duration), 0.0, np.where(raw < half, a, -a))
        else:  # impulses at the switches: zero almost everywhere
            out = np.zeros_like(tau)
        return float(out) if np.ndim(out) == 0 else out
