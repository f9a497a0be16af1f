"""Replanning a move from the state at a switch: the closed-motor-loop model, its observer
and a current-limited least-squares plan.

The paper switches controllers only at rest (6.2.3: identify, *return*, move, hold). Two
facts allow a switch in the middle of a motion instead (issue 13): the tip reference
``θnr`` (9) does not depend on the payload, and the arm with the motor loop closed is a
linear system, so the rest of the move can be replanned from the state at the switch.

**Model.** At the inner period ``T`` the loop that runs in the open-loop phases is the
augmented linear system of :func:`~flexarm.control.sampled_loop.general_scheme_matrices`
with no feedback gains: the plant ``x = (θm, ωm, Θ, Θ')`` (motor (2) with its coupling
torque (3), beam (1)) under a zero-order hold, the current computed one sample before
(computational delay), the inner loop of Fig. 3 with the coupling compensation of (4),
driven by the motor reference ``r_k``::

    z_{k+1} = A z_k + B r_k,   z = (x, pending current, θm[k−1], w[k−1], …).

Coulomb friction is not in the model: the compensation (4) cancels it while the motor
turns, and the observer below is fed the current *without* that compensation.

**Observer.** A steady-state Kalman filter on the plant ``x`` (``x_{k+1} = Φ x_k + Γ u_k``,
``u`` the current the controller applied over the sample, its Coulomb compensation taken
off), measuring the motor and mass angles: it gives the velocities (mass and motor) that
the backward difference (17) gives only with noise, and the plant state the plan starts
from. Its per-sample update is the compiled :func:`observer_update`; the controller
records the identification's inputs and measurements, and at the switch the filter is run
again over them from the rest state with the model of the *estimated* payload
(:func:`observer_replay`), so the state it hands to the planner is not biased by the
nominal model the identification ran with.

**Plan.** :func:`plan_move` chooses the motor references ``r_0 … r_{N−1}`` (then ``r = θf``,
the final rest position, held) minimising

    Σ_j (θn_j − θd_j)² + w_rest Σ_{j>N} |x_j − x_f|² + σ² Σ_j (r_j − r_{j−1})² (+ current)

over the horizon and a settling window after it (``θd`` the desired tip trajectory,
``r_{−1}`` the reference in force at the switch), plus the predicted current's increments
``Σ (i_j − i_{j−1})²``, the first of them (from the current computed before the switch
on) weighted heavily so that the motor command is continuous at the switch: bumpless.
The amplifier limit enters as a constraint made soft: samples whose predicted current
exceeds ``current_margin × limit`` get a heavy penalty on the excess and the problem is
solved again (a few passes of an active set). In the single move the tip tracking is
also asked, with weight ``hedge_weight`` each, of the arms carrying the estimate less and
more its relative standard deviation (``hedges``): a rough estimate gets a plan for the
masses it leaves possible. All of it is linear least squares: at the switch the
controller's compiled step pauses (``STATUS_PYTHON``) for it, as for retuning.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import DesignError, describe
from ..jit import jit
from ..model.arm import Arm
from .sampled_loop import general_scheme_matrices

__all__ = ["LoopModel", "loop_model", "observer_map", "observer_update", "observer_replay",
           "plan_move", "responses", "return_trajectory", "PlanSettings", "tracking_gain", "predicted_states",
           "BEAM_ACCELERATION_NOISE", "for_adaptation"]

#: ``PlanSettings.beam_acceleration_noise`` by adaptation [rad/s²] when it is ``None``.
#: Measured on the two-mass arm (18-162 g, seeds 0-2): 1.0 in the four phases makes
#: phase 2 time out at 3 mrad (0.1: at most 1.9 s); 0.1 in the single move lets it settle
#: in 0.86 s at 133 g with 1 mrad (1.0: 0.40 s, within the 0.8 s target).
BEAM_ACCELERATION_NOISE = {"four-phase": 0.1, "single-move": 1.0}


@dataclass(frozen=True)
class PlanSettings:
    """Weights of the replanning (:func:`plan_move`).

    Parameters
    ----------
    smoothing
        ``σ``: weight of the reference's increments [rad of tip error per rad of command].
    rest_weight
        Weight of the state's distance from rest at the target after the horizon.
    settle_time
        Length of the settling window after the horizon included in the cost [s].
    current_margin
        Fraction of the amplifier limit above which predicted currents are penalised.
    current_weight
        Weight of a predicted current's excess over the margin [rad/A].
    return_time
        Duration of the planned return of the four-phase experiment's phase 2 [s].
    return_rest_weight
        ``rest_weight`` of that return: heavier than the single move's, so that the arm
        reaches rest where the return ends (the rest test then ends phase 2 within a
        fraction of a second; with the single move's weight the two-mass arm ends the
        return 1–2 mrad off, and the slowest loop pole, −2.5 1/s at 133 g, takes the rest).
    current_smoothing, bumpless_weight, bumpless_time
        Weights of the predicted current's increments [rad/A], and the extra weight of the
        first ones (the switch: a bumpless transfer), decaying as ``e^{−t/bumpless_time}``.
    tracking_weight
        Weight ``ρ`` of the reference correction in the LQ tracking feedback about the
        plan (:func:`tracking_gain`); ``None``: play the plan in open loop.
    hedge_weight
        Single move: weight of the tip tracking of the arms carrying the estimate less and
        more its relative standard deviation ``u`` at the switch, ``m̂(1 ∓ u)`` (each from
        the observer replayed with its own model), beside the estimate's own (weight 1):
        the plan serves the mass the estimate leaves possible, not its value alone
        (docs/single-move.md; 0: the estimate alone).
    motor_noise, mass_noise
        Measurement standard deviations the observer is designed for [rad] (the mass
        sensors' until a switch, which designs it for the noise the estimator's fit
        showed).
    input_noise
        Standard deviation of the unmodelled current on the motor (friction, coupling) [A].
    beam_acceleration_noise
        Standard deviation of the unmodelled acceleration of each mass in the observer's
        beam model [rad/s²] (its tip mass is an estimate; :func:`observer_map`). ``None``
        (default): that of the adaptation, :data:`BEAM_ACCELERATION_NOISE` — the arm
        nearly at rest where the four phases' observer is used (the return's end, the
        hold), accelerating hard where the single move switches, so an estimate's error
        acts ten times as strongly.
    estimate_friction
        Estimate the motor's Coulomb friction from the identification's record at the
        switch (:mod:`~flexarm.adapt.friction_estimate`) and from there on compensate (4)
        and replay the observer with it; ``False``: the model's ``CF`` throughout.
    """

    smoothing: float = 0.3
    rest_weight: float = 1.0
    settle_time: float = 0.3
    current_margin: float = 0.85
    current_weight: float = 1.0
    return_time: float = 0.45
    return_rest_weight: float = 10.0
    current_smoothing: float = 1e-4
    bumpless_weight: float = 0.3
    bumpless_time: float = 0.015
    tracking_weight: float | None = 0.1
    hedge_weight: float = 5.0
    motor_noise: float = 2e-4
    mass_noise: float = 1e-3
    input_noise: float = 0.02
    beam_acceleration_noise: float | None = None
    estimate_friction: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.estimate_friction, bool):
            raise DesignError(f"plan.estimate_friction: expected true or false, got "
                              f"{describe(self.estimate_friction)}")
        for name in ("smoothing", "rest_weight", "return_rest_weight", "settle_time",
                     "current_margin",
                     "current_weight", "return_time", "motor_noise", "mass_noise",
                     "input_noise", "current_smoothing", "bumpless_weight", "bumpless_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"plan.{name}: expected a finite number > 0, got {describe(value)}")
        if self.tracking_weight is not None and not (
                isinstance(self.tracking_weight, (int, float))
                and math.isfinite(self.tracking_weight) and self.tracking_weight > 0):
            raise DesignError(f"plan.tracking_weight: expected a number > 0 or None, got "
                              f"{describe(self.tracking_weight)}")
        noise = self.beam_acceleration_noise
        if noise is not None and not (isinstance(noise, (int, float)) and math.isfinite(noise)
                                      and noise > 0):
            raise DesignError(f"plan.beam_acceleration_noise: expected a number > 0 or None, got "
                              f"{describe(noise)}")
        if self.current_margin > 1:
            raise DesignError(f"plan.current_margin: expected a fraction in (0, 1], got "
                              f"{describe(self.current_margin)}")


def for_adaptation(settings: "PlanSettings", adaptation: str | None) -> "PlanSettings":
    """``settings`` with ``beam_acceleration_noise`` that of ``adaptation``
    (:data:`BEAM_ACCELERATION_NOISE`; ``None``, a controller that does not adapt, as the
    four phases) where it is ``None``."""
    if settings.beam_acceleration_noise is not None:
        return settings
    key = "four-phase" if adaptation is None else adaptation
    return dataclasses.replace(settings, beam_acceleration_noise=BEAM_ACCELERATION_NOISE[key])


@dataclass(frozen=True, eq=False)
class LoopModel:
    """The sampled loop of the open-loop phases for one tip mass (module notes).

    Attributes
    ----------
    a, b
        ``z_{k+1} = A z_k + B r_k`` (augmented state, see the module notes).
    phi, gamma
        The plant ``x_{k+1} = Φ x_k + Γ u_k`` over one period (``x = z[:2n+2]``).
    current
        Row giving the current computed at a sample from ``(z_k, r_k)``: ``i_k =
        current[:-1]·z_k + current[-1]·r_k``.
    n
        Number of masses.
    period
        The inner period ``T`` [s].
    beam_phi, beam_hold, beam_ramp
        The beam alone driven by the motor angle (first-order hold,
        :meth:`~flexarm.model.arm.Arm.beam_transition`): ``(Θ, Θ')_{k+1} = Φb (Θ, Θ')_k +
        Γ0 θm_k + Γ1 θm_{k+1}``; the observer's beam part.
    """

    a: np.ndarray
    b: np.ndarray
    phi: np.ndarray
    gamma: np.ndarray
    current: np.ndarray
    n: int
    period: float
    beam_phi: np.ndarray
    beam_hold: np.ndarray
    beam_ramp: np.ndarray

    @property
    def plant_size(self) -> int:
        return 2 * self.n + 2

    @property
    def pending(self) -> int:
        """Index in ``z`` of the current waiting for the next sample."""
        return self.plant_size

    @property
    def previous_motor(self) -> int:
        return self.plant_size + 1

    @property
    def previous_w(self) -> int:
        return self.plant_size + 2

    @property
    def tracked_size(self) -> int:
        """Length of the part of ``z`` the tracking feedback uses: ``x``, the pending
        current, ``θm[k−1]``, ``w[k−1]`` (the rest of ``z`` does not act in these phases)."""
        return self.plant_size + 3


def loop_model(arm: Arm, design, *, model: Arm | None = None) -> LoopModel:
    """:class:`LoopModel` of ``arm`` (the tip mass to plan for) under the inner loop
    ``design``; ``model`` (default ``arm``) supplies the coupling compensation (4)."""
    n = arm.n
    _, hold = general_scheme_matrices(arm, np.zeros(2 * n), design=design, outer_ratio=1,
                                      model=model)
    size = hold.shape[0]
    held = 2 * n + 2 + 3               # θmr held, set to r_k before the step
    p = np.eye(size)
    p[held, held] = 0.0
    a = hold @ p
    b = hold[:, held].copy()
    nx = 2 * n + 2
    phi = hold[:nx, :nx].copy()
    gamma = hold[:nx, nx].copy()
    current = np.append(hold[nx] @ p, hold[nx, held])
    beam_phi, beam_hold, beam_ramp = arm.beam_transition(design.period)
    return LoopModel(a=a, b=b, phi=phi, gamma=gamma, current=current, n=n, period=design.period,
                     beam_phi=beam_phi, beam_hold=beam_hold, beam_ramp=beam_ramp)


def tracking_gain(model: LoopModel, weight: float) -> np.ndarray:
    """Infinite-horizon LQ gain ``K`` of the correction ``r = r_plan − K (z − z_plan)``
    about a plan: cost ``Σ (θn − θn,plan)² + 0.1 Σ_i (Θi − Θi,plan)² + weight·δr²`` on the
    loop model's first :attr:`LoopModel.tracked_size` states."""
    m = model.tracked_size
    a, b = model.a[:m, :m], model.b[:m]
    n = model.n
    q = np.zeros((m, m))
    for i in range(n):
        q[2 + i, 2 + i] = 0.1
    q[1 + n, 1 + n] += 1.0
    q[0, 0] = 1e-6                     # the motor angle barely: keeps the DARE well posed
    p = scipy.linalg.solve_discrete_are(a, b[:, None], q, np.array([[weight]]))
    return (b @ p @ a) / (weight + b @ p @ b)


