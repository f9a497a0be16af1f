"""The sampled-data simulator.

The plant is continuous (``Plant``); the controller is a discrete object driven only
through its interface (``period``, ``reset()``, ``step(t, motor_angle, mass_angles)``).
At every sample instant ``t_k = k·T``:

1. the sensors read the plant (noise and quantisation from a seeded generator);
2. ``controller.step(t_k, θm, Θ)`` returns a current;
3. that current is applied from ``t_{k+1}`` — the one-sample computational delay of
   Fig. 3 — and held (zero-order hold) until ``t_{k+2}``; the amplifier saturates it.

Multi-rate controllers (an outer loop slower than the inner one) keep their own clocks
inside ``step()``; the simulator calls ``step()`` once per ``period``.

The simulator records every signal at the sample instants in a
:class:`SimulationResult`; plotting and metrics live in :mod:`flexarm.report` and
:mod:`flexarm.analysis`.

Faults (:mod:`flexarm.sim.faults`) are injected with ``faults=[...]``: sensor faults
change what ``step()`` is given, plant faults change the actual arm mid-run, jitter
moves the sample instants. Without faults the loop computes exactly what it computes
with ``faults=()`` — the same random draws in the same order.

One loop, compiled. For flexarm's controllers (:class:`~flexarm.control.controller.Controller`)
the whole loop — sensors, faults, the controller's own compiled step (the very kernel
``ctrl.step()`` calls), the plant — runs in :func:`_loop`; it returns to Python only
where Python is needed (a retuning, a plant fault, a full log) and resumes. Any other
object with ``period``, ``reset()`` and ``step()`` runs in a Python loop around the same
sensor, fault and plant kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from collections import namedtuple

import numpy as np

from ..control.controller import (D_SIGNALS, S_OWN, STATUS_LOG, STATUS_PYTHON, Controller,
                                  compiled_kernel)
from ..errors import SimulationError, describe
from ..jit import Layout, inline, jit, part
from ..model.arm import Arm
from .faults import FaultInjector, check_faults, sensor_faults
from .plant import Plant, advance, advance_by, friction_events, work_arrays
from .sensors import Sensors, measure

__all__ = ["SimulationResult", "simulate", "run_length"]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Every signal of one run, sampled at the controller's instants ``t``.

    Attributes
    ----------
    t
        Sample instants [s], shape ``(N,)`` (``k·T``; the true, jittered instants with a
        :class:`~flexarm.sim.faults.SampleJitter` fault).
    motor_angle, mass_angles
        True plant angles [rad], shapes ``(N,)`` and ``(N, n)``.
    measured_motor_angle, measured_mass_angles
        What the sensors delivered to the controller [rad].
    motor_velocity
        True motor velocity [rad/s].
    current
        Current the amplifier applied during ``[t_k, t_{k+1})`` [A] (after saturation).
    current_command
        Current the controller returned at ``t_k`` (applied from ``t_{k+1}``) [A].
    stuck
        True where the motor was stuck by friction at ``t_k``.
    signals
        The controller's own signals (``controller.signals()``), e.g. ``tip_reference``,
        ``motor_reference``, ``payload_estimate``; each an array of shape ``(N,)``.
    events
        Friction transitions ``(time, "stick" | "slip+" | "slip-")``.
    payload_estimate
        The controller's ``payload_estimate`` at the end of the run [kg], or ``None``: the
        tip mass of the simulated arm it implies (for a controller designed on a reduced
        model, its estimate of the model's tip mass plus
        :attr:`~flexarm.model.reduction.ReducedModel.tip_offset`).
    payload_estimate_std
        Its standard deviation from the fit (``payload_estimate_std``) [kg], or ``None``.
    controller_events
        The controller's fail-safe events ``(time, kind, detail)`` (its ``events``
        attribute at the end of the run; see :mod:`flexarm.control.guard`), e.g.
        ``"bad-sample"``, ``"fallback"``, ``"estimate-rejected"``.
    faults
        The faults injected (:mod:`flexarm.sim.faults`).
    """

    arm: Arm
    period: float
    seed: int | None
    t: np.ndarray
    motor_angle: np.ndarray
    motor_velocity: np.ndarray
    mass_angles: np.ndarray
    measured_motor_angle: np.ndarray
    measured_mass_angles: np.ndarray
    current: np.ndarray
    current_command: np.ndarray
    stuck: np.ndarray
    signals: dict = field(default_factory=dict)
    events: tuple = ()
    payload_estimate: float | None = None
    payload_estimate_std: float | None = None
    controller_events: tuple = ()
    faults: tuple = ()

    @property
    def bad_samples(self) -> int:
        """Samples the controller screened out (its ``"bad-sample"`` events)."""
        return sum(1 for event in self.controller_events if event[1] == "bad-sample")

    @property
    def tip_angle(self) -> np.ndarray:
        """True tip angle ``θn`` [rad]."""
        return self.mass_angles[:, -1]

    @property
    def tip_reference(self) -> np.ndarray:
        """The tip reference actually commanded (``θnr``) [rad]."""
        if "tip_reference" not in self.signals:
            raise SimulationError("result: the controller reported no 'tip_reference' signal")
        return self.signals["tip_reference"]

    @property
    def tip_error(self) -> np.ndarray:
        """``θnr − θn`` [rad]."""
        return self.tip_reference - self.tip_angle

    def __repr__(self) -> str:
        """A one-line summary (the arrays are in the attributes and :meth:`to_dataframe`)."""
        samples = int(np.size(self.t))
        duration = float(self.t[-1] - self.t[0]) if samples > 1 else 0.0
        parts = [f"tip mass {self.arm.tip_mass * 1e3:.4g} g (payload included)",
                 f"{duration:.4g} s", f"{samples} samples at {self.period * 1e3:.4g} ms",
                 f"seed {self.seed}"]
        if self.payload_estimate is None:
            parts.append("no estimate")
        else:
            estimate = f"estimate {self.payload_estimate * 1e3:.4g} g"
            std = self.payload_estimate_std
            if std is not None and math.isfinite(std):
                estimate += f" ± {std * 1e3:.2g} g"
            parts.append(estimate)
        parts.append(self._count(len(self.events), "friction event"))
        parts.append(self._count(len(self.controller_events), "controller event"))
        if self.faults:
            parts.append(self._count(len(self.faults), "fault"))
        return f"<SimulationResult {self.arm.name!r}: {', '.join(parts)}>"

    def to_dataframe(self):
        """Every sampled signal as a ``pandas.DataFrame``, one row per sample, the unit in
        each column's name.

        Columns: ``t_s``; the true plant ``motor_angle_rad``,
        ``motor_velocity_rad_per_s``, ``mass1_angle_rad`` … ``massN_angle_rad`` (base to
        tip); what the sensors delivered, ``measured_motor_angle_rad``,
        ``measured_mass1_angle_rad`` …; ``current_A`` (applied, after saturation),
        ``current_command_A`` (returned by the controller), ``stuck`` (bool); then each
        controller signal, with its unit where known (``tip_reference`` →
        ``tip_reference_rad``; names that already end in a unit, such as
        ``payload_estimate_kg``, are kept; ``phase`` is a code, no unit).

        ``attrs`` holds ``arm``, ``period_s``, ``seed``, ``tip_mass_kg``,
        ``payload_estimate_kg`` and ``payload_estimate_std_kg``.
        """
        import pandas as pd

        columns: dict[str, np.ndarray] = {"t_s": np.asarray(self.t, dtype=float),
                                          "motor_angle_rad": np.asarray(self.motor_angle, dtype=float),
                                          "motor_velocity_rad_per_s":
                                              np.asarray(self.motor_velocity, dtype=float)}
        masses = np.asarray(self.mass_angles, dtype=float).reshape(len(self.t), -1)
        measured = np.asarray(self.measured_mass_angles, dtype=float).reshape(len(self.t), -1)
        for i in range(masses.shape[1]):
            columns[f"mass{i + 1}_angle_rad"] = masses[:, i]
        columns["measured_motor_angle_rad"] = np.asarray(self.measured_motor_angle, dtype=float)
        for i in range(measured.shape[1]):
            columns[f"measured_mass{i + 1}_angle_rad"] = measured[:, i]
        columns["current_A"] = np.asarray(self.current, dtype=float)
        columns["current_command_A"] = np.asarray(self.current_command, dtype=float)
        columns["stuck"] = np.asarray(self.stuck, dtype=bool)
        for name, values in self.signals.items():
            column = self._signal_column(name)
            if column in columns:  # never overwrite a plant signal
                column = f"signal_{column}"
            columns[column] = np.asarray(values, dtype=float)
        frame = pd.DataFrame(columns)
        frame.attrs.update(arm=self.arm.name, period_s=float(self.period), seed=self.seed,
                           tip_mass_kg=float(self.arm.tip_mass),
                           payload_estimate_kg=self.payload_estimate,
                           payload_estimate_std_kg=self.payload_estimate_std)
        return frame

    #: Units of the controllers' signals whose names carry none (``Controller.SIGNALS``).
    _SIGNAL_UNITS = {"tip_reference": "rad", "motor_reference": "rad",
                     "motor_feedforward": "rad", "eta": "kg_rad_per_s2"}
    _UNIT_SUFFIXES = ("_rad", "_kg", "_A", "_s", "_rad_per_s", "_rad_per_s2", "_N_m")

    @classmethod
    def _signal_column(cls, name: str) -> str:
        """The column name of controller signal ``name``: with its unit where known."""
        if name.endswith(cls._UNIT_SUFFIXES):
            return name
        unit = cls._SIGNAL_UNITS.get(name)
        return name if unit is None else f"{name}_{unit}"

    @staticmethod
    def _count(number: int, noun: str) -> str:
        return f"{number} {noun}" + ("" if number == 1 else "s")


