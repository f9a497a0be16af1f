"""A reduced design model of a many-mass arm: ``k`` point masses keeping its first ``k``
clamped modes, its static gain and its tip output.

The paper's own lumped models are reduced models of a continuous beam (Part I); a
designer designs on a few modes and checks the loop on many. The reduced model here is
itself an arm of the paper's form (1)–(3), so that every design step — the feedforward
(11)–(12), (21)/(22), the LQR (13)–(14), the estimator (18)/(19) and the retuning —
works on it unchanged, with the tip mass still the one parameter that the payload
changes:

* its ``k`` points are ``k`` of the full model's mass points (the last one the tip);
  the angles measured there are ``Θ_p = C Θ`` with ``C`` a selection matrix;
* the beam between them is the full model's massless beam: its transverse stiffness at
  the points is the static condensation (Schur complement) of the full model's
  ``Kc = −X·EI·A·X⁻¹`` onto them — exact for a static load at the points, so the static
  gain (``θ_i/θm = 1``) and the hub coupling identities of :class:`~.arm.Beam` hold;
* its ``k`` masses are those for which its ``k`` clamped natural frequencies equal the
  full model's first ``k`` (Newton's method on ``log m`` with the eigenvalue
  sensitivities ``∂λ_i/∂m_j = −λ_i φ_ij²`` of mass-normalised modes);
* a payload ``Δm`` added at the tip adds ``Δm`` to both tip masses: the reduced tip mass
  is the full one minus :attr:`ReducedModel.tip_offset` [kg].

This is a reduction of geometric beams (point masses on a massless beam, as
:func:`~.geometry.beam_from_geometry` and :func:`~.geometry.lumped_distributed_beam`
build, and any identified beam whose radii :func:`~.geometry.radius_from_identified`
recovers).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.interpolate
import scipy.linalg

from ..errors import ModelError, ModelTypeError, describe
from .arm import Arm
from .geometry import beam_from_stiffness, radius_from_identified

__all__ = ["ReducedModel", "reduce_arm", "measurement_points", "design_mode_count", "ModalPlant",
           "modal_plant", "TipRelation", "tip_relation", "tip_damping_row"]


@dataclass(frozen=True, eq=False)
class ReducedModel:
    """A ``k``-mass design model of a full arm (:func:`reduce_arm`).

    Attributes
    ----------
    full
        The full arm (its tip mass the nominal one).
    arm
        The reduced arm: ``k`` masses at :attr:`positions`, same motor, maneuver and
        controller options.
    positions
        Radii of the reduced model's points [m], ascending, the last the tip.
    indices
        The full model's masses at those points (0-based).
    measurement
        ``C`` (``k × n``): the angles at the points, ``Θ_p = C Θ``.
    tip_offset
        ``full tip mass − reduced tip mass`` [kg] (the same for every payload).
    """

    full: Arm
    arm: Arm
    positions: np.ndarray
    indices: np.ndarray
    measurement: np.ndarray
    tip_offset: float

    @property
    def modes(self) -> int:
        """``k``, the number of modes (and masses) of the reduced model."""
        return self.arm.n

    def reduced_tip_mass(self, full_tip_mass: float) -> float:
        """The reduced model's tip mass for the full arm carrying ``full_tip_mass`` [kg]."""
        return float(full_tip_mass) - self.tip_offset

    def full_tip_mass(self, reduced_tip_mass: float) -> float:
        """The full arm's tip mass for the reduced model's ``reduced_tip_mass`` [kg]."""
        return float(reduced_tip_mass) + self.tip_offset


def _radii(arm: Arm) -> np.ndarray:
    x = radius_from_identified(arm.beam)
    if x is None:
        raise ModelError(f"arm {arm.name!r}: a reduced design model needs a beam of point "
                         "masses on a massless beam (geometry or distributed form); the radii "
                         "of this beam's masses cannot be recovered from its matrices")
    return x


