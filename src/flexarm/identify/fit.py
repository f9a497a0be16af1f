"""The grey-box fit: the model (1)–(3) on the logged current, its simulated angles fitted
to the logged ones by least squares (an output-error prediction-error method).

For a parameter vector ``p`` (:class:`~flexarm.identify.parameters.Parameters`) every
log is replayed (:class:`~flexarm.identify.replay.Replay`: the simulator's plant, with
the hub's stick–slip friction, driven by the logged current from rest at the first
sample), and the residuals are the measured angles minus the simulated ones, each
channel less its mean (the sensors' offsets, one per channel and log, projected out: a
variable projection) and divided by the channel's noise level. ``scipy.optimize
.least_squares`` (trust region reflective, bounds of
:meth:`~flexarm.identify.parameters.Parameters.bounds`, finite-difference Jacobian)
minimises their sum of squares from the starting estimate (:mod:`.start`) over growing
horizons (:data:`HORIZONS`, then the whole log; the break-away torque held at the Coulomb
friction's), then, the noise levels set to the residuals' RMS per channel (maximum
likelihood for white Gaussian noise of unknown level per channel), once more with every
parameter free.

The hub is fitted **with its stick–slip**: no sample is excluded, the simulated motor
sticks where the model's friction holds it. The output error is continuous in the
parameters but not smooth everywhere: where the hub only just sticks, a stick starts an
integration step earlier or later as a parameter changes. Forward differences of small
steps can then mislead the trust region; the final solve takes central differences of
:data:`DIFF_STEP` of each parameter's size and is restarted with steps
:data:`RESTART_FACTORS` times larger and smaller while that lowers the cost.

Uncertainty: the covariance of ``p`` at the solution is the sandwich ``(JᵀJ)⁻¹ S (JᵀJ)⁻¹``
(``J`` the Jacobian of the weighted, projected residuals — by central secants over one
standard deviation of each parameter, :data:`SECANT_PASSES` times from the solver's
Jacobian, so that the kinks below the estimate's own spread do not count —, ``S`` the
Newey–West estimate of the long-run covariance of the scores ``Jᵀe``,
:func:`_covariance`; Newey & West, Econometrica 55, 1987): for white noise the
usual ``s²(JᵀJ)⁻¹``, the Cramér–Rao bound to first order; residuals correlated in time
(the encoder's quantisation error is constant while the hub sticks; a beam with modes the
model lacks leaves coloured residuals) widen it. That is the covariance of the minimum of
the cost *smoothed* over the estimate's spread (the secants' cost). The stick–slip cost is
rough on that scale: the trust region can stop where the secant Gauss–Newton step is still
up to 3.6 standard deviations long, which no local covariance sees (longer Newey–West lags do not
help: over 8 seeds they leave the coverage as it is). So the fit takes up to
:data:`SMOOTHED_STEPS` such steps while they lower the cost, and the step left over, ``δ``
(the estimate's distance from the smoothed minimum, this realisation's error of the
optimiser), is added as ``δδᵀ``: the stated covariance is the mean-square error
``Σ + δδᵀ`` (variance plus squared bias, the bias estimated by ``δ``). Derived quantities
(masses, frequencies, the paper's matrices) get theirs by the delta method. It is the
spread of the estimate over repeated experiments *if the model's structure is right*
(docs/identification.md measures its coverage over seeds); it does not include the bias
of a model that lacks modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from ..errors import FlexarmValueError, ModelError, SimulationError
from ..model.arm import Arm, Maneuver
from .logs import Experiment
from .parameters import Parameters, parameter_names
from .replay import Replay
from .start import VISCOUS_RATE, ModalEstimate, starting_estimate

__all__ = ["Identification", "identify", "residuals", "DIFF_STEP"]

#: Step of the finite-difference Jacobian, relative to each parameter's size
#: (:func:`_difference_steps`). Not smaller: the output error with stick–slip friction is
#: rough on small scales (a stick that starts one integration step earlier), and a
#: Jacobian from steps of 1e-6 can leave the trust region stuck far from the minimum.
DIFF_STEP = 1e-4
#: The final fit is restarted with its finite-difference steps scaled by these while a
#: restart lowers the cost by more than :data:`RESTART_GAIN` (relative).
RESTART_FACTORS = (10.0, 0.1)
RESTART_GAIN = 1e-6
#: A solve stops when an iteration lowers the cost by less than this share (the cost is
#: half the sum of squared weighted residuals, about half their number: 1e-6 of it is a
#: hundredth or less, where one standard deviation of a parameter is 0.5).
FTOL = 1e-6
#: Evaluations of one least-squares solve at most.
MAX_EVALUATIONS = 400
#: Lags of the Newey–West covariance [samples] (0.77 s at 3 ms: the quantised encoder's
#: residual keeps a small correlation over the hub's sticks).
HAC_LAGS = 256
#: Passes of the secant covariance: the Jacobian by central secants over one standard
#: deviation of each parameter, the deviations from the previous pass.
SECANT_PASSES = 2
#: Gauss–Newton steps at most on the secant Jacobian after the solve (:func:`identify`),
#: and the step (in standard deviations of every parameter) below which they stop.
SMOOTHED_STEPS = 4
SMOOTHED_TOLERANCE = 0.05
#: The fit's growing horizons [s] (then the whole log): a short log's output error has
#: wider valleys (phase errors have less time to grow).
HORIZONS = (2.0, 4.0, 8.0)


def _difference_steps(vector: np.ndarray, n: int) -> np.ndarray:
    """``diff_step`` of ``scipy.optimize.least_squares`` (which steps by
    ``diff_step·max(1, |x|)``) giving each entry of :meth:`Parameters.vector` a step of
    :data:`DIFF_STEP` of its size: of the logarithms 1e-4 absolute (relative steps of the
    inertias and the Cholesky diagonal), of ``V`` ``DIFF_STEP·max(V, J·``
    :data:`~flexarm.identify.start.VISCOUS_RATE` ``)``, of ``CF`` and the break-away excess
    ``DIFF_STEP·CF``, of the Cholesky's off-diagonal entries ``DIFF_STEP`` times
    its row's diagonal, of ``ζ`` 1e-5 absolute."""
    rows, cols = np.tril_indices(n)
    size = np.ones(vector.size)
    friction = max(abs(vector[2]), 1e-6)
    size[1] = max(abs(vector[1]), math.exp(vector[0]) * VISCOUS_RATE)
    size[2] = size[3] = friction
    entries = slice(4 + n, 4 + n + rows.size)
    diagonal = np.exp(vector[entries][rows == cols])
    offdiagonal = np.where(rows == cols, 1.0, diagonal[rows])
    size[entries] = offdiagonal
    size[-1] = 0.1
    return DIFF_STEP * size / np.maximum(1.0, np.abs(vector))


