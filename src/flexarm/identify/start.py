"""The starting estimate of the fit: the beam's modes from the measured angles, then the
motor's parameters by linear regression.

Why a scan. The output error of a lightly damped mode is not convex in its frequency: a
model whose mode is off by more than about ``π/T`` (``T`` the log's length: 0.15 rad/s
for 20 s) rings out of phase with the data and sits in another valley. Peak-picking a
frequency response of a 20 s log resolves ``2π/T`` at best, and an equation-error or
subspace estimate is biased by the sensor noise on the regressors; neither guarantees a
start inside the right valley for every mode. The beam's part of the model, driven by the
*measured* motor angle, is linear in its residues once the modes are fixed, so its output
error can be scanned cheaply over the band, mode after mode:

1. **Modes** (:func:`modal_scan`). The deflections ``δ = Θ − θm·1`` are, mode by mode,
   ``δ = Σ_j r_j q_j`` with ``q_j = −s²/(s² + 2ζω_j s + ω_j²)·θm`` (``r_j`` the residue
   vector of mode ``j``, ``Σ r_j = 1``): each ``q_j`` is the measured motor angle through a
   digital filter (Tustin's, prewarped at ``ω_j``), the residues and the sensors' offsets
   a linear least squares. For ``j = 1 … n`` the frequency of mode ``j`` is scanned over
   the band on a grid finer than ``π/T`` with the modes found so far kept, then all
   frequencies and the common damping are refined together
   (``scipy.optimize.least_squares``, the residues projected out).
2. **Beam** (:func:`beam_from_modes`). ``M⁻¹EI·A = −R Λ R⁻¹`` (``R = [r_1 … r_n]``,
   ``Λ = diag(ω_j²)``).
3. **Motor** (:func:`motor_regression`). ``K i = J θm'' + V θm' + H δ + CF·sign(θm')``
   by linear least squares on the log, solved for the acceleration, every signal through
   the same Savitzky–Golay smoother, **samples where the hub sticks or nearly sticks
   excluded** (the only place they are: the fit that follows simulates the stick–slip).
   Rough (on the paper's arms ``J`` comes out 5–20 % high, ``V`` often 0 or negative: the
   fit then starts from ``V = J·``:data:`VISCOUS_RATE`), but the output error is smooth in
   the motor's parameters over ±30 %: the fit needs no better.
   ``H = 1ᵀJ_g·M⁻¹EI·A`` then gives the lumps' inertias ``J_g`` and ``K_g = −J_g·M⁻¹EI·A``
   (symmetrised).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize
import scipy.signal

from ..errors import FlexarmValueError
from .logs import Experiment
from .parameters import Parameters

__all__ = ["modal_scan", "beam_from_modes", "motor_regression", "starting_estimate",
           "ModalEstimate"]

#: Damping ratio the modes are scanned with.
SCAN_DAMPING = 0.005
#: Grid of the scan: relative step, and the largest absolute step as a share of ``π/T``.
SCAN_RELATIVE_STEP = 0.004
SCAN_BASIN_SHARE = 0.3
#: Two modes of the scan are at least this ratio apart (a beam's clamped modes are).
SCAN_SEPARATION = 1.3
#: The smallest ``V/J`` [1/s] the fit starts from (the regression's ``V`` is often 0 or
#: negative: the hub's friction is mostly Coulomb's; the paper's motor has 2.2 1/s).
VISCOUS_RATE = 1.0
#: Samples of the motor regression's Savitzky–Golay smoother (21 ms at 3 ms).
SMOOTHING = 7
#: Samples within :data:`SMOOTHING` of one whose motor speed is below this [rad/s] are
#: left out of the regression (the hub sticks or nearly sticks there).
STICK_SPEED = 0.1


class ModalEstimate:
    """What :func:`modal_scan` found: ``omega`` [rad/s] (ascending), ``damping``,
    ``residues`` (``n × modes``: column ``j`` the residue vector of mode ``j``) and the
    RMS residual per mass channel ``noise`` [rad]."""

    def __init__(self, omega, damping, residues, noise) -> None:
        self.omega, self.damping, self.residues, self.noise = omega, damping, residues, noise


def _mode_filter(omega: float, damping: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``−s²/(s² + 2ζωs + ω²)`` by Tustin's rule prewarped at ``ω``: ``(b, a)``."""
    c = omega / math.tan(0.5 * omega * period)
    den = np.array([c * c + 2 * damping * omega * c + omega**2, 2 * (omega**2 - c * c),
                    c * c - 2 * damping * omega * c + omega**2])
    num = -c * c * np.array([1.0, -2.0, 1.0])
    return num / den[0], den / den[0]


