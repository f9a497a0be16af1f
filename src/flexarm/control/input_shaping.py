"""Input shapers: ZV, ZVD and EI (Singer & Seering 1990; Singhose, Seering & Singer 1994).

An input shaper is a train of impulses ``(A_i, t_i)``, ``Σ A_i = 1``; a reference
convolved with it, ``r_s(t) = Σ A_i r(t − t_i)``, excites a mode of frequency ``ω`` and
damping ratio ``ζ`` with the residual vibration (the amplitude left after the last
impulse, relative to that of the unshaped reference)

    V(ω, ζ) = e^{−ζ ω t_N} · |Σ A_i e^{ζ ω t_i} e^{j ω_d t_i}|,   ω_d = ω √(1 − ζ²).

With ``K = exp(−ζπ/√(1 − ζ²))`` and the damped period ``T_d = 2π/ω_d`` of the design
mode, the published closed forms are

- **ZV** (zero vibration): ``A = (1, K)/(1 + K)`` at ``t = (0, T_d/2)``;
- **ZVD** (zero vibration and derivative): ``A = (1, 2K, K²)/(1 + K)²`` at
  ``t = (0, T_d/2, T_d)``;
- **EI** (extra insensitive, undamped mode), for a tolerable vibration ``V_tol``:
  ``A = ((1 + V_tol)/4, (1 − V_tol)/2, (1 + V_tol)/4)`` at ``t = (0, T_d/2, T_d)``.
  ``V = V_tol`` at the design frequency (not 0) and ``V ≤ V_tol`` over the band
  ``r = ω/ω_0 ∈ [r_−, 2 − r_−]``, ``cos(π r_−) = (3V_tol − 1)/(1 + V_tol)``
  (``±20 %`` at ``V_tol = 5 %``; :func:`ei_band`), against ``±14 %`` for ZVD and
  ``±3 %`` for ZV.

The EI closed form is that of an undamped mode; for a damped mode the published
shapers are curve fits, not implemented here (:func:`ei_shaper` raises).

Shapers for two modes are the convolution of one shaper per mode
(:meth:`InputShaper.convolve`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, describe, positive_number
from ..names import SHAPER_KINDS

__all__ = ["InputShaper", "zv_shaper", "zvd_shaper", "ei_shaper", "ei_band", "shaper",
           "SHAPER_KINDS", "residual_vibration"]

#: Default tolerable vibration of the EI shaper (5 %).
EI_TOLERANCE = 0.05


@dataclass(frozen=True, eq=False)
class InputShaper:
    """Impulse amplitudes ``A_i`` (summing to 1) at times ``t_i`` [s] (``t_0 = 0``,
    increasing)."""

    amplitudes: np.ndarray
    times: np.ndarray
    name: str = "shaper"

    def __post_init__(self) -> None:
        amplitudes = np.array(self.amplitudes, dtype=float).ravel()
        times = np.array(self.times, dtype=float).ravel()
        if amplitudes.size == 0 or amplitudes.shape != times.shape:
            raise DesignError(f"shaper: expected as many amplitudes as times (at least one), got "
                              f"{amplitudes.size} amplitudes and {times.size} times")
        if not (np.all(np.isfinite(amplitudes)) and np.all(np.isfinite(times))):
            raise DesignError("shaper: expected finite amplitudes and times")
        if abs(amplitudes.sum() - 1.0) > 1e-9:
            raise DesignError(f"shaper: expected amplitudes summing to 1, got {amplitudes.sum():.12g}")
        if times[0] != 0.0 or np.any(np.diff(times) < 0):
            raise DesignError(f"shaper: expected increasing times from 0 s, got {describe(times.tolist())}")
        amplitudes.flags.writeable = False
        times.flags.writeable = False
        object.__setattr__(self, "amplitudes", amplitudes)
        object.__setattr__(self, "times", times)

    @property
    def duration(self) -> float:
        """Time of the last impulse [s]: the delay the shaper adds to a move."""
        return float(self.times[-1])

    def convolve(self, other: "InputShaper") -> "InputShaper":
        """The shaper of both in series (for two modes): impulses at ``t_i + s_j``, with
        amplitudes ``A_i B_j`` (coincident times merged)."""
        times = (self.times[:, None] + other.times[None, :]).ravel()
        amplitudes = (self.amplitudes[:, None] * other.amplitudes[None, :]).ravel()
        order = np.argsort(times, kind="stable")
        times, amplitudes = times[order], amplitudes[order]
        keep = np.concatenate([[True], np.diff(times) > 1e-12 * max(1.0, times[-1])])
        merged = np.add.reduceat(amplitudes, np.nonzero(keep)[0])
        return InputShaper(merged, times[keep], name=f"{self.name}*{other.name}")

    def apply(self, reference, times) -> np.ndarray:
        """``Σ A_i r(t − t_i)`` at ``times`` for a callable reference ``r`` (vectorised)."""
        t = np.asarray(times, dtype=float)
        return sum(a * np.asarray(reference(t - ti), dtype=float)
                   for a, ti in zip(self.amplitudes, self.times))


def _mode(frequency: float, damping: float) -> tuple[float, float]:
    """``(K, T_d)`` of a mode: ``K = exp(−ζπ/√(1−ζ²))``, damped period ``2π/ω_d`` [s]."""
    frequency = positive_number("shaper frequency", frequency, error=DesignError, unit="rad/s")
    if not (isinstance(damping, (int, float)) and math.isfinite(damping) and 0.0 <= damping < 1.0):
        raise DesignError(f"shaper damping: expected a ratio in [0, 1), got {describe(damping)}")
    root = math.sqrt(1.0 - damping * damping)
    return math.exp(-damping * math.pi / root), 2.0 * math.pi / (frequency * root)


def zv_shaper(frequency: float, damping: float = 0.0) -> InputShaper:
    """ZV shaper of a mode of ``frequency`` [rad/s] and ``damping`` ratio (Singer &
    Seering): ``A = (1, K)/(1 + K)``, ``t = (0, T_d/2)``."""
    k, td = _mode(frequency, damping)
    return InputShaper(np.array([1.0, k]) / (1.0 + k), np.array([0.0, 0.5 * td]), name="zv")


def zvd_shaper(frequency: float, damping: float = 0.0) -> InputShaper:
    """ZVD shaper: ``A = (1, 2K, K²)/(1 + K)²``, ``t = (0, T_d/2, T_d)``."""
    k, td = _mode(frequency, damping)
    return InputShaper(np.array([1.0, 2.0 * k, k * k]) / (1.0 + k) ** 2,
                       np.array([0.0, 0.5 * td, td]), name="zvd")


def ei_shaper(frequency: float, damping: float = 0.0, tolerance: float = EI_TOLERANCE) -> InputShaper:
    """EI shaper of an undamped mode for the tolerable vibration ``tolerance``:
    ``A = ((1 + V)/4, (1 − V)/2, (1 + V)/4)``, ``t = (0, T/2, T)``.

    Raises
    ------
    DesignError
        For a damped mode (``damping > 0``: the published EI shapers are curve fits) or a
        tolerance outside ``(0, 1)``.
    """
    _, td = _mode(frequency, damping)
    if damping != 0.0:
        raise DesignError(f"EI shaper: the closed form is for an undamped mode, got damping "
                          f"{describe(damping)}; use zvd for a damped mode")
    if not (isinstance(tolerance, (int, float)) and 0.0 < tolerance < 1.0):
        raise DesignError(f"EI shaper tolerance: expected a fraction in (0, 1), got {describe(tolerance)}")
    v = float(tolerance)
    return InputShaper(np.array([(1.0 + v) / 4.0, (1.0 - v) / 2.0, (1.0 + v) / 4.0]),
                       np.array([0.0, 0.5 * td, td]), name="ei")


def ei_band(tolerance: float = EI_TOLERANCE) -> tuple[float, float]:
    """``(r_−, r_+)``: the frequency ratios ``ω/ω_0`` between which the undamped EI shaper
    leaves at most ``tolerance`` of the vibration: ``cos(π r_−) = (3V − 1)/(1 + V)``,
    ``r_+ = 2 − r_−``."""
    low = math.acos((3.0 * tolerance - 1.0) / (1.0 + tolerance)) / math.pi
    return low, 2.0 - low


def shaper(kind: str, frequency: float, damping: float = 0.0) -> InputShaper:
    """The shaper ``kind`` (``"zv"``, ``"zvd"`` or ``"ei"``) of one mode."""
    makers = {"zv": zv_shaper, "zvd": zvd_shaper, "ei": ei_shaper}
    if kind not in makers:
        raise DesignError(f"shaper: expected one of {', '.join(SHAPER_KINDS)}, got {describe(kind)}")
    return makers[kind](frequency, damping)


def residual_vibration(shaper_: InputShaper, frequency, damping: float = 0.0):
    """``V(ω, ζ)`` of the module notes: the residual vibration of a mode of ``frequency``
    [rad/s] (scalar or array) left by ``shaper_``, relative to one impulse."""
    omega = np.asarray(frequency, dtype=float)
    wd = omega * math.sqrt(1.0 - damping * damping)
    a, t = shaper_.amplitudes, shaper_.times
    decay = np.exp(damping * omega[..., None] * (t - t[-1]))
    phase = wd[..., None] * t
    c = np.sum(a * decay * np.cos(phase), axis=-1)
    s = np.sum(a * decay * np.sin(phase), axis=-1)
    out = np.hypot(c, s)
    return float(out) if out.ndim == 0 else out
