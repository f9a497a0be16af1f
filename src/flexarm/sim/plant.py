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

Compiled blocks (:mod:`flexarm.jit`): :func:`advance` integrates one sample interval.
With the friction regime unchanged over the interval, its ``m`` steps are one affine map
``x ← P x + q u`` (``P = T^m``, :func:`plant_tables`); whether the regime is unchanged at
the end of every step is checked exactly with precomputed rows (the ``m`` step-end
velocities, or drive torques, are linear in ``x``), with a margin. An interval that fails
the check is integrated step by step, events located by :func:`first_root`, except that
on stiff arms (at least :data:`_MIN_JUMP_STEPS` steps per interval) runs of steps without
an event at their ends are jumped over with the maps of ``2^b`` steps (:func:`_jump`;
the same rows check them, from any state since the plant is time-invariant, with a
velocity margin of a bound on their rounding instead of the interval check's: a motor
slipping slowly is jumped over up to its stop, not stepped through). Composing changes
rounding only (about 1e-15 rad; 3e-13 rad over a 3 s run of a 10-lump beam with 74
friction events).

Speed (issue 12): the checks and the step maps are summed column by column
(:func:`_holding`, :func:`_product`), loops the compiler vectorises, each sum in the
order of a dot product — the same bits as row by row. A 40-lump beam (2422 steps per
3 ms sample), 5.9 s simulated with 787 friction events: 0.8 s of CPU before, 0.3 s
after (benchmarks/distributed_beam.md).