def _mode_response(experiment: Experiment, omega: float, damping: float) -> np.ndarray:
    b, a = _mode_filter(omega, damping, experiment.period)
    return scipy.signal.lfilter(b, a, experiment.motor - experiment.motor[0])


def _projected(experiments, responses) -> tuple[float, list[np.ndarray], np.ndarray]:
    """Least squares of every log's deflections on its modes' responses and a constant
    per channel: ``(cost, residuals per log, residues)`` (the residues shared by the logs,
    the constants per log)."""
    blocks, targets = [], []
    count = len(experiments)
    for index, (experiment, q) in enumerate(zip(experiments, responses)):
        constants = np.zeros((q.shape[0], count))
        constants[:, index] = 1.0
        blocks.append(np.hstack([q, constants]))
        targets.append(experiment.masses - experiment.motor[:, None])
    design, target = np.vstack(blocks), np.vstack(targets)
    coefficients, *_ = np.linalg.lstsq(design, target, rcond=None)
    residual = target - design @ coefficients
    modes = responses[0].shape[1]
    return (float(np.sum(residual**2)), residual, coefficients[:modes].T)


def _grid(band: tuple[float, float], length: float) -> np.ndarray:
    step = SCAN_BASIN_SHARE * math.pi / length
    grid = [band[0]]
    while grid[-1] < band[1]:
        grid.append(grid[-1] + min(step, SCAN_RELATIVE_STEP * grid[-1]))
    return np.array(grid)


def _constants(experiments) -> np.ndarray:
    """One constant regressor per log (the sensors' offsets), stacked."""
    count = len(experiments)
    blocks = []
    for index, experiment in enumerate(experiments):
        block = np.zeros((len(experiment), count))
        block[:, index] = 1.0
        blocks.append(block)
    return np.vstack(blocks)


def modal_scan(experiments: list[Experiment], modes: int, band: tuple[float, float],
               *, progress=None) -> ModalEstimate:
    """The beam's ``modes`` modes from the measured angles (module notes, step 1).

    Raises
    ------
    FlexarmValueError
        If the scan finds fewer distinct modes in the band than asked.
    """
    length = max(e.t[-1] - e.t[0] for e in experiments)
    grid = _grid(band, length)
    target = np.vstack([e.masses - e.motor[:, None] for e in experiments])
    regressors = _constants(experiments)
    found: list[float] = []
    for j in range(modes):
        basis, _ = np.linalg.qr(regressors)
        residual = target - basis @ (basis.T @ target)
        total = float(np.sum(residual**2))
        costs = np.full(grid.size, np.inf)
        for g, omega in enumerate(grid):
            if any(abs(math.log(omega / w)) < math.log(SCAN_SEPARATION) for w in found):
                continue
            q = np.concatenate([_mode_response(e, omega, SCAN_DAMPING) for e in experiments])
            q -= basis @ (basis.T @ q)
            size = float(q @ q)
            if size > 0.0:
                costs[g] = total - float(np.sum((q @ residual) ** 2)) / size
        if progress is not None:
            progress(j, modes, f"mode {j + 1} of {modes}: scanned {grid.size} frequencies")
        if not np.isfinite(costs).any():
            raise FlexarmValueError(f"identification: found only {j} distinct modes in the band "
                                    f"{band[0]:g}-{band[1]:g} rad/s; expected {modes} (--masses)")
        best = float(grid[int(np.argmin(costs))])
        found.append(best)
        regressors = np.column_stack([regressors, np.concatenate(
            [_mode_response(e, best, SCAN_DAMPING) for e in experiments])])
    omega, damping = _refine_modes(experiments, np.array(found))
    order = np.argsort(omega)
    omega = omega[order]
    responses = [np.column_stack([_mode_response(e, w, damping) for w in omega])
                 for e in experiments]
    cost, residual, residues = _projected(experiments, responses)
    return ModalEstimate(omega, damping, residues, np.sqrt(np.mean(residual**2, axis=0)))