def predicted_states(model: LoopModel, z0: np.ndarray, references: np.ndarray) -> np.ndarray:
    """States ``z_j`` (rows, first :attr:`LoopModel.tracked_size` entries) at the samples
    ``j = 0 … N−1`` of a plan, before its reference ``r_j`` is applied."""
    out = np.empty((references.size, model.tracked_size))
    z = np.array(z0, dtype=float)
    for j, r in enumerate(references):
        out[j] = z[:model.tracked_size]
        z = model.a @ z + model.b * r
    return out


#: Slowest decay of the observer's beam error [1/s] (:func:`observer_map`): twice the
#: margin the loop that runs must keep (:data:`~flexarm.control.sampled_loop.STABILITY_MARGIN`),
#: so that trusting the beam's model, lightly damped as it is, never leaves the loop slow.
OBSERVER_DECAY = 2.0


def _kalman_gain(phi: np.ndarray, c: np.ndarray, process: np.ndarray,
                 measurement: np.ndarray, shift: float = 1.0) -> np.ndarray:
    """Steady-state Kalman gain ``L`` of ``x_{k+1} = Φ x_k + w``, ``y = C x + v``
    (covariances ``process``, ``measurement``): ``x̂ ← x̂⁻ + L (y − C x̂⁻)``; designed
    on ``shift·Φ`` (``shift ≥ 1``), its error dynamics ``(I − L C) Φ`` have every
    eigenvalue within ``1/shift`` (a prescribed degree of stability, Anderson & Moore)."""
    p = scipy.linalg.solve_discrete_are(shift * phi.T, c.T, process, measurement)
    return p @ c.T @ np.linalg.inv(c @ p @ c.T + measurement)


