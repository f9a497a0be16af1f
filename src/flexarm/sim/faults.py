"""Faults the simulator can inject: ``simulate(arm, controller, faults=[...])``.

Each fault is a frozen dataclass, validated on construction
(:class:`~flexarm.errors.SimulationError` naming the field, the value and what was
expected). A fault acts on the run *on top of* the fault-free simulation: the sensor
model draws its noise exactly as without faults, and the random faults (noise burst,
jitter) draw from their own generators, seeded from the run's seed and the fault's
position in the list (``numpy.random.SeedSequence(seed).spawn``) — so a run with faults
is reproducible, and the fault-free part of it is the fault-free run's.

Sensor faults change what the controller reads (the result's ``measured_*`` arrays),
not the plant. They act on *channels*: ``"motor"`` (the encoder), ``"mass1"`` …
``"massN"``, ``"tip"`` (= the last mass), ``"masses"`` (all mass sensors) or ``"all"``.
A window ``[start, start + duration)`` contains the sample instants ``t_k`` with
``start − 1 ns ≤ t_k < start + duration − 1 ns`` (so a 30 ms window starting on a
sample holds 10 samples at 3 ms). Several sensor faults apply in the order given.

===========================  ==========================================================
fault                        effect
===========================  ==========================================================
:class:`SensorDropout`       the channels read NaN in the window
:class:`NoiseBurst`          extra Gaussian noise of standard deviation ``std`` [rad]
:class:`StuckSensor`         the channels keep the value read at the window's first
                             sample (``duration=None``: to the end of the run)
:class:`SensorGlitch`        ``offset`` [rad] added in the window (a jump; e.g. an
                             encoder counter wrapping)
:class:`CalibrationOffset`   ``offset`` [rad] added from ``start`` to the end (a sensor
                             zeroed wrong)
:class:`EncoderQuantisation` the channels rounded to ``resolution`` [rad] from ``start``
:class:`SampleJitter`        sample ``k`` is taken at ``k·T + δ_k``, ``δ_k`` uniform in
                             ``±fraction·T`` (``δ_0 = 0``); the controller still believes
                             it runs at ``k·T`` (it is called with ``t = k·T``), its
                             current is applied from the next true instant, and the plant
                             is integrated over the true intervals; the result's ``t``
                             holds the true instants
:class:`FrictionScale`       the actual motor's Coulomb and break-away friction times
                             ``factor`` from ``start``
:class:`PayloadChange`       the actual tip mass becomes ``tip_mass`` [kg] at ``start``
:class:`AmplifierSaturation` the actual amplifier limits the current to
                             ``current_limit`` [A] from ``start``
===========================  ==========================================================

Plant faults (the last three) take effect at the first sample instant ``t_k ≥ start``
(``start = 0``: from the beginning): the plant is rebuilt for the changed arm and the
state — angles, velocities and the friction regime — carries over unchanged.

The sensor faults are the compiled block :func:`sensor_faults` over the tables of a
:class:`FaultInjector` (one row per fault); the simulator's loop calls it after the
sensors, every sample. The random draws of a noise burst are taken beforehand from the
fault's generator, in the order a draw per active sample would take them.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe, positive_number
from ..jit import Layout, jit
from ..model.arm import Arm

__all__ = ["Fault", "SensorDropout", "NoiseBurst", "StuckSensor", "SensorGlitch",
           "EncoderQuantisation", "CalibrationOffset", "SampleJitter", "FrictionScale",
           "PayloadChange", "AmplifierSaturation", "FaultInjector", "check_faults", "CHANNELS", "sensor_faults"]

#: Channel names besides ``"mass1"`` … ``"massN"``.
CHANNELS = ("motor", "tip", "masses", "all")
_MASS = re.compile(r"mass([1-9][0-9]*)")
_EPS = 1e-9  # s: a sample instant within 1 ns of a window's edge counts as on it


def _number(owner: str, name: str, value, *, allow_zero: bool = False, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        suffix = f" {unit}" if unit else ""
        relation = ">= 0" if allow_zero else "> 0"
        raise SimulationError(f"{owner}.{name}: expected a finite number {relation}{suffix}, "
                              f"got {describe(value)}")
    return positive_number(f"{owner}.{name}", value, error=SimulationError,
                           allow_zero=allow_zero, unit=unit)


def _channel(owner: str, value) -> str:
    if isinstance(value, str) and (value in CHANNELS or _MASS.fullmatch(value)):
        return value
    raise SimulationError(f"{owner}.channel: expected one of {', '.join(CHANNELS)} or "
                          f"'mass1', 'mass2', …, got {describe(value)}")


class Fault:
    """Base of the fault descriptions (frozen dataclasses)."""

    #: Sensor faults change the measurements, plant faults the actual arm.
    acts_on = "sensor"

    @property
    def label(self) -> str:
        """A short description for tables (SI values with units)."""
        raise NotImplementedError


class _SensorFault(Fault):
    def _check_window(self, *, duration_optional: bool = False) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "channel", _channel(owner, self.channel))
        object.__setattr__(self, "start", _number(owner, "start", self.start, allow_zero=True, unit="s"))
        if self.duration is None and duration_optional:
            return
        object.__setattr__(self, "duration", _number(owner, "duration", self.duration, unit="s"))

    def active(self, t: float) -> bool:
        """The sample instant ``t`` is in the fault's window."""
        end = math.inf if self.duration is None else self.start + self.duration
        return self.start - _EPS <= t < end - _EPS

    def _window(self) -> str:
        end = "the end" if self.duration is None else f"{self.start + self.duration:.4g} s"
        return f"{self.channel}, {self.start:.4g} s to {end}"