def _motor_noise(experiments: list[Experiment]) -> float:
    """The motor sensor's noise: its step (an encoder count) over √12, at least 1e-6 rad."""
    steps = np.concatenate([np.abs(np.diff(e.motor)) for e in experiments])
    steps = steps[steps > 1e-12]
    return max(float(steps.min()) / math.sqrt(12.0) if steps.size else 0.0, 1e-6)


def _simulated(parameters: Parameters, experiment: Experiment, radii, torque_constant: float,
               current_limit: float) -> np.ndarray:
    arm = parameters.arm(radii=radii, torque_constant=torque_constant,
                         current_limit=current_limit)
    return Replay(arm, experiment.current, experiment.period,
                  motor_angle=float(experiment.motor[0])).angles


def residuals(parameters: Parameters, experiments: list[Experiment], *, radii,
              torque_constant: float, current_limit: float,
              noise: np.ndarray | None = None) -> list[np.ndarray]:
    """Per log, measured minus simulated angles (``θm``, then the masses), each channel
    less its mean, divided by ``noise`` (per channel; 1 if ``None``)."""
    out = []
    for experiment in experiments:
        measured = np.column_stack([experiment.motor, experiment.masses])
        error = measured - _simulated(parameters, experiment, radii, torque_constant,
                                      current_limit)
        error -= error.mean(axis=0)
        out.append(error if noise is None else error / noise)
    return out


