"""Tip-mass estimation from the beam equation (1), section 5.1.

The tip row of (1) reads ``m_n θn'' = f``, ``f = C_n·(EI·A Θ + EI·B θm)``, and ``f`` does
not depend on any mass. Three estimators follow:

- ``"acceleration"`` (18): ``m_n = f / θn''``;
- ``"double-integration"`` (19): ``m_n = ∫∫ f / Δθn``, no derivative of the noisy tip;
- ``"intermediate"``: ``m_n = ∫ f / Δθn'`` (one derivative, one integral).

Each is applied as a least-squares fit over all samples since the motion started
(``m = Σ y·x / Σ x²`` with ``x`` the tip term and ``y`` the force term), which equals
the paper's pointwise ratio for exact data and averages noise otherwise. Motions need
not start at zero: the tip angle and ``f`` are referred to their values at rest just
before the motion (averaged over up to ``rest_samples`` samples), so an initial angle
or a constant calibration offset in ``f`` cancels. The arm must start at rest.

For ``"acceleration"`` and ``"intermediate"`` every signal is first low-pass filtered
(first order, ``filter_cutoff`` rad/s, 100 in the paper) — all alike, so the relation
still holds — and the tip derivative comes from a least-squares parabola over the last
``window`` samples, taken at the window's centre (the force term is delayed to match).

The estimate is *released* ``release_after`` seconds after the motion starts (0.15 s in
the paper), if it is finite and within ``mass_range``; otherwise it is rejected and
``estimate`` stays ``None`` (the controller keeps its nominal tuning).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..errors import DesignError, describe
from ..model.arm import Arm

__all__ = ["PayloadEstimator", "ESTIMATOR_METHODS"]

ESTIMATOR_METHODS = ("double-integration", "acceleration", "intermediate")


class PayloadEstimator:
    """Estimate the tip mass ``m_n`` on line from the measured angles.

    Parameters
    ----------
    arm
        Nominal arm: supplies ``EI·A`` and ``EI·B`` (independent of the masses).
    period
        Sample time of ``update`` calls [s].
    start
        Time the motion starts [s].
    method
        One of ``ESTIMATOR_METHODS``.
    release_after
        Seconds after ``start`` at which the estimate is released.
    filter_cutoff
        Low-pass cut-off [rad/s] for the derivative-based methods.
    window
        Samples in the parabola fit (odd, ≥ 5).
    mass_range
        ``(low, high)`` [kg]: a released estimate outside it is rejected.
    rest_samples
        Samples before ``start`` averaged for the reference at rest.
    """

    def __init__(self, arm: Arm, *, period: float, start: float,
                 method: str = "double-integration", release_after: float = 0.15,
                 filter_cutoff: float = 100.0, window: int = 9,
                 mass_range: tuple[float, float] | None = None, rest_samples: int = 16) -> None:
        if method not in ESTIMATOR_METHODS:
            raise DesignError(f"estimator: expected one of {', '.join(ESTIMATOR_METHODS)}, got {describe(method)}")
        if not (isinstance(window, int) and window >= 5 and window % 2 == 1):
            raise DesignError(f"estimator.window: expected an odd number of samples >= 5, got {describe(window)}")
        for name, value in (("period", period), ("release_after", release_after),
                            ("filter_cutoff", filter_cutoff)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"estimator.{name}: expected a positive number, got {describe(value)}")
        if mass_range is None:
            mass_range = (arm.tip_mass / 20.0, arm.tip_mass * 20.0)
        low, high = (float(v) for v in mass_range)
        if not (0 < low < high and math.isfinite(high)):
            raise DesignError(f"estimator.mass_range: expected 0 < low < high in kg, got {describe(mass_range)}")
        self.method = method
        self.period = float(period)
        self.start = float(start)
        self.release_after = float(release_after)
        self.mass_range = (low, high)
        self.window = window
        self._row_a = np.array(arm.beam.stiffness[-1])
        self._row_b = float(arm.beam.input[-1])
        self._alpha = math.exp(-filter_cutoff * period)  # exact pole of the first-order filter
        self._rest_samples = rest_samples
        # least-squares parabola over the window: coefficient rows for value, slope, curvature
        tau = (np.arange(window) - (window - 1) / 2) * period
        design = np.vander(tau, 3, increasing=True)
        self._fit = np.linalg.pinv(design)  # rows: c0, c1, c2 (θ ≈ c0 + c1 τ + c2 τ²)
        self.reset()

    def reset(self) -> None:
        self.estimate: float | None = None
        self.running: float | None = None
        self.rejected: str | None = None
        self.released_at: float | None = None
        self._rest_f: deque = deque(maxlen=self._rest_samples)
        self._rest_tip: deque = deque(maxlen=self._rest_samples)
        self._f0 = 0.0
        self._tip0 = 0.0
        self._started = False
        self._filtered: np.ndarray | None = None
        self._tips: deque = deque(maxlen=self.window)
        self._forces: deque = deque(maxlen=self.window)
        self._integral1 = 0.0
        self._integral2 = 0.0
        self._previous_f = 0.0
        self._sxy = 0.0
        self._sxx = 0.0

    def _force(self, motor_angle: float, masses: np.ndarray) -> float:
        return float(self._row_a @ masses + self._row_b * motor_angle)

    def update(self, t: float, motor_angle: float, mass_angles) -> None:
        """Feed one sample of measured angles."""
        if self.estimate is not None or self.rejected is not None:
            return
        signals = np.concatenate([[motor_angle], np.asarray(mass_angles, dtype=float)])
        if self.method != "double-integration":
            if self._filtered is None:
                self._filtered = signals.copy()
            else:
                self._filtered = self._alpha * self._filtered + (1 - self._alpha) * signals
            signals = self._filtered
        force = self._force(signals[0], signals[1:])
        tip = float(signals[-1])
        if t < self.start - 1e-12:
            self._rest_f.append(force)
            self._rest_tip.append(tip)
            return
        if not self._started:
            self._started = True
            if self._rest_f:
                self._f0 = float(np.mean(self._rest_f))
                self._tip0 = float(np.mean(self._rest_tip))
            else:
                self._f0, self._tip0 = force, tip
            self._previous_f = force - self._f0
        force -= self._f0
        tip -= self._tip0
        self._accumulate(force, tip)
        if self._sxx > 0:
            self.running = self._sxy / self._sxx
        if t >= self.start + self.release_after - 1e-12:
            self._release(t)

    def _accumulate(self, force: float, tip: float) -> None:
        T = self.period
        previous_i1 = self._integral1
        self._integral1 += 0.5 * T * (force + self._previous_f)
        self._previous_f = force
        if self.method == "double-integration":
            self._integral2 += 0.5 * T * (self._integral1 + previous_i1)
            x, y = tip, self._integral2
        else:
            self._tips.append(tip)
            self._forces.append(self._integral1 if self.method == "intermediate" else force)
            if len(self._tips) < self.window:
                return
            coefficients = self._fit @ np.fromiter(self._tips, float, self.window)
            x = coefficients[1] if self.method == "intermediate" else 2.0 * coefficients[2]
            y = self._forces[(self.window - 1) // 2]
        self._sxy += x * y
        self._sxx += x * x

    def _release(self, t: float) -> None:
        value = self.running
        low, high = self.mass_range
        if value is None or not math.isfinite(value):
            self.rejected = "no motion seen: the tip did not move enough to estimate its mass"
        elif not low <= value <= high:
            self.rejected = f"estimate {value:.4g} kg outside the physical range [{low:.4g}, {high:.4g}] kg"
        else:
            self.estimate = float(value)
        self.released_at = t