def run_length(controller, duration: float | None) -> tuple[float, float]:
    """``(period, duration)`` of a run: the controller's period and ``duration`` (default
    ``controller.horizon``), both checked to be positive times [s]."""
    period = float(getattr(controller, "period", float("nan")))
    if not (math.isfinite(period) and period > 0):
        raise SimulationError(f"controller.period: expected a positive time in s, got {describe(period)}")
    if duration is None:
        duration = getattr(controller, "horizon", None)
        if duration is None:
            raise SimulationError("duration: not given and the controller has no 'horizon'")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration: expected a positive time in s, got {describe(duration)}")
    return period, duration


def simulate(arm: Arm, controller, *, duration: float | None = None, seed: int | None = 0,
             sensors: Sensors | None = None, max_step: float = 2.5e-4,
             initial_motor_angle: float = 0.0, faults=()) -> SimulationResult:
    """Run ``controller`` on the nonlinear plant of ``arm``.

    Parameters
    ----------
    arm
        The actual arm (true payload). The controller was designed from its own
        (nominal) model and never sees this one.
    controller
        A flexarm controller (:func:`flexarm.build_controller`), or any object with
        ``period``, ``reset()`` and ``step(t, motor_angle, mass_angles) -> current``.
        Optional: ``signals() -> dict`` of floats recorded each sample,
        ``payload_estimate``, ``events`` and ``horizon`` (default duration [s]).
    duration
        Simulated time [s]; defaults to ``controller.horizon``.
    seed
        Seed of the ``numpy.random.Generator`` behind the sensor noise.
    sensors
        Sensor model; ``Sensors()`` (the documented defaults) if omitted.
    max_step
        Largest integration step of the plant [s].
    initial_motor_angle
        The arm starts at rest, undeflected, at this angle [rad].
    faults
        Faults to inject (:mod:`flexarm.sim.faults`), applied in the order given; their
        random draws come from generators of their own, seeded from ``seed``.
    """
    period, duration = run_length(controller, duration)
    sensors = Sensors() if sensors is None else sensors
    if not isinstance(sensors, Sensors):
        raise SimulationError(f"sensors: expected a flexarm.sim.Sensors, got {describe(sensors)}")
    faults = check_faults(faults)
    rng = np.random.default_rng(seed)
    plant = Plant(arm, max_step=max_step)
    state = plant.initial_state(initial_motor_angle)
    steps = int(round(duration / period))
    n = arm.n
    indices = _measured_masses(arm, controller)
    measured = indices.size
    draws = sensors.draws(rng, steps + 1, measured)
    injector = FaultInjector(faults, n=measured, period=period, steps=steps, seed=seed)
    clock = np.arange(steps + 1) * period  # the instants the controller believes it samples at
    run = _Run(arm=arm, plant=plant, tables=plant.tables(period), period=period, steps=steps,
               sensors=sensors.parameters(measured, indices), draws=draws, injector=injector,
               clock=clock,
               times=injector.times if injector.jitter is not None else clock,
               x=state.x.copy(), regime=np.array([state.mode, state.direction], dtype=np.int64),
               out=_outputs(steps, n, measured, len(getattr(controller, "SIGNALS", ()))),
               events=np.empty((16 * steps + 64, 2)), event_count=np.zeros(1, dtype=np.int64),
               max_step=max_step)
    controller.reset()
    if isinstance(controller, Controller):
        signals = _run_compiled(run, controller)
    else:
        signals = _run_python(run, controller)
    out = run.out
    return SimulationResult(
        arm=arm, period=period, seed=seed, t=run.times.copy(), motor_angle=out.motor,
        motor_velocity=out.velocity, mass_angles=out.masses,
        measured_motor_angle=out.measured_motor, measured_mass_angles=out.measured_masses,
        current=out.applied, current_command=out.command, stuck=out.stuck, signals=signals,
        events=tuple(friction_events(run.events, int(run.event_count[0]))),
        payload_estimate=getattr(controller, "payload_estimate", None),
        payload_estimate_std=getattr(controller, "payload_estimate_std", None),
        controller_events=tuple(event if isinstance(event, tuple) else tuple(event)
                                for event in getattr(controller, "events", ())),
        faults=faults,
    )