def observer_map(model: LoopModel, settings: PlanSettings, *,
                 mass_noise: float | None = None) -> np.ndarray:
    """The observer's sample as one linear map ``x̂_{k+1} = M (x̂_k, u_k, θm_{k+1}, Θ_{k+1})``
    (shape ``(2n+2, 2n+2+1+n+1)``), ``u_k`` the current applied over the sample (its
    Coulomb compensation taken off), ``θm, Θ`` the angles measured at its end.

    Two steady-state Kalman filters (module notes): the **motor** ``(θm, ωm)`` driven by
    the current, with the beam's coupling torque (3) from the estimated beam state, and an
    unmodelled current of ``settings.input_noise`` (friction, the compensation's error),
    measured by the encoder (``settings.motor_noise``); the **beam** ``(Θ, Θ')`` of (1)
    driven by the motor angle the motor filter has just estimated (first-order hold
    between samples, :attr:`LoopModel.beam_phi`), with an unmodelled acceleration of
    ``settings.beam_acceleration_noise`` on each mass (the model's error: its tip mass is
    an estimate), measured with ``mass_noise`` (default ``settings.mass_noise``; at a
    switch, the noise the estimator's fit showed). Friction, the inner loop and the
    amplifier never enter the beam's model: the precise encoder stands for them, so the
    beam filter can trust its model and average the mass sensors' noise away."""
    n, nx = model.n, model.plant_size
    noise = settings.mass_noise if mass_noise is None else float(mass_noise)
    if settings.beam_acceleration_noise is None:
        raise DesignError("observer: plan.beam_acceleration_noise: expected a number > 0, got "
                          "None (resolve it with for_adaptation)")
    if not (math.isfinite(noise) and noise > 0):
        raise DesignError(f"observer: mass_noise: expected a finite angle > 0 rad, got "
                          f"{describe(noise)}")
    # motor filter: the beam's coupling is a known input here
    motor_phi, motor_gamma = model.phi[:2, :2], model.gamma[:2]
    motor_gain = _kalman_gain(motor_phi, np.array([[1.0, 0.0]]),
                              np.outer(motor_gamma, motor_gamma) * settings.input_noise**2
                              + np.diag([0.0, 1e-12]) * motor_gamma[1]**2,
                              np.array([[settings.motor_noise**2]]))[:, 0]
    # beam filter, driven by the motor angle
    c = np.hstack([np.eye(n), np.zeros((n, n))])
    g = np.vstack([np.zeros((n, n)), np.eye(n) * model.period])
    beam_gain = _kalman_gain(model.beam_phi, c,
                             g @ g.T * settings.beam_acceleration_noise**2,
                             np.eye(n) * noise**2,
                             shift=math.exp(OBSERVER_DECAY * model.period))
    # as one map on (x̂, u, θm, Θ): first the motor, then the beam on its new angle
    width = nx + 1 + n + 1
    u, y = nx, nx + 1
    prior = np.zeros((2, width))
    prior[:, :nx] = model.phi[:2]
    prior[:, u] = motor_gamma
    motor = prior - np.outer(motor_gain, prior[0])
    motor[:, y] += motor_gain
    beam = np.zeros((2 * n, width))
    beam[:, 2:nx] = model.beam_phi
    beam[:, 0] += model.beam_hold
    beam += np.outer(model.beam_ramp, motor[0])
    correction = np.eye(2 * n) - beam_gain @ c
    beam = correction @ beam
    beam[:, y + 1:] += beam_gain
    return np.vstack([motor, beam])