def _refine_modes(experiments, omega: np.ndarray) -> tuple[np.ndarray, float]:
    """All frequencies and the common damping, refined by least squares (residues and
    constants projected out), from ``omega`` and :data:`SCAN_DAMPING`."""
    def residual(p):
        responses = [np.column_stack([_mode_response(e, w, p[-1]) for w in p[:-1]])
                     for e in experiments]
        return _projected(experiments, responses)[1].ravel()

    start = np.concatenate([omega, [SCAN_DAMPING]])
    low = np.concatenate([0.9 * omega, [0.0]])
    high = np.concatenate([1.1 * omega, [0.3]])
    solution = scipy.optimize.least_squares(residual, start, bounds=(low, high),
                                            x_scale="jac", method="trf", max_nfev=60)
    return solution.x[:-1], float(solution.x[-1])


def beam_from_modes(modal: ModalEstimate) -> np.ndarray:
    """``M⁻¹EI·A = −R Λ R⁻¹`` [1/s²] (module notes, step 2)."""
    r = modal.residues
    return -np.linalg.solve(r.T, (r * modal.omega[None, :] ** 2).T).T


def motor_regression(experiments: list[Experiment], torque_constant: float) -> dict:
    """``J, V, CF`` and ``H`` by the regression of the module notes (step 3): a dict of
    those keys (``H`` an array) in SI units.

    Solved for the acceleration, ``θm'' = (K/J) i − (V/J) θm' − (H/J) δ − (CF/J) sign θm'``,
    so that the noisiest signal (the twice-differentiated encoder) is the one on the left,
    where noise causes no bias; derivatives and the current by the same Savitzky–Golay
    smoother (:data:`SMOOTHING` samples, cubic)."""
    rows, targets = [], []
    for e in experiments:
        smooth = dict(window_length=SMOOTHING, polyorder=3, axis=0)
        velocity = scipy.signal.savgol_filter(e.motor, deriv=1, delta=e.period, **smooth)
        acceleration = scipy.signal.savgol_filter(e.motor, deriv=2, delta=e.period, **smooth)
        # the current acting around t_k: the intervals before and after it
        current = scipy.signal.savgol_filter(
            0.5 * (e.current + np.concatenate([e.current[1:], e.current[-1:]])), **smooth)
        deflection = scipy.signal.savgol_filter(e.masses - e.motor[:, None], **smooth)
        slow = np.abs(velocity) < STICK_SPEED
        near = np.convolve(slow.astype(float), np.ones(2 * SMOOTHING + 1), "same") > 0
        moving = ~near
        moving[:SMOOTHING] = moving[-SMOOTHING:] = False
        design = np.column_stack([current, velocity, deflection, np.sign(velocity)])
        rows.append(design[moving])
        targets.append(acceleration[moving])
    design, target = np.vstack(rows), np.concatenate(targets)
    if design.shape[0] < 10 * design.shape[1]:
        raise FlexarmValueError("identification: the hub hardly moves in the logs (fewer than "
                                f"{10 * design.shape[1]} samples where it turns faster than "
                                f"{STICK_SPEED:g} rad/s); expected an excitation")
    n = experiments[0].n
    c, *_ = np.linalg.lstsq(design, target, rcond=None)
    inertia = torque_constant / c[0] if c[0] > 0 else math.nan
    return {"inertia": float(inertia), "viscous_friction": float(-c[1] * inertia),
            "coupling": -c[2:2 + n] * inertia, "coulomb_friction": float(-c[-1] * inertia)}