# ---------------------------------------------------------------------------------------
# the run's arrays, and the two drivers
# ---------------------------------------------------------------------------------------
Outputs = namedtuple("Outputs", [
    "motor", "velocity", "masses", "measured_motor", "measured_masses", "applied", "command",
    "stuck", "signals"])


def _measured_masses(arm: Arm, controller) -> np.ndarray:
    """The plant's masses whose angles the controller takes: all of them, or those of the
    points of its reduced design model (``controller.reduction``,
    :class:`~flexarm.model.reduction.ReducedModel`)."""
    reduction = getattr(controller, "reduction", None)
    if reduction is None:
        return np.arange(arm.n)
    if reduction.full.n != arm.n:
        raise SimulationError(f"arm: the controller measures masses {reduction.indices.tolist()} "
                              f"of a {reduction.full.n}-mass arm, got an arm of {arm.n} masses")
    return np.asarray(reduction.indices, dtype=np.int64)


def _outputs(steps: int, n: int, measured: int, signals: int) -> Outputs:
    size = steps + 1
    return Outputs(motor=np.empty(size), velocity=np.empty(size), masses=np.empty((size, n)),
                   measured_motor=np.empty(size), measured_masses=np.empty((size, measured)),
                   applied=np.empty(size), command=np.empty(size),
                   stuck=np.empty(size, dtype=np.bool_), signals=np.empty((size, max(signals, 1))))