@jit
def observer_update(m, x, applied, motor_angle, masses):
    """One sample of the observer (:func:`observer_map` ``m``): ``x̂ ← M (x̂, u, θm, Θ)``
    with the current ``applied`` over the last sample and the angles measured at its end;
    ``x`` is updated in place."""
    nx = x.size
    n = masses.size
    new = np.empty(nx)
    for i in range(nx):
        total = m[i, nx] * applied + m[i, nx + 1] * motor_angle
        for j in range(nx):
            total += m[i, j] * x[j]
        for j in range(n):
            total += m[i, nx + 2 + j] * masses[j]
        new[i] = total
    x[:] = new


def observer_replay(m: np.ndarray, start_state: np.ndarray, history: np.ndarray) -> np.ndarray:
    """The observer (map ``m``) run from ``start_state`` over recorded rows
    ``(applied current, θm, Θ…)``: the state estimate after the last row."""
    x = np.array(start_state, dtype=float)
    for row in history:
        observer_update(m, x, float(row[0]), float(row[1]), np.ascontiguousarray(row[2:]))
    return x


def return_trajectory(position: float, velocity: float, final: float, duration: float,
                      times: np.ndarray) -> np.ndarray:
    """Quintic from ``(position, velocity, 0)`` at 0 to ``(final, 0, 0)`` at ``duration``
    (positions, velocities and accelerations matched), at ``times``; ``final`` after."""
    tau = np.clip(np.asarray(times, dtype=float) / duration, 0.0, 1.0)
    v = velocity * duration
    d = final - position
    # p(τ) = p0 + v τ + c3 τ³ + c4 τ⁴ + c5 τ⁵ with p(1) = final, p'(1) = p''(1) = 0
    c3 = 10.0 * d - 6.0 * v
    c4 = -15.0 * d + 8.0 * v
    c5 = 6.0 * d - 3.0 * v
    return position + v * tau + c3 * tau**3 + c4 * tau**4 + c5 * tau**5


