"""Reference profiles for the tip, ``Pp(t)`` (section 4, Fig. 6).

A *parabolic* profile (order 2) is bang–bang acceleration: ``+a`` for the first half of
the move, ``−a`` for the second, with ``a = 4·distance/duration²``. Every derivative is
exact (no numerical differentiation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, DesignTypeError, describe, finite_number
from ..jit import inline, jit

__all__ = ["ParabolicProfile", "parabolic_at"]


class _RestToRest:
    """Shared properties of rest-to-rest profiles (fields ``start``, ``duration``,
    ``initial``, ``distance``)."""

    def _check_fields(self, names) -> None:
        """Finite real numbers (wrong types: :class:`~flexarm.errors.DesignTypeError`),
        ``duration > 0`` and ``distance != 0``. Python ints and floats are kept as given,
        other real numbers (NumPy integers, fractions) are stored as floats."""
        for name in names:
            value = getattr(self, name)
            number = finite_number(f"profile.{name}", value, error=DesignError)
            if not isinstance(value, (int, float)):
                object.__setattr__(self, name, number)
        if self.duration <= 0:
            raise DesignError(f"profile.duration: expected a time > 0 s, got {describe(self.duration)}")
        if self.distance == 0:
            raise DesignError("profile.distance: expected a non-zero angle in rad, got 0")

    @staticmethod
    def _check_order(order) -> None:
        if isinstance(order, bool) or order not in (0, 1, 2, 3, 4):
            error = DesignTypeError if isinstance(order, (bool, str, bytes)) or order is None else DesignError
            raise error(f"profile derivative order: expected 0..4, got {describe(order)}")

    @staticmethod
    def _check_time(t) -> None:
        if isinstance(t, (str, bytes, bool)) or t is None:
            raise DesignTypeError(f"t: expected a time in s (a number or an array of numbers), "
                                  f"got {describe(t)}")

    @property
    def end(self) -> float:
        """Time at which the move ends [s]."""
        return self.start + self.duration

    @property
    def final(self) -> float:
        """Tip angle after the move [rad]."""
        return self.initial + self.distance


@dataclass(frozen=True)
class ParabolicProfile(_RestToRest):
    """Rest-to-rest parabolic profile.

    Parameters
    ----------
    distance
        Tip displacement [rad] (may be negative, not zero).
    duration
        Time of the move [s], > 0.
    start
        Time at which the move begins [s].
    initial
        Tip angle before the move [rad].

    Raises
    ------
    DesignError
        On a non-finite field, ``duration <= 0`` or ``distance == 0``;
        :class:`~flexarm.errors.DesignTypeError` (also a ``TypeError``) on a field that
        is not a real number (a string, a bool, ``None``).
    """

    distance: float
    duration: float
    start: float = 0.0
    initial: float = 0.0

    def __post_init__(self) -> None:
        self._check_fields(("distance", "duration", "start", "initial"))

    @property
    def acceleration_level(self) -> float:
        """``a = 4·distance/duration²`` [rad/s²]."""
        return 4.0 * self.distance / self.duration**2

    @property
    def parameters(self) -> np.ndarray:
        """``(start, duration, initial, distance)`` for :func:`parabolic_at`."""
        return np.array([self.start, self.duration, self.initial, self.distance], dtype=float)

    def evaluate(self, t, order: int = 0):
        """``d^order Pp / dt^order`` at ``t`` (scalar or array); orders 0–4.

        From ``end`` on the profile is at rest exactly: position ``final``, every
        derivative 0. Scalars and arrays go through the same compiled
        :func:`parabolic_at` (what a controller's ``step()`` runs).
        """
        self._check_order(order)
        self._check_time(t)
        p = self.parameters
        if type(t) in (float, int):
            return parabolic_at(p, float(t), order)
        times = np.asarray(t, dtype=float)
        out = _parabolic_many(p, np.ascontiguousarray(times.ravel()), order).reshape(times.shape)
        return float(out) if np.ndim(out) == 0 else out


@inline
def parabolic_at(p, t, order):
    """``d^order Pp/dt^order`` of the parabolic profile ``p = (start, duration, initial,
    distance)`` at ``t``: acceleration ``±a``, ``a = 4·distance/duration²``, switching at
    half time; at rest exactly from the end on."""
    start, duration, initial, distance = p[0], p[1], p[2], p[3]
    if t >= start + duration:
        return initial + distance if order == 0 else 0.0
    raw = t - start
    tau = min(max(raw, 0.0), duration)
    half = 0.5 * duration
    a = 4.0 * distance / duration**2
    late = tau - half
    if order == 0:
        if tau <= half:
            return initial + 0.5 * a * (tau * tau)
        return initial + (0.5 * a * (half * half) + a * half * late - 0.5 * a * (late * late))
    if order == 1:
        return a * tau if tau <= half else a * half - a * late
    if order == 2:
        if raw < 0 or raw >= duration:
            return 0.0
        return a if raw < half else -a
    return 0.0  # impulses at the switches: zero almost everywhere


@jit
def _parabolic_many(p, times, order):
    out = np.empty(times.size)
    for i in range(times.size):
        out[i] = parabolic_at(p, times[i], order)
    return out


# -- quasi-parabolic profile (section 4.2.1, Fig. 6) -------------------------------------

#: Septic smoothstep ``σ(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷`` (ascending coefficients): the
#: normalised acceleration blend over one transition, ``σ(0) = 0``, ``σ(1) = 1``,
#: ``σ'(u) = 140 u³ (1 − u)³``.
_BLEND = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def _poly_scale(coefficients: np.ndarray, factor: float) -> np.ndarray:
    """Coefficients of ``p(factor·x)`` from those of ``p(x)`` (ascending powers)."""
    return coefficients * factor ** np.arange(coefficients.size)


@dataclass(frozen=True)
class QuasiParabolicProfile(_RestToRest):
    """Rest-to-rest *quasi-parabolic* profile: smoothed bang–bang acceleration.

    Section 4.2.1 and Fig. 6: for a non-minimum-phase arm the feedforward ``ĝn·Pp`` of
    (11) contains ``Pp''''``, so the switches of the parabolic profile (``0 → +a`` at
    the start, ``+a → −a`` in the middle, ``−a → 0`` at the end) are blended over
    ``transition`` seconds each. With ``τ = t − start``, ``D = duration`` and
    ``T = transition`` the acceleration is

    ============================  ==================================
    ``0 ≤ τ ≤ T``                 ``a·σ(τ/T)``
    ``T ≤ τ ≤ D/2 − T/2``         ``a``
    ``|τ − D/2| ≤ T/2``           ``a·(1 − 2σ((τ − D/2 + T/2)/T))``
    ``D/2 + T/2 ≤ τ ≤ D − T``     ``−a``
    ``D − T ≤ τ ≤ D``             ``−a·(1 − σ((τ − D + T)/T))``
    ============================  ==================================

    with the septic smoothstep ``σ(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷``, so that during a
    transition the jerk is the polynomial bump ``Δa·140 u³(1 − u)³ / T`` (``Δa`` the
    change of acceleration). The jerk and its first two derivatives vanish at both ends
    of every transition: the jerk is C², hence ``Pp`` is C⁵ and its derivatives up to
    the 5th are continuous and bounded (more than the bounded 4th derivative the
    feedforward needs). Velocity, acceleration, jerk and snap are zero at the start and
    at the end. Outside ``[start, end]`` the profile is at rest.

    Level: each blend is symmetric about the middle of its transition
    (``σ(u) + σ(1 − u) = 1``), so it preserves the velocity of the sharp switch at the
    transition's centre and shifts the position after it by ``c·Δa·T²`` with the same
    constant ``c`` for every transition. The three jumps ``+a, −2a, +a`` sum to zero, so
    the final position is that of the sharp bang–bang profile switching at ``T/2``,
    ``D/2`` and ``D − T/2``, i.e. of a parabolic move of duration ``D − T``:

        distance = a·(D − T)²/4,   a = 4·distance/(D − T)².

    Every derivative is an exact piecewise polynomial (degree 9 for the position),
    obtained by exact integration/differentiation of polynomial coefficients — no
    numerical differentiation.

    Parameters
    ----------
    distance
        Tip displacement [rad] (may be negative, not zero).
    duration
        Time of the move ``D`` [s], > 0.
    transition
        Length ``T`` [s] of each of the three acceleration blends,
        ``0 < T ≤ D/3`` (at ``D/3`` the constant-acceleration plateaus vanish).
    start
        Time at which the move begins [s].
    initial
        Tip angle before the move [rad].

    Raises
    ------
    DesignError
        On a non-finite field, ``duration <= 0``, ``distance == 0`` or a transition
        outside ``(0, duration/3]``; :class:`~flexarm.errors.DesignTypeError` (also a
        ``TypeError``) on a field that is not a real number.

    Examples
    --------
    >>> p = QuasiParabolicProfile(distance=0.2, duration=0.4, transition=0.04)
    >>> p.evaluate(p.end) == p.final
    True
    """

    distance: float
    duration: float
    transition: float
    start: float = 0.0
    initial: float = 0.0

    #: Highest derivative order accepted by :meth:`evaluate`.
    max_order = 4

    def __post_init__(self) -> None:
        self._check_fields(("distance", "duration", "transition", "start", "initial"))
        if not 0 < self.transition <= self.duration / 3.0 * (1.0 + 1e-12):
            raise DesignError(
                f"profile.transition: expected a time in (0, duration/3] = (0, "
                f"{self.duration / 3.0:g}] s, got {describe(self.transition)}"
            )
        object.__setattr__(self, "_pieces", self._build_pieces())

    # -- construction ------------------------------------------------------------------
    def _build_pieces(self) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Knots (relative to ``start``) and per-order coefficient tables (ascending)."""
        d, tr, a = float(self.duration), float(self.transition), self.acceleration_level
        half = 0.5 * d
        blend = _poly_scale(_BLEND, 1.0 / tr)             # σ(x/T), x = local time
        one = np.zeros_like(blend)
        one[0] = 1.0
        accelerations = [
            (0.0, a * blend),                               # 0 → +a
            (tr, a * one),                                  # +a
            (half - 0.5 * tr, a * (one - 2.0 * blend)),     # +a → −a
            (half + 0.5 * tr, -a * one),                    # −a
            (d - tr, -a * (one - blend)),                   # −a → 0
        ]
        knots = [k for k, _ in accelerations] + [d]
        keep = [i for i in range(5) if knots[i + 1] > knots[i]]  # drop empty plateaus
        degree = _BLEND.size + 1                            # position: degree 9
        position = np.zeros((len(keep), degree + 1))
        velocity0 = position0 = 0.0
        for row, i in enumerate(keep):
            start, acc = accelerations[i]
            length = knots[i + 1] - start
            vel = np.polynomial.polynomial.polyint(acc, k=[velocity0])
            pos = np.polynomial.polynomial.polyint(vel, k=[position0])
            position[row, :pos.size] = pos
            velocity0 = float(np.polynomial.polynomial.polyval(length, vel))
            position0 = float(np.polynomial.polynomial.polyval(length, pos))
        tables = [position]
        for _ in range(self.max_order):
            previous = tables[-1]
            tables.append(previous[:, 1:] * np.arange(1, previous.shape[1]))
        knot_array = np.array([knots[i] for i in keep] + [d])
        for table in tables:
            table.setflags(write=False)
        knot_array.setflags(write=False)
        return knot_array, tuple(tables)

    # -- properties --------------------------------------------------------------------
    @property
    def acceleration_level(self) -> float:
        """``a = 4·distance/(duration − transition)²`` [rad/s²] (see class notes)."""
        return 4.0 * self.distance / (self.duration - self.transition) ** 2

    @property
    def breakpoints(self) -> np.ndarray:
        """Absolute times [s] where the piecewise-polynomial formula changes.

        The profile is C⁵ everywhere; its 6th derivative jumps at these times.
        """
        return self.start + self._pieces[0]

    # -- evaluation --------------------------------------------------------------------
    def evaluate(self, t, order: int = 0):
        """``d^order Pp / dt^order`` at ``t`` [s]; orders 0–4.

        Parameters
        ----------
        t
            Time(s) [s], scalar or array.
        order
            Derivative order, 0 (position, rad) … 4 (snap, rad/s⁴).

        Returns
        -------
        float or numpy.ndarray
            A float for scalar ``t``, otherwise an array shaped like ``t``.
        """
        self._check_order(order)
        self._check_time(t)
        knots, tables = self._pieces
        table = tables[order]
        time = np.asarray(t, dtype=float)
        tau = time - self.start
        before, after = time <= self.start, time >= self.end
        # the move is point-symmetric about its middle: the second half is evaluated as
        # the mirror of the first, Pp(T − s) = final − (Pp(s) − initial), so that it
        # reaches the target as exactly (and as monotonically) as the first half leaves
        # the start, instead of carrying the rounding accumulated over the pieces
        clipped = np.clip(tau, 0.0, self.duration)
        mirror = clipped > 0.5 * self.duration
        local = np.where(mirror, self.duration - clipped, clipped)
        index = np.clip(np.searchsorted(knots, local, side="right") - 1, 0, table.shape[0] - 1)
        x = local - knots[index]
        coefficients = table[index]
        out = np.zeros(np.shape(x))
        for k in range(table.shape[1] - 1, -1, -1):  # Horner, vectorised over samples
            out = out * x + coefficients[..., k]
        if order == 0:
            out = np.where(mirror, self.distance - out, out)
            out = np.where(before, 0.0, out) + self.initial
            out = np.where(after, self.final, out)
        else:  # d^k/dt^k of final − g(T − t) is (−1)^(k+1) g^(k)(T − t)
            out = np.where(mirror, (-1.0) ** (order + 1) * out, out)
            out = np.where(before | after, 0.0, out)
        return float(out) if np.ndim(out) == 0 else out


__all__.append("QuasiParabolicProfile")