class _Run:
    """The arrays and the plant of one run (mutable: plant faults replace the plant)."""

    def __init__(self, **fields) -> None:
        self.__dict__.update(fields)
        self.loop = LOOP.zeros()
        self.changes = list(self.injector.changes)

    def next_change(self) -> int:
        return self.changes[0][0] if self.changes else self.steps + 1

    def change_plant(self) -> None:
        """Apply the plant faults due at this sample: the state carries over."""
        _, due = self.changes.pop(0)
        for fault in due:
            self.arm = fault.apply(self.arm)
        self.plant = Plant(self.arm, max_step=self.max_step)
        self.tables = self.plant.tables(self.period)

    def grow_events(self) -> None:
        self.events = np.concatenate([self.events, np.empty_like(self.events)])


# the loop's own state: the sample to run next, whether it resumes a sample the controller
# paused in, the current held (applied over the next interval)
LOOP = Layout("LOOP_NEXT LOOP_RESUME LOOP_HELD")
LOOP_NEXT, LOOP_RESUME, LOOP_HELD = LOOP
# loop status
_DONE, _PAUSE_PYTHON, _PAUSE_PLANT, _PAUSE_LOG, _PAUSE_EVENTS, _FRICTION_STORM = range(6)


def _run_compiled(run: _Run, controller: Controller) -> dict:
    inj = run.injector
    table = inj.table[:inj.sensor_count]
    kernel = compiled_kernel(controller.kernel_code)
    while True:
        status = _loop(kernel, controller.design_array, controller.state_array,
                       controller.guard.log.array, run.tables, run.sensors, run.draws,
                       run.times, run.clock, inj.jitter is not None, run.x, run.regime, table,
                       inj.channels, inj.state, inj.draws, run.next_change(), run.loop, run.out,
                       run.events, run.event_count, work_arrays(run.x.size))
        if status == _DONE:
            break
        if status == _PAUSE_PYTHON:
            controller.service()
        elif status == _PAUSE_PLANT:
            run.change_plant()
        elif status == _PAUSE_LOG:
            controller.guard.events  # noqa: B018 - reading drains the log into Python
        elif status == _PAUSE_EVENTS:
            run.grow_events()
        else:
            _storm(run)
    offsets = controller.signal_offsets() if hasattr(controller, "signal_offsets") else {}
    return {name: run.out.signals[:, i] + offsets[name] if name in offsets
            else run.out.signals[:, i].copy() for i, name in enumerate(controller.SIGNALS)}