def _free_and_pulse(model: LoopModel, z0: np.ndarray, count: int, total: int,
                    final: float) -> tuple[np.ndarray, np.ndarray]:
    """``free`` (the states from ``z0`` under zero references, then ``r = final`` from
    sample ``count`` on; shape ``(total+1, size)``) and ``pulse`` (the response at lag
    ``m`` to a unit reference, ``pulse[0] = 0``; same shape) of :func:`responses`."""
    a, b = model.a, model.b
    size = a.shape[0]
    free = np.empty((total + 1, size))
    z = np.array(z0, dtype=float)
    for j in range(total + 1):
        free[j] = z
        z = a @ z + b * (final if j >= count else 0.0)
    pulse = np.empty((total + 1, size))
    z = b.copy()
    pulse[0] = 0.0
    for m in range(1, total + 1):
        pulse[m] = z
        z = a @ z
    return free, pulse


def _lagged(pulse: np.ndarray, rows: np.ndarray, count: int) -> np.ndarray:
    """``pulse[j − i]`` for the samples ``j`` in ``rows`` and references ``i < count``
    (zero where ``j − i < 1``): shape ``(rows.size, count) + pulse.shape[1:]``."""
    lag = rows[:, None] - np.arange(count)[None, :]
    mask = lag >= 1
    picked = pulse[np.where(mask, lag, 0)]
    return picked * mask.reshape(mask.shape + (1,) * (pulse.ndim - 1))