@dataclass(frozen=True)
class SensorDropout(_SensorFault):
    """The ``channel`` reads NaN over ``[start, start + duration)`` [s]."""

    channel: str
    start: float
    duration: float

    def __post_init__(self) -> None:
        self._check_window()

    @property
    def label(self) -> str:
        return f"dropout {self.duration * 1e3:.4g} ms ({self._window()})"


@dataclass(frozen=True)
class NoiseBurst(_SensorFault):
    """Extra Gaussian noise of standard deviation ``std`` [rad] on ``channel`` over
    ``[start, start + duration)`` [s], from the fault's own seeded generator."""

    channel: str
    start: float
    duration: float
    std: float

    def __post_init__(self) -> None:
        self._check_window()
        object.__setattr__(self, "std", _number("NoiseBurst", "std", self.std, unit="rad"))

    @property
    def label(self) -> str:
        return f"noise burst {self.std * 1e3:.4g} mrad ({self._window()})"


@dataclass(frozen=True)
class StuckSensor(_SensorFault):
    """``channel`` keeps the value it read at the first sample of the window
    ``[start, start + duration)`` [s]; ``duration=None``: stuck to the end of the run."""

    channel: str
    start: float
    duration: float | None = None

    def __post_init__(self) -> None:
        self._check_window(duration_optional=True)

    @property
    def label(self) -> str:
        return f"stuck sensor ({self._window()})"


@dataclass(frozen=True)
class SensorGlitch(_SensorFault):
    """``offset`` [rad] (finite, non-zero) added to ``channel`` over
    ``[start, start + duration)`` [s]."""

    channel: str
    start: float
    duration: float
    offset: float

    def __post_init__(self) -> None:
        self._check_window()
        self._check_offset("SensorGlitch")

    def _check_offset(self, owner: str) -> None:
        value = self.offset
        if (isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating))
                or not math.isfinite(value) or value == 0):
            raise SimulationError(f"{owner}.offset: expected a finite non-zero angle in rad, "
                                  f"got {describe(value)}")
        object.__setattr__(self, "offset", float(value))

    @property
    def label(self) -> str:
        return f"glitch {self.offset:+.4g} rad ({self._window()})"


