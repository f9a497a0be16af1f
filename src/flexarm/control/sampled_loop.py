"""Exact linear model of the sampled-data loop, for analysis.

The design models of the paper assume an ideal inner loop (``θm = θmr``) and continuous
time. The loop that runs has the inner loop of Fig. 3 at ``T`` with its one-sample
computational delay, the outer loop at ``R·T`` holding ``θmr``, and velocities by the
backward difference (17). This module builds that loop as a linear periodic system —
motor (2) with its coupling torque (3), beam (1), the coupling compensation of (4)
computed from the sampled angles and applied one sample later, no Coulomb friction —
exactly what the simulator integrates for a frictionless motor, exact sensors and no
saturation. It returns the closed-loop poles: the eigenvalues ``μ`` of the monodromy
matrix over one outer period, as equivalent continuous poles ``ln(μ)/(R·T)``.

Used to show how far the sampled loop is from the design (e.g. the two-mass LQR's
secondary pair) and to scan payloads for stability.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.linalg

from ..errors import DesignError
from ..model.arm import Arm

#: Slowest real part [1/s] the loop that runs must reach, by default, before the LQR of
#: (13)-(14) is kept as it is (``feedback="auto"``), and the observer-fed return and
#: hold are used (:meth:`GeneralSchemeLoop.observer_poles`): a pole slower than ``-1/s``
#: decays by less than ``e`` per second, so a hold of a few seconds does not show it
#: settle.
STABILITY_MARGIN = 1.0

__all__ = ["GeneralSchemeLoop", "general_scheme_matrices", "general_scheme_poles",
           "minimum_phase_scheme_matrices", "minimum_phase_scheme_poles", "current_noise_gain",
           "general_scheme_noise_gain",
           "tune_on_sampled_loop", "lqr_on_sampled_loop"]


def _plant(arm: Arm, period: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of x = (θm, ωm, Θ, Θ') driven by the current (with coupling):
    :meth:`~flexarm.model.arm.Arm.plant_matrices` held over ``period``."""
    f, g = arm.plant_matrices()
    size = f.shape[0]
    big = np.zeros((size + 1, size + 1))
    big[:size, :size], big[:size, size] = f, g
    e = scipy.linalg.expm(big * period)
    return e[:size, :size], e[:size, size]


def _continuous(mu: np.ndarray, period: float) -> np.ndarray:
    mu = mu[np.abs(mu) > 1e-300]
    return np.log(mu.astype(complex)) / period


def _compensation(model: Arm, size: int, angles: np.ndarray | None = None,
                  motor: np.ndarray | None = None) -> np.ndarray:
    """Row of the coupling compensation current ``(H Θ_p + h θm)/K`` of (4) (model
    values) on a state of ``size``: the measured angles ``Θ_p = angles·z`` and
    ``θm = motor·z`` (rows of ``size``; default the model's own ``θm = z[0]`` and
    ``Θ = z[2:2+n]``)."""
    if motor is None:
        motor = np.zeros(size)
        motor[0] = 1.0
    if angles is None:
        angles = np.zeros((model.n, size))
        angles[:, 2:2 + model.n] = np.eye(model.n)
    return (model.beam.coupling_motor * motor + model.beam.coupling @ angles) / model.motor.torque_constant


def _outputs(plant) -> np.ndarray:
    """``(n + 1) × (2n + 2)`` rows giving ``θm`` and the ``n`` mass angles from the plant's
    state: for an :class:`~flexarm.model.arm.Arm` its own coordinates, for a
    :class:`~flexarm.model.reduction.ModalPlant` its ``outputs``."""
    rows = getattr(plant, "outputs", None)
    if rows is not None:
        return np.asarray(rows)
    n = plant.n
    rows = np.zeros((n + 1, 2 * n + 2))
    rows[0, 0] = 1.0
    rows[1:, 2:2 + n] = np.eye(n)
    return rows