def _covariance(jacobian: np.ndarray, residual: np.ndarray, lengths: list[int], channels: int,
                correction: float) -> np.ndarray:
    """The covariance of the estimate from the weighted residuals' ``jacobian`` and
    ``residual`` (rows sample by sample, channels within): the sandwich
    ``(JᵀJ)⁻¹ S (JᵀJ)⁻¹`` with ``S`` the Newey–West estimate of the scores' long-run
    covariance (scores ``g_k = Σ_c J_kc e_kc``, Bartlett weights over :data:`HAC_LAGS`
    samples), times ``correction`` (samples over degrees of freedom). For white residuals
    it is the usual ``s²(JᵀJ)⁻¹``; residuals correlated in time (a quantised encoder while
    the hub sticks, modes the model lacks) widen it as they should."""
    size = jacobian.shape[1]
    bread = np.linalg.pinv(jacobian.T @ jacobian)
    meat = np.zeros((size, size))
    start = 0
    for length in lengths:
        rows = slice(start, start + length * channels)
        scores = (jacobian[rows].reshape(length, channels, size)
                  * residual[rows].reshape(length, channels, 1)).sum(axis=1)
        meat += scores.T @ scores
        for lag in range(1, min(HAC_LAGS, length - 1) + 1):
            weight = 1.0 - lag / (HAC_LAGS + 1.0)
            product = scores[:-lag].T @ scores[lag:]
            meat += weight * (product + product.T)
        start += length * channels
    return correction * bread @ meat @ bread