@dataclass(frozen=True)
class CalibrationOffset(_SensorFault):
    """A constant ``offset`` [rad] (finite, non-zero) on ``channel`` from ``start`` [s] to
    the end of the run: a sensor zeroed on a bent beam, a misaligned camera (5.1)."""

    channel: str
    offset: float
    start: float = 0.0
    duration: None = dataclasses.field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._check_window(duration_optional=True)
        SensorGlitch._check_offset(self, "CalibrationOffset")

    @property
    def label(self) -> str:
        return f"calibration offset {self.offset * 1e3:+.4g} mrad ({self._window()})"


@dataclass(frozen=True)
class EncoderQuantisation(_SensorFault):
    """``channel`` rounded to multiples of ``resolution`` [rad] from ``start`` [s] on
    (on top of the sensor model's own quantisation)."""

    resolution: float
    channel: str = "motor"
    start: float = 0.0
    duration: None = dataclasses.field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._check_window(duration_optional=True)
        object.__setattr__(self, "resolution",
                           _number("EncoderQuantisation", "resolution", self.resolution, unit="rad"))

    @property
    def label(self) -> str:
        counts = 2 * math.pi / self.resolution
        return f"coarse quantisation {self.resolution * 1e3:.4g} mrad ({counts:.4g} counts/turn, {self.channel})"


@dataclass(frozen=True)
class SampleJitter(Fault):
    """Sample ``k`` at ``k·T + δ_k``, ``δ_k`` uniform in ``±fraction·T``
    (``0 < fraction < 0.5``, so the instants stay in order); ``δ_0 = 0``."""

    fraction: float
    acts_on = "timing"

    def __post_init__(self) -> None:
        value = _number("SampleJitter", "fraction", self.fraction)
        if not value < 0.5:
            raise SimulationError(f"SampleJitter.fraction: expected a number in (0, 0.5), "
                                  f"got {describe(self.fraction)}")
        object.__setattr__(self, "fraction", value)

    @property
    def label(self) -> str:
        return f"sample-time jitter ±{100 * self.fraction:.4g} % of T"


class _PlantFault(Fault):
    acts_on = "plant"

    def apply(self, arm: Arm) -> Arm:  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass(frozen=True)
class FrictionScale(_PlantFault):
    """The actual motor's Coulomb and break-away friction times ``factor`` (>= 0) from
    ``start`` [s]."""

    factor: float
    start: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "factor", _number("FrictionScale", "factor", self.factor, allow_zero=True))
        object.__setattr__(self, "start", _number("FrictionScale", "start", self.start,
                                                  allow_zero=True, unit="s"))

    def apply(self, arm: Arm) -> Arm:
        return arm.with_motor(arm.motor.with_friction_scale(self.factor))

    @property
    def label(self) -> str:
        when = "" if self.start == 0 else f" from {self.start:.4g} s"
        return f"Coulomb friction ×{self.factor:.4g}{when}"


@dataclass(frozen=True)
class PayloadChange(_PlantFault):
    """The actual tip mass (payload included) becomes ``tip_mass`` [kg] at ``start`` [s]."""

    tip_mass: float
    start: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "tip_mass", _number("PayloadChange", "tip_mass", self.tip_mass, unit="kg"))
        object.__setattr__(self, "start", _number("PayloadChange", "start", self.start,
                                                  allow_zero=True, unit="s"))

    def apply(self, arm: Arm) -> Arm:
        return arm.with_tip_mass(self.tip_mass)

    @property
    def label(self) -> str:
        return f"payload → {self.tip_mass * 1e3:.4g} g at {self.start:.4g} s"