class GeneralSchemeLoop:
    """The general scheme's hold/return loop on one plant, for any feedback gains.

    Only the outer update depends on the gains ``Λ``, and only through the held
    reference ``θmr``, which enters three rows (the current command, ``w`` and ``θmr``
    itself) linearly: the update matrix is ``U₀ + e vᵀ(Λ)`` and the monodromy over one
    outer period ``H^{R−1}(U₀ + e vᵀ(Λ))`` a rank-one update of a matrix computed once.
    Evaluating the poles for new gains is then one eigenvalue problem (no matrix
    exponential, no products), which is what makes tuning and payload scans cheap.

    Parameters are those of :func:`general_scheme_matrices` (without the gains).
    """

    def __init__(self, arm, *, design, outer_ratio: int = 2, model: Arm | None = None,
                 measurement=None) -> None:
        model = arm if model is None else model
        outputs = _outputs(arm)
        n = outputs.shape[0] - 1
        c = np.eye(n) if measurement is None else np.asarray(measurement, dtype=float)
        k = c.shape[0]
        T = design.period
        phi, gamma = _plant(arm, T)
        nx = phi.shape[0]
        ip, it, iw, ir, io = nx, nx + 1, nx + 2, nx + 3, nx + 4
        size = io + k
        motor = np.zeros(size)
        motor[:nx] = outputs[0]
        angles = np.zeros((k, size))      # Θ_p = C Θ from the state
        angles[:, :nx] = c @ outputs[1:]
        compensation = _compensation(model, size, angles, motor)

        def step(update: bool) -> np.ndarray:
            theta_r = np.zeros(size)
            if not update:
                theta_r[ir] = 1.0     # θmr held; at an update it is v(Λ)·z (added below)
            theta_m = motor.copy()
            w = theta_r - design.b0 * theta_m
            w[it] -= design.b1
            i_cmd = design.a0 * w + compensation
            i_cmd[iw] += design.a1
            m = np.zeros((size, size))
            m[:nx, :nx] = phi
            m[:nx, ip] = gamma          # the pending current acts during this sample
            m[ip] = i_cmd               # the new command waits one sample
            m[it] = theta_m
            m[iw] = w
            m[ir] = theta_r
            if update:
                m[io:io + k] = angles
            else:
                m[io:io + k, io:io + k] = np.eye(k)
            return m

        self.base_update, self.hold = step(True), step(False)
        self.direction = np.zeros(size)         # e: the rows θmr enters
        self.direction[[ip, iw, ir]] = design.a0, 1.0, 1.0
        power = None                            # H^{R-1} (None: R = 1, the identity)
        for _ in range(outer_ratio - 1):
            power = self.hold if power is None else self.hold @ power
        self._base = self.base_update if power is None else power @ self.base_update
        self._column = self.direction if power is None else power @ self.direction
        self._angles, self._k, self._io = angles, k, io
        self._motor, self._pending = motor, ip
        self._outer_ratio = outer_ratio
        self._outer_period = outer_ratio * T
        self._size = size

    def reference_row(self, gains) -> np.ndarray:
        """``v(Λ)``: ``θmr = v·z = −Λ1 Θ_p[k] − Λ2 (Θ_p[k] − Θ_p[k−R])/(R T)``."""
        lam = np.asarray(gains, dtype=float).ravel()
        k, io, To = self._k, self._io, self._outer_period
        l1, l2 = lam[:k], lam[k:]
        row = (-l1 - l2 / To) @ self._angles
        row[io:io + k] += l2 / To
        return row

    def matrices(self, gains) -> tuple[np.ndarray, np.ndarray]:
        """The step matrices ``(with outer update, without)`` for ``gains``."""
        return self.base_update + np.outer(self.direction, self.reference_row(gains)), self.hold

    def poles(self, gains) -> np.ndarray:
        """Equivalent continuous poles [1/s] of the loop with ``gains``."""
        monodromy = self._base + np.outer(self._column, self.reference_row(gains))
        return _continuous(np.linalg.eigvals(monodromy), self._outer_period)

    def modes(self, gains) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(poles, vectors, outputs)`` of the loop with ``gains``: its equivalent
        continuous poles [1/s], the monodromy's eigenvectors (columns, over ``z`` at an
        outer sample) and the rows giving the measured angles ``(θm, Θ_p)`` from ``z``."""
        monodromy = self._base + np.outer(self._column, self.reference_row(gains))
        mu, vectors = np.linalg.eig(monodromy)
        keep = np.abs(mu) > 1e-300
        return (np.log(mu[keep].astype(complex)) / self._outer_period, vectors[:, keep],
                np.vstack([self._motor, self._angles]))

    def observer_poles(self, gains, observer) -> np.ndarray:
        """Equivalent continuous poles [1/s] of the loop whose feedback (13) acts on an
        observer's state instead of the measured angles and (17): ``θmr = −Λ1 Θ̂ − Λ2 Θ̂'``
        at outer samples, where ``x̂ = (θ̂m, ω̂m, Θ̂, Θ̂')`` of the controller's (design)
        model is updated every inner sample as
        :func:`~flexarm.control.replanning.observer_update` does it —
        ``x̂_{k+1} = M (x̂_k, i_k, θm_{k+1}, Θ_p,k+1)`` with the current applied over the
        sample and the angles measured at its end (the adaptive general scheme's return
        and hold once retuned).

        ``observer``: the map ``M`` of :func:`~flexarm.control.replanning.observer_map`
        for a model with ``k`` measured angles (``2k + 2`` states). The plant, the inner
        loop and the coupling compensation are this loop's; the observer's state is
        appended to ``z``."""
        m_o = np.asarray(observer, dtype=float)
        k, size = self._k, self._size
        n_o = 2 * k + 2
        if m_o.shape != (n_o, n_o + k + 2):
            raise DesignError(f"observer: expected the map of a model with {k} measured angles, "
                              f"shape ({n_o}, {n_o + k + 2}), got shape {m_o.shape}")
        outputs = np.vstack([self._motor, self._angles])          # y = (θm, Θ_p) from z
        total = size + n_o

        def with_observer(m: np.ndarray) -> np.ndarray:
            out = np.zeros((total, total))
            out[:size, :size] = m
            out[size:, size:] = m_o[:, :n_o]
            out[size:, self._pending] += m_o[:, n_o]          # the current applied over the sample
            out[size:, :size] += m_o[:, n_o + 1:] @ (outputs @ m)   # the angles measured at its end
            return out

        lam = np.asarray(gains, dtype=float).ravel()
        row = np.zeros(total)
        row[size + 2:size + 2 + k] = -lam[:k]
        row[size + 2 + k:size + 2 + 2 * k] = -lam[k:]
        direction = np.concatenate([self.direction, np.zeros(n_o)])
        monodromy = with_observer(self.base_update) + np.outer(direction, row)
        hold = with_observer(self.hold)
        for _ in range(self._outer_ratio - 1):
            monodromy = hold @ monodromy
        return _continuous(np.linalg.eigvals(monodromy), self._outer_period)


def general_scheme_matrices(arm: Arm, gains, *, design, outer_ratio: int = 2,
                            model: Arm | None = None,
                            measurement=None) -> tuple[np.ndarray, np.ndarray]:
    """The step matrices ``(with outer update, without)`` of the augmented state
    ``z = (x, pending current, θm[k−1], w[k−1], θmr held, Θ_p at the last outer sample)``.

    ``arm`` is the plant; ``model`` (default ``arm``) supplies the coupling compensation.
    ``measurement``: ``C`` (``k × n``), the controller measures ``Θ_p = C Θ`` of the
    plant's ``n`` mass angles and its ``gains`` act on those (a controller designed on a
    ``k``-mass reduced model, :mod:`flexarm.model.reduction`); default ``I``.
    """
    return GeneralSchemeLoop(arm, design=design, outer_ratio=outer_ratio, model=model,
                             measurement=measurement).matrices(gains)


def general_scheme_poles(arm: Arm, gains, *, design, outer_ratio: int = 2,
                         model: Arm | None = None, measurement=None) -> np.ndarray:
    """Closed-loop poles of the general scheme's hold/return loop (regulation to rest).

    ``θmr = −Λ1 Θ[k] − Λ2 (Θ[k] − Θ[k−R])/(R T)`` at outer samples, held between them;
    the inner loop ``i = A(z)(θmr − B(z) θm) + i_c`` with one-sample delay; the motor
    and beam of ``arm`` (the *actual* arm). ``model`` and ``measurement``: a controller
    designed on a reduced model, see :func:`general_scheme_matrices`.
    """
    return GeneralSchemeLoop(arm, design=design, outer_ratio=outer_ratio, model=model,
                             measurement=measurement).poles(gains)


def general_scheme_noise_gain(arm: Arm, gains, *, design, outer_ratio: int = 2) -> float:
    """Standard deviation of the amplifier current [A] per rad of white noise on each
    measured mass angle, in steady state on the general scheme's sampled loop
    (:func:`general_scheme_matrices`: linear, no saturation, no friction); ``inf`` if that
    loop is unstable.

    The measured angles enter only the controller's rows of the step matrices (the
    feedback, the stored outer sample, the coupling compensation), so those columns are
    the noise input. The covariance is periodic over the outer period: ``X = Φ X Φᵀ + Q``
    at its start (discrete Lyapunov equation), propagated through the period; the
    result is the current's variance averaged over it."""
    n = arm.n
    nx = 2 * n + 2
    update, hold = general_scheme_matrices(arm, gains, design=design, outer_ratio=outer_ratio)
    steps = [update] + [hold] * (outer_ratio - 1)
    size = update.shape[0]
    inputs = []
    for m in steps:
        g = np.zeros((size, n))
        g[nx:] = m[nx:, 2:2 + n]
        inputs.append(g)
    phi, q = np.eye(size), np.zeros((size, size))
    for m, g in zip(steps, inputs):
        phi, q = m @ phi, m @ q @ m.T + g @ g.T
    if np.max(np.abs(np.linalg.eigvals(phi))) >= 1.0:
        return math.inf
    x = _lyapunov(phi, q)
    variances = []
    for m, g in zip(steps, inputs):
        x = m @ x @ m.T + g @ g.T
        variances.append(x[nx, nx])   # the pending current, applied during the next sample
    return float(math.sqrt(max(float(np.mean(variances)), 0.0)))