def beam_response(experiment: Experiment, parameters: Parameters) -> np.ndarray:
    """The deflections ``δ`` [rad] ``(N, n)`` of the beam of ``parameters`` driven by the
    measured motor angle: ``Σ_j r_j q_j`` over its modes (``r_j = Φ_j Φ_jᵀ J_g 1``,
    ``Φ`` the modes normalised by ``J_g``), ``q_j`` by :func:`_mode_filter`."""
    scale = 1.0 / np.sqrt(parameters.lump_inertia)
    lam, u = np.linalg.eigh(scale[:, None] * parameters.lump_stiffness * scale[None, :])
    phi = scale[:, None] * u
    residues = phi * (phi.T @ parameters.lump_inertia)[None, :]
    q = np.column_stack([_mode_response(experiment, math.sqrt(max(value, 1e-12)),
                                        parameters.damping) for value in lam])
    return q @ residues.T


def beam_fit(experiments: list[Experiment], start: Parameters) -> Parameters:
    """The beam of ``start`` refined on the measured angles alone (module notes, step 4):
    ``J_g`` up to its scale, ``K_g`` and ``ζ`` by least squares of the deflections driven
    by the measured motor angle (:func:`beam_response`), the sensors' offsets projected
    out; the scale of ``J_g`` and ``K_g`` then set so that ``H = −1ᵀK_g`` fits ``start``'s
    in least squares."""
    n = start.n
    full = start.vector()
    low, high = Parameters.bounds(n)
    free = np.arange(5, full.size)         # ln J_g[1:], the Cholesky entries, ζ
    constants = _constants(experiments)
    basis, _ = np.linalg.qr(constants)
    target = np.vstack([e.masses - e.motor[:, None] for e in experiments])

    def fun(v):
        vector = full.copy()
        vector[free] = v
        parameters = Parameters.from_vector(vector, n)
        model = np.vstack([beam_response(e, parameters) for e in experiments])
        error = target - model
        return (error - basis @ (basis.T @ error)).ravel()

    solution = scipy.optimize.least_squares(fun, full[free], bounds=(low[free], high[free]),
                                            x_scale="jac", method="trf", max_nfev=100)
    vector = full.copy()
    vector[free] = solution.x
    fitted = Parameters.from_vector(vector, n)
    coupling = -fitted.lump_stiffness.sum(axis=0)
    wanted = -start.lump_stiffness.sum(axis=0)
    ratio = float(coupling @ wanted / (coupling @ coupling))
    ratio = ratio if ratio > 0 else 1.0
    return Parameters(inertia=start.inertia, viscous_friction=start.viscous_friction,
                      coulomb_friction=start.coulomb_friction, static_excess=start.static_excess,
                      lump_inertia=fitted.lump_inertia * ratio,
                      lump_stiffness=fitted.lump_stiffness * ratio, damping=fitted.damping)


def starting_estimate(experiments: list[Experiment], *, torque_constant: float,
                      band: tuple[float, float], progress=None) -> tuple[Parameters, ModalEstimate]:
    """:class:`Parameters` to start the fit from, and the modal estimate (module notes)."""
    n = experiments[0].n
    modal = modal_scan(experiments, n, band, progress=progress)
    clamped = beam_from_modes(modal)
    motor = motor_regression(experiments, torque_constant)
    # H = 1ᵀ J_g (M⁻¹EI·A): J_g from the coupling; K_g = −J_g M⁻¹EI·A, symmetrised
    lump = np.linalg.solve(clamped.T, motor["coupling"])
    if np.any(lump <= 0) or not np.all(np.isfinite(lump)):
        lump = np.full(n, max(abs(float(np.sum(lump))) / n, 1e-6))
    stiffness = -lump[:, None] * clamped
    stiffness = 0.5 * (stiffness + stiffness.T)
    lam, vec = np.linalg.eigh(stiffness)
    stiffness = (vec * np.maximum(lam, 1e-3 * lam.max())) @ vec.T
    if not math.isfinite(motor["inertia"]) or motor["inertia"] <= 0:
        raise FlexarmValueError("identification: the motor's regression gives no positive "
                                "inertia; expected a log in which the current drives the motor")
    start = Parameters(inertia=motor["inertia"],
                       viscous_friction=max(motor["viscous_friction"],
                                            VISCOUS_RATE * motor["inertia"]),
                       coulomb_friction=max(motor["coulomb_friction"], 0.0), static_excess=0.0,
                       lump_inertia=lump, lump_stiffness=stiffness, damping=modal.damping)
    return beam_fit(experiments, start), modal
