"""Screening of measurements and the fail-safe state of a controller (issue 6).

Every controller calls :meth:`MeasurementGuard.screen` at the top of ``step()``. The
guard decides, per channel, whether the sample can be used; the controller runs on the
screened values and, after a run of bad samples, falls back.

Channels
    ``c = 0`` the motor angle ``θm``; ``c = 1 … n`` the mass angles ``θ1 … θn``
    (``θn`` the tip). Event texts call them ``motor``, ``mass1`` … ``massN``.

The rule (exactly as implemented, in the compiled block :func:`guard_screen`)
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

Defaults
    ``max_speed`` = 2000 rad/s leaves every run of the paper's experiments untouched,
    diverging ones included (a diverging run must show up as unstable, not be hidden by
    the guard), and still rejects gross faults; ``max_bad_samples`` = 20 is 60 ms at
    3 ms. The measurements behind both are in docs/robustness.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, SimulationError, describe, positive_number
from ..jit import Block, Layout, inline, interpreted, jit
from .motor_loop import motor_loop_reset, motor_loop_step
from .sampled_loop import STABILITY_MARGIN

__all__ = ["SafetySettings", "MeasurementGuard", "FALLBACKS", "NORMAL", "NOMINAL", "REST",
           "guard_screen", "guard_output_failed", "guard_rest_current", "guard_reset",
           "guard_screened", "log_estimate", "log_status", "EventLog"]

FALLBACKS = ("rest", "nominal")

#: Modes of the guard (names; the compiled block codes them 0, 1, 2).
NORMAL = "normal"
NOMINAL = "nominal"
REST = "rest"
MODES = (NORMAL, NOMINAL, REST)
MODE_NORMAL, MODE_NOMINAL, MODE_REST = 0, 1, 2

# design array
DESIGN = Layout("LIMIT MAX_BAD FALLBACK_NOMINAL CHANNELS")
LIMIT, MAX_BAD, FALLBACK_NOMINAL, CHANNELS = DESIGN
# state array: scalars, then from GOOD the arrays of CHANNEL_ARRAYS, each one value per
# channel (motor, mass1 … massN)
STATE = Layout("MODE BAD_SAMPLES CONSECUTIVE MOTOR_CONSECUTIVE SLOW READY MOTOR_GOOD "
               "REST_ANGLE HAS_REST_ANGLE FALLBACK_TIME LOOP_IDLE", tail="GOOD")
(MODE, BAD_SAMPLES, CONSECUTIVE, MOTOR_CONSECUTIVE, SLOW, READY, MOTOR_GOOD, REST_ANGLE,
 HAS_REST_ANGLE, FALLBACK_TIME, LOOP_IDLE, GOOD) = STATE
#: The per-channel arrays from GOOD, in order: the last good values, whether there is one,
#: the gaps since it, the channels bad now, the screened sample.
CHANNEL_ARRAYS = Layout("GOOD_VALUES HAS_GOOD_VALUES GAPS_VALUES BAD_VALUES SCREENED_VALUES")
GOOD_VALUES, HAS_GOOD_VALUES, GAPS_VALUES, BAD_VALUES, SCREENED_VALUES = CHANNEL_ARRAYS

# event log: row 0 = (rows written, rows lost); each event a row: EVENT_HEADER (its time,
# its kind, below), then its data, a layout per kind after the header
EVENT_HEADER = Layout("EVENT_TIME EVENT_KIND")
EVENT_TIME, EVENT_KIND = EVENT_HEADER
#: bad-sample: per channel (motor, mass1 … massN), from EVENT_HEADER.stop, this triple
CHANNEL_EVENT = Layout("CHANNEL_IS_BAD CHANNEL_READ CHANNEL_HELD")
CHANNEL_IS_BAD, CHANNEL_READ, CHANNEL_HELD = CHANNEL_EVENT
_CHANNEL_EVENTS_AT, _CHANNEL_EVENT_SIZE = EVENT_HEADER.stop, CHANNEL_EVENT.stop  # ints, for numba
FALLBACK_EVENT = Layout("FALLBACK_MODE FALLBACK_WHY FALLBACK_COUNT FALLBACK_REST_ANGLE",
                        after=EVENT_HEADER)
FALLBACK_MODE, FALLBACK_WHY, FALLBACK_COUNT, FALLBACK_REST_ANGLE = FALLBACK_EVENT
#: non-finite-output: which output (0 the motor reference, 1 the current), its value
OUTPUT_EVENT = Layout("OUTPUT_WHAT OUTPUT_VALUE", after=EVENT_HEADER)
OUTPUT_WHAT, OUTPUT_VALUE = OUTPUT_EVENT
#: estimate-released and estimate-refined: the estimate [kg], its relative standard
#: deviation (released in a single move: then the band it was kept nominal within, or NaN)
ESTIMATE_EVENT = Layout("EVENT_ESTIMATE EVENT_UNCERTAINTY EVENT_KEPT_WITHIN", after=EVENT_HEADER)
EVENT_ESTIMATE, EVENT_UNCERTAINTY, EVENT_KEPT_WITHIN = ESTIMATE_EVENT
#: estimate-rejected: the reason's code (payload_estimator.REJECTIONS), the offending value
REJECTED_EVENT = Layout("EVENT_REASON EVENT_REJECTED_VALUE", after=EVENT_HEADER)
EVENT_REASON, EVENT_REJECTED_VALUE = REJECTED_EVENT
GAIN_EVENT = Layout("GAIN_ESTIMATE GAIN_RETUNED GAIN_NOISE GAIN_PREDICTED GAIN_BUDGET",
                    after=EVENT_HEADER)
GAIN_ESTIMATE, GAIN_RETUNED, GAIN_NOISE, GAIN_PREDICTED, GAIN_BUDGET = GAIN_EVENT
#: observer-abandoned: phase 2's timeout [s] or NaN, the loop's slowest pole [1/s] or NaN
OBSERVER_EVENT = Layout("OBSERVER_TIMEOUT OBSERVER_SLOWEST", after=EVENT_HEADER)
OBSERVER_TIMEOUT, OBSERVER_SLOWEST = OBSERVER_EVENT
_EVENT_LAYOUTS = (FALLBACK_EVENT, OUTPUT_EVENT, ESTIMATE_EVENT, REJECTED_EVENT, GAIN_EVENT,
                  OBSERVER_EVENT)
BAD_SAMPLE, FALLBACK, NON_FINITE_OUTPUT, ESTIMATE_RELEASED, ESTIMATE_REJECTED = 1, 2, 3, 4, 5
GAIN_LIMITED, ESTIMATE_REFINED, OBSERVER_ABANDONED, FRICTION_ESTIMATED = 6, 7, 8, 9
EVENT_NAMES = {BAD_SAMPLE: "bad-sample", FALLBACK: "fallback",
               NON_FINITE_OUTPUT: "non-finite-output", ESTIMATE_RELEASED: "estimate-released",
               ESTIMATE_REJECTED: "estimate-rejected", GAIN_LIMITED: "gain-limited",
               ESTIMATE_REFINED: "estimate-refined", OBSERVER_ABANDONED: "observer-abandoned",
               FRICTION_ESTIMATED: "friction-estimated"}
# why a fallback happened
WHY_MOTOR, WHY_BAD, WHY_MOTOR_REFERENCE, WHY_CURRENT = 0, 1, 2, 3
_OUTPUTS = ("motor reference", "current")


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


@jit
def _offsets(d):
    """``(channels, good, has_good, gaps, channel_bad, screened)`` offsets in the state."""
    c = int(d[CHANNELS])
    return (c, GOOD + GOOD_VALUES * c, GOOD + HAS_GOOD_VALUES * c, GOOD + GAPS_VALUES * c,
            GOOD + BAD_VALUES * c, GOOD + SCREENED_VALUES * c)


@inline
def _channel_event(channel):
    """Where channel ``channel``'s triple (:data:`CHANNEL_EVENT`) of a bad-sample event
    starts in its row."""
    return _CHANNEL_EVENTS_AT + _CHANNEL_EVENT_SIZE * channel


#: The same, called from Python (no compilation; the function itself without numba).
_channel_event_in_python = getattr(_channel_event, "py_func", _channel_event)


@jit
def log_row(log):
    """The next free row of an event log (its index), or -1 if the log is full (the
    event is then counted as lost)."""
    count = int(log[0, 0])
    if count + 1 >= log.shape[0]:
        log[0, 1] += 1
        return -1
    log[0, 0] = count + 1
    row = count + 1
    log[row, :] = np.nan
    return row


@jit
def guard_reset(d, s):
    """Forget the last good values, the counters, the mode (the event log is the
    owner's)."""
    s[:] = 0.0
    s[SLOW] = 1.0
    s[FALLBACK_TIME] = np.nan
    s[REST_ANGLE] = np.nan
    c, good, has_good, gaps, bad, screened = _offsets(d)
    for i in range(c):
        s[gaps + i] = 1.0
        s[screened + i] = np.nan


@jit
def _fall_back(d, s, log, t, mode, why, count):
    c, good, has_good, gaps, bad, screened = _offsets(d)
    s[MODE] = mode
    if math.isnan(s[FALLBACK_TIME]):
        s[FALLBACK_TIME] = t
    row = log_row(log)
    if mode == MODE_REST:
        if s[MOTOR_GOOD] != 0.0 and s[has_good] != 0.0:
            s[REST_ANGLE] = s[good]
            s[HAS_REST_ANGLE] = 1.0
        else:
            s[HAS_REST_ANGLE] = 0.0
            s[LOOP_IDLE] = 1.0
    if row >= 0:
        log[row, EVENT_TIME], log[row, EVENT_KIND] = t, FALLBACK
        log[row, FALLBACK_MODE], log[row, FALLBACK_WHY] = mode, why
        log[row, FALLBACK_COUNT] = count
        log[row, FALLBACK_REST_ANGLE] = s[REST_ANGLE] if (mode == MODE_REST
                                                          and s[HAS_REST_ANGLE] != 0.0) else np.nan
    s[SLOW] = 1.0


@jit
def _screen_slowly(d, s, log, t, motor_angle, masses):
    c, good, has_good, gaps, channel_bad, screened = _offsets(d)
    limit = d[LIMIT]
    any_bad = False
    motor_bad = False
    row = -1
    for ch in range(c):
        value = motor_angle if ch == 0 else masses[ch - 1]
        if s[has_good + ch] == 0.0:
            ok = math.isfinite(value)
        else:
            ok = math.isfinite(value) and not abs(value - s[good + ch]) > limit * s[gaps + ch]
        if ok:
            s[good + ch] = value
            s[has_good + ch] = 1.0
            s[gaps + ch] = 1.0
        else:
            if not any_bad:
                any_bad = True
                motor_bad = ch == 0
                row = log_row(log)
                if row >= 0:
                    log[row, EVENT_TIME], log[row, EVENT_KIND] = t, BAD_SAMPLE
                    for other in range(c):
                        log[row, _channel_event(other) + CHANNEL_IS_BAD] = 0.0
            if s[has_good + ch] != 0.0:
                s[gaps + ch] += 1.0
            s[channel_bad + ch] += 1.0
            if row >= 0:  # (bad, read, held) of the channel
                at = _channel_event(ch)
                log[row, at + CHANNEL_IS_BAD] = 1.0
                log[row, at + CHANNEL_READ] = value
                log[row, at + CHANNEL_HELD] = s[good + ch] if s[has_good + ch] != 0.0 else np.nan
    if any_bad:
        s[BAD_SAMPLES] += 1.0
        s[CONSECUTIVE] += 1.0
        s[MOTOR_CONSECUTIVE] = s[MOTOR_CONSECUTIVE] + 1.0 if motor_bad else 0.0
    else:
        s[CONSECUTIVE] = 0.0
        s[MOTOR_CONSECUTIVE] = 0.0
    s[MOTOR_GOOD] = 0.0 if motor_bad else 1.0
    ready = True
    for ch in range(c):
        if s[has_good + ch] == 0.0:
            ready = False
    s[READY] = 1.0 if ready else 0.0
    motor = s[good] if s[has_good] != 0.0 else np.nan
    s[screened] = motor
    for ch in range(1, c):
        # a mass without any good value yet: the undeflected beam, θi = θm (or NaN)
        s[screened + ch] = s[good + ch] if s[has_good + ch] != 0.0 else motor
    if s[MODE] != MODE_REST:
        if s[MOTOR_CONSECUTIVE] >= d[MAX_BAD]:
            _fall_back(d, s, log, t, MODE_REST, WHY_MOTOR, s[MOTOR_CONSECUTIVE])
        elif s[MODE] == MODE_NORMAL and s[CONSECUTIVE] >= d[MAX_BAD]:
            mode = MODE_NOMINAL if d[FALLBACK_NOMINAL] != 0.0 else MODE_REST
            _fall_back(d, s, log, t, mode, WHY_BAD, s[CONSECUTIVE])
    slow = s[MODE] == MODE_REST or not ready
    for ch in range(c):
        if s[gaps + ch] > 1.0:
            slow = True
    s[SLOW] = 1.0 if slow else 0.0
    return False


@inline
def guard_screen(d, s, log, t, motor_angle, masses):
    """Screen one sample by the rule of the module docstring.

    Returns True if every channel is good and the guard needs no attention (the caller
    uses its own values); False: use the screened values (state part ``SCREENED``:
    good values as measured, bad ones held) and look at the mode and ``READY``. Bad
    samples and fallbacks are written to ``log``."""
    if s[SLOW] == 0.0:
        c, good, has_good, gaps, channel_bad, screened = _offsets(d)
        limit = d[LIMIT]
        ok = abs(motor_angle - s[good]) <= limit
        if ok:
            for i in range(c - 1):
                if not abs(masses[i] - s[good + 1 + i]) <= limit:
                    ok = False
                    break
        if ok:
            s[good] = motor_angle
            for i in range(c - 1):
                s[good + 1 + i] = masses[i]
            return True
    return _screen_slowly(d, s, log, t, motor_angle, masses)


@jit
def guard_output_failed(d, s, log, t, what, value, clean):
    """A non-finite internal value (``what``: 0 the motor reference, 1 the current) was
    not used: record it and latch the rest mode (the inner loop starts afresh)."""
    if clean:
        s[MOTOR_GOOD] = 1.0
        s[READY] = 1.0
    row = log_row(log)
    if row >= 0:
        log[row, EVENT_TIME], log[row, EVENT_KIND] = t, NON_FINITE_OUTPUT
        log[row, OUTPUT_WHAT], log[row, OUTPUT_VALUE] = what, value
    if s[MODE] != MODE_REST:
        _fall_back(d, s, log, t, MODE_REST, WHY_MOTOR_REFERENCE + what, 0.0)
    s[LOOP_IDLE] = 1.0


@jit
def guard_rest_current(d, s, motor_design, motor_state, motor_angle, masses):
    """Current [A] of the rest mode: the inner loop holding the motor at the rest angle.

    ``motor_angle`` and ``masses`` are the screened sample. While the motor channel is
    bad the current is 0 A; when it reads again (or after a non-finite output) the inner
    loop restarts and holds the motor where it then is."""
    if s[MOTOR_GOOD] == 0.0:
        s[LOOP_IDLE] = 1.0
        return 0.0
    if s[LOOP_IDLE] != 0.0 or s[HAS_REST_ANGLE] == 0.0:
        motor_loop_reset(motor_state)
        s[REST_ANGLE] = motor_angle
        s[HAS_REST_ANGLE] = 1.0
        s[LOOP_IDLE] = 0.0
    current = motor_loop_step(motor_design, motor_state, s[REST_ANGLE], motor_angle, masses)
    return current if math.isfinite(current) else 0.0


@inline
def guard_screened(d, s):
    """The screened sample ``(θm, θ1 … θn)`` of the last :func:`guard_screen` that
    returned False (a view)."""
    c = int(d[CHANNELS])
    return s[GOOD + SCREENED_VALUES * c:GOOD + (SCREENED_VALUES + 1) * c]


@jit
def log_estimate(log, t, released, estimate, reason, value):
    """Record the release (``estimate`` [kg], ``value`` its relative standard deviation)
    or the rejection (``reason`` code of :data:`flexarm.adapt.payload_estimator.REJECTIONS`,
    offending ``value``) of the payload estimate."""
    row = log_row(log)
    if row >= 0:
        log[row, EVENT_TIME] = t
        if released:
            log[row, EVENT_KIND] = ESTIMATE_RELEASED
            log[row, EVENT_ESTIMATE], log[row, EVENT_UNCERTAINTY] = estimate, value
        else:
            log[row, EVENT_KIND] = ESTIMATE_REJECTED
            log[row, EVENT_REASON], log[row, EVENT_REJECTED_VALUE] = reason, value


@jit
def log_gain_limited(log, t, estimate, gain, noise, predicted, budget):
    """Record that the retuned gain was limited to ``gain`` [kg] below the ``estimate``
    [kg] because the sensor ``noise`` [rad] would make ``predicted`` [A] (std) of current
    noise at the full gain, more than the ``budget`` [A]."""
    row = log_row(log)
    if row >= 0:
        log[row, EVENT_TIME], log[row, EVENT_KIND] = t, GAIN_LIMITED
        log[row, GAIN_ESTIMATE], log[row, GAIN_RETUNED] = estimate, gain
        log[row, GAIN_NOISE], log[row, GAIN_PREDICTED], log[row, GAIN_BUDGET] = noise, predicted, budget


@jit
def log_refined(log, t, estimate, uncertainty):
    """Record that the released estimate was refined to ``estimate`` [kg] (relative
    standard deviation ``uncertainty``) and the controller retuned for it."""
    row = log_row(log)
    if row >= 0:
        log[row, EVENT_TIME], log[row, EVENT_KIND] = t, ESTIMATE_REFINED
        log[row, EVENT_ESTIMATE], log[row, EVENT_UNCERTAINTY] = estimate, uncertainty


@jit
def log_observer_abandoned(log, t, timeout, slowest):
    """Record that the feedback goes back from the observer's state to the measured
    angles: phase 2 did not bring the arm to rest within ``timeout`` [s] (``slowest``
    NaN), or the observer-fed loop's slowest pole on the arm is ``slowest`` [1/s]
    (``timeout`` NaN)."""
    row = log_row(log)
    if row >= 0:
        log[row, EVENT_TIME], log[row, EVENT_KIND] = t, OBSERVER_ABANDONED
        log[row, OBSERVER_TIMEOUT], log[row, OBSERVER_SLOWEST] = timeout, slowest


@jit
def log_friction_estimated(log, t, estimate, model, samples, error):
    """Record that the compensation (4) takes the Coulomb friction ``estimate`` [N·m]
    (standard error ``error``) fitted to ``samples`` moving samples, for the model's
    ``model``."""
    row = log_row(log)
    if row >= 0:
        log[row, 0], log[row, 1], log[row, 2], log[row, 3] = t, FRICTION_ESTIMATED, estimate, model
        log[row, 4], log[row, 5] = samples, error


@inline
def log_status(log):
    """1 (:data:`flexarm.control.controller.STATUS_LOG`) when the log is half full."""
    return 1 if 2 * log[0, 0] >= log.shape[0] - 1 else 0


def refined_text(row: list) -> str:
    """The detail of an ``estimate-refined`` event (the controller retuned for it)."""
    return (f"{row[EVENT_ESTIMATE] * 1e3:.4g} g ± {100 * row[EVENT_UNCERTAINTY]:.2g} %; "
            "retuned for the refined estimate")


class EventLog:
    """The numeric event log a compiled controller writes, and its texts.

    ``array`` has a first row ``(rows written, rows lost)`` and one row per event
    ``(t, kind, data…)``; :meth:`drain` turns the rows into ``(time, kind, detail)``
    and empties the array.
    """

    def __init__(self, n: int, capacity: int = 256) -> None:
        self.channels = ["motor"] + [f"mass{i}" for i in range(1, n + 1)]
        widest = max(layout.stop for layout in _EVENT_LAYOUTS)
        self.array = np.zeros((capacity + 1, max(widest, _channel_event_in_python(n + 1))))

    @property
    def pending(self) -> int:
        return int(self.array[0, 0])

    def drain(self, estimate_text=None) -> list[tuple[float, str, str]]:
        """The events written since the last drain, as texts. ``estimate_text(kind,
        row)`` gives ``(kind, detail)`` of the estimate events (the controller's)."""
        a = self.array
        count = int(a[0, 0])
        lost = int(a[0, 1])
        events = []
        for row in a[1:1 + count].tolist():
            kind, t = int(row[EVENT_KIND]), row[EVENT_TIME]
            if kind in (ESTIMATE_RELEASED, ESTIMATE_REJECTED) or (
                    kind == ESTIMATE_REFINED and estimate_text is not None):
                events.append((t, *estimate_text(kind, row)))
            else:
                events.append((t, EVENT_NAMES[kind], self.detail(kind, row)))
        if lost:
            events.append((events[-1][0] if events else math.nan, "events-lost",
                           f"{lost} events not recorded (the log was full)"))
        a[0, 0] = a[0, 1] = 0.0
        return events

    def detail(self, kind: int, row: list) -> str:
        """The text of a guard event."""
        if kind == BAD_SAMPLE:
            parts = []
            for c, name in enumerate(self.channels):
                at = _channel_event_in_python(c)
                if row[at + CHANNEL_IS_BAD] == 1.0:
                    held = row[at + CHANNEL_HELD]
                    kept = "nothing to hold" if math.isnan(held) else f"held {held:.6g}"
                    parts.append(f"{name} read {row[at + CHANNEL_READ]!r}, {kept}")
            return "; ".join(parts)
        if kind == ESTIMATE_REFINED:
            return refined_text(row)
        if kind == OBSERVER_ABANDONED and math.isnan(row[OBSERVER_TIMEOUT]):
            return (f"the loop fed by the observer's state is too slow or unstable on the arm "
                    f"for the retuned gains (slowest pole {row[OBSERVER_SLOWEST]:+.3g} 1/s; required "
                    f"≤ −{STABILITY_MARGIN:g}): the feedback (13) takes the measured angles "
                    "and (17) after the planned return")
        if kind == OBSERVER_ABANDONED:
            return (f"phase 2 did not bring the arm to rest within {row[OBSERVER_TIMEOUT]:g} s on the "
                    "observer's state (its model is not the arm's): the feedback (13) takes "
                    "the measured angles and (17) from here on, and phase 2 starts again")
        if kind == FRICTION_ESTIMATED:
            return (f"Coulomb friction {row[2]:.4g} N·m from {int(row[4])} moving samples "
                    f"of the identification (the model's: {row[3]:.4g} N·m, "
                    f"{100 * (row[2] / row[3] - 1):+.0f} %): the compensation (4) and the "
                    "observer take it from here on")
        if kind == GAIN_LIMITED:
            return (f"m̂_n retuned to {row[GAIN_RETUNED] * 1e3:.4g} g, not to the estimate "
                    f"{row[GAIN_ESTIMATE] * 1e3:.4g} g: with the sensor noise the fit shows "
                    f"({row[GAIN_NOISE] * 1e3:.2g} mrad) the full gain would make "
                    f"{row[GAIN_PREDICTED]:.2g} A of current noise (std), more than the "
                    f"{row[GAIN_BUDGET]:.2g} A allowed")
        if kind == NON_FINITE_OUTPUT:
            return (f"{_OUTPUTS[int(row[OUTPUT_WHAT])]} was {row[OUTPUT_VALUE]!r}; not used, the motor is "
                    "brought to rest")
        mode, why = int(row[FALLBACK_MODE]), int(row[FALLBACK_WHY])
        count = int(row[FALLBACK_COUNT])
        reason = (f"{count} bad motor-encoder samples in a row", f"{count} bad samples in a row",
                  "non-finite motor reference", "non-finite current")[why]
        if mode == MODE_REST:
            rest = row[FALLBACK_REST_ANGLE]
            held = ("0 A while the encoder is bad, then the motor held where it is"
                    if math.isnan(rest) else f"the motor held at {rest:.6g} rad")
            return f"rest: {reason}; {held}"
        return f"nominal: {reason}; nominal tuning, running on held values"


class MeasurementGuard(Block):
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
    parameters, state
        The arrays of the compiled block (views of a controller's arrays once it holds
        the guard: :meth:`bind`).

    The next four describe the last sample for which :meth:`screen` returned ``False``:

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
        d = DESIGN.zeros()
        d[LIMIT] = settings.max_speed * self.period  # L = max_speed · period
        d[MAX_BAD] = settings.max_bad_samples
        d[FALLBACK_NOMINAL] = settings.fallback == "nominal"
        d[CHANNELS] = self.n + 1
        self.parameters = d
        self.state = STATE.zeros(CHANNEL_ARRAYS.stop * (self.n + 1))
        self.log = EventLog(self.n)
        #: ``(kind, row) -> (kind, detail)`` of estimate events (set by the controller).
        self.estimate_text = None
        self._events: list[tuple[float, str, str]] = []
        self.reset()

    def reset(self) -> None:
        """Forget the last good values, the counters, the mode and the events."""
        interpreted(guard_reset)(self.parameters, self.state)
        self._events = []
        self.log.array[0, :2] = 0.0

    # -- what the state says --------------------------------------------------------------
    def _part(self, k: int) -> np.ndarray:
        """Per-channel array ``k`` of :data:`CHANNEL_ARRAYS` (a view)."""
        c = self.n + 1
        return self.state[GOOD + k * c:GOOD + (k + 1) * c]

    @property
    def events(self) -> list[tuple[float, str, str]]:
        if self.log.pending or self.log.array[0, 1]:
            self._events.extend(self.log.drain(self.estimate_text))
        return self._events

    @property
    def mode(self) -> str:
        return MODES[int(self.state[MODE])]

    @property
    def bad_samples(self) -> int:
        return int(self.state[BAD_SAMPLES])

    @property
    def consecutive(self) -> int:
        return int(self.state[CONSECUTIVE])

    @property
    def motor_consecutive(self) -> int:
        return int(self.state[MOTOR_CONSECUTIVE])

    @property
    def channel_bad_samples(self) -> list[int]:
        return [int(v) for v in self._part(BAD_VALUES)]

    @property
    def motor_angle(self) -> float:
        return float(self._part(SCREENED_VALUES)[0])

    @property
    def mass_angles(self) -> np.ndarray:
        return self._part(SCREENED_VALUES)[1:].copy()

    @property
    def ready(self) -> bool:
        return bool(self.state[READY])

    @property
    def motor_good(self) -> bool:
        return bool(self.state[MOTOR_GOOD])

    @property
    def rest_angle(self) -> float | None:
        return float(self.state[REST_ANGLE]) if self.state[HAS_REST_ANGLE] else None

    @property
    def fallback_time(self) -> float | None:
        value = float(self.state[FALLBACK_TIME])
        return None if math.isnan(value) else value

    # -- the block from Python ----------------------------------------------------------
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
        masses = np.asarray(masses, dtype=float)
        if masses.shape != (self.n,):
            raise SimulationError(f"mass_angles: expected {self.n} angles, got shape {masses.shape}")
        return bool(guard_screen(self.parameters, self.state, self.log.array, float(t),
                                 float(motor_angle), masses))