@dataclass(frozen=True)
class AmplifierSaturation(_PlantFault):
    """The actual amplifier saturates at ``current_limit`` [A] from ``start`` [s]."""

    current_limit: float
    start: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "current_limit", _number("AmplifierSaturation", "current_limit",
                                                          self.current_limit, unit="A"))
        object.__setattr__(self, "start", _number("AmplifierSaturation", "start", self.start,
                                                  allow_zero=True, unit="s"))

    def apply(self, arm: Arm) -> Arm:
        return arm.with_motor(dataclasses.replace(arm.motor, current_limit=self.current_limit))

    @property
    def label(self) -> str:
        when = "" if self.start == 0 else f" from {self.start:.4g} s"
        return f"amplifier saturates at {self.current_limit:.4g} A{when}"


def check_faults(faults) -> tuple[Fault, ...]:
    """``faults`` as a tuple of :class:`Fault`, else :class:`SimulationError`."""
    if isinstance(faults, Fault):
        raise SimulationError(f"faults: expected a sequence of faults, got a single "
                              f"{type(faults).__name__} (wrap it in a list)")
    if isinstance(faults, (str, bytes)):
        raise SimulationError(f"faults: expected a sequence of faults, got {describe(faults)}")
    try:
        items = tuple(faults)
    except TypeError:
        raise SimulationError(f"faults: expected a sequence of faults, got {describe(faults)}") from None
    for i, fault in enumerate(items):
        if not isinstance(fault, Fault) or type(fault) in (Fault, _SensorFault, _PlantFault):
            raise SimulationError(f"faults[{i}]: expected a fault of flexarm.sim.faults "
                                  f"(e.g. SensorDropout), got {describe(fault)}")
    if sum(isinstance(f, SampleJitter) for f in items) > 1:
        raise SimulationError("faults: expected at most one SampleJitter, got "
                              f"{sum(isinstance(f, SampleJitter) for f in items)}")
    return items


def _indices(fault: _SensorFault, n: int, position: int) -> list[int]:
    """Indices of ``fault.channel`` in ``[motor, mass1, …, massN]``."""
    channel = fault.channel
    if channel == "motor":
        return [0]
    if channel == "tip":
        return [n]
    if channel == "masses":
        return list(range(1, n + 1))
    if channel == "all":
        return list(range(n + 1))
    index = int(_MASS.fullmatch(channel).group(1))
    if index > n:
        raise SimulationError(f"faults[{position}] ({type(fault).__name__}).channel: "
                              f"{channel!r}, but the arm has {n} mass{'es' if n > 1 else ''}; "
                              f"expected mass1 … mass{n}, tip, masses, motor or all")
    return [index]


# sensor-fault table: one row per fault
TABLE = Layout("KIND START END VALUE DRAWS_AT WIDTH")
KIND, START, END, VALUE, DRAWS_AT, WIDTH = TABLE
DROPOUT, BURST, GLITCH, STUCK, QUANTISE = range(5)
_KINDS = {SensorDropout: DROPOUT, NoiseBurst: BURST, SensorGlitch: GLITCH, StuckSensor: STUCK,
          EncoderQuantisation: QUANTISE, CalibrationOffset: GLITCH}
# fault state: one row per fault: (draws used, stuck now, the stuck values per channel)
STATE = Layout("USED HOLDING", tail="HELD")
USED, HOLDING, HELD = STATE