def _stiffness(arm: Arm, x: np.ndarray) -> np.ndarray:
    """``Kc = −X·EI·A·X⁻¹`` [N/m], symmetrised."""
    kc = -(x[:, None] * arm.beam.stiffness) / x[None, :]
    return 0.5 * (kc + kc.T)


def measurement_points(arm: Arm, count: int, positions=None) -> np.ndarray:
    """Indices of the ``count`` masses of ``arm`` at ``positions`` [m] (each a mass's
    radius, to 1e-6 relative: the radii :func:`~.geometry.radius_from_identified` recovers
    carry rounding errors of 1e-9 at 100 lumps), or by default at the masses nearest
    ``j·L/count``,
    ``j = 1 … count`` (``L`` the tip radius): distinct, ascending, the tip last."""
    x = _radii(arm)
    if positions is None:
        wanted = x[-1] * np.arange(1, count + 1) / count
    else:
        wanted = np.asarray(positions, dtype=float).ravel()
        if wanted.size != count:
            raise ModelError(f"sensor positions: expected {count} radii (one per design mode), "
                             f"got {wanted.size}")
    indices = []
    for value in wanted:
        index = int(np.argmin(np.abs(x - value)))
        if positions is not None and abs(x[index] - value) > 1e-6 * x[-1]:
            raise ModelError(f"sensor positions: {value:g} m is not the radius of a mass of the "
                             f"model; expected one of {describe(np.round(x, 6).tolist())} m (a "
                             "distributed beam gets a node at each sensor: [sensors] positions "
                             "in an arm file, or lumped_distributed_beam(..., nodes=...))")
        indices.append(index)
    indices = np.array(indices)
    if np.any(np.diff(indices) <= 0) or indices[-1] != x.size - 1:
        raise ModelError(f"sensor positions: expected {count} distinct, increasing radii, the "
                         f"last the tip ({x[-1]:g} m), got {describe(x[indices].tolist())} m")
    return indices


