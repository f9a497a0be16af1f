"""The lumped-mass flexible arm: beam submodel (1) and motor submodel (2)–(3).

The beam is a massless flexible structure carrying ``n`` point masses, the last at the
tip. With ``Θ`` the mass angles seen from the motor axis and ``θm`` the motor angle,

    M Θ'' = EI·A Θ + EI·B θm                               (1)
    K i   = J θm'' + V θm' + Ct + CF·sign(θm')              (2)
    Ct    = H Θ + h_{n+1} θm                                (3)

Only ``M = diag(m_1 … m_n)`` depends on the masses, which is what makes the payload
estimation of section 5.1 possible. Objects here are immutable; ``Arm.with_tip_mass``
returns a new arm.

All quantities are SI: kg, rad, s, A, N·m. ``EI·A`` and ``EI·B`` are stored already
multiplied by the flexural rigidity (units kg/s², so that ``M⁻¹·EI·A`` is in s⁻²).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import control
import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import ModelError, describe, positive_number

__all__ = ["Motor", "Beam", "Maneuver", "Arm"]


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    return positive_number(name, value, error=ModelError, allow_zero=allow_zero)


def _frozen_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name}: expected numbers, got {describe(value)}") from None
    if array.shape != shape:
        raise ModelError(f"{name}: expected shape {shape}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ModelError(f"{name}: expected finite numbers, got {describe(array.tolist())}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Motor:
    """DC motor submodel (2), section 6.1 of the paper.

    Parameters
    ----------
    inertia
        ``J`` [kg·m²].
    viscous_friction
        ``V`` [N·m·s/rad].
    torque_constant
        ``K`` [N·m/A].
    coulomb_friction
        ``CF``, the kinetic Coulomb friction torque [N·m].
    current_limit
        Amplifier saturation current [A] (not given in the paper; 3 A by default).
    static_friction
        Break-away torque [N·m]; ``None`` means equal to ``coulomb_friction``.
    """

    inertia: float
    viscous_friction: float
    torque_constant: float
    coulomb_friction: float
    current_limit: float = 3.0
    static_friction: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", _positive("motor.inertia", self.inertia))
        object.__setattr__(
            self, "viscous_friction",
            _positive("motor.viscous_friction", self.viscous_friction, allow_zero=True),
        )
        object.__setattr__(
            self, "torque_constant", _positive("motor.torque_constant", self.torque_constant)
        )
        object.__setattr__(
            self, "coulomb_friction",
            _positive("motor.coulomb_friction", self.coulomb_friction, allow_zero=True),
        )
        object.__setattr__(self, "current_limit", _positive("motor.current_limit", self.current_limit))
        if self.static_friction is not None:
            static = _positive("motor.static_friction", self.static_friction, allow_zero=True)
            if static < self.coulomb_friction:
                raise ModelError(
                    f"motor.static_friction: expected >= coulomb_friction "
                    f"({self.coulomb_friction:g} N*m), got {static:g} N*m"
                )
            object.__setattr__(self, "static_friction", static)

    @property
    def breakaway_torque(self) -> float:
        """Torque [N·m] the motor must exceed to leave rest."""
        return self.coulomb_friction if self.static_friction is None else self.static_friction

    def with_friction_scale(self, scale: float) -> "Motor":
        """A motor whose Coulomb (and static) friction is multiplied by ``scale``."""
        scale = _positive("friction scale", scale, allow_zero=True)
        static = None if self.static_friction is None else self.static_friction * scale
        return dataclasses.replace(
            self, coulomb_friction=self.coulomb_friction * scale, static_friction=static
        )


@dataclass(frozen=True, eq=False)
class Beam:
    """Beam submodel (1) and coupling torque (3).

    Parameters
    ----------
    masses
        ``m_1 … m_n`` [kg]; the last is the tip mass, payload included.
    stiffness
        ``EI·A`` (n × n) [kg/s²].
    input
        ``EI·B`` (n,) [kg/s²].
    coupling
        ``H = (h_1 … h_n)`` [N·m/rad].
    coupling_motor
        ``h_{n+1}`` [N·m/rad].
    """

    masses: np.ndarray
    stiffness: np.ndarray
    input: np.ndarray
    coupling: np.ndarray
    coupling_motor: float

    def __post_init__(self) -> None:
        masses = np.atleast_1d(np.array(self.masses, dtype=float)) if np.ndim(self.masses) <= 1 else self.masses
        n = int(np.size(masses))
        if n < 1:
            raise ModelError("beam.masses: expected at least one mass, got none")
        masses = _frozen_array("beam.masses", masses, (n,))
        for i, m in enumerate(masses):
            _positive(f"beam.masses[{i}]", m)
        object.__setattr__(self, "masses", masses)
        object.__setattr__(self, "stiffness", _frozen_array("beam.stiffness", self.stiffness, (n, n)))
        object.__setattr__(self, "input", _frozen_array("beam.input", self.input, (n,)))
        object.__setattr__(self, "coupling", _frozen_array("beam.coupling", self.coupling, (n,)))
        try:
            h = float(self.coupling_motor)
        except (TypeError, ValueError):
            raise ModelError(f"beam.coupling_motor: expected a number, got {describe(self.coupling_motor)}") from None
        if not math.isfinite(h):
            raise ModelError(f"beam.coupling_motor: expected a finite number, got {describe(self.coupling_motor)}")
        object.__setattr__(self, "coupling_motor", h)
        # The clamped beam must be stable: -M^-1 EI A has positive real eigenvalues.
        eig = np.linalg.eigvals(np.linalg.solve(np.diag(masses), -self.stiffness))
        if np.any(np.abs(eig.imag) > 1e-9 * np.max(np.abs(eig))) or np.any(eig.real <= 0):
            raise ModelError(
                "beam.stiffness: expected EI*A such that -M^-1*EI*A has positive real "
                f"eigenvalues (a stable clamped beam), got eigenvalues {describe(np.round(eig, 6).tolist())}"
            )

    @property
    def n(self) -> int:
        """Number of lumped masses (= number of vibration modes)."""
        return int(self.masses.size)

    def with_tip_mass(self, tip_mass: float) -> "Beam":
        masses = np.array(self.masses)
        masses[-1] = _positive("tip mass", tip_mass)
        return dataclasses.replace(self, masses=masses)


@dataclass(frozen=True)
class Maneuver:
    """The arm's default motion: move the tip by ``distance`` [rad] in ``duration`` [s]."""

    distance: float
    duration: float

    def __post_init__(self) -> None:
        distance = float(self.distance)
        if not math.isfinite(distance) or distance == 0:
            raise ModelError(f"maneuver.distance: expected a finite non-zero angle, got {describe(self.distance)}")
        object.__setattr__(self, "distance", distance)
        object.__setattr__(self, "duration", _positive("maneuver.duration", self.duration))