class FaultInjector:
    """The faults of one run, as the tables of :func:`sensor_faults`, the sample instants
    and the plant changes (used by :func:`~flexarm.sim.simulate`).

    Parameters
    ----------
    faults
        Checked by :func:`check_faults`.
    n
        Number of mass angles of the arm.
    period
        The controller's period ``T`` [s].
    steps
        The run has the samples ``k = 0 … steps``.
    seed
        The run's seed; each fault ``i`` that draws random numbers uses the generator
        of ``SeedSequence(seed).spawn(len(faults))[i]``.

    Attributes
    ----------
    times
        The true sample instants [s] (jittered with a :class:`SampleJitter`).
    jitter
        The :class:`SampleJitter`, or ``None``.
    table, channels, state, draws
        The arrays of :func:`sensor_faults`.
    changes
        ``(k, [faults])``: the plant faults that take effect at sample ``k``, in order.
    """

    def __init__(self, faults, *, n: int, period: float, steps: int, seed) -> None:
        self.faults = check_faults(faults)
        children = np.random.SeedSequence(seed).spawn(len(self.faults)) if self.faults else []
        sensor = []
        plant = []
        self.jitter: SampleJitter | None = None
        nominal = np.arange(steps + 1) * period
        self.times = nominal
        rngs = []
        for i, fault in enumerate(self.faults):
            rng = np.random.default_rng(children[i])
            if isinstance(fault, _SensorFault):
                sensor.append((fault, _indices(fault, n, i)))
                rngs.append(rng)
            elif isinstance(fault, _PlantFault):
                plant.append(fault)
            else:  # SampleJitter
                self.jitter = fault
                delta = rng.uniform(-fault.fraction * period, fault.fraction * period, steps + 1)
                delta[0] = 0.0
                self.times = nominal + delta
        channels = n + 1
        self.table = np.zeros((max(len(sensor), 1), TABLE.stop))
        self.channels = np.zeros((max(len(sensor), 1), channels))
        self.state = np.zeros((max(len(sensor), 1), STATE.stop + channels))
        draws = []
        offset = 0
        for row, ((fault, indices), rng) in enumerate(zip(sensor, rngs)):
            end = math.inf if fault.duration is None else fault.start + fault.duration
            value = {SensorDropout: 0.0, StuckSensor: 0.0}.get(type(fault))
            if value is None:
                value = {NoiseBurst: "std", SensorGlitch: "offset", CalibrationOffset: "offset",
                         EncoderQuantisation: "resolution"}[type(fault)]
                value = getattr(fault, value)
            self.table[row] = (_KINDS[type(fault)], fault.start, end, value, offset, len(indices))
            self.channels[row, indices] = 1.0
            if isinstance(fault, NoiseBurst):
                active = int(np.count_nonzero((self.times >= fault.start - _EPS)
                                              & (self.times < end - _EPS)))
                draws.append(rng.standard_normal((active, len(indices))).ravel())
                offset += draws[-1].size
        self.sensor_count = len(sensor)
        self.draws = np.concatenate(draws) if draws else np.zeros(1)
        changes: dict[int, list] = {}
        for fault in sorted(plant, key=lambda f: f.start):  # stable: list order kept
            k = int(np.searchsorted(self.times + _EPS, fault.start, side="left"))
            if k <= steps:
                changes.setdefault(k, []).append(fault)
        self.changes = sorted(changes.items())


@jit
def sensor_faults(table, channels, state, draws, t, values):
    """Apply the sensor faults of ``table`` (in order) to ``values = (θm, θ1 … θn)``
    measured at the true instant ``t``, in place."""
    for f in range(table.shape[0]):
        row = table[f]
        kind = int(row[KIND])
        active = row[START] - _EPS <= t < row[END] - _EPS
        if not active:
            if kind == STUCK:
                state[f, HOLDING] = 0.0  # released: a later window freezes afresh
            continue
        if kind == STUCK and state[f, HOLDING] == 0.0:
            state[f, HOLDING] = 1.0
            for c in range(values.size):
                state[f, HELD + c] = values[c]
        used = int(state[f, USED])
        j = 0
        for c in range(values.size):
            if channels[f, c] == 0.0:
                continue
            if kind == DROPOUT:
                values[c] = np.nan
            elif kind == BURST:
                values[c] += row[VALUE] * draws[int(row[DRAWS_AT]) + used * int(row[WIDTH]) + j]
            elif kind == GLITCH:
                values[c] += row[VALUE]
            elif kind == STUCK:
                values[c] = state[f, HELD + c]
            elif math.isfinite(values[c]):  # QUANTISE
                values[c] = row[VALUE] * np.rint(values[c] / row[VALUE])
            j += 1
        if kind == BURST:
            state[f, USED] = used + 1
