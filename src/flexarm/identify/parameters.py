"""The grey-box model's parameters: what a hub-driven experiment can identify.

With ``δ = Θ − θm·1`` the beam's deflections seen from the hub, the model (1)–(3) of point
masses ``m_i`` at radii ``x_i`` on a massless beam is

    J_g δ'' + 2ζ·(modal) δ' + K_g δ = −J_g·1 θm''                        (1)
    K i = J θm'' + V θm' − 1ᵀK_g δ (+ its damping part) + CF·sign(θm')   (2), (3)

with ``J_g = diag(m_i x_i²)`` the lumps' inertias about the hub and ``K_g = X Kc X`` (``Kc``
the beam's transverse stiffness at the masses, symmetric positive definite): in the
paper's form ``M⁻¹EI·A = −J_g⁻¹K_g`` and ``H = −1ᵀK_g``. The log's current (times ``K``)
and angles determine ``J, V, CF`` (and the break-away torque, if the hub sticks), ``J_g``,
``K_g`` and ``ζ``; the radii then give the masses, ``m_i = J_g,i/x_i²``, and the
transverse stiffness. Not identifiable from the data: ``K`` (every torque, inertia and
mass above scales with it — the data give them as ratios to ``K``) and the radii (the data
give ``m_i x_i²``, not ``m_i``). So the fit takes both as known.

The vector the least squares works on (:meth:`Parameters.vector`): ``ln J, V, CF,
CS − CF``, ``ln J_g`` (n), the Cholesky factor ``L`` of ``K_g = L Lᵀ`` (its ``n(n+1)/2``
lower entries row by row, the diagonal as its logarithm: ``K_g`` is always positive
definite) and ``ζ``. Logarithms keep the inertias and stiffnesses positive and make the
trust region's steps relative.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from ..model.arm import Arm, Maneuver, Motor
from ..model.geometry import beam_from_stiffness

__all__ = ["Parameters", "parameter_names"]


def _lower(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tril_indices(n)


def parameter_names(n: int) -> list[str]:
    """Names of the entries of :meth:`Parameters.vector` for ``n`` masses."""
    rows, cols = _lower(n)
    return (["ln inertia", "viscous_friction", "coulomb_friction", "static_friction_excess"]
            + [f"ln lump_inertia[{i}]" for i in range(n)]
            + [f"ln stiffness_cholesky[{i}][{j}]" if i == j else f"stiffness_cholesky[{i}][{j}]"
               for i, j in zip(rows, cols)]
            + ["damping"])


@dataclass(frozen=True, eq=False)
class Parameters:
    """The identified quantities (SI units).

    Attributes
    ----------
    inertia, viscous_friction, coulomb_friction
        ``J`` [kg·m²], ``V`` [N·m·s/rad], ``CF`` [N·m].
    static_excess
        Break-away torque minus ``CF`` [N·m] (>= 0).
    lump_inertia
        ``J_g,i = m_i x_i²`` [kg·m²], shape ``(n,)``.
    lump_stiffness
        ``K_g`` [N·m/rad], ``(n, n)``, symmetric positive definite.
    damping
        Modal damping ratio ``ζ`` of every clamped mode.
    """

    inertia: float
    viscous_friction: float
    coulomb_friction: float
    static_excess: float
    lump_inertia: np.ndarray
    lump_stiffness: np.ndarray
    damping: float

    @property
    def n(self) -> int:
        return int(np.size(self.lump_inertia))

    # -- the least-squares vector ---------------------------------------------------------
    def vector(self) -> np.ndarray:
        """The entries of :func:`parameter_names`."""
        chol = np.linalg.cholesky(self.lump_stiffness)
        rows, cols = _lower(self.n)
        entries = chol[rows, cols]
        entries[rows == cols] = np.log(entries[rows == cols])
        return np.concatenate([[math.log(self.inertia), self.viscous_friction,
                                self.coulomb_friction, self.static_excess],
                               np.log(self.lump_inertia), entries, [self.damping]])

    @classmethod
    def from_vector(cls, vector, n: int) -> "Parameters":
        v = np.asarray(vector, dtype=float)
        rows, cols = _lower(n)
        chol = np.zeros((n, n))
        entries = v[4 + n:4 + n + rows.size].copy()
        entries[rows == cols] = np.exp(entries[rows == cols])
        chol[rows, cols] = entries
        return cls(inertia=math.exp(v[0]), viscous_friction=float(v[1]),
                   coulomb_friction=float(v[2]), static_excess=float(v[3]),
                   lump_inertia=np.exp(v[4:4 + n]), lump_stiffness=chol @ chol.T,
                   damping=float(v[-1]))

    @staticmethod
    def bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the vector (non-negative frictions, ``0 <= ζ <=
        0.5``; the logarithms free)."""
        rows, _ = _lower(n)
        size = 5 + n + rows.size
        low, high = np.full(size, -np.inf), np.full(size, np.inf)
        low[1:4] = 0.0
        low[-1], high[-1] = 0.0, 0.5
        return low, high

    # -- derived quantities --------------------------------------------------------------
    def clamped_matrix(self) -> np.ndarray:
        """``M⁻¹EI·A = −J_g⁻¹K_g`` [1/s²]."""
        return -self.lump_stiffness / self.lump_inertia[:, None]

    def natural_frequencies(self) -> np.ndarray:
        """Clamped natural frequencies [rad/s], ascending."""
        scale = 1.0 / np.sqrt(self.lump_inertia)
        return np.sqrt(np.sort(np.linalg.eigvalsh(scale[:, None] * self.lump_stiffness
                                                  * scale[None, :])))

    def arm(self, *, radii, torque_constant: float, current_limit: float,
            name: str = "identified arm", maneuver: Maneuver | None = None) -> Arm:
        """The arm of these parameters for masses at ``radii`` [m] and a motor of torque
        constant ``K`` [N·m/A] (the parameters are torques and inertias: the data give
        them in units of ``K``, so for an arm they are taken as they are)."""
        x = np.asarray(radii, dtype=float)
        if x.shape != (self.n,):
            raise ModelError(f"radii: expected {self.n} radii (one per mass), got {x.size}")
        static = self.coulomb_friction + self.static_excess
        motor = Motor(inertia=self.inertia, viscous_friction=self.viscous_friction,
                      torque_constant=torque_constant, coulomb_friction=self.coulomb_friction,
                      current_limit=current_limit,
                      static_friction=None if self.static_excess == 0.0 else static)
        transverse = self.lump_stiffness / x[:, None] / x[None, :]       # Kc = X⁻¹ K_g X⁻¹
        beam = beam_from_stiffness(0.5 * (transverse + transverse.T), x, self.lump_inertia / x**2)
        beam = dataclasses.replace(beam, damping=self.damping)
        return Arm(name, beam, motor, maneuver)

    @classmethod
    def from_arm(cls, arm: Arm, radii) -> "Parameters":
        """The parameters of ``arm`` whose masses sit at ``radii`` [m] (``K_g`` from its
        ``EI·A``: ``K_g = −X²·EI·A``, symmetrised)."""
        x = np.asarray(radii, dtype=float)
        stiffness = -(x**2)[:, None] * arm.beam.stiffness
        motor = arm.motor
        return cls(inertia=motor.inertia, viscous_friction=motor.viscous_friction,
                   coulomb_friction=motor.coulomb_friction,
                   static_excess=motor.breakaway_torque - motor.coulomb_friction,
                   lump_inertia=arm.beam.masses * x**2,
                   lump_stiffness=0.5 * (stiffness + stiffness.T), damping=arm.beam.damping)
