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

Every constructor validates its fields: wrong values raise
:class:`~flexarm.errors.ModelError` (a ``ValueError``), wrong types (a string, a bool,
``None`` where a number is expected) its ``TypeError`` flavour
:class:`~flexarm.errors.ModelTypeError` (not a ``ModelError``; both are
:class:`~flexarm.errors.FlexarmError`). Each message names the field, the value and what
was expected.
"""

from __future__ import annotations

import dataclasses
import operator
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import control
import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import (ModelConsistencyWarning, ModelError, ModelTypeError, describe,
                      finite_number, positive_number, real_array)

__all__ = ["Motor", "Beam", "Maneuver", "Arm", "CONTROLLER_OPTION_KEYS", "MOTOR_LOOP_CHOICES",
           "MOTOR_LOOP_KEYS", "LoopCoefficients",
           "IDENTITY_SILENT_RTOL", "RIGID_ROTATION_ERROR_RTOL", "COUPLING_ERROR_RTOL"]

#: Relative residual of ``B = −A·1`` or ``H·1 + h_{n+1} = 0`` (per row, against the
#: row's own scale) accepted silently: the rounding of data printed to 4 or more
#: significant digits (see :class:`Beam`).
IDENTITY_SILENT_RTOL = 1e-3
#: Relative residual of ``B = −A·1`` above which a beam is refused (see :class:`Beam`).
RIGID_ROTATION_ERROR_RTOL = 1e-2
#: Relative residual of ``H·1 + h_{n+1} = 0`` above which a beam is refused.
COUPLING_ERROR_RTOL = 1e-1

#: Keys an arm's ``controller_options`` may hold (keyword defaults of
#: :func:`flexarm.build_controller`; an arm file's ``[controller]`` section).
CONTROLLER_OPTION_KEYS = ("feedback", "retune", "estimator", "transition", "state_weight",
                          "input_weight", "design_modes", "sensor_positions", "motor_loop",
                          "period")
#: ``controller_options["motor_loop"]`` named (:func:`flexarm.build_controller`): ``"auto"``
#: (default) the paper's loop on the paper's motor, else the loop designed for the arm's
#: motor; ``"paper"``; ``"designed"``. Or the compensators: a
#: :class:`~flexarm.control.motor_loop.MotorLoopDesign`, or :class:`LoopCoefficients` (an
#: arm file's inline table of :data:`MOTOR_LOOP_KEYS`) run at ``period``.
MOTOR_LOOP_CHOICES = ("auto", "paper", "designed")
MOTOR_LOOP_KEYS = ("a0", "a1", "b0", "b1")


@dataclass(frozen=True)
class LoopCoefficients:
    """The inner loop's compensators as an arm file gives them (``[controller] motor_loop =
    {a0, a1, b0, b1}``): ``A(z) = a0 + a1 z⁻¹`` [A/rad], ``B(z) = b0 + b1 z⁻¹``, without a
    period (``[controller] period``, 3 ms by default; :func:`flexarm.build_controller`
    makes them a :class:`~flexarm.control.motor_loop.MotorLoopDesign`)."""

    a0: float
    a1: float
    b0: float
    b1: float


def _positive(name: str, value: float, *, allow_zero: bool = False, unit: str = "") -> float:
    return positive_number(name, value, error=ModelError, allow_zero=allow_zero, unit=unit)


def _frozen_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    array = real_array(name, value, error=ModelError, shape=shape)
    array.setflags(write=False)
    return array


def _identity_residuals(terms: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """``|Σ_j terms_ij + extra_i| / (Σ_j |terms_ij| + |extra_i|)`` per row (0 for a zero row)."""
    scale = np.abs(terms).sum(axis=1) + np.abs(extra)
    residual = np.abs(terms.sum(axis=1) + extra)
    return np.divide(residual, scale, out=np.zeros_like(residual), where=scale > 0)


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

    Raises
    ------
    ModelError
        Unless ``J``, ``K`` and the current limit are finite and > 0, the frictions
        finite and >= 0, and the static friction at least the Coulomb friction.
        :class:`~flexarm.errors.ModelTypeError` (also a ``TypeError``) for a value that
        is not a number (a string, a bool, ``None``).
    """

    inertia: float
    viscous_friction: float
    torque_constant: float
    coulomb_friction: float
    current_limit: float = 3.0
    static_friction: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", _positive("motor.inertia", self.inertia, unit="kg*m^2"))
        object.__setattr__(
            self, "viscous_friction",
            _positive("motor.viscous_friction", self.viscous_friction, allow_zero=True,
                      unit="N*m*s/rad"),
        )
        object.__setattr__(
            self, "torque_constant",
            _positive("motor.torque_constant", self.torque_constant, unit="N*m/A")
        )
        object.__setattr__(
            self, "coulomb_friction",
            _positive("motor.coulomb_friction", self.coulomb_friction, allow_zero=True, unit="N*m"),
        )
        object.__setattr__(self, "current_limit",
                           _positive("motor.current_limit", self.current_limit, unit="A"))
        if self.static_friction is not None:
            static = _positive("motor.static_friction", self.static_friction, allow_zero=True,
                               unit="N*m")
            if static < self.coulomb_friction:
                raise ModelError(
                    f"motor.static_friction: expected >= coulomb_friction "
                    f"({self.coulomb_friction:g} N*m), got {static:g} N*m"
                )
            object.__setattr__(self, "static_friction", static)

    @classmethod
    def from_gearbox(cls, *, rotor_inertia: float, torque_constant: float,
                     viscous_friction: float, coulomb_friction: float, gear_ratio: float = 1.0,
                     gear_efficiency: float = 1.0, hub_inertia: float = 0.0,
                     current_limit: float = 3.0, static_friction: float | None = None) -> "Motor":
        """The joint's motor (2) from a motor's datasheet and its gearbox.

        A gearbox of ratio ``N`` (motor turns per joint turn) and efficiency ``η`` reflects
        the motor to the joint as::

            J = J_hub + N² J_rotor        K = N η K_t

        (the rotor turns ``N`` times faster, so its kinetic energy ``½ J_rotor (N θm')²`` is
        that of an inertia ``N² J_rotor`` at the joint; the motor's torque ``K_t i`` is
        multiplied by ``N`` and loses ``1 − η`` in the gears, which are taken as driving,
        never back-driven). The frictions are the joint's as measured there (they include
        the gearbox's), as is the current limit of the amplifier.

        Parameters
        ----------
        rotor_inertia
            ``J_rotor`` [kg·m²], the motor's own (rotor and motor-side gear).
        torque_constant
            ``K_t`` [N·m/A], the motor's own.
        viscous_friction, coulomb_friction, current_limit, static_friction
            As for :class:`Motor`, at the joint.
        gear_ratio
            ``N > 0`` (1: direct drive).
        gear_efficiency
            ``η`` in ``(0, 1]``.
        hub_inertia
            ``J_hub`` [kg·m²] ``>= 0``: the hub and joint-side gear about the joint axis.

        Raises
        ------
        ModelError
            On a value out of range, naming it.
        """
        rotor = _positive("motor.rotor_inertia", rotor_inertia, unit="kg*m^2")
        torque = _positive("motor.torque_constant", torque_constant, unit="N*m/A")
        ratio = _positive("motor.gear_ratio", gear_ratio)
        efficiency = _positive("motor.gear_efficiency", gear_efficiency)
        if efficiency > 1.0:
            raise ModelError(f"motor.gear_efficiency: expected a fraction in (0, 1], got "
                             f"{describe(gear_efficiency)}")
        hub = _positive("motor.hub_inertia", hub_inertia, allow_zero=True, unit="kg*m^2")
        return cls(inertia=hub + ratio**2 * rotor, viscous_friction=viscous_friction,
                   torque_constant=ratio * efficiency * torque, coulomb_friction=coulomb_friction,
                   current_limit=current_limit, static_friction=static_friction)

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
        ``m_1 … m_n`` [kg], each finite and > 0; the last is the tip mass, payload
        included.
    stiffness
        ``EI·A`` (n × n) [kg/s²], such that ``−M⁻¹·EI·A`` has positive real eigenvalues
        (a stable clamped beam).
    input
        ``EI·B`` (n,) [kg/s²].
    coupling
        ``H = (h_1 … h_n)`` [N·m/rad].
    coupling_motor
        ``h_{n+1}`` [N·m/rad].
    damping
        Modal (structural) damping ratio ``ζ`` of every clamped mode, ``0 <= ζ < 1``
        (default 0: the paper's undamped beam). It acts on the beam's deformation rate
        ``Θ' − θm'·1`` (a rigid rotation is not damped) as the Kelvin–Voigt term
        ``EI·A·G·(Θ' − θm'·1)`` with ``G = 2ζ(−M⁻¹EI·A)^{−1/2}``, which gives each clamped
        mode ``ω_i`` the damping ``2ζω_i``; the coupling torque (3) gains ``H·G·(Θ' − θm'·1)``.
        Only the plant (:meth:`Arm.plant_matrices`) uses it; the designs do not.

    Raises
    ------
    ModelError
        On a non-positive or non-finite mass, a wrong shape, non-finite entries, an
        unstable clamped beam, or matrices that break the identities below.
    ModelTypeError
        (a ``TypeError``, not a ``ModelError``) when an entry is not a number (a string,
        a bool, ``None``).

    Warns
    -----
    ModelConsistencyWarning
        When an identity below holds only to between :data:`IDENTITY_SILENT_RTOL` and
        the error threshold.

    Notes
    -----
    Two identities hold for every beam clamped to the hub (docs/paper-notes.md §1):

    * ``EI·B = −EI·A·1`` — a rigid rotation (``Θ = θm·1``) stresses nothing, so each
      row of ``EI·A`` sums to minus the matching entry of ``EI·B``;
    * ``H·1 + h_{n+1} = 0`` — nor does it produce a coupling torque.

    They are checked row by row with the relative residual
    ``r_i = |Σ_j A_ij + B_i| / (Σ_j |A_ij| + |B_i|)`` (and
    ``|Σ_j h_j + h_{n+1}| / (Σ_j |h_j| + |h_{n+1}|)``, 0 when there is no coupling at all).
    If every entry carries a relative rounding error of at most δ, then ``r ≤ δ``, so:

    * ``r ≤ IDENTITY_SILENT_RTOL`` (1e-3, data printed to 4 or more significant
      digits, and floating-point rounding): accepted silently;
    * ``B = −A·1`` with ``1e-3 < r ≤ RIGID_ROTATION_ERROR_RTOL`` (1e-2), or the
      coupling with ``1e-3 < r ≤ COUPLING_ERROR_RTOL`` (1e-1; an identified coupling
      is often measured separately from the beam, and the user may mean it):
      a :class:`~flexarm.errors.ModelConsistencyWarning`, and the beam is used as
      given;
    * above: :class:`~flexarm.errors.ModelError` naming the row, the value, the value
      the identity expects and the residual (a sign error gives ``r`` of order 1).

    The beam is never modified, so valid input gives bit-identical results. The paper's
    data satisfy both identities exactly as printed ((24), (28), (29); residuals of the
    shipped presets ≤ 1e-16), and beams built from geometry
    (:func:`~flexarm.model.geometry.beam_from_geometry`) satisfy them by construction.
    """

    masses: np.ndarray
    stiffness: np.ndarray
    input: np.ndarray
    coupling: np.ndarray
    coupling_motor: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        damping = _positive("beam.damping", self.damping, allow_zero=True)
        if damping >= 1.0:
            raise ModelError(f"beam.damping: expected a modal damping ratio 0 <= zeta < 1, got "
                             f"{damping:g}")
        object.__setattr__(self, "damping", damping)
        if isinstance(self.masses, (str, bytes)):
            raise ModelTypeError(f"beam.masses: expected a sequence of masses in kg, got "
                                 f"{describe(self.masses)}")
        masses = self.masses if np.ndim(self.masses) > 1 else np.atleast_1d(
            real_array("beam.masses", self.masses, error=ModelError))
        n = int(np.size(masses))
        if n < 1:
            raise ModelError("beam.masses: expected at least one mass, got none")
        masses = _frozen_array("beam.masses", masses, (n,))
        for i, m in enumerate(masses):
            _positive(f"beam.masses[{i}]", m, unit="kg")
        object.__setattr__(self, "masses", masses)
        object.__setattr__(self, "stiffness", _frozen_array("beam.stiffness", self.stiffness, (n, n)))
        object.__setattr__(self, "input", _frozen_array("beam.input", self.input, (n,)))
        object.__setattr__(self, "coupling", _frozen_array("beam.coupling", self.coupling, (n,)))
        object.__setattr__(self, "coupling_motor",
                           finite_number("beam.coupling_motor", self.coupling_motor,
                                         error=ModelError, unit="N*m/rad"))
        # The clamped beam must be stable: -M^-1 EI A has positive real eigenvalues.
        eig = np.linalg.eigvals(np.linalg.solve(np.diag(masses), -self.stiffness))
        if np.any(np.abs(eig.imag) > 1e-9 * np.max(np.abs(eig))) or np.any(eig.real <= 0):
            raise ModelError(
                "beam.stiffness: expected EI*A such that -M^-1*EI*A has positive real "
                f"eigenvalues (a stable clamped beam), got eigenvalues {describe(np.round(eig, 6).tolist())}"
            )
        self._check_identities()

    def _check_identities(self) -> None:
        """``B = −A·1`` and ``H·1 + h_{n+1} = 0``; see the class notes for the rule."""
        rows = _identity_residuals(self.stiffness, self.input)
        i = int(np.argmax(rows))
        if rows[i] > IDENTITY_SILENT_RTOL:
            expected = -float(self.stiffness[i].sum())
            text = (f"beam.input[{i}]: expected EI*B = -EI*A*1 (a rigid rotation stresses "
                    f"nothing), i.e. input[{i}] = -(sum of row {i} of beam.stiffness) = "
                    f"{expected:.6g} kg/s^2, got {float(self.input[i]):.6g} (relative residual "
                    f"{rows[i]:.2g}")
            if rows[i] > RIGID_ROTATION_ERROR_RTOL:
                raise ModelError(f"{text} > {RIGID_ROTATION_ERROR_RTOL:g})")
            warnings.warn(f"{text} > {IDENTITY_SILENT_RTOL:g}, more than the rounding of "
                          "printed data); the beam is used as given",
                          ModelConsistencyWarning, stacklevel=4)
        coupling = float(_identity_residuals(self.coupling[None, :],
                                             np.array([self.coupling_motor]))[0])
        if coupling > IDENTITY_SILENT_RTOL:
            expected = -float(self.coupling.sum())
            text = (f"beam.coupling_motor: expected H*1 + h_(n+1) = 0 (a rigid rotation "
                    f"produces no coupling torque), i.e. coupling_motor = -(sum of "
                    f"beam.coupling) = {expected:.6g} N*m/rad, got {self.coupling_motor:.6g} "
                    f"(relative residual {coupling:.2g}")
            if coupling > COUPLING_ERROR_RTOL:
                raise ModelError(f"{text} > {COUPLING_ERROR_RTOL:g})")
            warnings.warn(f"{text} > {IDENTITY_SILENT_RTOL:g}, more than the rounding of "
                          "printed data); the beam is used as given",
                          ModelConsistencyWarning, stacklevel=4)

    @property
    def n(self) -> int:
        """Number of lumped masses (= number of vibration modes)."""
        return int(self.masses.size)

    def with_tip_mass(self, tip_mass: float) -> "Beam":
        masses = np.array(self.masses)
        masses[-1] = _positive("tip mass", tip_mass, unit="kg")
        return dataclasses.replace(self, masses=masses)


@dataclass(frozen=True)
class Maneuver:
    """The arm's default motion: move the tip by ``distance`` [rad] in ``duration`` [s].

    ``distance`` is a finite non-zero angle (either sign), ``duration`` a finite time > 0.
    """

    distance: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "distance",
                           finite_number("maneuver.distance", self.distance, error=ModelError,
                                         nonzero=True, unit="rad"))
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
        if not isinstance(self.name, str):
            raise ModelTypeError(f"arm.name: expected a non-empty string, got {describe(self.name)}")
        if not self.name.strip():
            raise ModelError(f"arm.name: expected a non-empty string, got {describe(self.name)}")
        for field_name, kind in (("beam", Beam), ("motor", Motor)):
            value = getattr(self, field_name)
            if not isinstance(value, kind):
                raise ModelTypeError(f"arm.{field_name}: expected a flexarm {kind.__name__}, "
                                     f"got {describe(value)}")
        if self.maneuver is not None and not isinstance(self.maneuver, Maneuver):
            raise ModelTypeError(f"arm.maneuver: expected a flexarm Maneuver or None, got "
                                 f"{describe(self.maneuver)}")
        if not isinstance(self.controller_options, Mapping):
            raise ModelTypeError(f"arm.controller_options: expected a mapping of "
                                 f"{', '.join(CONTROLLER_OPTION_KEYS)}, got "
                                 f"{describe(self.controller_options)}")
        unknown = sorted(str(k) for k in self.controller_options if k not in CONTROLLER_OPTION_KEYS)
        if unknown:
            raise ModelError(f"arm.controller_options: unknown key {unknown[0]!r}; expected "
                             f"one of {', '.join(CONTROLLER_OPTION_KEYS)}")
        object.__setattr__(self, "controller_options", MappingProxyType(dict(self.controller_options)))

    def __getstate__(self) -> dict:
        """Picklable (the read-only options mapping travels as a dict)."""
        state = dict(self.__dict__)
        state["controller_options"] = dict(self.controller_options)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "controller_options", MappingProxyType(state["controller_options"]))

    def __repr__(self) -> str:
        """Name, number of masses, tip mass and phase, e.g. ``<Arm 'two-mass': 2 masses,
        tip mass 54 g (payload included), non-minimum phase>``."""
        try:
            phase = "minimum phase" if self.is_minimum_phase() else "non-minimum phase"
        except Exception:  # a repr never raises
            phase = "phase unknown"
        masses = f"{self.n} mass" + ("" if self.n == 1 else "es")
        return (f"<Arm {self.name!r}: {masses}, tip mass {self.tip_mass * 1e3:.4g} g "
                f"(payload included), {phase}>")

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
        """The same arm carrying a tip mass of ``tip_mass`` kg (payload included, > 0)."""
        return dataclasses.replace(self, beam=self.beam.with_tip_mass(tip_mass))

    def with_motor(self, motor: Motor) -> "Arm":
        """The same arm with another motor (a :class:`Motor`)."""
        return dataclasses.replace(self, motor=motor)

    # -- linear beam dynamics ---------------------------------------------------------
    def beam_matrices(self, tip_mass: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(M⁻¹·EI·A, M⁻¹·EI·B)``: ``Θ'' = M⁻¹EI·A Θ + M⁻¹EI·B θm`` [s⁻²].

        ``tip_mass``: those of the arm carrying this tip mass [kg] instead (only ``M``
        depends on it), as ``with_tip_mass(tip_mass).beam_matrices()`` without building
        the arm."""
        inv_m = 1.0 / self.beam.masses
        if tip_mass is not None:
            inv_m[-1] = 1.0 / tip_mass
        return inv_m[:, None] * self.beam.stiffness, inv_m * self.beam.input

    def plant_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F_slip, g)`` of the sliding plant without Coulomb friction, ``x' = F x + g i``.

        The motor (2) with its coupling torque (3) and the beam (1), as a linear system
        in the state ``x = (θm, ωm, Θ, Θ')`` (length ``2n + 2``) driven by the current
        ``i``::

            θm' = ωm
            J ωm' = K i − V ωm − (H Θ + h_{n+1} θm)          (2), (3)
            Θ''  = M⁻¹EI·A Θ + M⁻¹EI·B θm                     (1)

        Returns
        -------
        F_slip : numpy.ndarray, shape (2n + 2, 2n + 2)
            ::

                ⎡   0        1      0     0 ⎤
                ⎢ −h/J     −V/J   −H/J    0 ⎥
                ⎢   0        0      0     I ⎥
                ⎣ M⁻¹EI·B    0   M⁻¹EI·A  0 ⎦

            with ``h = h_{n+1}``, ``H`` a row of ``n``, ``M⁻¹EI·B`` a column of ``n``
            and ``M⁻¹EI·A`` the ``n × n`` block of :meth:`beam_matrices`.
        g : numpy.ndarray, shape (2n + 2,)
            ``(0, K/J, 0, …, 0)``.

        Notes
        -----
        With a beam damping ``ζ > 0`` (:class:`Beam`), ``Θ''`` gains
        ``−2ζ(−M⁻¹EI·A)^{1/2}(Θ' − ωm·1)`` and ``J ωm'`` the torque
        ``−H·G·(Θ' − ωm·1)``, ``G = 2ζ(−M⁻¹EI·A)^{−1/2}``.

        This is the plant while the motor turns (slip), with the Coulomb term
        ``−CF·sign(θm')`` of (2) left out — exactly linear when ``CF = 0``. The simulator
        (:class:`flexarm.sim.plant.Plant`) adds the friction regimes to it, and
        :mod:`flexarm.control.sampled_loop` discretises it. Fresh arrays on every call.

        Examples
        --------
        >>> import flexarm
        >>> f, g = flexarm.load_arm("single-mass").plant_matrices()
        >>> f.shape, g.shape
        ((4, 4), (4,))
        """
        n = self.n
        motor, beam = self.motor, self.beam
        a, b = self.beam_matrices()
        size = 2 * n + 2
        f = np.zeros((size, size))
        f[0, 1] = 1.0
        f[1, 0] = -beam.coupling_motor / motor.inertia
        f[1, 1] = -motor.viscous_friction / motor.inertia
        f[1, 2:2 + n] = -beam.coupling / motor.inertia
        f[2:2 + n, 2 + n:] = np.eye(n)
        f[2 + n:, 0] = b
        f[2 + n:, 2:2 + n] = a
        if beam.damping > 0.0:
            # −a = Φ Λ Φ⁻¹ (positive real Λ): the modal damping 2ζ√Λ and G = 2ζ/√Λ
            lam, phi = np.linalg.eig(-a)
            root = np.sqrt(lam.real)
            solve = np.linalg.solve(phi.real.T, np.eye(n)).T    # Φ⁻¹ = (Φᵀ \ I)ᵀ
            damping = 2.0 * beam.damping * (phi.real * root[None, :]) @ solve
            torque = beam.coupling @ (2.0 * beam.damping * (phi.real / root[None, :]) @ solve)
            f[2 + n:, 2 + n:] = -damping
            f[2 + n:, 1] = damping.sum(axis=1)
            f[1, 2 + n:] -= torque / motor.inertia
            f[1, 1] += torque.sum() / motor.inertia
        g = np.zeros(size)
        g[1] = motor.torque_constant / motor.inertia
        return f, g

    def beam_transition(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ, Γ0, Γ1)`` of the beam (1) driven by the motor angle over one ``period``
        [s], the angle interpolated linearly between samples (first-order hold; its rate,
        which the modal damping acts on, constant between them)::

            x_{k+1} = Φ x_k + Γ0 θm_k + Γ1 θm_{k+1},     x = (Θ, Θ')

        The beam's rows of :meth:`plant_matrices` (``x' = F x + b θm + d θm'``), from the
        exponential of the system augmented with ``θm`` and its rate. Shapes ``(2n, 2n)``,
        ``(2n,)``, ``(2n,)``."""
        size = 2 * self.n
        f, _ = self.plant_matrices()
        beam, angle, rate = f[2:, 2:], f[2:, 0], f[2:, 1]
        # in the time s = τ/T, with θm = v + w·s: x' = T F x + T b v + d w, v' = w, w' = 0
        big = np.zeros((size + 2, size + 2))
        big[:size, :size] = beam * period
        big[:size, size] = angle * period
        big[:size, size + 1] = rate
        big[size, size + 1] = 1.0
        e = scipy.linalg.expm(big)
        phi, hold, ramp = e[:size, :size], e[:size, size], e[:size, size + 1]
        return phi, hold - ramp, ramp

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
        try:
            if isinstance(index, bool):
                raise TypeError
            number = operator.index(index)
        except TypeError:
            raise ModelTypeError(f"mass index: expected an integer 0..{self.n - 1}, "
                                 f"got {describe(index)}") from None
        if not 0 <= number < self.n:
            raise ModelError(f"mass index: expected 0..{self.n - 1}, got {describe(index)}")
        index = number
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

    def state_matrices(self, tip_mass: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of the state equation (14), ``x' = A x + B θm`` with
        ``x = (Θ, Θ')``: ``A = [[0, I], [M⁻¹EI·A, 0]]``, ``B = (0, M⁻¹EI·B)`` (a vector);
        ``tip_mass`` as for :meth:`beam_matrices`."""
        n = self.n
        a, b = self.beam_matrices(tip_mass)
        big_a = np.block([[np.zeros((n, n)), np.eye(n)], [a, np.zeros((n, n))]])
        return big_a, np.concatenate([np.zeros(n), b])

    def state_space(self) -> control.StateSpace:
        """State equation (14): ``x = (Θ, Θ')``, input ``θm``, outputs ``Θ``."""
        n = self.n
        big_a, big_b = self.state_matrices()
        big_c = np.hstack([np.eye(n), np.zeros((n, n))])
        return control.ss(big_a, big_b[:, None], big_c, np.zeros((n, 1)))

    def coupling_torque(self, mass_angles, motor_angle: float) -> float:
        """Coupling torque (3), ``Ct = H Θ + h_{n+1} θm`` [N·m]."""
        return float(self.beam.coupling @ np.asarray(mass_angles, dtype=float)
                     + self.beam.coupling_motor * motor_angle)