def _lyapunov(m: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``X = M X Mᵀ + Q`` for a stable ``M``, checked (the matrices mix angles and
    currents, so scipy's conditioning warning is expected and the residual decides)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        x = scipy.linalg.solve_discrete_lyapunov(m, q)
    residual = np.max(np.abs(m @ x @ m.T + q - x))
    if not residual <= 1e-8 * max(np.max(np.abs(x)), 1.0):
        raise FloatingPointError(f"noise gain: the Lyapunov equation was solved to "
                                 f"{residual:.3g} only")
    return x


def minimum_phase_scheme_matrices(arm: Arm, *, design, gc_filter, gain: float,
                                  filter_alpha: float | None = None
                                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The step of the minimum-phase scheme (law (7), Fig. 4) regulating to rest, with
    white noise on the measured mass angles: ``z[k+1] = M z[k] + G ν[k]``.

    ``z = (x, pending current, θm[k−1], w[k−1], Gc states, filtered Θ)``; ``ν`` the noise
    of the ``n`` measured mass angles. ``θmr = (gain·Gc(z)(−θ̃n) − EI·C_n A Θ̃)/(EI·C_n B)``
    with ``Θ̃`` the measured angles, low-pass filtered when ``filter_alpha`` is given
    (``e^{−ω_c T}`` of :mod:`~flexarm.control.measurement_filter`; the coupling
    compensation of (4) then uses the filtered angles too, as the controller does).
    Returns ``(M, G, c)``: ``c`` is the row of the current the amplifier applies.
    """
    n = arm.n
    T = design.period
    phi, gamma = _plant(arm, T)
    nx = 2 * n + 2
    b_coef, a_coef = gc_filter.b, gc_filter.a
    order = b_coef.size - 1
    ip, it, iw, ig = nx, nx + 1, nx + 2, nx + 3
    i_f = ig + order
    size = i_f + (n if filter_alpha is not None else 0)
    # rows over (z, ν): what the controller uses for the mass angles
    used = np.zeros((n, size + n))
    for i in range(n):
        if filter_alpha is None:
            used[i, 2 + i] = used[i, size + i] = 1.0
        else:
            used[i, i_f + i] = filter_alpha
            used[i, 2 + i] = used[i, size + i] = 1.0 - filter_alpha
    row_a = np.array(arm.beam.stiffness[-1])  # nominal structure: EI·A, EI·B are mass-free
    row_b = float(arm.beam.input[-1])
    # Gc in direct form II transposed on u = −θ̃n: y = b0 u + s0; s_i' = s_{i+1} + b_{i+1} u − a_{i+1} y
    u = -used[n - 1]
    y = b_coef[0] * u
    if order:
        y[ig] += 1.0
    theta_r = gain * y / row_b - row_a @ used / row_b
    theta_m = np.zeros(size + n)
    theta_m[0] = 1.0
    w = theta_r - design.b0 * theta_m
    w[it] -= design.b1
    compensation = _compensation(arm, size + n)
    i_cmd = design.a0 * w + compensation[0] * theta_m + compensation[2:2 + n] @ used
    i_cmd[iw] += design.a1
    full = np.zeros((size, size + n))
    full[:nx, :nx] = phi
    full[:nx, ip] = gamma
    full[ip] = i_cmd
    full[it] = theta_m
    full[iw] = w
    for i in range(order):
        row = b_coef[i + 1] * u - a_coef[i + 1] * y
        if i + 1 < order:
            row[ig + i + 1] += 1.0
        full[ig + i] = row
    if filter_alpha is not None:
        full[i_f:i_f + n] = used
    current = np.zeros(size)
    current[ip] = 1.0
    return full[:, :size], full[:, size:], current


def minimum_phase_scheme_poles(arm: Arm, *, design, gc_filter, gain: float,
                               filter_alpha: float | None = None) -> np.ndarray:
    """Closed-loop poles of the minimum-phase scheme (law (7), Fig. 4) regulating to rest
    (:func:`minimum_phase_scheme_matrices`); ``gain`` is ``m̂_n``."""
    m, _, _ = minimum_phase_scheme_matrices(arm, design=design, gc_filter=gc_filter, gain=gain,
                                            filter_alpha=filter_alpha)
    return _continuous(np.linalg.eigvals(m), design.period)


def current_noise_gain(arm: Arm, *, design, gc_filter, gain: float,
                       filter_alpha: float | None = None) -> float:
    """Standard deviation of the amplifier current [A] per rad of white noise on each
    measured mass angle, in steady state on the minimum-phase loop (linear: no
    saturation, no friction); ``inf`` if that loop is unstable.

    The variance is ``c X cᵀ`` with ``X = M X Mᵀ + G Gᵀ`` (discrete Lyapunov equation)."""
    m, g, c = minimum_phase_scheme_matrices(arm, design=design, gc_filter=gc_filter, gain=gain,
                                            filter_alpha=filter_alpha)
    if np.max(np.abs(np.linalg.eigvals(m))) >= 1.0:
        return math.inf
    x = _lyapunov(m, g @ g.T)
    return float(math.sqrt(max(c @ x @ c, 0.0)))


def tune_on_sampled_loop(arm: Arm, gains, *, design, target_poles, outer_ratio: int = 2,
                         max_evaluations: int = 4000, plant: Arm | None = None,
                         measurement=None, margin: float = 0.0) -> np.ndarray:
    """Feedback gains ``Λ`` whose *sampled* loop has its slowest ``2n`` poles near
    ``target_poles`` (typically the LQR design's, computed for an ideal inner loop).

    Minimises ``Σ (|p − p*|/|p*|)²`` over optimally paired poles, plus a penalty on any
    pole slower than the slowest target, by Nelder–Mead from ``gains`` (deterministic).
    When the loop that runs with ``gains`` is unstable (LQR gains of a many-mass arm,
    whose fast modes the sampled loop cannot follow), the search first moves the gains
    to a stable loop: Nelder–Mead (adaptive to the dimension) on the slowest real part,
    stopped as soon as it reaches the slowest target; the pole matching starts there.
    Costs 0.2–1 s for n = 2–3: a design-time or once-per-payload computation, not one
    for every sample.

    ``plant`` and ``measurement``: tune a controller designed on the reduced model
    ``arm`` on the loop it runs on ``plant`` (more modes), measuring ``Θ_p = C Θ``
    (:func:`general_scheme_matrices`): the spillover of the modes ``arm`` lacks is then
    part of the poles tuned.

    ``margin`` [1/s]: if the matched gains leave a pole at ``Re > −margin``, the search
    goes on from them on the slowest real part (as when starting from an unstable loop)
    and keeps what it finds if that is faster. The default 0 keeps the matched gains of
    any stable loop.
    """
    from ..adapt.retune import pole_deviation
    import scipy.optimize

    n = arm.n
    target = np.asarray(target_poles, dtype=complex)
    slowest_target = float(target.real.max())
    loop = (GeneralSchemeLoop(arm, design=design, outer_ratio=outer_ratio) if plant is None else
            GeneralSchemeLoop(plant, design=design, outer_ratio=outer_ratio, model=arm,
                              measurement=measurement))
    poles_of = loop.poles

    def cost(values: np.ndarray) -> float:
        poles = poles_of(values)
        slow = poles[np.argsort(-poles.real)][:2 * n]
        deviation = pole_deviation(slow, target)
        return float(np.sum(deviation**2)) + 10.0 * max(0.0, float(poles.real.max()) - slowest_target)

    start = np.asarray(gains, dtype=float).ravel()
    origin = start
    if poles_of(start).real.max() >= 0.0:
        start = _stabilised(poles_of, start, slowest_target, max_evaluations)
    result = scipy.optimize.minimize(cost, start, method="Nelder-Mead",
                                     options={"maxfev": max_evaluations, "xatol": 1e-7,
                                              "fatol": 1e-12})
    best = result.x if result.fun <= cost(start) else start
    if start is not origin and poles_of(best).real.max() >= 0.0:
        best = start
    if poles_of(best).real.max() > -margin:
        # the matching ended with too slow a pole: move on towards a faster loop
        alternative = _stabilised(poles_of, np.asarray(best, dtype=float), slowest_target,
                                  max_evaluations)
        if poles_of(alternative).real.max() < poles_of(best).real.max():
            best = alternative
    return np.asarray(best, dtype=float)


def _stein_pair(a: np.ndarray, w: np.ndarray, q: np.ndarray):
    """``(X, P)`` with ``X = A X Aᵀ + W`` and ``P = Aᵀ P A + Q`` by doubling
    (``X = Σ A^k W A^kᵀ`` summed over ``2^j`` terms with ``A^{2^j}``: a few dozen matrix
    products, no eigenvalue problem), or ``None`` if the sums do not converge in 64
    doublings — ``A`` is not stable (spectral radius ``≥ 1``, or within about 1e-15
    of it)."""
    x, p, power = w.copy(), q.copy(), a
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(64):
            dx = power @ x @ power.T
            dp = power.T @ p @ power
            x += dx
            p += dp
            step = max(np.abs(dx).max() / np.abs(x).max(), np.abs(dp).max() / np.abs(p).max())
            if not step <= 1e-16:          # also false for inf and nan
                if not math.isfinite(step):
                    return None
                power = power @ power
                continue
            return x, p
    return None


def _stabilised(poles_of, start: np.ndarray, goal: float, max_evaluations: int) -> np.ndarray:
    """Gains near ``start`` whose slowest pole is at ``Re ≤ goal`` if the search finds
    them (else the most stable gains it found): Nelder–Mead on the slowest real part."""
    import scipy.optimize

    best = {"x": start, "value": float(poles_of(start).real.max())}

    def abscissa(values: np.ndarray) -> float:
        value = float(poles_of(values).real.max())
        if value < best["value"]:
            best["x"], best["value"] = np.array(values), value
        return value

    def stop(intermediate) -> None:
        if best["value"] <= goal:
            raise StopIteration

    scipy.optimize.minimize(abscissa, start, method="Nelder-Mead", callback=stop,
                            options={"maxfev": max_evaluations, "adaptive": True})
    return best["x"]


def lqr_on_sampled_loop(arm: Arm, gains, *, design, state_weight, input_weight: float,
                        outer_ratio: int = 2, plant=None, measurement=None, margin: float = 1.0,
                        max_stages: int = 40) -> np.ndarray:
    """Feedback gains ``Λ`` minimising the LQR cost (13) *on the loop that runs*, with a
    prescribed degree of stability ``margin`` [1/s], by continuation from the LQR gains
    ``gains`` (deterministic; a smooth problem solved to tight tolerance, so the gains
    depend continuously on the plant and converge as a beam's lumps grow).

    The loop is :class:`GeneralSchemeLoop` on ``plant`` (default ``arm``) measured by
    ``measurement``, its outer-period map ``z ← M(Λ) z`` (``M`` affine in ``Λ``). The cost

        J_α(Λ) = Σ_j e^{2αjR T} z_jᵀ Q z_j,   Q = R T (Sᵀ R1 S + R2 mᵀ m),

    with ``S z = (Θ_p, Θ_p')`` the measured angles and their rates (the design model's
    state of (14)), ``m z = θm`` (its input) and ``R1 = state_weight``, ``R2 =
    input_weight``, summed from a unit impulse of motor torque (``z_0`` the plant's input
    column: every mode the hub drives is excited), is ``tr(Q X)`` with ``X = A X Aᵀ + z_0
    z_0ᵀ``, ``A = e^{α R T} M(Λ)`` — finite exactly when those poles lie left of
    ``Re = −α`` (a prescribed degree of stability), with the gradient
    ``2 e^{αRT} Vᵀ X Aᵀ P e`` (``P = Aᵀ P A + Q``, ``M = M_0 + e (VΛ)ᵀ``; both sums by
    doubling, :func:`_stein_pair`).

    The LQR gains of the design model may leave the loop that runs unstable, so ``α``
    starts negative (the LQR's slowest pole plus 0.5 1/s: a discounted cost its loop has)
    and each stage minimises ``J_α`` by BFGS (10 iterations at most, a gradient of 1e-2)
    from the previous stage's gains, then moves
    ``α`` 90 % of the way to the slowest pole just reached, up to ``margin``; the last
    stage is solved to a gradient of 1e-9. If ``margin`` is not reached in
    ``max_stages`` stages, or a stage moves ``α`` by less than 1e-3 1/s, the gains of the
    last stage are returned (the caller's check of the loop that runs then decides).
    """
    import scipy.optimize

    model = arm
    loop = GeneralSchemeLoop(model if plant is None else plant, design=design,
                             outer_ratio=outer_ratio, model=model, measurement=measurement)
    plant = model if plant is None else plant
    k = model.n
    outputs = _outputs(plant)
    f, g = plant.plant_matrices()
    nx = f.shape[0]
    c = np.eye(k) if measurement is None else np.asarray(measurement, dtype=float)
    size, period = loop._size, loop._outer_period
    rows = np.zeros((2 * k, size))
    rows[:k, :nx] = c @ outputs[1:]
    rows[k:, :nx] = c @ outputs[1:] @ f           # Θ_p' (the current does not drive angles)
    motor = np.zeros(size)
    motor[:nx] = outputs[0]
    r1 = np.asarray(state_weight, dtype=float)
    r1 = np.diag(r1) if r1.ndim == 1 else r1
    weight = period * (rows.T @ r1 @ rows + float(input_weight) * np.outer(motor, motor))
    kick = np.zeros(size)
    kick[:nx] = g
    initial = np.outer(kick, kick)
    reference = np.array([loop.reference_row(e) for e in np.eye(2 * k)]).T   # V
    start = np.asarray(gains, dtype=float).ravel()
    scale = np.maximum(np.abs(start), 1e-2 * np.abs(start).max())

    def cost(u: np.ndarray, alpha: float):
        shift = math.exp(alpha * period)
        a = shift * (loop._base + np.outer(loop._column, reference @ (start + scale * u)))
        solved = _stein_pair(a, initial, weight)
        if solved is None:
            return math.inf, np.zeros_like(u)
        x, p = solved
        gradient = 2.0 * shift * reference.T @ (x @ (a.T @ (p @ loop._column)))
        return float(np.sum(weight * x)), gradient * scale

    u = np.zeros(start.size)
    alpha = min(margin, -(float(loop.poles(start).real.max()) + 0.5))
    for _ in range(max_stages):
        last = alpha >= margin
        result = scipy.optimize.minimize(cost, u, args=(alpha,), jac=True, method="BFGS",
                                         options={"gtol": 1e-9 if last else 1e-2,
                                                  "maxiter": 500 if last else 10})
        if np.isfinite(result.fun):
            u = result.x
        if last:
            break
        slowest = float(loop.poles(start + scale * u).real.max())
        step = min(margin, alpha + 0.9 * (-slowest - alpha)) - alpha
        if step < 1e-3:         # stalled: the gains do not move the slowest pole further
            break
        alpha += step
    return start + scale * u