Stiff arms (issue 12): where the Taylor step ``0.05/ρ`` is shorter than
``max_step/EXACT_CHECKS`` (``Plant.stiff``: more Taylor steps than the exact path's, the
lumped distributed beams from about 10 lumps; not the paper's arms, whose path above is
untouched to the bit, nor mildly stiff ones), the steps are *exact* instead
(``Plant(exact=None)``, the default, picks them; :func:`_interval_maps` and
:func:`_sub_steps`, the ``exact`` fields of :class:`PlantTables`): the step map of
``h = period/m`` is ``e^{F h}``, with the input column from the exponential of the
augmented ``[[F, e₁], [0, 0]]`` (scipy), and ``m = EXACT_CHECKS·⌈period/max_step⌉`` (96 per 3 ms
sample; the Taylor steps' number if fewer, with ``exact=True`` on a mildly stiff arm) —
whatever ρ, so the steps no longer grow like ``n²``. The interval maps, their check rows
and the jumps are built from these maps as above (and are now exact). Between its check
points the regime is guaranteed by a margin: with ``M`` a bound on ``|f''|`` of the
checked quantity ``f`` (motor velocity while slipping, drive torque while stuck) from
the current state on (:func:`_curvature`, from the plant's eigenvectors: no mode grows),
``f`` stays above the chord between two points ``ℓ`` apart minus ``M ℓ²/8``, so checking
``f > M ℓ²/8`` at both ends excludes a double zero crossing (a velocity dip, a torque
burst) between them (about 1e-5 rad/s for ``ℓ = h``; the bound is 2–7 times the largest
``|f''|`` in practice). A step that fails its check (:func:`_exact_step`) is halved,
with precomputed exact maps of ``h/2^k``, down to ``ρ·h/2^L ≤ 0.05`` where the order-4
polynomial is valid and :func:`_substep` locates the event with :func:`first_root` as
before (there, as on the Taylor path, only a sub-step's end is checked: a dip within it,
at most ``M ℓ²/8`` deep — about 1e-10 rad/s at 100 lumps — is not looked for). The
100-lump example beam, 5.9 s simulated: 173 s of CPU before, 0.9 s after; 40 lumps
0.23–0.35 s before, 0.12 s after (benchmarks/distributed_beam.md). Jittered sample
intervals (:func:`advance_by`) keep Taylor steps of at most ``0.05/ρ`` (slow on stiff
arms).

Modules: this one holds the plant, its tables and the state (the public import path);
:mod:`flexarm.sim.plant_interval` the sample interval's kernels (:func:`advance`),
:mod:`flexarm.sim.taylor_step` the order-4 step with its events located,
:mod:`flexarm.sim.event_roots` the roots of the step's polynomial.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..conventions import COUNT_SLACK
from ..errors import SimulationError, describe
from ..jit import jit
from ..model.arm import Arm
from .event_roots import first_root
from .plant_interval import advance, advance_by, work_arrays

__all__ = ["Plant", "PlantState", "PlantTables", "STICK", "SLIP", "EVENT_KINDS", "advance",
           "advance_by", "first_root", "plant_tables", "work_arrays", "friction_events"]

STICK = 0
SLIP = 1
MAX_STEPS_PER_INTERVAL = 20_000
#: The same limit on the finest sub-steps' number per interval of the exact tables
#: (:func:`_exact_step`: ρ·h ≤ 0.05), which cost little more than the 96 exact steps: a
#: 200-lump example beam has 60,700, the single-mass arm with a 1e-9 g tip 92,000.
MAX_FINE_STEPS_PER_INTERVAL = 80_000
#: Friction events as logged by the kernels (code 0, 1, 2).
EVENT_KINDS = ("stick", "slip+", "slip-")
_MAX_COMPOSED = 2_000_000  # rows × states of the composed-interval tables
#: Steps per interval from which the stepwise intervals jump over quiet steps
#: (:func:`_jump`): stiff, many-lump arms. Below (the paper's arms: 12 steps of 0.25 ms)
#: every step is taken, so their results stay those of single steps to the last bit.
_MIN_JUMP_STEPS = 64
#: Largest ``ρ·h`` of an order-4 Taylor step (its local error ≈ (ρh)^5/120 ≈ 3e-9).
_TAYLOR_RHO_H = 0.05
#: Exact tables: check points (exact steps) per ``max_step`` of the interval.
EXACT_CHECKS = 8
#: Factor on :func:`_curvature`'s bound for the rounding of its eigendecomposition
#: (residual at most :data:`_BEND_RESIDUAL`).
_BEND_SAFETY = 1.01
_BEND_RESIDUAL = 1e-8

#: What the kernels know of a plant for sample intervals of ``period``. The step and
#: interval maps (``t_*``, ``p_*``, ``pow_*``) are stored transposed and the check rows
#: as columns (``cols_*``), for the column-wise products of :func:`_product` and
#: :func:`_holding`. Exact tables (``exact``): ``t_*``/``s_slip`` are exact step maps,
#: ``sub_*`` the exact maps of ``h/2^k`` (``k = 1 … levels``) of :func:`_exact_step`,
#: ``bend_*`` and ``bend_scale`` :func:`_curvature`'s rows (empty on the Taylor path).
PlantTables = namedtuple("PlantTables", [
    "f_stick", "f_slip", "drive", "k", "j", "cf", "cs", "limit", "steps", "h", "max_step",
    "composed", "p_slip", "q_slip", "cols_v", "rv", "p_stick", "cols_tau", "margin_v",
    "margin_tau", "t_slip", "s_slip", "t_stick", "pow_slip", "pow_q", "pow_stick",
    "jump_margin_v", "exact", "levels", "sub_slip", "sub_q", "sub_stick", "bend_slip_re",
    "bend_slip_im", "bend_stick_re", "bend_stick_im", "bend_scale"])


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


# ---------------------------------------------------------------------------------------
# tables and the Python face
# ---------------------------------------------------------------------------------------
@jit
def _taylor_maps(f, h):
    """``T`` and ``S`` with one step ``x ← T x + S g`` (order-4 Taylor)."""
    size = f.shape[0]
    t = np.eye(size)
    s = np.zeros((size, size))
    power = np.eye(size)  # F^{k-1}
    factorial = 1.0
    for k in range(1, 5):
        factorial *= k
        s += h**k / factorial * power
        power = power @ f
        t += h**k / factorial * power
    return t, s


@jit
def _compose(t_slip, s, t_stick, drive, steps):
    """The interval's maps ``P = T^m``, ``q`` (slip) and ``T_stick^m``, the rows giving
    the motor velocity (slip) or drive torque (stick) at every step's end, and the maps of
    ``2^b`` steps (``b = 0, 1, …`` while ``2^b <= m``) for :func:`_stepwise`'s jumps."""
    size = s.size
    rows_v = np.empty((steps, size))
    rv = np.empty(steps)
    rows_tau = np.empty((steps + 1, size))
    p, q = np.eye(size), np.zeros(size)
    p_stick = np.eye(size)
    rows_tau[0] = drive
    levels = 1
    while (1 << levels) <= steps:
        levels += 1
    pow_slip = np.empty((levels, size, size))
    pow_q = np.empty((levels, size))
    pow_stick = np.empty((levels, size, size))
    level = 0
    for i in range(steps):
        p, q = t_slip @ p, t_slip @ q + s
        rows_v[i], rv[i] = p[1], q[1]
        p_stick = t_stick @ p_stick
        rows_tau[i + 1] = drive @ p_stick
        if i + 1 == (1 << level):
            pow_slip[level], pow_q[level], pow_stick[level] = p, q, p_stick
            level += 1
    return p, q, rows_v, rv, p_stick, rows_tau, pow_slip, pow_q, pow_stick


def _exact_maps(f, h, slip):
    """``e^{F h}`` and (``slip``) the input's column ``∫₀ʰ e^{F s} ds · e₁`` of one exact
    step, from the exponential of the augmented ``[[F h, e₁ h], [0, 0]]``; a stuck step
    keeps ``θm`` and ``ωm`` (rows 0 and 1 of the identity, as the Taylor map's)."""
    size = f.shape[0]
    big = np.zeros((size + 1, size + 1))
    big[:size, :size] = f * h
    big[1, size] = h if slip else 0.0
    e = scipy.linalg.expm(big)
    t, s = e[:size, :size].copy(), e[:size, size].copy()
    if not slip:
        t[:2] = np.eye(size)[:2]
    return t, s


def _bend_rows(f, row, first):
    """The rows of :func:`_curvature`'s bound for the quantity ``row·x`` of the plant
    ``x' = F x`` restricted to ``x[first:]`` (the beam alone while the motor sticks):
    ``(re, im, growth, error)`` with ``re + i·im`` the rows ``|(r V)_j λ_j| (V⁻¹)_j``
    (one per conjugate pair, doubled), ``growth`` the largest ``Re λ`` (≤ 0 but for
    rounding) and ``error`` the relative residual of the eigendecomposition."""
    size = f.shape[0]
    block = f[first:, first:]
    lam, v = np.linalg.eig(block)
    w = np.linalg.inv(v)
    error = max(float(np.abs(v @ np.diag(lam) @ w - block).max() / np.abs(block).max()),
                float(np.abs(v @ w - np.eye(block.shape[0])).max()))
    weight = np.abs((row[first:] @ v) * lam)
    keep = lam.imag >= 0.0
    weight = np.where(lam.imag > 0.0, 2.0 * weight, weight)[keep]
    rows = np.zeros((int(keep.sum()), size), dtype=complex)
    rows[:, first:] = weight[:, None] * w[keep]
    return (np.ascontiguousarray(rows.real), np.ascontiguousarray(rows.imag),
            float(lam.real.max()), error)


def _interval_maps(plant: "Plant", period: float):
    """``(steps, h, t_slip, s, t_stick)``: the interval's step maps — the order-4 Taylor
    step of :meth:`Plant.steps_per`, or (``plant.exact``) the exact step of
    ``period / m``, ``m = EXACT_CHECKS · ⌈period / max_step⌉`` or the Taylor steps'
    number if fewer (never more check points than the Taylor steps have)."""
    f_stick, f_slip = plant._f
    if plant.exact:
        steps = min(EXACT_CHECKS * max(1, math.ceil(period / plant.requested_step - COUNT_SLACK)),
                    plant.steps_per(period, limit=MAX_FINE_STEPS_PER_INTERVAL))
        h = period / steps
        t_slip, s = _exact_maps(f_slip, h, True)
        t_stick, _ = _exact_maps(f_stick, h, False)
        return steps, h, t_slip, s, t_stick
    steps = plant.steps_per(period)
    h = period / steps
    t_slip, s_slip = _taylor_maps(f_slip, h)
    t_stick, _ = _taylor_maps(f_stick, h)
    return steps, h, t_slip, np.ascontiguousarray(s_slip[:, 1]), t_stick


def _sub_steps(plant: "Plant", h: float):
    """Exact tables: ``(levels, sub_slip, sub_q, sub_stick)``, the exact maps of
    ``h/2^k`` (``k = 1 … levels``, stored transposed), ``levels`` the fewest halvings
    that bring ``ρ·h/2^levels`` to at most 0.05 (:func:`_exact_step`'s finest sub-step,
    where the order-4 polynomial is valid)."""
    levels = 0
    while plant.spectral_radius * h / (1 << levels) > _TAYLOR_RHO_H:
        levels += 1
    size = 2 * plant.n + 2
    count = max(levels, 1)
    sub_slip, sub_stick = np.zeros((count, size, size)), np.zeros((count, size, size))
    sub_q = np.zeros((count, size))
    f_stick, f_slip = plant._f
    for k in range(1, levels + 1):
        t, q = _exact_maps(f_slip, h / (1 << k), True)
        sub_slip[k - 1], sub_q[k - 1] = t.T, q
        sub_stick[k - 1] = _exact_maps(f_stick, h / (1 << k), False)[0].T
    return levels, sub_slip, sub_q, sub_stick


def plant_tables(plant: "Plant", period: float) -> PlantTables:
    """The kernels' description of ``plant`` for sample intervals of ``period`` [s]."""
    steps, h, t_slip, s, t_stick = _interval_maps(plant, period)
    size = 2 * plant.n + 2
    f_stick, f_slip = (np.ascontiguousarray(m) for m in plant._f)
    composed = steps * size <= _MAX_COMPOSED
    drive = np.ascontiguousarray(plant._drive)
    if composed:
        p, q, rows_v, rv, p_st, rows_tau, pow_slip, pow_q, pow_stick = _compose(
            t_slip, s, t_stick, drive, steps)
        if steps < _MIN_JUMP_STEPS:   # no jumps (see _MIN_JUMP_STEPS)
            pow_slip, pow_q, pow_stick = pow_slip[:1], pow_q[:1], pow_stick[:1]
        cols_v, cols_tau = np.ascontiguousarray(rows_v.T), np.ascontiguousarray(rows_tau.T)
        # the rounding of a row's value (and of the maps composed over the interval),
        # bounded by 8·m·ε·(|r_k|₁ + |rv_k|) per unit of max(|x|, |u|)
        row_size = float(np.max(np.abs(rows_v).sum(axis=1) + np.abs(rv)))
        jump_margin_v = 8.0 * steps * np.finfo(float).eps * row_size
    else:
        jump_margin_v = row_size = 0.0
        p = cols_v = cols_tau = p_st = np.zeros((1, 1))
        q, rv = np.zeros(1), np.zeros(1)
        pow_slip = pow_stick = np.zeros((1, 1, 1))
        pow_q = np.zeros((1, 1))
    if plant.exact:   # the interval check's rounding guard, from its rows' size
        margin_v = 1e-12 * max(1.0, row_size)
        levels, sub_slip, sub_q, sub_stick = _sub_steps(plant, h)
        bend = plant._bend
        bend_scale = _BEND_SAFETY * math.exp(max(bend[4], 0.0) * period)
    else:
        margin_v = 1e-9 * max(1.0, float(np.max(np.abs(f_slip)))) * 1e-3
        levels, sub_slip, sub_stick, sub_q = 0, np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), \
            np.zeros((1, 1))
        bend = (np.zeros((0, size)),) * 4 + (0.0,)
        bend_scale = 0.0
    # every map stored transposed, for the column-wise products (_product)
    t_slip, t_stick, p, p_st = (np.ascontiguousarray(m.T) for m in (t_slip, t_stick, p, p_st))
    pow_slip, pow_stick = (np.ascontiguousarray(m.transpose(0, 2, 1))
                           for m in (pow_slip, pow_stick))
    return PlantTables(
        f_stick=f_stick, f_slip=f_slip, drive=drive,
        k=float(plant._k), j=float(plant._j), cf=float(plant._cf), cs=float(plant._cs),
        limit=float(plant._limit), steps=int(steps), h=float(h), max_step=float(plant.max_step),
        composed=bool(composed), p_slip=p, q_slip=q, cols_v=cols_v, rv=rv,
        p_stick=p_st, cols_tau=cols_tau, margin_v=margin_v,
        margin_tau=1e-9 * max(float(plant._cs), 1e-12), t_slip=t_slip,
        s_slip=np.ascontiguousarray(s), t_stick=t_stick, pow_slip=pow_slip, pow_q=pow_q,
        pow_stick=pow_stick, jump_margin_v=jump_margin_v, exact=bool(plant.exact),
        levels=int(levels), sub_slip=sub_slip, sub_q=sub_q, sub_stick=sub_stick,
        bend_slip_re=bend[0], bend_slip_im=bend[1], bend_stick_re=bend[2],
        bend_stick_im=bend[3], bend_scale=float(bend_scale))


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
    exact
        ``True``: exact step maps ``e^{F h}``, ``EXACT_CHECKS`` per ``max_step``, events
        located on halved sub-steps (module docstring); ``False``: order-4 Taylor steps
        of at most ``0.05/ρ``; ``None`` (default): exact for a stiff arm (``0.05/ρ <
        max_step/EXACT_CHECKS``: more Taylor steps than exact ones), Taylor otherwise —
        and Taylor too if the plant matrix is not diagonalisable to 1e-8 (the margin
        between check points needs its eigenvectors; ``True`` then raises).
    """

    def __init__(self, arm: Arm, *, max_step: float = 2.5e-4, exact: bool | None = None) -> None:
        if not (isinstance(max_step, (int, float)) and math.isfinite(max_step) and max_step > 0):
            raise SimulationError(f"max_step: expected a positive time in s, got {describe(max_step)}")
        if exact not in (None, True, False):
            raise SimulationError(f"exact: expected None, True or False, got {describe(exact)}")
        self.arm = arm
        self.max_step = float(max_step)
        self.requested_step = float(max_step)
        n = arm.n
        self.n = n
        motor = arm.motor
        f, g = arm.plant_matrices()
        f_stick = f.copy()
        f_stick[0, :] = 0.0
        f_stick[1, :] = 0.0
        self._f = (f_stick, f)
        self._g = g
        # drive torque τ(x, i) = K i − H Θ − h θm (− H·G·Θ' with beam damping)  =  K i + c·x,
        # used while the motor is stuck (ωm = 0): the torque row of F times J
        c = motor.inertia * f[1].copy()
        c[1] = 0.0
        self._drive = c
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
            self.max_step = min(self.max_step, _TAYLOR_RHO_H / radius)
        #: Whether the Taylor steps would outnumber the exact ones (EXACT_CHECKS per
        #: ``max_step``): the step bounded by the fastest mode, well below ``max_step``.
        self.stiff = self.max_step * EXACT_CHECKS < self.requested_step
        self.exact = self.stiff if exact is None else exact
        self._bend = None
        if self.exact:
            slip = _bend_rows(f, np.eye(2 * n + 2)[1], 0)
            stick = _bend_rows(f_stick, c, 2)
            if max(slip[3], stick[3]) > _BEND_RESIDUAL:
                if exact:
                    raise SimulationError(
                        f"exact: arm {arm.name!r}: its plant matrix is not diagonalisable to "
                        f"{_BEND_RESIDUAL:g} (residual {max(slip[3], stick[3]):.3g}); "
                        "expected exact=None or False for it")
                self.exact = False
            else:
                self._bend = (slip[0], slip[1], stick[0], stick[1], max(slip[2], stick[2]))
        self._tables: dict[float, PlantTables] = {}
        self._work = None

    def linear_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F, g)`` of the sliding plant without Coulomb friction, ``x' = F x + g i``
        (:meth:`flexarm.model.Arm.plant_matrices`)."""
        return self._f[SLIP].copy(), self._g.copy()

    def steps_per(self, duration: float, limit: int = MAX_STEPS_PER_INTERVAL) -> int:
        """Order-4 Taylor steps (of at most ``max_step`` and ``0.05/ρ``) in an interval
        of ``duration`` [s]; more than ``limit`` is refused."""
        steps = max(1, math.ceil(duration / self.max_step - COUNT_SLACK))
        if steps > limit:
            raise SimulationError(
                f"arm {self.arm.name!r}: its fastest mode ({self.spectral_radius:.3g} rad/s) needs "
                f"{steps} integration steps per {duration * 1e3:g} ms sample, more than "
                f"{limit}; expected a physically plausible arm (check tiny "
                "masses or very many lumps)")
        return steps

    def tables(self, period: float) -> PlantTables:
        """:class:`PlantTables` for sample intervals of ``period`` [s] (cached)."""
        key = float(period)
        tables = self._tables.get(key)
        if tables is None:
            if len(self._tables) >= 4:
                self._tables.clear()
            tables = self._tables[key] = plant_tables(self, key)
        return tables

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
    def advance(self, state: PlantState, current: float, duration: float,
                events: list | None = None, t0: float = 0.0) -> None:
        """Integrate ``state`` in place over ``duration`` [s] with constant ``current``.

        ``current`` is saturated by the amplifier first. Friction transitions are
        appended to ``events`` as ``(time, "stick" | "slip+" | "slip-")`` if given.
        """
        pt = self.tables(duration)
        if self._work is None:
            self._work = work_arrays(2 * self.n + 2)
        x = np.ascontiguousarray(state.x, dtype=float)
        regime = np.array([state.mode, state.direction], dtype=np.int64)
        buffer = np.empty((8 * pt.steps + 8, 2))
        counts = np.zeros(1, dtype=np.int64)
        ok = advance(pt, x, regime, float(current), float(t0), buffer, counts, self._work)
        state.x = x
        state.mode, state.direction = int(regime[0]), int(regime[1])
        if not ok:
            raise SimulationError(f"friction model: more than 8 stick/slip transitions in one "
                                  f"step near t={t0:.6f} s; reduce max_step")
        if events is not None:
            events.extend(friction_events(buffer, int(counts[0])))


def friction_events(buffer: np.ndarray, count: int) -> list[tuple[float, str]]:
    """The kernels' event rows as ``(time, "stick" | "slip+" | "slip-")``."""
    count = min(count, buffer.shape[0])
    return list(zip(buffer[:count, 0].tolist(),
                    [EVENT_KINDS[code] for code in buffer[:count, 1].astype(int).tolist()]))