def responses(model: LoopModel, z0: np.ndarray, count: int, total: int,
              final: float) -> tuple[np.ndarray, np.ndarray]:
    """States ``z_j = free_j + Σ_i response[j, i] r_i`` (``j = 0 … total``) of ``model``
    from ``z0`` under free references ``r_0 … r_{count−1}``, then ``r = final`` held:
    ``free`` (shape ``(total+1, size)``) and ``response`` (``(total+1, count, size)``)."""
    free, pulse = _free_and_pulse(model, z0, count, total, final)
    return free, _lagged(pulse, np.arange(total + 1), count)


def _held_rest(model: LoopModel, final: float) -> np.ndarray | None:
    """A rest state of the loop under the reference held at ``final``, ``z = A z + b·final``
    (the least-norm one: states that do not act on the loop, such as the last reference,
    may be anywhere), or ``None`` if there is none."""
    size = model.a.shape[0]
    lhs, rhs = np.eye(size) - model.a, model.b * final
    rest = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    if np.abs(lhs @ rest - rhs).max() > 1e-12 * max(1.0, abs(final)):
        return None
    return rest


def _window_form(model: LoopModel, *, tip: int, scale: np.ndarray, c_row: np.ndarray,
                 step_weight: np.ndarray, settle: int) -> np.ndarray:
    """Rows ``F`` with ``‖F e_0‖²`` = the settling window's cost for the offset ``e_0`` from
    the held rest at its first sample: ``Σ_m |e_m,tip|² + ‖scale·e_m,plant‖²`` over its
    ``settle`` samples and ``Σ_m w_m² (c (A − I) e_m)²`` over the current increments after
    its second (``e_m = A^m e_0``; ``w`` = ``step_weight``)."""
    a = model.a
    size = a.shape[0]
    q = np.zeros((size, size))
    q[tip, tip] = 1.0
    nx = scale.size
    q[np.arange(nx), np.arange(nx)] += scale ** 2
    g = (a - np.eye(size)).T @ c_row
    g = np.outer(g, g)
    form = np.zeros((size, size))
    power = np.eye(size)
    for m in range(settle):
        term = q + (step_weight[m] ** 2 * g if m < step_weight.size else 0.0)
        form += power.T @ term @ power
        power = a @ power
    values, vectors = np.linalg.eigh(0.5 * (form + form.T))
    keep = values > 1e-14 * max(values.max(), 0.0)
    return np.sqrt(values[keep])[:, None] * vectors[:, keep].T