def _lambda_to_s(coefficients: np.ndarray) -> np.ndarray:
    """Polynomial in ``λ = s²`` (highest power first) → polynomial in ``s``."""
    out = np.zeros(2 * len(coefficients) - 1)
    out[::2] = coefficients
    return out


def _zeros_in_lambda(a: np.ndarray, b: np.ndarray, index: int) -> np.ndarray:
    """Finite zeros ``λ`` of ``C_i (λI − a)⁻¹ b``: generalized eigenvalues of the
    Rosenbrock pencil ``([[a, b], [C_i, 0]], diag(I, 0))``. Accurate even when the
    numerator's coefficients span many decades (long lumped chains)."""
    n = a.shape[0]
    pencil = np.zeros((n + 1, n + 1))
    pencil[:n, :n] = a
    pencil[:n, n] = b
    pencil[n, index] = 1.0
    weight = np.zeros((n + 1, n + 1))
    weight[:n, :n] = np.eye(n)
    values = scipy.linalg.eigvals(pencil, weight)
    finite = values[np.isfinite(values) & (np.abs(values) < 1e12 * (1.0 + np.max(np.abs(a))))]
    return np.real_if_close(finite, tol=1e6)


@dataclass(frozen=True)
class Arm:
    """A single-link flexible arm: beam + motor (+ its default maneuver).

    Examples
    --------
    >>> import flexarm
    >>> arm = flexarm.load_arm("two-mass")
    >>> [round(w, 3) for w in arm.natural_frequencies()]
    [6.014, 40.012]
    """

    name: str
    beam: Beam
    motor: Motor
    maneuver: Maneuver | None = field(default=None)
    #: Controller settings the arm file recommends (``[controller]`` section): keyword
    #: defaults for :func:`flexarm.build_controller`, which explicit arguments override.
    controller_options: Mapping[str, object] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller_options", MappingProxyType(dict(self.controller_options)))

    # -- basic properties -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of lumped masses."""
        return self.beam.n

    @property
    def tip_mass(self) -> float:
        """Mass of the tip lump, payload included [kg]."""
        return float(self.beam.masses[-1])

    def with_tip_mass(self, tip_mass: float) -> "Arm":
        """The same arm carrying a tip mass of ``tip_mass`` kg (payload included)."""
        return dataclasses.replace(self, beam=self.beam.with_tip_mass(tip_mass))

    def with_motor(self, motor: Motor) -> "Arm":
        """The same arm with another motor."""
        return dataclasses.replace(self, motor=motor)

    # -- linear beam dynamics ---------------------------------------------------------
    def beam_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(M⁻¹·EI·A, M⁻¹·EI·B)``: ``Θ'' = M⁻¹EI·A Θ + M⁻¹EI·B θm`` [s⁻²]."""
        inv_m = 1.0 / self.beam.masses
        return inv_m[:, None] * self.beam.stiffness, inv_m * self.beam.input

    def natural_frequencies(self) -> np.ndarray:
        """Clamped natural frequencies [rad/s], ascending (motor held fixed)."""
        a, _ = self.beam_matrices()
        return np.sort(np.sqrt(np.linalg.eigvals(-a).real))

    def _lambda_transfer(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of ``θ_i/θm`` in ``λ = s²`` (highest power first).

        The numerator is ``g·Π(λ − z_k)`` over the pencil's zeros, with the gain fixed
        by the static gain ``num(0)/den(0) = −C_i a⁻¹ b`` (= 1 for a rigid rotation).
        """
        a, b = self.beam_matrices()
        den = np.poly(a)
        zeros = _zeros_in_lambda(a, b, index)
        monic = np.real(np.poly(zeros)) if zeros.size else np.array([1.0])
        if abs(monic[-1]) > 1e-12 * np.max(np.abs(monic)):
            static = -float(np.linalg.solve(a, b)[index])
            gain = static * den[-1] / monic[-1]
        else:  # a zero at λ = 0: use the first non-zero Markov parameter C a^(r−1) b
            markov = b.copy()
            for _ in range(self.n - zeros.size - 1):
                markov = a @ markov
            gain = float(markov[index])
        return gain * monic, np.asarray(den)

    def mass_transfer_function(self, index: int) -> control.TransferFunction:
        """``θ_i(s)/θm(s) = C_i (M s² − EI·A)⁻¹ EI·B`` for mass ``index`` (0-based)."""
        if not 0 <= index < self.n:
            raise ModelError(f"mass index: expected 0..{self.n - 1}, got {describe(index)}")
        num, den = self._lambda_transfer(index)
        return control.tf(_lambda_to_s(num), _lambda_to_s(den))

    def tip_transfer_function(self) -> control.TransferFunction:
        """Tip transfer function ``g_n(s)``, equation (6). Only even powers of ``s``."""
        return self.mass_transfer_function(self.n - 1)

    def tip_zeros(self) -> np.ndarray:
        """Zeros of ``g_n(s)``, sorted by real part. They come in pairs ``±b``."""
        a, b = self.beam_matrices()
        lam = _zeros_in_lambda(a, b, self.n - 1)
        zeros = np.concatenate([np.sqrt(lam.astype(complex)), -np.sqrt(lam.astype(complex))])
        zeros = np.where(np.abs(zeros.imag) < 1e-9 * (1 + np.abs(zeros)), zeros.real, zeros)
        return np.array(sorted(zeros, key=lambda z: (np.real(z), np.imag(z))))

    def non_minimum_phase_zeros(self) -> np.ndarray:
        """The right half-plane zeros ``b_j > 0`` of ``g_n(s)``."""
        zeros = self.tip_zeros()
        return np.sort(np.real(zeros[np.real(zeros) > 1e-9]))

    def is_minimum_phase(self) -> bool:
        """True when ``g_n(s)`` has no zero in the open right half-plane."""
        return self.non_minimum_phase_zeros().size == 0

    def state_space(self) -> control.StateSpace:
        """State equation (14): ``x = (Θ, Θ')``, input ``θm``, outputs ``Θ``."""
        n = self.n
        a, b = self.beam_matrices()
        big_a = np.block([[np.zeros((n, n)), np.eye(n)], [a, np.zeros((n, n))]])
        big_b = np.concatenate([np.zeros(n), b])[:, None]
        big_c = np.hstack([np.eye(n), np.zeros((n, n))])
        return control.ss(big_a, big_b, big_c, np.zeros((n, 1)))

    def coupling_torque(self, mass_angles, motor_angle: float) -> float:
        """Coupling torque (3), ``Ct = H Θ + h_{n+1} θm`` [N·m]."""
        return float(self.beam.coupling @ np.asarray(mass_angles, dtype=float)
                     + self.beam.coupling_motor * motor_angle)