def _fit_masses(kc: np.ndarray, target: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Masses whose clamped eigenvalues ``λ`` of ``Kc φ = λ M φ`` equal ``target``."""
    log_m = np.log(start)
    for _ in range(100):
        m = np.exp(log_m)
        lam, phi = scipy.linalg.eigh(kc, np.diag(m))        # φᵀ M φ = I
        residual = np.log(lam) - np.log(target)
        if np.max(np.abs(residual)) < 1e-13:
            return m
        # ∂ log λ_i / ∂ log m_j = −m_j φ_ji²
        jacobian = -(phi.T**2) * m[None, :]
        step = np.linalg.solve(jacobian, -residual)
        log_m = log_m + np.clip(step, -0.5, 0.5)
    raise ModelError(f"design modes: no masses at the chosen points reproduce the first "
                     f"{target.size} clamped frequencies {describe(np.sqrt(target).round(3).tolist())} "
                     "rad/s; expected other sensor positions or fewer design modes")


def reduce_arm(arm: Arm, modes: int, positions=None) -> ReducedModel:
    """The ``modes``-mass design model of ``arm`` (see the module notes).

    Parameters
    ----------
    arm
        A geometric arm (point masses on a massless beam).
    modes
        ``k``, ``1 <= k <= arm.n``.
    positions
        Radii [m] of the reduced model's points, each that of a mass of ``arm``, the last
        the tip; default :func:`measurement_points`.

    Returns
    -------
    ReducedModel
        For ``k = n`` with the points the arm's own, the arm itself.

    Raises
    ------
    ModelError
        If the arm's radii cannot be recovered, ``modes`` is out of range, the positions
        are not masses' radii, or no positive masses match the frequencies.
    """
    if not isinstance(arm, Arm):
        raise ModelTypeError(f"arm: expected a flexarm Arm, got {describe(arm)}")
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)):
        raise ModelTypeError(f"design_modes: expected an integer 1..{arm.n}, got {describe(modes)}")
    if not 1 <= modes <= arm.n:
        raise ModelError(f"design_modes: expected an integer 1..{arm.n} (the arm's masses), "
                         f"got {modes}")
    k = int(modes)
    x = _radii(arm)
    indices = measurement_points(arm, k, positions)
    measurement = np.zeros((k, arm.n))
    measurement[np.arange(k), indices] = 1.0
    measurement.setflags(write=False)
    points = x[indices]
    points.setflags(write=False)
    if k == arm.n:
        return ReducedModel(full=arm, arm=arm, positions=points, indices=indices,
                            measurement=measurement, tip_offset=0.0)
    kc = _stiffness(arm, x)
    others = np.setdiff1d(np.arange(arm.n), indices)
    condensed = kc[np.ix_(indices, indices)] - kc[np.ix_(indices, others)] @ np.linalg.solve(
        kc[np.ix_(others, others)], kc[np.ix_(others, indices)])
    condensed = 0.5 * (condensed + condensed.T)
    target = np.sort(scipy.linalg.eigh(kc, np.diag(arm.beam.masses), eigvals_only=True))[:k]
    # start: each full mass lumped to the nearest point (total mass kept)
    owner = np.clip(np.searchsorted(points, x - 1e-12 * x[-1]), 0, k - 1)
    start = np.bincount(owner, weights=arm.beam.masses, minlength=k)
    masses = _fit_masses(condensed, target, start)
    beam = beam_from_stiffness(condensed, points, masses)
    reduced = dataclasses.replace(arm, name=f"{arm.name} (first {k} modes)", beam=beam)
    return ReducedModel(full=arm, arm=reduced, positions=points, indices=indices,
                        measurement=measurement, tip_offset=float(arm.tip_mass - masses[-1]))


def design_mode_count(arm: Arm, bandwidth: float) -> int:
    """``k``: the number of ``arm``'s clamped modes below ``bandwidth`` [rad/s] (the
    bandwidth the loops can act on), at least 1 and at most ``arm.n``."""
    omega = arm.natural_frequencies()
    return int(min(arm.n, max(1, np.count_nonzero(omega < bandwidth))))


@dataclass(frozen=True, eq=False)
class ModalPlant:
    """The plant of an arm — motor (2) with its coupling torque (3), beam (1), its
    damping — on the hub rotation and the arm's clamped modes slower than a cutoff
    (:func:`modal_plant`).

    What a reduced design is tuned on and scanned over (the loop that runs,
    :class:`~flexarm.control.sampled_loop.GeneralSchemeLoop`): unlike a reduced *arm*,
    whose masses are fitted to the frequencies only, the kept modes are the full arm's
    own — frequencies, shapes, hub coupling and damping —, so the loop's slow poles
    converge to the full arm's as the cutoff grows (docs/distributed-beams.md).

    Attributes
    ----------
    arm
        The full arm (its nominal tip mass).
    cutoff
        Clamped modes with ``ω <`` this [rad/s] are kept.
    tip_mass
        The tip mass [kg] of this plant (:meth:`with_tip_mass`; ``arm``'s by default).
    radii
        The arm's mass radii [m].
    f, g
        ``z' = F z + g i``, ``z = (θm, q, θm', q')`` (no Coulomb friction).
    outputs
        ``(n + 1) × size``: ``θm`` then the arm's ``n`` mass angles ``Θ = θm·1 + Φ q``.
    frequencies
        ``ω`` [rad/s] of the kept clamped modes.
    """

    arm: Arm
    cutoff: float
    tip_mass: float
    radii: np.ndarray
    f: np.ndarray
    g: np.ndarray
    outputs: np.ndarray
    frequencies: np.ndarray

    @property
    def n(self) -> int:
        """Clamped modes kept."""
        return int(self.frequencies.size)

    def plant_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F, g)`` of the truncated plant (fresh arrays)."""
        return self.f.copy(), self.g.copy()

    def with_tip_mass(self, tip_mass: float) -> "ModalPlant":
        """The same truncation of the arm carrying ``tip_mass`` [kg] (its own modes)."""
        return _modal_plant(self.arm, self.cutoff, float(tip_mass), self.radii)


def modal_plant(arm: Arm, cutoff: float) -> ModalPlant:
    """``arm``'s plant on the hub rotation and its clamped modes with ``ω < cutoff``
    [rad/s] (a Craig–Bampton reduction with the hub as the one boundary coordinate).

    With ``M_g = diag(m_i x_i²)`` and ``K_g = −diag(x²)·EI·A`` (symmetric: ``K_g = X Kc
    X``) the arm is ``[[J + 1ᵀM_g1, 1ᵀM_g], [M_g1, M_g]]·(θm, δ)'' + diag(V, D)·(θm, δ)' +
    diag(0, K_g)·(θm, δ) = (K i, 0)`` in the deflections ``δ = Θ − θm·1`` — the hub row is
    (2) with the coupling torque (3), ``Ct = H δ = −1ᵀK_g δ`` — and the modal damping of
    :class:`~.arm.Beam` is ``ΦᵀDΦ = 2ζΩ``. With ``δ = Φ q`` on the kept modes
    (``K_g Φ = M_g Φ Ω²``, ``Φᵀ M_g Φ = I``) the rigid rotation and the static gain are
    kept exactly; keeping every mode gives :meth:`~.arm.Arm.plant_matrices` to rounding
    (``tests/test_reduction.py``). One ``n × n`` symmetric eigenproblem: milliseconds at
    100 lumps.
    """
    return _modal_plant(arm, float(cutoff), arm.tip_mass, _radii(arm))


def _modal_plant(arm: Arm, cutoff: float, tip_mass: float, x: np.ndarray) -> ModalPlant:
    mass = arm.beam.masses * x**2
    mass[-1] = tip_mass * x[-1] ** 2
    stiffness = -(x**2)[:, None] * arm.beam.stiffness
    lam, shapes = scipy.linalg.eigh(0.5 * (stiffness + stiffness.T), np.diag(mass))
    omega = np.sqrt(np.maximum(lam, 0.0))
    r = max(1, int(np.count_nonzero(omega < cutoff)))
    shapes, omega = shapes[:, :r], omega[:r]
    inertia = np.eye(r + 1)
    inertia[0, 0] = arm.motor.inertia + mass.sum()
    inertia[0, 1:] = inertia[1:, 0] = mass @ shapes
    stiffness = np.diag(np.concatenate([[0.0], omega**2]))
    damping = np.diag(np.concatenate([[arm.motor.viscous_friction],
                                      2.0 * arm.beam.damping * omega]))
    size = 2 * (r + 1)
    f = np.zeros((size, size))
    f[:r + 1, r + 1:] = np.eye(r + 1)
    f[r + 1:, :r + 1] = -np.linalg.solve(inertia, stiffness)
    f[r + 1:, r + 1:] = -np.linalg.solve(inertia, damping)
    force = np.zeros(r + 1)
    force[0] = arm.motor.torque_constant
    g = np.concatenate([np.zeros(r + 1), np.linalg.solve(inertia, force)])
    outputs = np.zeros((arm.n + 1, size))
    outputs[0, 0] = 1.0
    outputs[1:, 0] = 1.0
    outputs[1:, 1:r + 1] = shapes
    for array in (f, g, outputs):
        array.setflags(write=False)
    return ModalPlant(arm=arm, cutoff=cutoff, tip_mass=tip_mass, radii=x, f=f, g=g,
                      outputs=outputs, frequencies=omega)


@dataclass(frozen=True, eq=False)
class TipRelation:
    """What the reduced model's tip relation (19) leaves out of the full arm, as the
    payload estimator adds it back (:func:`tip_relation`).

    In the estimator's double-integrated tip relation, written for the full arm,
    ``(m_N + g_NN)·θN ≈ ∬f + inertia·(θm, Θ_p) − Σ_j d_j(m)·∫(θ_j − θm)`` (up to the
    nuisance terms ``θ0 + v0·t``), with ``f`` the reduced model's tip force of (19).

    Attributes
    ----------
    inertia
        ``(k + 1,)``: coefficients on the measured angles ``(θm, θ_1 … θ_k)`` (the tip's
        own is 0: it is ``self_inertia``, on the left) — the beam's inertia between the
        points, which the reduced model's massless beam leaves out [kg].
    self_inertia
        ``g_NN`` [kg]: the part of the beam's inertia that moves with the tip.
    tip_offset
        The reduced model's :attr:`ReducedModel.tip_offset` [kg]: the estimator's value
        ``m_N + g_NN − self_inertia − tip_offset`` is the reduced model's tip mass.
    masses
        ``(G,)``: reduced-model tip masses [kg] of the damping table, ascending (outside
        it the nearest entry holds).
    damping
        ``(G, k)``: ``d_j(m)``, the full arm's modal damping force on the tip per unit
        deflection rate ``θ_j' − θm'`` at the points [kg/s], for the arm carrying each of
        ``masses`` (interpolated linearly in ``log m`` between them); zeros for an
        undamped beam.
    """

    inertia: np.ndarray
    self_inertia: float
    tip_offset: float
    masses: np.ndarray
    damping: np.ndarray

    @property
    def mass_offset(self) -> float:
        """``self_inertia + tip_offset`` [kg]: subtracted from the fitted tip inertia."""
        return self.self_inertia + self.tip_offset


def tip_relation(reduction: ReducedModel, mass_range: tuple[float, float], *,
                 grid: int = 33, solves: int = 8) -> TipRelation:
    """The corrections of the tip relation (19) for an estimator measuring the full arm of
    ``reduction`` at its points (docs/distributed-beams.md, "The estimate").

    The reduced model's tip row ``m θN'' = f`` holds exactly for a massless beam between
    the points; the full arm has mass there, and structural damping. With the points'
    deflections ``w_p = X_p (Θ_p − θm·1)`` and the others' ``w_q`` (``Kc`` the full arm's
    transverse stiffness, ``T = −Kc_qq⁻¹ Kc_qp``):

    * quasi-statically ``w_q = T w_p`` (the static condensation the reduced model's
      stiffness is), and to first order in the inertia of the beam between the points
      ``w_q = T w_p − Kc_qq⁻¹ M_q (T w_p'' + x_q θm'')`` (Guyan's consistent mass);
      substituted in the full arm's tip row it adds
      ``−(Tᵀ M_q T)_N· w_p'' − (Tᵀ M_q x_q)_N θm''`` to the tip force ``x_N f``; the
      tip's own term ``g_NN = (Tᵀ M_q T)_NN`` joins the tip mass on the left;
    * the modal damping of :class:`~.arm.Beam` adds the tip row of the damping force,
      ``C_g = M_g Φ (2ζΩ) Φᵀ M_g`` in the coordinates of :func:`modal_plant`, with the
      deflections interpolated as above (``C_g`` depends on the tip mass: tabulated over
      ``mass_range``).

    Integrated twice from the motion's start, the accelerations become angles and the
    rates once-integrated angles, so the estimator needs no derivative of a measured angle.
    Neglected: the second order in the inter-point inertia (the interior's clamped modes,
    327 rad/s and up on the example beam, against the motion's few rad/s; residual bias
    ≤ 0.6 % there).

    Parameters
    ----------
    reduction
        The reduced design model and its full arm.
    mass_range
        ``(low, high)`` reduced-model tip masses [kg] the damping table covers.
    grid
        Masses in the table (log-spaced).
    solves
        Masses (log-spaced over the same range) at which the full arm's eigenproblem is
        solved; the table between them is a cubic spline in ``log m`` (within 0.1 % of
        the largest exact entry on the example beam, ``tests/test_beam_estimation.py``;
        8 solves instead of 33 save 25 ms at 100 lumps).
    """
    full = reduction.full
    x = _radii(full)
    k = reduction.modes
    points = reduction.indices
    # the table's masses: the full arm's tip mass stays positive (at least 1/20 of its own)
    low = max(float(mass_range[0]), reduction.reduced_tip_mass(full.tip_mass / 20.0))
    masses_grid = np.geomspace(low, max(float(mass_range[1]), 2.0 * low), int(grid))
    if k == full.n:   # the reduced model is the arm: nothing left out
        return TipRelation(inertia=np.zeros(k + 1), self_inertia=0.0, tip_offset=0.0,
                           masses=masses_grid, damping=np.zeros((masses_grid.size, k)))
    others, t = _interpolation(full, x, points)
    m_q = full.beam.masses[others]
    g = t.T @ (m_q[:, None] * t)                 # Tᵀ M_q T, over w_p''
    g_motor = t.T @ (m_q * x[others])            # Tᵀ M_q x_q, over θm''
    xp = x[points]
    inertia = np.zeros(k + 1)
    inertia[1:k] = -g[-1, :-1] * xp[:-1] / xp[-1]
    inertia[0] = (g[-1] @ xp - g_motor[-1]) / xp[-1]
    shape = _deflection_shape(full.n, points, others, t, x)
    damping = np.zeros((masses_grid.size, k))
    if full.beam.damping > 0.0:
        solved = np.geomspace(masses_grid[0], masses_grid[-1], int(solves))
        rows = np.array([_tip_damping_row(full, reduction.full_tip_mass(mass), x, shape)
                         for mass in solved])
        damping = scipy.interpolate.CubicSpline(np.log(solved), rows, axis=0)(
            np.log(masses_grid))
    damping = np.ascontiguousarray(damping)
    for array in (inertia, masses_grid, damping):
        array.setflags(write=False)
    return TipRelation(inertia=inertia, self_inertia=float(g[-1, -1]),
                       tip_offset=reduction.tip_offset, masses=masses_grid, damping=damping)


def tip_damping_row(reduction: ReducedModel, reduced_tip_mass: float) -> np.ndarray:
    """``d(m)`` of :class:`TipRelation` computed exactly for one reduced-model tip mass
    [kg] (what :func:`tip_relation` tabulates): the full arm's modal damping force on the
    tip per unit deflection rate at the points [kg/s]."""
    full = reduction.full
    x = _radii(full)
    points = reduction.indices
    others, t = _interpolation(full, x, points)
    return _tip_damping_row(full, reduction.full_tip_mass(reduced_tip_mass), x,
                            _deflection_shape(full.n, points, others, t, x))


def _interpolation(full: Arm, x: np.ndarray, points) -> tuple[np.ndarray, np.ndarray]:
    """``(others, T)``: the masses not at ``points`` and ``T = −Kc_qq⁻¹ Kc_qp``, their
    static deflections from the points' (the static condensation's)."""
    kc = _stiffness(full, x)
    others = np.setdiff1d(np.arange(full.n), points)
    return others, -np.linalg.solve(kc[np.ix_(others, others)], kc[np.ix_(others, points)])


def _deflection_shape(n: int, points, others, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``δ = X⁻¹ T_full X_p δ_p``: every mass's deflection angle from the points'."""
    xp = x[points]
    shape = np.zeros((n, points.size))
    shape[points] = np.eye(points.size)
    shape[others] = t * xp[None, :] / x[others, None]
    return shape


def _tip_damping_row(full: Arm, full_tip_mass: float, x: np.ndarray,
                     shape: np.ndarray) -> np.ndarray:
    """The tip row of the modal damping ``C_g = M_g Φ (2ζΩ) Φᵀ M_g`` of ``full`` carrying
    ``full_tip_mass``, on the points' deflection rates (``shape``), per ``x_N²``."""
    stiffness = -(x**2)[:, None] * full.beam.stiffness
    stiffness = 0.5 * (stiffness + stiffness.T)
    m_g = full.beam.masses * x**2
    m_g[-1] = full_tip_mass * x[-1] ** 2
    lam, phi = scipy.linalg.eigh(stiffness, np.diag(m_g))
    omega = np.sqrt(np.maximum(lam, 0.0))
    tip_row = m_g[-1] * (phi[-1] * 2.0 * full.beam.damping * omega) @ (phi.T * m_g[None, :])
    return tip_row @ shape / x[-1] ** 2