def _triangle(matrix: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, c)`` with ``‖matrix·r − target‖² = ‖R r − c‖² + const``: the upper triangle
    of the QR factorisation of ``[matrix target]`` (``matrix`` of full column rank, at
    least as many rows as columns)."""
    columns = matrix.shape[1]
    factor = scipy.linalg.qr(np.column_stack([matrix, target]), mode="r",
                             check_finite=False)[0]
    return factor[:columns, :columns], factor[:columns, columns]


def plan_move(model: LoopModel, z0: np.ndarray, previous_reference: float, desired: np.ndarray,
              final: float, limit: float, settings: PlanSettings,
              hedges=()) -> tuple[np.ndarray, np.ndarray]:
    """Motor references from the state ``z0`` along the tip trajectory ``desired`` to rest
    at ``final`` (module notes).

    Parameters
    ----------
    model
        The loop for the payload planned for.
    z0
        Augmented state at the first planned sample (before its reference is applied).
    previous_reference
        Motor reference in force before the switch [rad] (for a continuous command).
    desired
        Desired tip angles ``θd_j`` at samples ``j = 1 … N`` after the switch [rad];
        ``N = desired.size`` references are planned.
    final
        Rest position at the end [rad] (reference held from sample ``N`` on).
    limit
        Amplifier current limit [A].
    settings
        Weights.
    hedges
        ``(model, z0)`` of other arms whose tip tracking the plan also weighs
        (``settings.hedge_weight``): the arms carrying the ends of the estimate's
        uncertainty, each in the state its observer gives.

    Returns
    -------
    references, currents
        The ``N`` planned references and the currents predicted for them and for the
        settling window.
    """
    n = model.n
    period_count = desired.size
    settle = max(1, int(round(settings.settle_time / model.period)))
    total = period_count + settle
    tip = 2 + n - 1
    nx = model.plant_size
    # the states z_j = free_j + Σ_i pulse_{j−i} r_i: only the rows the cost needs are formed
    free, pulse = _free_and_pulse(model, z0, period_count, total, final)
    c_row = model.current[:-1]
    c_ref = model.current[-1]
    wanted = np.concatenate([desired, np.full(total - period_count, final)])   # j = 1 … total
    later = np.arange(1, total + 1)

    def tip_tracking(free, pulse, weight, rows=total):
        """Rows of the tip tracking over the first ``rows`` samples (the horizon and the
        settling window unless that is folded)."""
        return (weight * _lagged(pulse[:, tip], later[:rows], period_count),
                weight * (wanted[:rows] - free[1:rows + 1, tip]))

    # rest after the horizon: positions on the target, velocities zero
    rest = np.full(nx, final)
    rest[1] = 0.0
    rest[2 + n:] = 0.0
    scale = np.ones(nx)
    scale[1] = scale[2 + n:] = 0.05                    # velocities in rad/s: ~20 ms lever
    scale *= math.sqrt(settings.rest_weight)
    # Over the settling window the reference is held, so the state's offset from the loop's
    # rest under r = final is e_m = A^m e_0 (e_0 at sample N + 1): the window's tip, rest and
    # current-increment terms are one quadratic form in e_0, folded into a few rows.
    held = _held_rest(model, final)
    folded = held is not None and np.allclose(held[:nx], rest, rtol=0.0,
                                              atol=1e-9 * max(1.0, abs(final)))
    parts = [tip_tracking(free, pulse, 1.0, period_count if folded else total)]
    hedge = math.sqrt(settings.hedge_weight)
    for other, other_z0 in hedges if hedge > 0 else ():
        parts.append(tip_tracking(*_free_and_pulse(other, other_z0, period_count, total, final),
                                  hedge))
    if not folded:                                     # the window's states one row each
        after = np.arange(period_count + 1, total + 1)
        parts.append(((_lagged(pulse[:, :nx], after, period_count) * scale).transpose(0, 2, 1)
                      .reshape(-1, period_count),
                      (scale[None, :] * (rest[None, :] - free[after, :nx])).ravel()))
    # smooth, continuous references: (r_0 − r_{−1}), (r_i − r_{i−1}), (final − r_{N−1})
    sigma = settings.smoothing
    diff = np.zeros((period_count + 1, period_count))
    diff[np.arange(period_count), np.arange(period_count)] = 1.0
    diff[np.arange(1, period_count), np.arange(period_count - 1)] = -1.0
    diff[period_count, period_count - 1] = -1.0
    diff_target = np.zeros(period_count + 1)
    diff_target[0] = previous_reference
    diff_target[-1] = -final
    # predicted currents i_j = c·z_j + c_ref r_j
    current_rows = _lagged(pulse @ c_row, np.arange(total), period_count)
    current_free = free[:total] @ c_row
    reference_part = np.zeros((total, period_count))
    reference_part[np.arange(period_count), np.arange(period_count)] = c_ref
    current_rows = current_rows + reference_part
    current_free = current_free + np.where(np.arange(total) >= period_count, c_ref * final, 0.0)
    # current increments i_j − i_{j−1} (i_{−1}: the current computed before the switch),
    # the first one heavily: a bumpless switch
    step_rows = np.diff(np.vstack([np.zeros(period_count), current_rows]), axis=0)
    step_free = np.diff(np.concatenate([[z0[model.pending]], current_free]))
    blend = max(1.0, settings.bumpless_time / model.period)
    step_weight = settings.current_smoothing + settings.bumpless_weight * np.exp(
        -np.arange(total) / blend)
    explicit = period_count + 2 if folded else total   # increments i_j − i_{j−1}, j < this
    parts += [(sigma * diff, sigma * diff_target),
              (step_weight[:explicit, None] * step_rows[:explicit],
               -step_weight[:explicit] * step_free[:explicit])]
    if folded:
        form = _window_form(model, tip=tip, scale=scale, c_row=c_row,
                            step_weight=step_weight[period_count + 2:], settle=settle)
        start = _lagged(pulse, np.array([period_count + 1]), period_count)[0]   # (count, size)
        parts.append((form @ start.T, form @ (held - free[period_count + 1])))
    base = np.vstack([rows for rows, _ in parts])
    base_target = np.concatenate([target for _, target in parts])
    # the tall problem reduced once to its triangle: min ‖A r − b‖² = ‖R r − c‖² + const
    # (R, c from the triangular factor of [A b]; Q is never formed), so each pass of the
    # current bounds factors only R with the bounded currents' rows
    triangle, reduced = _triangle(base, base_target)
    diagonal = np.abs(np.diag(triangle))
    full_rank = diagonal.min() > 1e-10 * diagonal.max()
    bound = settings.current_margin * limit
    active = np.zeros(total, dtype=bool)
    references = np.zeros(period_count)
    for _ in range(8):
        extra = np.nonzero(active)[0]
        matrix, target = triangle, reduced
        if extra.size:
            currents = current_free + current_rows @ references
            side = np.sign(currents[extra])
            matrix = np.vstack([triangle, settings.current_weight * current_rows[extra]])
            target = np.concatenate([reduced, settings.current_weight
                                     * (side * bound - current_free[extra])])
        if full_rank:
            factor, rhs = _triangle(matrix, target) if extra.size else (triangle, reduced)
            references = scipy.linalg.solve_triangular(factor, rhs, check_finite=False)
        else:
            references = np.linalg.lstsq(matrix, target, rcond=None)[0]
        currents = current_free + current_rows @ references
        over = np.abs(currents) > bound
        if not np.any(over & ~active):
            break
        active |= over
    return references, current_free + current_rows @ references


