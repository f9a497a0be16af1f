"""What every flexarm controller is: a thin Python face over one compiled step.

A controller is built from blocks — the motor loop (Fig. 3), the measurement guard
(:mod:`flexarm.control.guard`), optionally a payload estimator (5.1) and the general
scheme's supervisor (6.2.3) — plus its own tip law. At construction each block's frozen
design and mutable state are packed (:func:`flexarm.jit.pack`) into **one design array
and one state array** for the whole controller; the block objects keep views into them,
so ``ctrl.estimator.running`` or ``ctrl.guard.mode`` always read what the compiled step
wrote.

``step(t, θm, Θ)`` is one call of the controller's compiled kernel with those arrays
and the event log; the simulator's compiled loop calls the very same kernel. The kernel
returns ``(current, status)``: status :data:`STATUS_LOG` asks for the event log to be
read (it is half full), :data:`STATUS_PYTHON` for work that needs Python (a retuning
that calls python-control): :meth:`Controller.service` does it and the kernel is called
again for the same sample, which it resumes where it stopped.

The base class owns what both controllers share: the guard and its events, the
fail-safe output (a finite current within the amplifier's limit, whatever happens), the
calling convention, ``reset()``.

Kernel registry. Every subclass is registered when it is defined
(``__init_subclass__``): its :attr:`Controller.kernel_code` is its place in the
registry, and :func:`compiled_kernel` turns a code into the class's kernel as a
first-class function of :data:`KERNEL_SIGNATURE`, which the simulator's compiled loop
takes as an argument. The loop is compiled once for every kernel, flexarm's or a
controller defined anywhere else (a test file); an unregistered code, or a class that
sets no kernel, raises :class:`~flexarm.errors.SimulationError` — no other kernel runs
in its place.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..adapt.payload_estimator import REJECTIONS
from ..errors import SimulationError
from numba import types

from ..jit import Layout, first_class, inline, jit, ordered_parts, pack, part, view
from .guard import (ESTIMATE_REFINED, ESTIMATE_RELEASED, EVENT_ESTIMATE, EVENT_REASON,
                    EVENT_REJECTED_VALUE, EVENT_UNCERTAINTY, HAS_REST_ANGLE, MODE, MODE_NOMINAL,
                    MODE_REST, READY, REST_ANGLE, MeasurementGuard, guard_output_failed,
                    guard_rest_current, guard_screen, guard_screened, refined_text)

__all__ = ["Controller", "Event", "STATUS_LOG", "STATUS_PYTHON", "KERNEL_SIGNATURE",
           "compiled_kernel", "DESIGN_PREFIX", "STATE_PREFIX", "guard_entry", "output_ok",
           "GUARD_RUN", "GUARD_REST", "GUARD_WAIT", "GUARD_NOMINAL", "D_OWN", "D_MOTOR", "D_GUARD",
           "D_ESTIMATOR", "D_SIGNALS", "D_FILTER", "S_OWN", "S_MOTOR", "S_GUARD",
           "S_ESTIMATOR", "S_FILTER"]

#: Kernel status bits.
STATUS_LOG = 1
STATUS_PYTHON = 2

#: The parts every controller's design array begins with (:meth:`Controller._assemble`
#: packs them): its own scalars, the motor loop, the guard, the estimator (empty without
#: one), the indices of its signals in its own state, the measurement filter. A
#: controller's own parts follow: ``Layout("D_X D_Y", after=DESIGN_PREFIX)``.
DESIGN_PREFIX = Layout("D_OWN D_MOTOR D_GUARD D_ESTIMATOR D_SIGNALS D_FILTER")
D_OWN, D_MOTOR, D_GUARD, D_ESTIMATOR, D_SIGNALS, D_FILTER = DESIGN_PREFIX
#: The parts every controller's state array begins with (its own scalars, the motor
#: loop, the guard, the estimator, the measurement filter); its own parts follow.
STATE_PREFIX = Layout("S_OWN S_MOTOR S_GUARD S_ESTIMATOR S_FILTER")
S_OWN, S_MOTOR, S_GUARD, S_ESTIMATOR, S_FILTER = STATE_PREFIX

_VECTOR = types.float64[::1]
#: What every controller's kernel takes and returns:
#: ``(design, state, log, t, motor_angle, masses) -> (current, status)``.
KERNEL_SIGNATURE = types.Tuple((types.float64, types.int64))(
    _VECTOR, _VECTOR, types.float64[:, ::1], types.float64, types.float64, _VECTOR)

#: The controller classes by kernel code (:meth:`Controller.__init_subclass__`).
_REGISTRY: list[type] = []


def compiled_kernel(code):
    """The kernel of the controller class registered under ``code``, as a first-class
    function of :data:`KERNEL_SIGNATURE` (:func:`flexarm.jit.first_class`).

    Raises
    ------
    SimulationError
        If no class is registered under ``code``, or the class has no kernel, or its
        kernel does not return ``(float, int)``.
    """
    if isinstance(code, bool) or not isinstance(code, (int, np.integer)) \
            or not 0 <= code < len(_REGISTRY):
        known = ", ".join(f"{i} ({cls.__name__})" for i, cls in enumerate(_REGISTRY))
        raise SimulationError(f"kernel code: expected a registered controller's code, one of "
                              f"{known}; got {code!r}")
    cls = _REGISTRY[int(code)]
    kernel = cls.__dict__.get("kernel", cls.kernel)
    kernel = getattr(kernel, "__func__", kernel)
    if kernel is None:
        raise SimulationError(f"{cls.__name__}: no compiled kernel (set the class's `kernel`)")
    try:
        return first_class(kernel, KERNEL_SIGNATURE)
    except TypeError as error:
        raise SimulationError(f"{cls.__name__}.kernel: {error}") from None


#: What a kernel does after the guard's screen (:func:`guard_entry`): run on (the sample,
#: or the screened one), return the rest mode's current (:func:`rest_current`), return
#: 0 A (no good value to hold yet: the arm rests before the motion), or run on in the
#: ``"nominal"`` fallback (the controller reverts to its nominal tuning once).
GUARD_RUN, GUARD_REST, GUARD_WAIT, GUARD_NOMINAL = 0, 1, 2, 3


@inline
def guard_entry(d, s, log, t, motor_angle, masses):
    """The guard's entry into a controller's kernel, written once: screen ``(θm, Θ)``
    (:func:`~flexarm.control.guard.guard_screen`) and say what to do.

    Returns ``(action, clean, motor_angle, masses)``: one of :data:`GUARD_RUN`,
    :data:`GUARD_REST`, :data:`GUARD_WAIT`, :data:`GUARD_NOMINAL`; whether the sample was
    clean; the angles to use (the sample's, or the screened ones: bad channels held)."""
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    clean = guard_screen(gd, gs, log, t, motor_angle, masses)
    if clean:
        return GUARD_RUN, True, motor_angle, masses
    screened = guard_screened(gd, gs)
    action = GUARD_RUN
    if gs[MODE] == MODE_REST:
        action = GUARD_REST
    elif gs[READY] == 0.0:
        action = GUARD_WAIT
    elif gs[MODE] == MODE_NOMINAL:
        action = GUARD_NOMINAL
    return action, False, screened[0], screened[1:]


@inline
def output_ok(d, s, log, t, what, value, clean):
    """The guard's exit, written once: True if the kernel's ``value`` (``what``: 0 the
    motor reference, 1 the current) is finite; else it is recorded and the rest mode
    latched (:func:`~flexarm.control.guard.guard_output_failed`), False: the kernel
    returns the rest mode's current (:func:`rest_current`) instead."""
    if math.isfinite(value):
        return True
    guard_output_failed(part(d, D_GUARD), part(s, S_GUARD), log, t, what, value, clean)
    return False


@jit
def rest_current(d, s, own, motor_angle, masses, tip_reference, motor_reference):
    """The guard's rest mode for a controller whose own state holds a tip and a motor
    reference (at indices ``tip_reference``, ``motor_reference``): the current that holds
    the motor at its last good angle, both references reporting that angle."""
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    current = guard_rest_current(gd, gs, part(d, D_MOTOR), part(s, S_MOTOR), motor_angle, masses)
    if gs[HAS_REST_ANGLE] != 0.0:
        own[tip_reference] = gs[REST_ANGLE]
    own[motor_reference] = own[tip_reference]
    return current


def _pack_after(prefix: dict, parts) -> np.ndarray:
    """The prefix's parts and a controller's own ``parts`` (``{index: array}``, or a
    sequence: the parts in order after the prefix), packed by index."""
    if parts is None:
        parts = {}
    elif not isinstance(parts, dict):
        parts = dict(enumerate(parts, start=len(prefix)))
    if set(parts) & set(prefix):
        raise ValueError(f"parts: slots {sorted(set(parts) & set(prefix))} are the prefix's")
    every = {**prefix, **parts}
    return pack(*ordered_parts(every, len(every)))[0]


class Event(NamedTuple):
    """One fail-safe or estimate event of a controller (:attr:`Controller.events`).

    A named tuple: ``time, kind, detail = event`` and ``event == (time, kind, detail)``
    keep working.
    """

    time: float
    """Sample instant of the event [s]."""
    kind: str
    """What happened, e.g. ``"bad-sample"``, ``"fallback"``, ``"estimate-released"``."""
    detail: str
    """A human-readable description."""


class Controller:
    """Base of the controllers: ``period``, ``reset()``, ``step()``, ``signals()``,
    ``payload_estimate``, ``events``, ``bad_samples``.

    Subclasses set ``kernel`` (their compiled step, of :data:`KERNEL_SIGNATURE`),
    ``SIGNALS`` (names of ``signals()``) and call :meth:`_assemble` once their blocks
    exist; each is registered when defined, its ``kernel_code`` assigned
    (:func:`compiled_kernel`).
    """

    kernel = None
    #: The class's code in the kernel registry (assigned by ``__init_subclass__``).
    kernel_code = -1
    SIGNALS: tuple[str, ...] = ()
    guard: MeasurementGuard

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        cls.kernel_code = len(_REGISTRY)
        _REGISTRY.append(cls)

    def _assemble(self, own_design, own_state, design_parts=None, state_parts=None,
                  signal_indices=()) -> None:
        """Pack the blocks into the controller's two arrays (the prefixes,
        :data:`DESIGN_PREFIX` and :data:`STATE_PREFIX`, then the controller's own parts)
        and point the blocks at their views.

        ``design_parts`` / ``state_parts``: ``{index: array}`` of the controller's own
        parts (its layout's indices after the prefix, every one of them), packed in the
        order of their indices; a plain sequence is taken as the parts in that order."""
        estimator = self.estimator
        empty = np.zeros(0)
        design = {D_OWN: own_design, D_MOTOR: self.motor_loop.parameters,
                  D_GUARD: self.guard.parameters,
                  D_ESTIMATOR: empty if estimator is None else estimator.parameters,
                  D_SIGNALS: np.asarray(signal_indices, dtype=float),
                  D_FILTER: self.measurement_filter.parameters}
        state = {S_OWN: own_state, S_MOTOR: self.motor_loop.state, S_GUARD: self.guard.state,
                 S_ESTIMATOR: empty if estimator is None else estimator.state,
                 S_FILTER: self.measurement_filter.state}
        self.design_array = _pack_after(design, design_parts)
        self.state_array = _pack_after(state, state_parts)
        self._signal_indices = [int(i) for i in signal_indices]
        self._shape = (self.arm.n,)
        self._bind_views()

    def _bind_views(self) -> None:
        """Point the blocks at their parts of the packed arrays (after packing, and after
        unpickling or copying, which would otherwise leave them with copies)."""
        d, s = self.design_array, self.state_array
        self.motor_loop.bind(view(d, D_MOTOR), view(s, S_MOTOR))
        self.guard.bind(view(d, D_GUARD), view(s, S_GUARD))
        if self.estimator is not None:
            self.estimator.bind(view(d, D_ESTIMATOR), view(s, S_ESTIMATOR))
        self.measurement_filter.bind(view(d, D_FILTER), view(s, S_FILTER))
        self.guard.estimate_text = self._estimate_text
        self._own = view(s, S_OWN)

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def __repr__(self) -> str:
        arm = getattr(self, "arm", None)
        name = getattr(arm, "name", None)
        kind = "adaptive" if getattr(self, "adaptive", False) else "nominal"
        period = getattr(self, "period", None)
        parts = [repr(name) if name is not None else "no arm", kind]
        if isinstance(period, (int, float)) and math.isfinite(period):
            parts.append(f"period {period * 1e3:.4g} ms")
            outer = getattr(self, "outer_period", None)
            if isinstance(outer, (int, float)) and math.isfinite(outer) and outer != period:
                parts.append(f"outer loop {outer * 1e3:.4g} ms")
        return f"<{type(self).__name__} {', '.join(parts)}>"

    # -- the interface ------------------------------------------------------------------
    def step(self, t: float, motor_angle: float, mass_angles) -> float:
        """Current [A] to apply at the next sample, from the measured angles at ``t``.

        Never raises on bad measurements (see :mod:`flexarm.control.guard`); the current
        is always finite and within the motor's current limit.

        Raises
        ------
        SimulationError
            If ``mass_angles`` does not hold ``n`` angles (a caller's error).
        """
        masses = np.asarray(mass_angles, dtype=float)
        if masses.shape != self._shape:
            raise SimulationError(f"mass_angles: expected {self._shape[0]} angles, got shape {masses.shape}")
        t = float(t)
        motor_angle = float(motor_angle)
        current, status = self.kernel(self.design_array, self.state_array, self.guard.log.array,
                                      t, motor_angle, masses)
        while status:
            if status & STATUS_LOG:
                self.guard.events  # noqa: B018 - reading drains the log into Python
            if not status & STATUS_PYTHON:
                break
            self.service()
            current, status = self.kernel(self.design_array, self.state_array,
                                          self.guard.log.array, t, motor_angle, masses)
        return current

    def service(self) -> None:
        """Do the work the kernel asked Python for (:data:`STATUS_PYTHON`)."""
        raise NotImplementedError

    def signals(self) -> dict[str, float]:
        """Internal signals of the last ``step`` (for logging), in the terms of the arm
        the controller drives (:meth:`signal_offsets`)."""
        own = self._own
        offsets = self.signal_offsets()
        return {name: float(own[i]) + offsets[name] if name in offsets else float(own[i])
                for name, i in zip(self.SIGNALS, self._signal_indices)}

    def signal_offsets(self) -> dict[str, float]:
        """What to add to a signal of the compiled step to say it in the terms of the arm
        the controller drives: for a design on a reduced model (``reduction``), its tip
        offset (:attr:`~flexarm.model.reduction.ReducedModel.tip_offset`) to the tip-mass
        signals (``*_kg``: the reduced model's tip mass → the full arm's); none
        otherwise."""
        reduction = getattr(self, "reduction", None)
        if reduction is None or reduction.tip_offset == 0.0:
            return {}
        return {name: float(reduction.tip_offset) for name in self.SIGNALS
                if name.endswith("_kg")}

    @property
    def payload_estimate(self) -> float | None:
        """The released estimate as the tip mass of the arm the controller drives [kg], or
        ``None``: for a design on a reduced model (``reduction``), the model's estimate
        (:attr:`model_payload_estimate`) plus its tip offset
        (:meth:`~flexarm.model.reduction.ReducedModel.full_tip_mass`), as the events, the
        signals and the run log say it."""
        estimate = self.model_payload_estimate
        reduction = getattr(self, "reduction", None)
        if estimate is None or reduction is None:
            return estimate
        return reduction.full_tip_mass(estimate)

    @property
    def model_payload_estimate(self) -> float | None:
        """The released estimate of the design model's tip mass [kg] (what the retuning
        uses; the arm's own tip mass without a reduction), or ``None``."""
        return None if self.estimator is None else self.estimator.estimate

    @property
    def payload_estimate_std(self) -> float | None:
        """Standard deviation of the released estimate [kg] (from the fit's residuals),
        or ``None``."""
        return None if self.estimator is None else self.estimator.estimate_std

    @property
    def events(self) -> list[Event]:
        """Every fail-safe and estimate event since ``reset()``, each an
        :class:`Event` ``(time, kind, detail)``."""
        return [Event(*event) for event in self.guard.events]

    @property
    def bad_samples(self) -> int:
        """Samples with at least one bad channel since ``reset()``."""
        return self.guard.bad_samples

    # -- events ---------------------------------------------------------------------------
    def _estimate_text(self, kind: int, row: list) -> tuple[str, str]:
        if kind == ESTIMATE_REFINED:
            return "estimate-refined", refined_text(row)
        if kind == ESTIMATE_RELEASED:
            return self.estimate_event(row[EVENT_ESTIMATE], None, row[EVENT_UNCERTAINTY])
        value = row[EVENT_REJECTED_VALUE]
        reason = self.estimator.rejection(REJECTIONS[int(row[EVENT_REASON])],
                                          None if math.isnan(value) else value)
        return self.estimate_event(None, reason)

    def estimate_event(self, estimate: float | None, rejected: str | None,
                       uncertainty: float = math.nan) -> tuple[str, str]:
        """``(kind, detail)`` of the event recorded when the estimate is released (with
        its relative standard deviation ``uncertainty``) or rejected."""
        raise NotImplementedError

    def _estimate_text_of(self, estimate: float, uncertainty: float) -> str:
        """An estimate [kg] of the design model's tip mass as the events say it: the tip
        mass of the arm it implies (for a reduced design model, ``reduction``, plus its
        tip offset; the model's own value beside it)."""
        reduction = getattr(self, "reduction", None)
        offset = 0.0 if reduction is None else reduction.tip_offset
        tip_mass = estimate + offset
        relative = uncertainty * estimate / tip_mass if tip_mass != 0.0 else math.inf
        spread = "" if not math.isfinite(relative) else f" ± {100 * relative:.2g} %"
        if offset == 0.0:
            return f"{estimate * 1e3:.4g} g{spread}"
        return f"{tip_mass * 1e3:.4g} g{spread} (the design model's tip mass {estimate * 1e3:.4g} g)"
