"""The nonlinear continuous-time plant: DC motor with stick–slip friction + beam.

State ``x = (θm, ωm, Θ, Θ')`` (length ``2n + 2``). Between friction events the plant is
linear and affine in ``x``:

- **slip** with direction ``d = ±1`` (motor turning):
  ``J ωm' = K i − V ωm − (H Θ + h_{n+1} θm) − d·CF``        (2), (3)
- **stick** (motor at rest): ``θm' = ωm' = 0`` while the drive torque
  ``τ = K i − H Θ − h_{n+1} θm`` stays within the break-away torque; the beam keeps
  vibrating about the fixed motor angle, ``M Θ'' = EI·A Θ + EI·B θm``       (1)

Transitions are located exactly (to rounding) inside each integration step:
slip → stick/reverse when ``ωm`` reaches zero, stick → slip when ``|τ|`` exceeds the
break-away torque. At rest the motor therefore *really* sticks: it neither chatters
nor creeps, however long it stays there.

Integration uses fixed steps of the order-4 Taylor polynomial of the exact flow
``x(t) = x0 + Σ_{k=1..4} t^k/k! · F^{k−1} (F x0 + g)``, which is exactly what the
classical Runge–Kutta method computes for a linear system; events are roots of the same
polynomial, so the located event and the step agree. The local error is
``O((ρ h)^5)``, ``ρ`` the spectral radius of ``F``; the step is at most 0.25 ms and at
most ``0.05/ρ`` (for the paper's arms the first bound rules), so the solution is
accurate to about 1e-9 rad (see the tests) for any arm.

The current is limited by the amplifier's saturation before it acts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe
from ..model.arm import Arm

__all__ = ["Plant", "PlantState", "STICK", "SLIP"]

STICK = 0
SLIP = 1
MAX_STEPS_PER_INTERVAL = 20_000

_ORDER = 4
_FACTORIALS = np.array([math.factorial(k) for k in range(_ORDER + 1)], dtype=float)


@dataclass
class PlantState:
    """Mutable integration state: ``x`` plus the friction regime.

    ``mode`` is ``STICK`` or ``SLIP``; ``direction`` is the sign of the motor velocity
    while slipping (``+1`` or ``−1``), ``0`` while stuck.
    """

    x: np.ndarray
    mode: int
    direction: int

    def copy(self) -> "PlantState":
        return PlantState(self.x.copy(), self.mode, self.direction)


class Plant:
    """Motor + beam of an :class:`~flexarm.model.Arm`, ready to integrate.

    Parameters
    ----------
    arm
        The *actual* arm (true payload, true friction).
    max_step
        Largest integration step [s]; each sample interval is split into equal steps
        no longer than this, nor than ``0.05/ρ(F)`` (``ρ`` the plant's fastest rate), so
        stiff arms (long distributed beams) stay accurate.
    """

    def __init__(self, arm: Arm, *, max_step: float = 2.5e-4) -> None:
        if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
            raise SimulationError(f"max_step: expected a positive time in s, got {describe(max_step)}")
        self.arm = arm
        self.max_step = float(max_step)
        n = arm.n
        self.n = n
        motor, beam = arm.motor, arm.beam
        a, b = arm.beam_matrices()
        size = 2 * n + 2
        f = np.zeros((size, size))
        f[0, 1] = 1.0
        f[1, 1] = -motor.viscous_friction / motor.inertia
        f[1, 0] = -beam.coupling_motor / motor.inertia
        f[1, 2:2 + n] = -beam.coupling / motor.inertia
        f[2:2 + n, 2 + n:] = np.eye(n)
        f[2 + n:, 2:2 + n] = a
        f[2 + n:, 0] = b
        f_stick = f.copy()
        f_stick[0, :] = 0.0
        f_stick[1, :] = 0.0
        self._f = (f_stick, f)
        # drive torque τ(x, i) = K i − H Θ − h θm  =  K i + c·x
        c = np.zeros(size)
        c[0] = -beam.coupling_motor
        c[2:2 + n] = -beam.coupling
        self._drive = c
        self._velocity = np.zeros(size)
        self._velocity[1] = 1.0
        self._j = motor.inertia
        self._k = motor.torque_constant
        self._cf = motor.coulomb_friction
        self._cs = motor.breakaway_torque
        self._limit = motor.current_limit
        # keep ρ(F)·h ≤ 0.05 whatever the arm: the order-4 step is then accurate to
        # ~1e-9 per step and far from its stability limit (ρh ≈ 2.8) on stiff arms
        radius = max(float(np.max(np.abs(np.linalg.eigvals(m)))) for m in self._f)
        self.spectral_radius = radius
        if radius > 0:
            self.max_step = min(self.max_step, 0.05 / radius)

    def linear_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F, g)`` of the sliding plant without Coulomb friction, ``x' = F x + g i``.

        With the motor turning (or ``CF = 0``) the plant is linear; this is the matrix the
        integrator uses while slipping, and the one :mod:`flexarm.control.sampled_loop`
        discretises.
        """
        g = np.zeros(2 * self.n + 2)
        g[1] = self._k / self._j
        return self._f[SLIP].copy(), g

    # -- state helpers ----------------------------------------------------------------
    def initial_state(self, motor_angle: float = 0.0, mass_angles=None) -> PlantState:
        """The arm at rest, motor stuck, beam undeflected unless ``mass_angles`` given."""
        x = np.zeros(2 * self.n + 2)
        x[0] = motor_angle
        x[2:2 + self.n] = motor_angle if mass_angles is None else np.asarray(mass_angles, float)
        return PlantState(x, STICK, 0)

    def saturate(self, current: float) -> float:
        """The amplifier's output for a commanded ``current`` [A]."""
        return min(max(current, -self._limit), self._limit)

    def drive_torque(self, x: np.ndarray, current: float) -> float:
        """Motor torque minus coupling torque, ``K i − Ct`` [N·m] (viscous term excluded)."""
        return self._k * current + float(self._drive @ x)

    # -- integration ------------------------------------------------------------------
    def _coefficients(self, state: PlantState, current: float) -> np.ndarray:
        """Rows ``v_k / k!`` so that ``x(t) = Σ_k t^k · row_k`` (row 0 = x0)."""
        f = self._f[state.mode]
        g = np.zeros_like(state.x)
        if state.mode == SLIP:
            g[1] = (self._k * current - state.direction * self._cf) / self._j
        rows = np.empty((_ORDER + 1, state.x.size))
        rows[0] = state.x
        v = f @ state.x + g
        for k in range(1, _ORDER + 1):
            rows[k] = v / _FACTORIALS[k]
            v = f @ v
        return rows

    @staticmethod
    def _first_root(poly: np.ndarray, h: float) -> float | None:
        """Smallest ``t`` in ``[0, h]`` with ``Σ poly_k t^k = 0`` (roots within
        ``1e-9·h`` of zero count as zero: the event happens at the step's start)."""
        roots = np.roots(poly[::-1])
        real = roots[np.abs(roots.imag) <= 1e-9 * (1.0 + np.abs(roots.real))].real
        real = real[(real > -1e-9 * h) & (real <= h * (1 + 1e-12))]
        return max(float(real.min()), 0.0) if real.size else None

    def _settle_at_rest(self, state: PlantState, current: float) -> None:
        """At zero motor velocity choose stick or slip from the drive torque."""
        tau = self.drive_torque(state.x, current)
        state.x[1] = 0.0
        if abs(tau) > self._cs:
            state.mode, state.direction = SLIP, (1 if tau > 0 else -1)
        else:
            state.mode, state.direction = STICK, 0

    def advance(self, state: PlantState, current: float, duration: float,
                events: list | None = None, t0: float = 0.0) -> None:
        """Integrate ``state`` in place over ``duration`` [s] with constant ``current``.

        ``current`` is saturated by the amplifier first. Friction transitions are
        appended to ``events`` as ``(time, "stick" | "slip+" | "slip-")`` if given.
        """
        current = self.saturate(current)
        steps = max(1, math.ceil(duration / self.max_step - 1e-9))
        if steps > MAX_STEPS_PER_INTERVAL:
            raise SimulationError(
                f"arm {self.arm.name!r}: its fastest mode ({self.spectral_radius:.3g} rad/s) needs "
                f"{steps} integration steps per {duration * 1e3:g} ms sample, more than "
                f"{MAX_STEPS_PER_INTERVAL}; expected a physically plausible arm (check tiny "
                "masses or very many lumps)")
        h = duration / steps
        t = t0
        for _ in range(steps):
            self._step(state, current, h, events, t)
            t += h

    def _step(self, state: PlantState, current: float, h: float, events, t: float) -> None:
        remaining = h
        for _ in range(8):  # a few friction events at most inside one short step
            if state.mode == STICK:
                tau = self.drive_torque(state.x, current)
                if abs(tau) > self._cs:
                    self._switch(state, SLIP, 1 if tau > 0 else -1, events, t + h - remaining)
                    continue
            rows = self._coefficients(state, current)
            powers = remaining ** np.arange(_ORDER + 1)
            x1 = powers @ rows
            if state.mode == SLIP:
                w1 = x1[1] * state.direction
                if w1 > 0.0:
                    state.x = x1
                    return
                poly = rows @ self._velocity
                t_event = self._first_root(poly, remaining)
                if t_event is None:  # velocity exactly reaches 0 at the end
                    t_event = remaining
            else:
                tau1 = self._k * current + float(self._drive @ x1)
                if abs(tau1) <= self._cs:
                    state.x = x1
                    return
                sign = 1.0 if tau1 > 0 else -1.0
                poly = rows @ self._drive
                poly[0] += self._k * current - sign * self._cs
                t_event = self._first_root(poly, remaining)
                if t_event is None:
                    t_event = remaining
            state.x = (t_event ** np.arange(_ORDER + 1)) @ rows
            remaining -= t_event
            if state.mode == SLIP:
                old = (state.mode, state.direction)
                self._settle_at_rest(state, current)
                if (state.mode, state.direction) != old:
                    self._log(events, t + h - remaining, state)
                elif t_event <= 1e-9 * h:
                    # at rest and pushed on the same way: no event after all, the
                    # velocity only touched zero — integrate the rest of the step
                    state.x = ((remaining) ** np.arange(_ORDER + 1)) @ self._coefficients(state, current)
                    return
            else:
                tau = self.drive_torque(state.x, current)
                self._switch(state, SLIP, 1 if tau > 0 else -1, events, t + h - remaining)
            if remaining <= 1e-15:
                return
        raise SimulationError(
            f"friction model: more than 8 stick/slip transitions in one step at t={t:.6f} s; "
            "reduce max_step"
        )

    def _switch(self, state: PlantState, mode: int, direction: int, events, t: float) -> None:
        state.mode, state.direction = mode, direction
        if mode == SLIP:
            state.x[1] = 0.0
        self._log(events, t, state)

    @staticmethod
    def _log(events, t: float, state: PlantState) -> None:
        if events is not None:
            kind = "stick" if state.mode == STICK else ("slip+" if state.direction > 0 else "slip-")
            events.append((t, kind))