def _storm(run: _Run):
    k = int(run.loop[LOOP_NEXT])
    raise SimulationError(f"friction model: more than 8 stick/slip transitions in one step "
                          f"near t={run.times[k]:.6f} s; reduce max_step")


@inline
def _sample(out, k, x, regime, sensors, draws, table, channels, fault_state, fault_draws, t,
            values):
    """Record the plant at sample ``k`` and measure it (into ``values``: θm, then Θ)."""
    n = out.masses.shape[1]
    out.motor[k] = x[0]
    out.velocity[k] = x[1]
    for i in range(n):
        out.masses[k, i] = x[2 + i]
    out.stuck[k] = regime[0] == 0
    values[0] = measure(sensors, x, draws[k], values[1:])
    if table.shape[0]:
        sensor_faults(table, channels, fault_state, fault_draws, t, values)
    out.measured_motor[k] = values[0]
    for i in range(out.measured_masses.shape[1]):
        out.measured_masses[k, i] = values[1 + i]


@inline
def _interval(pt, k, x, regime, held, times, jitter, events, counts, work):
    """Apply the held current over ``[t_k, t_{k+1})``: False on a friction storm."""
    if jitter:
        return advance_by(pt, x, regime, held, times[k + 1] - times[k], times[k], events,
                          counts, work)
    return advance(pt, x, regime, held, times[k], events, counts, work)