def _secants(fun, vector: np.ndarray, columns: np.ndarray, spans: np.ndarray,
             low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The Jacobian of ``fun`` at ``vector`` in ``columns`` by central secants over
    ``± spans`` (clipped to the bounds, one-sided there)."""
    out = []
    for column, span in zip(columns, spans):
        up, down = vector.copy(), vector.copy()
        up[column] = min(vector[column] + span, high[column])
        down[column] = max(vector[column] - span, low[column])
        out.append((fun(up) - fun(down)) / (up[column] - down[column]))
    return np.column_stack(out)


def _rms_text(parts: list[np.ndarray]) -> str:
    """The residuals' RMS per channel, in mrad."""
    rms = np.sqrt(np.mean(np.vstack(parts) ** 2, axis=0))
    return ", ".join(f"{value * 1e3:.3g}" for value in rms) + " mrad"


@dataclass(frozen=True, eq=False)
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    parameters
        The fitted :class:`~flexarm.identify.parameters.Parameters`.
    covariance
        Covariance of :meth:`Parameters.vector` (see the module notes).
    start
        The starting estimate, and ``modal`` the modes it started from.
    arm
        The identified arm (``radii``, ``torque_constant``, ``current_limit`` as given).
    offsets
        Per log, the fitted offset of each channel (``θm``, then the masses) [rad]: the
        mean of measured minus simulated (for the motor, its encoder's zero against the
        first sample's reading).
    noise
        RMS residual per channel over all logs [rad].
    evaluations
        Replays of the logs the least squares made (per log).
    names, at_bound
        The names of the vector's entries, and which ended at a bound (not estimated:
        no variance; e.g. the break-away torque at the Coulomb friction's, ``ζ = 0``).
    """

    parameters: Parameters
    covariance: np.ndarray
    start: Parameters
    modal: ModalEstimate
    arm: Arm
    radii: np.ndarray
    torque_constant: float
    current_limit: float
    offsets: list
    noise: np.ndarray
    evaluations: int
    samples: int
    names: list = field(default_factory=list)
    at_bound: np.ndarray | None = None

    @property
    def standard_deviations(self) -> np.ndarray:
        """Standard deviations of :meth:`Parameters.vector`."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    def derived(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Quantities of the arm with their standard deviations (delta method):
        ``{name: (value, std)}`` for ``inertia``, ``viscous_friction``,
        ``coulomb_friction``, ``static_friction``, ``masses``, ``tip_mass``,
        ``natural_frequencies``, ``damping``, ``stiffness`` (``EI·A``), ``input``
        (``EI·B``), ``coupling`` (``H``) and ``coupling_motor`` (``h_{n+1}``)."""
        n = self.parameters.n
        radii = self.radii

        def quantities(vector):
            p = Parameters.from_vector(vector, n)
            stiffness = -p.lump_stiffness / (radii**2)[:, None]
            coupling = -p.lump_stiffness.sum(axis=0)
            masses = p.lump_inertia / radii**2
            return {"inertia": np.array([p.inertia]),
                    "viscous_friction": np.array([p.viscous_friction]),
                    "coulomb_friction": np.array([p.coulomb_friction]),
                    "static_friction": np.array([p.coulomb_friction + p.static_excess]),
                    "masses": masses, "tip_mass": masses[-1:],
                    "natural_frequencies": p.natural_frequencies(),
                    "damping": np.array([p.damping]),
                    "stiffness": stiffness.ravel(), "input": -stiffness.sum(axis=1),
                    "coupling": coupling, "coupling_motor": np.array([-coupling.sum()])}

        vector = self.parameters.vector()
        values = quantities(vector)
        sigma = self.standard_deviations
        gradients = {name: np.zeros((value.size, vector.size)) for name, value in values.items()}
        for k in range(vector.size):
            step = 1e-6 * max(abs(vector[k]), sigma[k], 1e-12)
            up, down = vector.copy(), vector.copy()
            up[k] += step
            down[k] -= step
            high, low = quantities(up), quantities(down)
            for name in values:
                gradients[name][:, k] = (high[name] - low[name]) / (2 * step)
        out = {}
        for name, value in values.items():
            g = gradients[name]
            std = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", g, self.covariance, g), 0.0))
            shape = (n, n) if name == "stiffness" else value.shape
            out[name] = (value.reshape(shape), std.reshape(shape))
        return out


def identify(experiments: list[Experiment], *, radii, torque_constant: float,
             current_limit: float, band: tuple[float, float], name: str = "identified arm",
             maneuver: Maneuver | None = None, progress=None) -> Identification:
    """Fit the model (1)–(3) to the ``experiments`` (module notes).

    Parameters
    ----------
    experiments
        The checked logs (:func:`~flexarm.identify.logs.read_experiments`), all of the
        same number of masses and period.
    radii
        The masses' radii [m], ascending, the tip last (the data give ``m_i x_i²``).
    torque_constant
        ``K`` [N·m/A] (the data give torques in units of ``K``).
    current_limit
        The amplifier's limit [A] of the arm written (the logs stay below it).
    band
        The band the logs excite [rad/s]: the modes are looked for there.
    name, maneuver
        Of the identified arm.
    progress
        ``progress(index, total, label)`` called as the work proceeds, or ``None``.

    Raises
    ------
    FlexarmValueError
        If the logs do not determine the model (no modes found, no motion of the hub,
        or the fit leaves a model the arm's constructors refuse).
    """
    radii = np.asarray(radii, dtype=float)
    n = experiments[0].n
    if radii.shape != (n,) or np.any(radii <= 0) or np.any(np.diff(radii) <= 0):
        raise FlexarmValueError(f"--radii: expected {n} increasing radii > 0 (one per mass "
                                f"column of the logs), got {radii.tolist()}")
    length = max(e.t[-1] - e.t[0] for e in experiments)
    horizons = [h for h in HORIZONS if h < length] + [length]
    total = 4 + len(horizons)

    def step(index: int, label: str) -> None:
        if progress is not None:
            progress(index, total, label)

    step(0, "starting estimate: scanning the modes")
    start, modal = starting_estimate(experiments, torque_constant=torque_constant, band=band)
    step(1, "starting estimate: modes at " + ", ".join(f"{w:.4g}" for w in modal.omega)
         + " rad/s")
    noise = np.concatenate([[_motor_noise(experiments)], np.maximum(modal.noise, 1e-7)])
    low, high = Parameters.bounds(n)
    options = dict(radii=radii, torque_constant=torque_constant, current_limit=current_limit)
    size = sum(len(e) for e in experiments) * (n + 1)
    evaluations = 0

    steps = _difference_steps(start.vector(), n)

    def solve(make, x0, lower, upper, noise, logs, diff_step, jac="2-point"):
        """least_squares of the weighted residuals of ``make(v)`` (a Parameters)."""
        nonlocal evaluations
        count = sum(len(e) for e in logs) * (n + 1)

        def fun(v):
            try:
                parts = residuals(make(v), logs, noise=noise, **options)
            except (ModelError, SimulationError):   # a model the arm or the plant refuses
                return np.full(count, 1e6)           # (a trust-region excursion)
            return np.concatenate([p.ravel() for p in parts])

        solution = scipy.optimize.least_squares(
            fun, np.clip(x0, lower, upper), bounds=(lower, upper), x_scale="jac",
            method="trf", jac=jac, diff_step=diff_step, max_nfev=MAX_EVALUATIONS, xtol=1e-10,
            ftol=FTOL)
        evaluations += solution.nfev + solution.njev * x0.size * (2 if jac == "3-point" else 1)

        return solution

    vector = start.vector()
    fixed = vector.copy()
    free = np.ones(vector.size, dtype=bool)
    free[3] = False                      # the static friction's excess: last
    for stage, horizon in enumerate(horizons):
        logs = [e.prefix(horizon) for e in experiments]

        def partial(v):
            full = fixed.copy()
            full[free] = v
            return Parameters.from_vector(full, n)

        solution = solve(partial, vector[free], low[free], high[free], noise, logs, steps[free])
        vector[free] = solution.x
        fixed = vector.copy()
        step(2 + stage, f"fit over the first {horizon:.3g} s: residual RMS "
             + _rms_text(residuals(partial(solution.x), logs, **options)))
    # the noise levels from the residuals, then everything (the break-away torque too)
    parts = residuals(Parameters.from_vector(vector, n), experiments, **options)
    noise = np.maximum(np.sqrt(np.mean(np.vstack(parts) ** 2, axis=0)), 1e-9)
    def every(v):
        return Parameters.from_vector(v, n)

    solution = solve(every, vector, low, high, noise, experiments, steps, jac="3-point")
    # the trust region can stall where the rough output error misleads the Jacobian
    # (central differences, above, do so less than forward ones): restart it with steps
    # RESTART_FACTORS times larger or smaller while that lowers the cost, then once more
    # with the steps of the fit (its Jacobian gives the covariance)
    best = solution
    improved = True
    while improved:
        improved = False
        for factor in RESTART_FACTORS:
            trial = solve(every, best.x, low, high, noise, experiments, steps * factor)
            if trial.cost < best.cost * (1.0 - RESTART_GAIN):
                best, improved = trial, True
    if best is not solution:   # (trust region steps only lower the cost: no worse than best)
        solution = solve(every, best.x, low, high, noise, experiments, steps, jac="3-point")
    vector = solution.x
    parts = residuals(Parameters.from_vector(vector, n), experiments, **options)
    step(2 + len(horizons), "fit of every parameter, each channel weighted by its noise: "
         "residual RMS " + _rms_text(parts))
    # parameters held at a bound (the break-away torque at the Coulomb friction's, an
    # undamped beam's ζ = 0) are not estimated: exactly the bound, no variance
    active = solution.active_mask != 0
    vector = np.where(solution.active_mask < 0, low, np.where(solution.active_mask > 0, high,
                                                               vector))
    parameters = Parameters.from_vector(vector, n)
    dof = size - int(np.sum(~active)) - (n + 1) * len(experiments)
    lengths = [len(e) for e in experiments]
    free = ~active
    jacobian = solution.jac[:, free]
    block = _covariance(jacobian, solution.fun, lengths, n + 1, size / max(dof, 1))
    # the sensitivities over one standard deviation rather than at a point: secants
    # smooth the kinks of the cost at the scale of the estimate's spread
    def weighted(v):
        return np.concatenate([p.ravel() for p in residuals(
            Parameters.from_vector(v, n), experiments, noise=noise, **options)])

    base = steps * np.maximum(1.0, np.abs(vector))
    residual = solution.fun
    correction = size / max(dof, 1)

    def secant_covariance(vector, block, residual):
        spread = np.maximum(np.sqrt(np.maximum(np.diag(block), 0.0)), base[free])
        jacobian = _secants(weighted, vector, np.flatnonzero(free), spread, low, high)
        return jacobian, spread, _covariance(jacobian, residual, lengths, n + 1, correction)

    for _ in range(SECANT_PASSES):
        jacobian, spread, block = secant_covariance(vector, block, residual)
    # the trust region, misled by the rough cost, can stop short of the minimum by more
    # than the estimate's spread: Gauss–Newton steps on the secant Jacobian (the cost
    # smoothed over that spread) while they lower the cost
    for _ in range(SMOOTHED_STEPS):
        shift = spread * np.linalg.lstsq(jacobian * spread, -residual, rcond=None)[0]
        trial = vector.copy()
        trial[free] = np.clip(vector[free] + shift, low[free], high[free])
        try:
            candidate = weighted(trial)
        except (ModelError, SimulationError):
            break
        if candidate @ candidate >= residual @ residual:
            break
        vector, residual = trial, candidate
        jacobian, spread, block = secant_covariance(vector, block, residual)
        if np.all(np.abs(shift) < SMOOTHED_TOLERANCE * np.sqrt(np.maximum(np.diag(block), 0))):
            break
    # what is left of the step: the estimate's distance from the smoothed cost's minimum,
    # an error of this realisation the local covariance does not see (its mean square
    # is added: the stated deviation is a root-mean-square error)
    shift = spread * np.linalg.lstsq(jacobian * spread, -residual, rcond=None)[0]
    shift = np.clip(vector[free] + shift, low[free], high[free]) - vector[free]
    block = block + np.outer(shift, shift)
    parameters = Parameters.from_vector(vector, n)
    parts = residuals(parameters, experiments, **options)
    covariance = np.zeros((vector.size, vector.size))
    covariance[np.ix_(free, free)] = block
    offsets = []
    for experiment in experiments:
        measured = np.column_stack([experiment.motor, experiment.masses])
        offsets.append((measured - _simulated(parameters, experiment, **options)).mean(axis=0))
    try:
        arm = parameters.arm(radii=radii, torque_constant=torque_constant,
                             current_limit=current_limit, name=name, maneuver=maneuver)
    except ModelError as exc:
        raise FlexarmValueError(f"identification: the fitted model is not a valid arm ({exc})") \
            from None
    step(total - 1, "done")
    return Identification(parameters=parameters, covariance=covariance, start=start,
                          modal=modal, arm=arm, radii=radii, torque_constant=torque_constant,
                          current_limit=current_limit, offsets=offsets,
                          noise=np.sqrt(np.mean(np.vstack(parts) ** 2, axis=0)),
                          evaluations=evaluations, samples=size, names=parameter_names(n),
                          at_bound=active)
