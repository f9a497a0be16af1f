"""Beam submodel (1) and coupling torque (3) from the geometry of the arm.

Section 2 of the paper (resuming section 2 of Part I) states that ``A`` and ``B`` in (1)
depend only on the geometry of the beam and the ``h_i`` of (3) not at all on the masses.
This module makes that explicit for a massless Euler–Bernoulli cantilever, clamped at
the hub and rotating with the motor, that carries point masses ``m_i`` at radii
``0 < x_1 < … < x_n`` (the last at the tip):

* compliance (deflection at ``x_i`` per unit transverse force at ``x_j``)
  ``c_ij = x_i²(3x_j − x_i)/(6EI)`` for ``x_i ≤ x_j``, symmetric;
  transverse stiffness ``Kc = c⁻¹`` [N/m];
* with the deflections ``y_i = x_i(θ_i − θm)`` and ``X = diag(x)``,
  ``M Θ'' = EI·A Θ + EI·B θm`` with ``EI·A = −X⁻¹ Kc X`` and ``EI·B = −EI·A·1``
  (a rigid rotation stresses nothing);
* the beam is massless, so the torque it exerts on the hub is the moment of the
  inertial forces of the masses, ``Ct = Σ x_i² m_i θ_i'' = (x²)ᵀ(EI·A Θ + EI·B θm)``:
  ``H = (x²)ᵀ EI·A``, ``h_{n+1} = (x²)ᵀ EI·B`` — mass-independent, as (3) requires.

Checked against the paper: one mass gives ``Ct = C(θm − θ1)`` with ``C = x²·3EI/x³`` as in
(23)–(24); masses at ``x = (l, 2l)`` give ``EI·A ∝ [[−96, 60], [15, −12]]``, proportional to
(29), and ``H1/H2 = −3`` as in (28) (see ``docs/distributed-beams.md``).

A uniform *distributed* beam is approximated by lumping it (Part I, section 4):
:func:`lumped_distributed_beam` builds the lumped model and :func:`convergence_table`
compares its clamped frequencies with the exact Euler–Bernoulli ones from
:func:`euler_bernoulli_frequencies`.

All quantities are SI (m, kg, N·m², rad/s).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from ..errors import ModelError, ModelTypeError, describe, positive_number, real_array
from .arm import Beam

__all__ = [
    "massless_beam_shape",
    "beam_from_geometry",
    "beam_from_stiffness",
    "radius_from_identified",
    "lumped_distributed_beam",
    "euler_bernoulli_frequencies",
    "convergence_table",
]

#: A radius within this fraction of the beam's length of the tip, or of a node, counts as
#: it (radii given in a file or computed from the lumps carry rounding errors).
RADIUS_RTOL = 1e-9


# -- validation helpers -------------------------------------------------------------------
def _vector(name: str, value) -> np.ndarray:
    if isinstance(value, (str, bytes)) or np.ndim(value) == 0:
        raise ModelTypeError(f"{name}: expected a sequence of numbers, got {describe(value)}")
    array = real_array(name, value, error=ModelError)
    if array.ndim != 1:
        raise ModelError(f"{name}: expected a one-dimensional sequence of numbers, got "
                         f"{describe(value)} (shape {array.shape})")
    if array.size < 1:
        raise ModelError(f"{name}: expected at least one entry (n >= 1), got none")
    if not np.all(np.isfinite(array)):
        raise ModelError(f"{name}: expected finite numbers, got {describe(array.tolist())}")
    return array


def _positions(value) -> np.ndarray:
    x = _vector("positions", value)
    for i, xi in enumerate(x):
        if xi <= 0:
            raise ModelError(f"positions[{i}]: expected a radius > 0 m (the hub is at x = 0), "
                             f"got {xi:g} m")
    steps = np.diff(x)
    if np.any(steps <= 0):
        i = int(np.nonzero(steps <= 0)[0][0])
        raise ModelError(f"positions: expected strictly increasing radii, got positions[{i}] = "
                         f"{x[i]:g} m followed by positions[{i + 1}] = {x[i + 1]:g} m")
    return x


def _count(name: str, value, *, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ModelTypeError(f"{name}: expected an integer >= {minimum}, got {describe(value)}")
    if value < minimum:
        raise ModelError(f"{name}: expected an integer >= {minimum}, got {describe(value)}")
    return int(value)


# -- geometry → matrices ------------------------------------------------------------------
def _transverse_stiffness(flexural_rigidity: float, x: np.ndarray) -> np.ndarray:
    """``Kc = c⁻¹`` [N/m] for loads at radii ``x`` on a cantilever clamped at 0.

    The beam between two loaded points carries no distributed load, so its deflection is
    an exact cubic there: assembling Hermite beam elements between consecutive points and
    condensing out the slopes gives ``c⁻¹`` exactly, without inverting the (badly
    conditioned, ``cond ~ n⁴``) compliance matrix. ``tests/test_geometry.py`` checks that
    the result equals the inverse of ``c_ij = x_i²(3x_j − x_i)/(6EI)``.
    """
    scale = x[-1]
    k_ww, k_wp, k_pp = _hermite_blocks(x / scale)
    condensed = k_ww - k_wp @ np.linalg.solve(k_pp, k_wp.T)
    condensed = 0.5 * (condensed + condensed.T)
    return condensed * (flexural_rigidity / scale**3)


def _hermite_blocks(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K_ww, K_wφ, K_φφ)``: the stiffness (per ``EI``) of Hermite beam elements between
    the radii ``0 < ξ_1 < … < ξ_n`` (dimensionless), clamped at 0, split into the nodes'
    deflections ``w`` and slopes ``φ``."""
    n = xi.size
    h = np.diff(np.concatenate([[0.0], xi]))  # element lengths
    k = np.zeros((2 * n + 2, 2 * n + 2))  # DOFs (w_0, φ_0, w_1, φ_1, …); node 0 clamped
    for e, le in enumerate(h):
        ke = np.array([[12, 6 * le, -12, 6 * le],
                       [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                       [-12, -6 * le, 12, -6 * le],
                       [6 * le, 2 * le**2, -6 * le, 4 * le**2]]) / le**3
        k[2 * e:2 * e + 4, 2 * e:2 * e + 4] += ke
    k = k[2:, 2:]
    w, phi = slice(0, None, 2), slice(1, None, 2)
    return k[w, w], k[w, phi], k[phi, phi]


def massless_beam_shape(positions, deflections, radii) -> np.ndarray:
    """The deflection [m] at ``radii`` of the model's beam — massless, Euler–Bernoulli,
    clamped at the hub, loaded only at its masses (section 2; docs/distributed-beams.md)
    — whose masses at ``positions`` [m] are deflected by ``deflections`` [m].

    Between point loads such a beam is an exact cubic: the slopes at the masses follow
    from the deflections (no moment acts there: ``φ = −K_φφ⁻¹ K_φw w`` of the same Hermite
    elements as :func:`beam_from_geometry`), then each element is the Hermite cubic of
    its ends' deflections and slopes. Independent of ``EI``. ``deflections`` may be
    ``(frames, n)``: the result is ``(frames, radii.size)``; radii beyond the tip continue
    the last element's cubic.
    """
    x = _positions(positions)
    w = np.asarray(deflections, dtype=float)
    r = np.asarray(radii, dtype=float)
    if w.shape[-1] != x.size:
        raise ModelError(f"deflections: expected {x.size} per frame (one per mass), got shape "
                         f"{w.shape}")
    scale = x[-1]
    _, k_wp, k_pp = _hermite_blocks(x / scale)
    flat = np.atleast_2d(w) / scale
    slopes = -np.linalg.solve(k_pp, k_wp.T @ flat.T).T            # (frames, n), dw/dx
    nodes = np.concatenate([[0.0], x])
    wn = np.concatenate([np.zeros((flat.shape[0], 1)), flat * scale], axis=1)
    pn = np.concatenate([np.zeros((flat.shape[0], 1)), slopes], axis=1)
    e = np.clip(np.searchsorted(nodes, r, side="right") - 1, 0, x.size - 1)
    le = nodes[e + 1] - nodes[e]
    s = (r - nodes[e]) / le
    shape = (wn[:, e] * (1 - 3 * s**2 + 2 * s**3) + pn[:, e] * le * (s - 2 * s**2 + s**3)
             + wn[:, e + 1] * (3 * s**2 - 2 * s**3) + pn[:, e + 1] * le * (s**3 - s**2))
    return shape if w.ndim > 1 else shape[0]


def beam_from_geometry(flexural_rigidity: float, positions, masses) -> Beam:
    """Beam submodel (1) and coupling (3) of point masses on a massless cantilever.

    Parameters
    ----------
    flexural_rigidity
        ``EI`` of the beam [N·m²], constant along it (section 2 of the paper).
    positions
        Radii ``x_1 < … < x_n`` of the masses from the motor axis [m], strictly increasing
        and positive; the last one is the tip.
    masses
        ``m_1 … m_n`` [kg], all > 0; the last is the tip mass (payload included).

    Returns
    -------
    Beam
        ``EI·A = −X⁻¹ Kc X`` and ``EI·B = −EI·A·1`` [kg/s²], ``H = (x²)ᵀ EI·A`` and
        ``h_{n+1} = (x²)ᵀ EI·B`` [N·m/rad], with ``X = diag(x)`` and ``Kc`` the inverse of the
        compliance ``c_ij = x_i²(3x_j − x_i)/(6EI)`` (``x_i ≤ x_j``). ``A``, ``B``, ``H``
        and ``h_{n+1}`` do not depend on the masses, as the paper states for (1) and (3).

    Raises
    ------
    ModelError
        If ``EI`` is not a finite number > 0, the positions are not finite, positive and
        strictly increasing, or the masses are not finite, > 0 and one per position.

    Notes
    -----
    Sign convention (that of (2)–(3) and of the presets): ``Ct`` is the torque the beam
    exerts against the motor, ``Ct = Σ x_i² m_i θ_i''``. One mass at radius ``x`` gives
    ``Ct = C(θm − θ1)`` with ``C = 3EI/x`` > 0, i.e. (23); two masses at ``(l, 2l)`` give
    ``H1/H2 = −3`` as in (28).

    Examples
    --------
    >>> beam = beam_from_geometry(1.0, [0.5, 1.0], [0.1, 0.1])
    >>> [round(float(v), 4) for v in beam.stiffness[0] / beam.stiffness[1, 1]]
    [8.0, -5.0]
    """
    ei = positive_number("flexural_rigidity", flexural_rigidity, error=ModelError, unit="N*m^2")
    x = _positions(positions)
    m = _vector("masses", masses)
    if m.size != x.size:
        raise ModelError(f"masses: expected one mass per position ({x.size}), got {m.size}")
    for i, mi in enumerate(m):
        if mi <= 0:
            raise ModelError(f"masses[{i}]: expected a mass > 0 kg, got {mi:g} kg")
    return beam_from_stiffness(_transverse_stiffness(ei, x), x, m)


def beam_from_stiffness(transverse_stiffness: np.ndarray, x: np.ndarray, masses) -> Beam:
    """The beam (1), (3) of point masses ``masses`` at radii ``x`` on a massless beam whose
    transverse stiffness at those points is ``Kc`` [N/m] (symmetric, positive definite):
    ``EI·A = −X⁻¹ Kc X``, ``EI·B = −EI·A·1``, ``H = (x²)ᵀ EI·A``, ``h_{n+1} = (x²)ᵀ EI·B``
    (see :func:`beam_from_geometry`, which validates its inputs and calls this)."""
    kc = transverse_stiffness
    stiffness = -(kc * x[None, :]) / x[:, None]          # −X⁻¹ Kc X
    inputs = -stiffness.sum(axis=1)                      # −EI·A·1
    x2 = x**2
    coupling = x2 @ stiffness                            # (x²)ᵀ EI·A
    coupling_motor = float(x2 @ inputs)                  # (x²)ᵀ EI·B = −H·1
    return Beam(masses=np.asarray(masses, dtype=float), stiffness=stiffness, input=inputs,
                coupling=coupling, coupling_motor=coupling_motor)


def radius_from_identified(beam: Beam, *, rtol: float = 1e-6) -> np.ndarray | None:
    """Radii ``x`` that explain an identified beam's coupling, if there are any.

    Solves ``(x²)ᵀ [EI·A | EI·B] = [H | h_{n+1}]`` for ``u = x²`` in the least-squares
    sense and accepts the answer when it fits to ``rtol``, is positive and strictly
    increasing, and makes ``Kc = −X·EI·A·X⁻¹`` symmetric to ``rtol`` (a massless
    cantilever with point masses has a symmetric stiffness). Useful to read the geometry
    of the paper's arms from (23)–(24) and (28)–(29).

    Parameters
    ----------
    beam
        A beam with identified ``EI·A``, ``EI·B``, ``H``, ``h_{n+1}`` (masses in kg).
    rtol
        Relative tolerance of the three consistency checks.

    Returns
    -------
    numpy.ndarray or None
        The radii [m], or ``None`` when no geometry of this kind is consistent with the beam.

    Raises
    ------
    ModelError
        If ``beam`` is not a :class:`~flexarm.model.arm.Beam` or ``rtol`` is not > 0.
    """
    if not isinstance(beam, Beam):
        raise ModelTypeError(f"beam: expected a flexarm Beam, got {describe(beam)}")
    rtol = positive_number("rtol", rtol, error=ModelError)
    system = np.column_stack([beam.stiffness, beam.input])  # n × (n+1)
    target = np.concatenate([beam.coupling, [beam.coupling_motor]])
    u, *_ = np.linalg.lstsq(system.T, target, rcond=None)
    residual = np.linalg.norm(system.T @ u - target)
    if not np.all(np.isfinite(u)) or residual > rtol * max(np.linalg.norm(target), 1e-300):
        return None
    if np.any(u <= 0) or np.any(np.diff(u) <= 0):
        return None
    x = np.sqrt(u)
    kc = -(x[:, None] * beam.stiffness) / x[None, :]
    if np.linalg.norm(kc - kc.T) > rtol * np.linalg.norm(kc):
        return None
    return x


# -- distributed beam ---------------------------------------------------------------------
def _distributed_inputs(length, flexural_rigidity, linear_density, tip_mass):
    return (positive_number("length", length, error=ModelError, unit="m"),
            positive_number("flexural_rigidity", flexural_rigidity, error=ModelError, unit="N*m^2"),
            positive_number("linear_density", linear_density, error=ModelError, unit="kg/m"),
            positive_number("tip_mass", tip_mass, error=ModelError, allow_zero=True, unit="kg"))


def lumped_distributed_beam(length: float, flexural_rigidity: float, linear_density: float,
                            tip_mass: float, lumps: int, *, nodes=None) -> tuple[Beam, np.ndarray]:
    """Lump a uniform Euler–Bernoulli beam with a tip mass into ``lumps`` point masses.

    Part I, section 4 models distributed beams by lumping; Part I is not available here,
    so the rule is ours (the "half segment to each end" rule): the beam is cut into
    ``n = lumps`` equal segments of length ``L/n``; each segment's mass is split equally between
    its two end nodes ``x_k = kL/n``. The interior nodes ``k = 1 … n−1`` thus carry
    ``ρL/n``, the tip node carries ``ρL/(2n) + tip_mass``. The hub half segment
    (``ρL/(2n)`` at ``x = 0``) sits on the motor axis, where the clamped beam does not
    move, so it is dropped from the beam (its inertia belongs to the motor's ``J``, and
    as a point on the axis it has none).

    ``nodes`` adds nodes at given radii (where a user's sensors are): the grid becomes
    ``{kL/n} ∪ nodes`` and each of its (now unequal) segments again gives half its mass
    ``ρ·Δx`` to each end node. Between nodes the lumped beam is the massless beam, so the
    angle of a node is an angle of the model, measured exactly where the sensor is.

    Parameters
    ----------
    length
        ``L`` [m].
    flexural_rigidity
        ``EI`` [N·m²].
    linear_density
        ``ρ``, mass per unit length [kg/m].
    tip_mass
        Point mass at the tip [kg], may be 0.
    lumps
        Number of segments ``n >= 1`` of the uniform grid.
    nodes
        Optional further node radii [m], each ``0 < r <= L``; one within ``RADIUS_RTOL·L`` of a
        grid node is that node.

    Returns
    -------
    beam : Beam
        From :func:`beam_from_geometry`; one mass (and mode) per node.
    positions : numpy.ndarray
        The node radii, ascending [m]: ``x_k = kL/n``, ``k = 1 … n``, and ``nodes``.

    Raises
    ------
    ModelError
        On a non-positive length, rigidity or density, a negative tip mass, ``lumps``
        that is not an integer >= 1, or a node radius outside ``(0, L]``.
    """
    length, ei, rho, tip = _distributed_inputs(length, flexural_rigidity, linear_density, tip_mass)
    n = _count("lumps", lumps)
    positions = length * np.arange(1, n + 1) / n
    if nodes is not None:
        extra = np.atleast_1d(np.asarray(nodes, dtype=float)).ravel()
        bad = extra[~(np.isfinite(extra) & (extra > 0.0) & (extra <= length * (1 + RADIUS_RTOL)))]
        if bad.size:
            raise ModelError(f"nodes: expected radii in (0, {length:g}] m (on the beam), got "
                             f"{describe(bad.tolist())} m")
        for r in extra:
            if np.min(np.abs(positions - r)) > RADIUS_RTOL * length:
                positions = np.sort(np.append(positions, r))
    if positions.size == n:
        masses = np.full(n, rho * length / n)
        masses[-1] = rho * length / (2 * n) + tip
    else:
        segments = np.diff(np.concatenate([[0.0], positions]))
        masses = 0.5 * rho * (segments + np.append(segments[1:], 0.0))
        masses[-1] += tip
    return beam_from_geometry(ei, positions, masses), positions


def _characteristic(lam: np.ndarray | float, mu: float):
    """``(1 + cos λ cosh λ + μλ(cos λ sinh λ − sin λ cosh λ)) / (cosh λ (1 + μλ))``.

    Same roots as the clamped-free (tip mass) frequency equation, but bounded: no
    overflow of ``cosh`` and the ``μλ`` growth divided out.
    """
    lam = np.asarray(lam, dtype=float)
    e = np.exp(-2.0 * lam)
    sech = 2.0 * np.exp(-lam) / (1.0 + e)
    tanh = (1.0 - e) / (1.0 + e)
    value = sech + np.cos(lam) + mu * lam * (np.cos(lam) * tanh - np.sin(lam))
    return value / (1.0 + mu * lam)


def euler_bernoulli_frequencies(length: float, flexural_rigidity: float, linear_density: float,
                                tip_mass: float = 0.0, count: int = 3) -> np.ndarray:
    """Clamped-free natural frequencies of a uniform Euler–Bernoulli beam with a tip mass.

    The roots ``λ_k`` of ``1 + cos λ cosh λ + μλ(cos λ sinh λ − sin λ cosh λ) = 0``,
    ``μ = tip_mass/(ρL)`` (tip mass without rotary inertia), give
    ``ω_k = λ_k² sqrt(EI/(ρL⁴))``. Without a tip mass ``λ = 1.87510, 4.69409, 7.85476, …``.
    This is the clamped ("motor held fixed") beam that the lumped models of
    :func:`lumped_distributed_beam` approximate.

    Parameters
    ----------
    length, flexural_rigidity, linear_density
        ``L`` [m], ``EI`` [N·m²], ``ρ`` [kg/m].
    tip_mass
        Point mass at the free end [kg], ``>= 0``.
    count
        Number of frequencies, ``>= 1``.

    Returns
    -------
    numpy.ndarray
        ``ω_1 < … < ω_count`` [rad/s].

    Raises
    ------
    ModelError
        On invalid inputs.

    Notes
    -----
    The equation is divided by ``cosh λ (1 + μλ)`` and its roots bracketed on a grid
    finer than half their spacing (consecutive roots are at least about ``π/2`` apart
    for ``λ > 1``; the first one, ``≈ (3/μ)^{1/4}`` for a heavy tip, is bracketed by a
    logarithmic grid near 0), then refined with :func:`scipy.optimize.brentq`.
    """
    length, ei, rho, tip = _distributed_inputs(length, flexural_rigidity, linear_density, tip_mass)
    count = _count("count", count)
    mu = tip / (rho * length)
    start = min(1e-2, 0.05 * (3.0 / mu) ** 0.25) if mu > 0 else 1e-2
    grid = np.concatenate([np.geomspace(start, 1.0, 200, endpoint=False),
                           np.arange(1.0, (count + 2) * math.pi + 1.0, 0.05)])
    values = _characteristic(grid, mu)
    change = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
    if change.size < count:  # cannot happen for valid inputs; keep the failure explicit
        raise ModelError(f"count: found only {change.size} roots of the frequency equation "
                         f"below λ = {grid[-1]:.1f}, expected {count}")
    roots = np.array([scipy.optimize.brentq(_characteristic, grid[i], grid[i + 1], args=(mu,),
                                            xtol=1e-14, rtol=1e-14, maxiter=200)
                      for i in change[:count]])
    return roots**2 * math.sqrt(ei / (rho * length**4))


def _clamped_frequencies(beam: Beam, positions: np.ndarray) -> np.ndarray:
    """Clamped frequencies [rad/s] of a geometric beam, by a symmetric eigenproblem.

    ``−M⁻¹ EI·A = M⁻¹ X⁻¹ Kc X`` is similar to ``M^{-1/2} Kc M^{-1/2}`` with the symmetric
    ``Kc = −X EI·A X⁻¹``; its eigenvalues are the same as those
    :meth:`~flexarm.model.arm.Arm.natural_frequencies` computes, but obtained stably
    for many lumps.
    """
    x = positions
    kc = -(x[:, None] * beam.stiffness) / x[None, :]
    s = 1.0 / np.sqrt(beam.masses)
    sym = s[:, None] * kc * s[None, :]
    return np.sqrt(np.linalg.eigvalsh(0.5 * (sym + sym.T)))


def convergence_table(length: float, flexural_rigidity: float, linear_density: float,
                      tip_mass: float, lumps=(2, 5, 10, 20, 40, 80), modes: int = 3) -> list[dict]:
    """Relative error of the lumped model's clamped frequencies against Euler–Bernoulli.

    Parameters
    ----------
    length, flexural_rigidity, linear_density, tip_mass
        As for :func:`lumped_distributed_beam`.
    lumps
        The numbers of lumps ``n`` to tabulate (each an integer >= 1).
    modes
        Number of modes compared (``>= 1``); for ``n < modes`` only the ``n`` modes the
        lumped model has are compared.

    Returns
    -------
    list of dict
        One row per ``n``: ``{"lumps": n, "frequencies": ω_lumped [rad/s],
        "exact": ω_EB [rad/s], "relative_errors": (ω_lumped − ω_EB)/ω_EB}`` (signed;
        arrays of length ``min(n, modes)``).

    Raises
    ------
    ModelError
        On invalid inputs.
    """
    modes = _count("modes", modes)
    if isinstance(lumps, (str, bytes)) or not hasattr(lumps, "__iter__"):
        raise ModelTypeError(f"lumps: expected a sequence of integers >= 1, got {describe(lumps)}")
    counts = [_count(f"lumps[{i}]", n) for i, n in enumerate(lumps)]
    if not counts:
        raise ModelError("lumps: expected at least one number of lumps, got none")
    exact = euler_bernoulli_frequencies(length, flexural_rigidity, linear_density, tip_mass, modes)
    rows = []
    for n in counts:
        beam, positions = lumped_distributed_beam(length, flexural_rigidity, linear_density,
                                                  tip_mass, n)
        k = min(n, modes)
        omega = _clamped_frequencies(beam, positions)[:k]
        rows.append({"lumps": n, "frequencies": omega, "exact": exact[:k].copy(),
                     "relative_errors": (omega - exact[:k]) / exact[:k]})
    return rows