@jit
def _loop(kernel, d, s, log, pt, sensors, draws, times, clock, jitter, x, regime, table,
          channels, fault_state, fault_draws, change_at, loop, out, events, counts, work):
    """The sampled-data loop from sample ``loop[LOOP_NEXT]`` with a flexarm controller's
    kernel (a first-class function, :func:`~flexarm.control.controller.compiled_kernel`:
    this loop is compiled once for all of them); returns a status (``_DONE`` or why it
    paused; ``loop`` says where to resume)."""
    steps = times.size - 1
    n = out.measured_masses.shape[1]
    values = np.empty(n + 1)
    signal_index = part(d, D_SIGNALS)
    own = part(s, S_OWN)
    for k in range(int(loop[LOOP_NEXT]), steps + 1):
        if loop[LOOP_RESUME] != 0.0:  # resume the sample the controller paused in
            loop[LOOP_RESUME] = 0.0
            values[0] = out.measured_motor[k]
            for i in range(n):
                values[1 + i] = out.measured_masses[k, i]
        else:
            if k == change_at:
                loop[LOOP_NEXT] = k
                return _PAUSE_PLANT
            if counts[0] + 8 * pt.steps + 8 > events.shape[0]:
                loop[LOOP_NEXT] = k
                return _PAUSE_EVENTS
            _sample(out, k, x, regime, sensors, draws, table, channels, fault_state,
                    fault_draws, times[k], values)
        current, status = kernel(d, s, log, clock[k], values[0], values[1:])
        if status & STATUS_PYTHON:
            loop[LOOP_NEXT], loop[LOOP_RESUME] = k, 1.0
            return _PAUSE_PYTHON
        held = loop[LOOP_HELD]
        out.command[k] = current
        out.applied[k] = min(max(held, -pt.limit), pt.limit)
        for j in range(signal_index.size):
            out.signals[k, j] = own[int(signal_index[j])]
        if k < steps and not _interval(pt, k, x, regime, held, times, jitter, events, counts,
                                       work):
            loop[LOOP_NEXT] = k
            return _FRICTION_STORM
        loop[LOOP_HELD] = current
        if status & STATUS_LOG:
            loop[LOOP_NEXT] = k + 1
            return _PAUSE_LOG
    loop[LOOP_NEXT] = steps + 1
    return _DONE


def _run_python(run: _Run, controller) -> dict:
    """The same loop around a controller that is a Python object."""
    steps, n = run.steps, run.out.measured_masses.shape[1]
    out = run.out
    inj = run.injector
    table = inj.table[:inj.sensor_count]
    values = np.empty(n + 1)
    work = work_arrays(run.x.size)
    report = getattr(controller, "signals", None)
    signals: dict[str, list[float]] = {}
    held = 0.0  # nothing computed yet: the amplifier starts at zero
    jitter = run.injector.jitter is not None
    for k in range(steps + 1):
        if k == run.next_change():
            run.change_plant()
        if run.event_count[0] + 8 * run.tables.steps + 8 > run.events.shape[0]:
            run.grow_events()
        _sample(out, k, run.x, run.regime, run.sensors, run.draws, table, inj.channels,
                inj.state, inj.draws, float(run.times[k]), values)
        current = float(controller.step(float(run.clock[k]), float(values[0]), values[1:].copy()))
        if not math.isfinite(current):
            raise SimulationError(f"controller.step returned {describe(current)} at "
                                  f"t={run.times[k]:.4f} s; expected a finite current in A")
        out.command[k] = current
        out.applied[k] = run.plant.saturate(held)
        if report is not None:
            for name, value in report().items():
                signals.setdefault(name, []).append(value)
        if k < steps and not _interval(run.tables, k, run.x, run.regime, held, run.times, jitter,
                                       run.events, run.event_count, work):
            run.loop[LOOP_NEXT] = k
            _storm(run)
        held = current
    return {name: np.asarray(values, dtype=float) for name, values in signals.items()}
