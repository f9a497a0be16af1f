"""Tip-mass estimation from the beam equation (1), section 5.1.

The tip row of (1) reads ``m_n θn'' = f``, ``f = C_n·(EI·A Θ + EI·B θm)``, and ``f`` does
not depend on any mass. Three estimators follow, from the motion's start ``t0``:

- ``"acceleration"`` (18): ``m_n θn''(t) = f(t)``;
- ``"intermediate"``: ``m_n (θn'(t) − v0) = ∫ f``  (one derivative, one integral);
- ``"double-integration"`` (19): ``m_n (θn(t) − θ0 − v0 (t − t0)) = ∫∫ f``, no
  derivative of the noisy tip angle.

Each relation is fitted by linear least squares over all samples since ``t0``. For
exact data this equals the paper's pointwise ratio; with noise it averages. The initial
tip angle ``θ0`` and velocity ``v0`` are fitted as nuisance unknowns, so motions need
not start at zero, and an arm that is not perfectly still at the start (jiggling under
sensor noise) does not bias the estimate. A constant calibration offset in ``f`` is
*not* separable from the mass in (19) (both grow as ``t²`` on a parabolic profile) —
the sensitivity the paper reports; ``subtract_rest_force=True`` removes it by averaging
``f`` over ``rest_samples`` samples before ``t0`` (right only if the arm is then at rest).

For ``"acceleration"`` and ``"intermediate"`` every signal is first low-pass filtered
(first order, ``filter_cutoff`` rad/s, 100 in the paper) — all alike, so the relation
still holds — and the tip derivative comes from a least-squares parabola over the last
``window`` samples, taken at the window's centre (the force term is delayed to match).

Release. With ``release="time"`` the estimate is released ``release_after`` seconds
after ``t0`` (0.15 s in the paper, for (19) on the single-mass arm). With
``release="consistent"`` (for (18), whose early values are unreliable while ``θn'' ≈ 0``)
it is released at the first sample, no earlier than ``release_after``, at which the
running estimate has stayed within ``±consistency_tolerance`` (relative) of its current
value over the last ``consistency_samples`` samples; if that has not happened by
``max_time`` after ``t0`` the estimate is rejected as inconsistent. Either way a
released value must be finite and within ``mass_range``, else it is rejected,
``estimate`` stays ``None`` and the controller keeps its nominal tuning.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..errors import DesignError, describe
from ..model.arm import Arm

__all__ = ["PayloadEstimator", "ESTIMATOR_METHODS", "RELEASE_RULES"]

ESTIMATOR_METHODS = ("double-integration", "acceleration", "intermediate")
RELEASE_RULES = ("time", "consistent")

# number of unknowns: the mass plus the nuisance initial conditions
_UNKNOWNS = {"double-integration": 3, "intermediate": 2, "acceleration": 1}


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
        ``(low, high)`` [kg]: a released estimate outside it is rejected
        (default: 1/20 to 20 times the nominal tip mass).
    subtract_rest_force
        Remove a constant offset of ``f`` measured at rest before ``start``.
    rest_samples
        Samples before ``start`` averaged for that offset.
    release
        ``"time"`` or ``"consistent"`` (see the module docstring).
    consistency_samples, consistency_tolerance, max_time
        The consistency criterion: samples, relative band, and the time after
        ``start`` [s] by which it must be met.
    """

    def __init__(self, arm: Arm, *, period: float, start: float,
                 method: str = "double-integration", release_after: float = 0.15,
                 filter_cutoff: float = 100.0, window: int = 9,
                 mass_range: tuple[float, float] | None = None,
                 subtract_rest_force: bool = False, rest_samples: int = 16,
                 release: str = "time", consistency_samples: int = 10,
                 consistency_tolerance: float = 0.03, max_time: float = 0.4) -> None:
        if method not in ESTIMATOR_METHODS:
            raise DesignError(f"estimator: expected one of {', '.join(ESTIMATOR_METHODS)}, got {describe(method)}")
        if not (isinstance(window, int) and window >= 5 and window % 2 == 1):
            raise DesignError(f"estimator.window: expected an odd number of samples >= 5, got {describe(window)}")
        for name, value in (("period", period), ("release_after", release_after),
                            ("filter_cutoff", filter_cutoff)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"estimator.{name}: expected a positive number, got {describe(value)}")
        if not (isinstance(start, (int, float)) and math.isfinite(start)):
            raise DesignError(f"estimator.start: expected a finite time in s, got {describe(start)}")
        if release not in RELEASE_RULES:
            raise DesignError(f"estimator.release: expected one of {', '.join(RELEASE_RULES)}, got {describe(release)}")
        if not (isinstance(consistency_samples, int) and consistency_samples >= 2):
            raise DesignError(f"estimator.consistency_samples: expected an integer >= 2, got {describe(consistency_samples)}")
        for name, value in (("consistency_tolerance", consistency_tolerance), ("max_time", max_time)):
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
        self.subtract_rest_force = bool(subtract_rest_force)
        self.release = release
        self.consistency_samples = consistency_samples
        self.consistency_tolerance = float(consistency_tolerance)
        self.max_time = float(max_time)
        self._row_a = np.array(arm.beam.stiffness[-1])
        self._row_b = float(arm.beam.input[-1])
        self._alpha = math.exp(-filter_cutoff * period)  # exact pole of the first-order filter
        self._rest_samples = int(rest_samples)
        self._unknowns = _UNKNOWNS[method]
        # least-squares parabola over the window: θ ≈ c0 + c1 τ + c2 τ², τ centred
        tau = (np.arange(window) - (window - 1) / 2) * period
        self._fit = np.linalg.pinv(np.vander(tau, 3, increasing=True))
        self.reset()

    def reset(self) -> None:
        """Forget everything; ready for a new motion."""
        self.estimate: float | None = None
        self.running: float | None = None
        self.rejected: str | None = None
        self.released_at: float | None = None
        self._rest: deque = deque(maxlen=max(self._rest_samples, 1))
        self._offset = 0.0
        self._started = False
        self._filtered: np.ndarray | None = None
        self._tips: deque = deque(maxlen=self.window)
        self._terms: deque = deque(maxlen=self.window)
        self._integral1 = 0.0
        self._integral2 = 0.0
        self._previous_f = 0.0
        self._normal = np.zeros((self._unknowns, self._unknowns))
        self._rhs = np.zeros(self._unknowns)
        self._history: deque = deque(maxlen=self.consistency_samples)

    @property
    def done(self) -> bool:
        """True once the estimate has been released or rejected."""
        return self.estimate is not None or self.rejected is not None

    def update(self, t: float, motor_angle: float, mass_angles) -> None:
        """Feed one sample of measured angles (call every ``period``)."""
        if self.done:
            return
        signals = np.concatenate([[motor_angle], np.asarray(mass_angles, dtype=float)])
        if not np.all(np.isfinite(signals)):
            return  # a bad sample carries no information about the mass: skip it
        if self.method != "double-integration":
            if self._filtered is None:
                self._filtered = signals.copy()
            else:
                self._filtered = self._alpha * self._filtered + (1 - self._alpha) * signals
            signals = self._filtered
        force = float(self._row_a @ signals[1:] + self._row_b * signals[0])
        tip = float(signals[-1])
        if t < self.start - 1e-12:
            self._rest.append(force)
            return
        if not self._started:
            self._started = True
            if self.subtract_rest_force:
                self._offset = float(np.mean(self._rest)) if self._rest else force
            self._previous_f = force - self._offset
        self._accumulate(force - self._offset, tip, t - self.start)
        self.running = self._solve()
        self._history.append(math.nan if self.running is None else self.running)
        elapsed = t - self.start
        if self.release == "time":
            if elapsed >= self.release_after - 1e-12:
                self._release(t)
        elif elapsed >= self.release_after - 1e-12 and self._consistent():
            self._release(t)
        elif elapsed >= self.max_time - 1e-12:
            self.rejected = self.rejection("inconsistent")
            self.released_at = t

    def rejection(self, reason: str, value: float | None = None) -> str:
        """The text of :attr:`rejected` for ``reason``: ``"inconsistent"`` (the
        consistency criterion not met by ``max_time``), ``"no-motion"`` (no estimate) or
        ``"range"`` (``value`` [kg] outside ``mass_range``)."""
        if reason == "inconsistent":
            return (f"not consistent within {self.max_time:g} s: the last "
                    f"{self.consistency_samples} estimates spread more than "
                    f"±{100 * self.consistency_tolerance:g} %")
        if reason == "no-motion":
            return "no motion seen: the tip did not move enough to estimate its mass"
        if reason == "range":
            low, high = self.mass_range
            return f"estimate {value:.4g} kg outside the physical range [{low:.4g}, {high:.4g}] kg"
        raise DesignError(f"reason: expected inconsistent, no-motion or range, got {describe(reason)}")

    def _consistent(self) -> bool:
        if len(self._history) < self.consistency_samples or self.running is None:
            return False
        values = np.asarray(self._history)
        if not np.all(np.isfinite(values)) or self.running <= 0:
            return False
        return bool(np.max(np.abs(values / self.running - 1.0)) <= self.consistency_tolerance)

    def _accumulate(self, force: float, tip: float, elapsed: float) -> None:
        T = self.period
        previous_i1 = self._integral1
        self._integral1 += 0.5 * T * (force + self._previous_f)
        self._previous_f = force
        if self.method == "double-integration":
            self._integral2 += 0.5 * T * (self._integral1 + previous_i1)
            # ∫∫f = m·θn(t) + (−m θ0)·1 + (−m v0)·(t − t0)
            regressors, target = np.array([tip, 1.0, elapsed]), self._integral2
        else:
            self._tips.append(tip)
            self._terms.append(self._integral1 if self.method == "intermediate" else force)
            if len(self._tips) < self.window:
                return
            c = self._fit @ np.fromiter(self._tips, float, self.window)
            target = self._terms[(self.window - 1) // 2]
            if self.method == "intermediate":  # ∫f = m·θn' + (−m v0)
                regressors = np.array([c[1], 1.0])
            else:  # f = m·θn''
                regressors = np.array([2.0 * c[2]])
        self._normal += np.outer(regressors, regressors)
        self._rhs += regressors * target

    def _solve(self) -> float | None:
        normal = self._normal
        if not (np.all(np.isfinite(normal)) and np.all(np.isfinite(self._rhs))):
            return None
        scale = np.sqrt(np.diag(normal))
        if np.any(scale == 0):
            return None
        scaled = normal / np.outer(scale, scale)
        if np.linalg.cond(scaled) > 1e12:
            return None
        solution = np.linalg.solve(scaled, self._rhs / scale) / scale
        return float(solution[0])

    def _release(self, t: float) -> None:
        value = self.running
        low, high = self.mass_range
        if value is None or not math.isfinite(value):
            self.rejected = self.rejection("no-motion")
        elif not low <= value <= high:
            self.rejected = self.rejection("range", value)
        else:
            self.estimate = float(value)
        self.released_at = t
