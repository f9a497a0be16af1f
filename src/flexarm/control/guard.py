"""Screening of measurements and the fail-safe state of a controller (issue 6).

Every controller calls :meth:`MeasurementGuard.screen` at the top of ``step()``. The
guard decides, per channel, whether the sample can be used; the controller runs on the
screened values and, after a run of bad samples, falls back.

Channels
    ``c = 0`` the motor angle ``θm``; ``c = 1 … n`` the mass angles ``θ1 … θn``
    (``θn`` the tip). Event texts call them ``motor``, ``mass1`` … ``massN``.

The rule (exactly as implemented; the compiled path mirrors it)
    With ``L = max_speed · period`` (computed once, in that order, in floating point),
    ``g_c`` the channel's last good value and ``k_c`` the number of samples since it
    (``k_c = 1`` when the previous sample of the channel was good), the sample ``x_c``
    is **bad** if

        ``not isfinite(x_c)``  or  ``|x_c − g_c| > L · k_c``

    (``k_c`` an integer; with ``k_c = 1`` the test is ``|x_c − g_c| > L``). The first
    sample after ``reset()`` has no ``g_c``: only the finiteness test applies; the same
    holds for a channel that has not yet had a good sample. A good value becomes the
    new ``g_c`` and sets ``k_c = 1``; a bad one is replaced by ``g_c`` (*held*) and
    ``k_c ← k_c + 1``. Because the allowed change grows with ``k_c``, a channel whose
    true value moved during an outage is accepted again as soon as the move is one the
    arm could have made at ``max_speed``.

Counting and fallback
    A *sample* (one call of ``step()``) is bad if any channel is bad. ``bad_samples``
    counts bad samples; ``consecutive`` counts bad samples in a row (a sample with every
    channel good resets it), ``motor_consecutive`` the same for the motor channel
    alone. When ``consecutive`` reaches ``max_bad_samples`` the guard falls back once:

    - ``fallback="rest"``: latch the **rest** mode until ``reset()``: the motor
      reference is held, through the inner loop, at the motor channel's last good value
      (this sample's if the encoder reads). While the motor channel is bad the current
      is 0 A; when it reads again the inner loop restarts (reset) and holds the motor
      where it then is, rather than dragging it back to where it was.
    - ``fallback="nominal"``: latch the **nominal** mode: an adaptive controller
      returns to its nominal tuning (gains, tip-mass model), stops estimating, and goes
      on running on held values; a controller that is not adaptive has nothing to
      revert and goes on running on held values.

    The inner loop cannot run without its encoder, so whatever ``fallback`` says, when
    ``motor_consecutive`` reaches ``max_bad_samples`` the guard latches **rest**.
    Until a channel has had a good value there is nothing to hold: the controller then
    returns 0 A (the arm is at rest before the motion) — this happens only if the very
    first samples after ``reset()`` are bad.

Outputs
    The controller checks its own result too: a non-finite motor reference or current
    (never caused by measurements, which are screened — a symptom of corrupt internal
    state) is not used; the guard records ``"non-finite-output"`` and latches rest. The
    current returned is then the rest current (or 0 A), always finite and within the
    inner loop's current limit.

Events
    ``events`` is a list of ``(time, kind, detail)``, cleared by ``reset()``; kinds:
    ``"bad-sample"`` (one per bad sample: which channels, what they read, what was
    held), ``"fallback"``, ``"non-finite-output"``, and, recorded by adaptive
    controllers, ``"estimate-released"`` and ``"estimate-rejected"``.

Default ``max_speed`` = 2000 rad/s
    Per-sample speeds measured in the simulations (seed 0, default sensors): every
    stable run of the paper's experiments stays below 33 rad/s (motor and masses); the
    runs that diverge by design (Fig. 14's nominal controller at 15.73 g, the two-mass
    nominal controller at 18 g) reach 560 rad/s, about the motor's no-load speed at the
    3 A limit, ``K·i_max/V = 539`` rad/s; a 5 g tip on the single-mass arm under the
    nominal controller swings at 1200 rad/s. 2000 rad/s (6 rad per 3 ms sample) leaves
    every one of those runs untouched — a diverging run must show up as unstable, not
    be hidden by the guard — and still rejects gross faults (a counter that wraps, a
    garbled word). On a real arm under a working controller a far tighter bound, e.g.
    50 rad/s for the paper's arms, also rejects smaller glitches.

Default ``max_bad_samples`` = 20
    60 ms at the paper's 3 ms: a 30 ms dropout (10–11 samples) is held through; a
    third of the single-mass arm's clamped period (0.95 s) and 40 % of the two-mass
    arm's second mode (0.16 s) is as long as the tip loop should run blind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, SimulationError, describe, positive_number

__all__ = ["SafetySettings", "MeasurementGuard", "GuardReport", "FALLBACKS", "NORMAL", "NOMINAL", "REST"]

FALLBACKS = ("rest", "nominal")

#: Modes of the guard.
NORMAL = "normal"
NOMINAL = "nominal"
REST = "rest"


@dataclass(frozen=True)
class SafetySettings:
    """How a controller screens its measurements and when it falls back.

    Parameters
    ----------
    max_speed
        Fastest change of any measured angle the arm can make [rad/s] (see the module
        docstring for the rule and the default of 2000 rad/s).
    max_bad_samples
        Bad samples in a row that trigger the fallback (an integer >= 1).
    fallback
        ``"rest"`` (hold the motor at its last good angle) or ``"nominal"`` (return to
        the nominal tuning and go on on held values).
    mass_range
        ``(low, high)`` [kg]: the physical range of the tip mass, payload included; an
        estimate outside it is rejected and the nominal tuning kept. ``None``: the
        estimator's default, 1/20 to 20 times the nominal tip mass.
    """

    max_speed: float = 2000.0
    max_bad_samples: int = 20
    fallback: str = "rest"
    mass_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.max_speed, bool) or not isinstance(
                self.max_speed, (int, float, np.integer, np.floating)):  # no strings, None, arrays
            raise DesignError(f"safety.max_speed: expected a finite number > 0 rad/s, "
                              f"got {describe(self.max_speed)}")
        object.__setattr__(self, "max_speed", positive_number(
            "safety.max_speed", self.max_speed, error=DesignError, unit="rad/s"))
        count = self.max_bad_samples
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise DesignError(f"safety.max_bad_samples: expected an integer >= 1, got {describe(count)}")
        object.__setattr__(self, "max_bad_samples", int(count))
        if self.fallback not in FALLBACKS:
            raise DesignError(f"safety.fallback: expected one of {', '.join(FALLBACKS)}, "
                              f"got {describe(self.fallback)}")
        if self.mass_range is not None:
            try:
                low, high = (float(v) for v in self.mass_range)
            except (TypeError, ValueError):
                raise DesignError(f"safety.mass_range: expected (low, high) in kg, "
                                  f"got {describe(self.mass_range)}") from None
            if not (0 < low < high and math.isfinite(high)):
                raise DesignError(f"safety.mass_range: expected 0 < low < high, finite, in kg, "
                                  f"got {describe(self.mass_range)}")
            object.__setattr__(self, "mass_range", (low, high))


class MeasurementGuard:
    """The screening rule and the fail-safe state of one controller.

    Parameters
    ----------
    settings
        The thresholds and the fallback.
    period
        The controller's sample time [s] (one ``screen`` per period).
    n
        Number of mass angles.

    Attributes
    ----------
    mode
        ``"normal"``, ``"nominal"`` or ``"rest"`` (see the module docstring).
    bad_samples, consecutive, motor_consecutive, channel_bad_samples
        The counters of the module docstring (``channel_bad_samples`` per channel).
    events
        ``(time, kind, detail)`` since ``reset()``.
    rest_angle
        The motor angle the rest mode holds [rad] (``None`` before it has one).
    fallback_time
        Time of the first fallback [s], or ``None``.

    The next three describe the last sample for which :meth:`screen` returned ``False``:

    motor_angle, mass_angles
        The screened sample: good values as measured, bad ones held; a channel without
        any good value yet reads NaN (the motor) or the motor's value (a mass: the
        undeflected beam, used only by the rest mode's coupling compensation).
    ready
        Every channel has a value (false only before a channel's first good sample).
    motor_good
        The motor channel of this sample was good.
    """

    def __init__(self, settings: SafetySettings, *, period: float, n: int) -> None:
        if not isinstance(settings, SafetySettings):
            raise DesignError(f"safety: expected a SafetySettings, got {describe(settings)}")
        self.settings = settings
        self.period = float(period)
        self.n = int(n)
        self._limit = settings.max_speed * self.period  # L = max_speed · period
        self._max_bad = settings.max_bad_samples
        self._shape = (self.n,)
        self._names = ["motor"] + [f"mass{i}" for i in range(1, self.n + 1)]
        self.reset()

    def reset(self) -> None:
        """Forget the last good values, the counters, the mode and the events."""
        self._good: list | None = None       # g_c, or None before the first sample
        self._gaps = [1] * (self.n + 1)      # k_c
        self._slow = True                     # first sample, some k_c > 1, a channel
        #                                       without g_c, or the rest mode
        self.mode = NORMAL
        self.bad_samples = 0
        self.channel_bad_samples = [0] * (self.n + 1)
        self.consecutive = 0
        self.motor_consecutive = 0
        self.events: list[tuple[float, str, str]] = []
        self.motor_angle = math.nan
        self.mass_angles = np.full(self.n, math.nan)
        self.ready = False
        self.motor_good = False
        self.rest_angle: float | None = None
        self.fallback_time: float | None = None
        self._loop_idle = False

    # -- screening ----------------------------------------------------------------------
    def screen(self, t: float, motor_angle: float, masses: np.ndarray) -> bool:
        """Screen one sample; ``True`` if every channel is good and the guard is not at
        rest (the caller then uses its own ``motor_angle`` and ``masses`` unchanged).

        ``False``: use :attr:`motor_angle` and :attr:`mass_angles` (held values), and
        look at :attr:`mode` and :attr:`ready`.

        Raises
        ------
        SimulationError
            If ``masses`` does not hold ``n`` angles (a caller's error, not a
            measurement fault).
        """
        if masses.shape != self._shape:
            raise SimulationError(f"mass_angles: expected {self.n} angles, got shape {masses.shape}")
        values = masses.tolist()
        good = self._good
        if not self._slow:
            limit = self._limit
            if abs(motor_angle - good[0]) <= limit:
                i = 1
                for value in values:
                    if not abs(value - good[i]) <= limit:
                        break
                    i += 1
                else:
                    good[0] = motor_angle
                    good[1:] = values
                    return True
        return self._screen_slowly(t, motor_angle, values)

    def _screen_slowly(self, t: float, motor_angle: float, values: list) -> bool:
        channels = [motor_angle] + values
        good = self._good
        first = good is None
        if first:
            good = self._good = [None] * (self.n + 1)
        gaps = self._gaps
        limit = self._limit
        bad = []
        for c, value in enumerate(channels):
            last = good[c]
            if last is None:
                ok = math.isfinite(value)
            else:
                ok = math.isfinite(value) and not abs(value - last) > limit * gaps[c]
            if ok:
                good[c] = value
                gaps[c] = 1
            else:
                if last is not None:
                    gaps[c] += 1
                bad.append(c)
                self.channel_bad_samples[c] += 1
        if bad:
            self.bad_samples += 1
            self.consecutive += 1
            self.motor_consecutive = self.motor_consecutive + 1 if bad[0] == 0 else 0
            self.events.append((float(t), "bad-sample", self._describe_bad(channels, bad)))
        else:
            self.consecutive = 0
            self.motor_consecutive = 0
        self.motor_good = not bad or bad[0] != 0
        self.ready = all(value is not None for value in good)
        motor = good[0]
        self.motor_angle = math.nan if motor is None else motor
        # a mass without any good value yet: the undeflected beam, θi = θm (or NaN)
        self.mass_angles = np.array([self.motor_angle if value is None else value
                                     for value in good[1:]], dtype=float)
        if self.mode != REST:
            if self.motor_consecutive >= self._max_bad:
                self._fall_back(t, REST, f"{self.motor_consecutive} bad motor-encoder samples in a row")
            elif self.mode == NORMAL and self.consecutive >= self._max_bad:
                self._fall_back(t, REST if self.settings.fallback == "rest" else NOMINAL,
                                f"{self.consecutive} bad samples in a row")
        self._slow = self.mode == REST or not self.ready or any(k > 1 for k in gaps)
        return False

    def _describe_bad(self, channels: list, bad: list) -> str:
        parts = []
        for c in bad:
            held = self._good[c]
            kept = "nothing to hold" if held is None else f"held {held:.6g}"
            parts.append(f"{self._names[c]} read {channels[c]!r}, {kept}")
        return "; ".join(parts)

    # -- fallback -----------------------------------------------------------------------
    def _fall_back(self, t: float, mode: str, why: str) -> None:
        self.mode = mode
        if self.fallback_time is None:
            self.fallback_time = float(t)
        if mode == REST:
            if self.motor_good and self._good is not None:
                self.rest_angle = self._good[0]
                held = f"the motor held at {self.rest_angle:.6g} rad"
            else:
                self.rest_angle = None
                self._loop_idle = True
                held = "0 A while the encoder is bad, then the motor held where it is"
            self.events.append((float(t), "fallback", f"rest: {why}; {held}"))
        else:
            self.events.append((float(t), "fallback", f"nominal: {why}; nominal tuning, "
                                                      "running on held values"))
        self._slow = True

    def output_failed(self, t: float, what: str, value: float, *, clean: bool) -> None:
        """Record a non-finite internal value (``what``) and latch the rest mode.

        ``clean``: :meth:`screen` returned ``True`` for this sample (every channel good).
        The inner loop is reset before it runs the rest mode.
        """
        if clean:
            self.motor_good = self.ready = True
        self.events.append((float(t), "non-finite-output",
                            f"{what} was {value!r}; not used, the motor is brought to rest"))
        if self.mode != REST:
            self._fall_back(t, REST, f"non-finite {what}")
        self._loop_idle = True  # the inner loop starts afresh, where the motor is

    def record(self, t: float, kind: str, detail: str) -> None:
        """Append an event (used by the controllers for estimator events)."""
        self.events.append((float(t), kind, detail))

    def rest_current(self, motor_loop, motor_angle: float, masses: np.ndarray) -> float:
        """Current [A] of the rest mode: the inner loop holding the motor at
        :attr:`rest_angle`.

        ``motor_angle`` and ``masses`` are the screened sample. While the motor channel
        is bad the current is 0 A; when it reads again (or after a non-finite output)
        the inner loop is reset and holds the motor where it then is — not at an angle
        it has coasted away from.
        """
        if not self.motor_good:
            self._loop_idle = True
            return 0.0
        if self._loop_idle or self.rest_angle is None:
            motor_loop.reset()
            self.rest_angle = float(motor_angle)
            self._loop_idle = False
        current = motor_loop.step(self.rest_angle, motor_angle, masses)
        return current if math.isfinite(current) else 0.0


class GuardReport:
    """What a guarded controller (``self.guard``) reports: ``events``, ``bad_samples``."""

    guard: MeasurementGuard

    @property
    def events(self) -> list[tuple[float, str, str]]:
        """``(time, kind, detail)`` of every fail-safe event since ``reset()``."""
        return list(self.guard.events)

    @property
    def bad_samples(self) -> int:
        """Samples with at least one bad channel since ``reset()``."""
        return self.guard.bad_samples
