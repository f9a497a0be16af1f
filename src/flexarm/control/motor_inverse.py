"""Preview compensation of the inner loop for a precomputed motor trajectory.

The general scheme assumes the motor loop is transparent (``θm = θmr``, section 4). At
3 ms the loop of Fig. 3 settles in about 70 ms, and the optimal feedforward ``θ̂mr`` of
a 0.4 s move has content near the beam's second mode (40 rad/s), so the motor lags it
by up to 0.2 rad and the tip error grows tenfold. Because ``θ̂mr`` is known in advance
(it is precomputed from the profile), the command can anticipate the loop: choose the
sampled command ``r`` that makes the *linear* inner loop ``L(z)`` (compensated motor (5),
ZOH, computational delay, ``A(z)``, ``B(z)``) reproduce ``θ̂mr`` in the least-squares
sense,

    r = argmin ‖H r − θ̂mr‖² + (σ ‖D r‖)²,

``H`` the lower-triangular Toeplitz matrix of ``L``'s impulse response and ``D`` first
differences (``σ`` damps the near-Nyquist zero of the ZOH motor). The map is linear,
so it is applied to both components of (21) and the one-multiply-add retuning remains.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg

from ..errors import DesignError, describe

__all__ = ["preview_command"]


def preview_command(loop: control.TransferFunction, desired, *, smoothing: float = 0.02,
                    settle: int = 40) -> np.ndarray:
    """Command samples ``r`` such that ``loop`` driven by ``r`` tracks ``desired``.

    Parameters
    ----------
    loop
        Discrete closed inner loop ``θm/θmr`` (unit DC gain), sampled at the grid's period.
    desired
        Desired motor angles on the grid, shape ``(N,)`` or ``(N, k)`` (columns solved
        together). Samples before the first are taken as ``desired[0]`` at rest.
    smoothing
        ``σ``: weight of the command's first differences relative to tracking errors.
    settle
        Extra samples appended at the final value so the command can settle.

    Returns
    -------
    numpy.ndarray
        Commands with the shape of ``desired``; beyond the grid the final value holds.
    """
    if not control.isdtime(loop, strict=True):
        raise DesignError("preview_command: expected a discrete-time inner loop")
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise DesignError(f"smoothing: expected a number >= 0, got {describe(smoothing)}")
    y = np.asarray(desired, dtype=float)
    single = y.ndim == 1
    y = y[:, None] if single else y
    y = np.vstack([y, np.repeat(y[-1:], settle, axis=0)])
    offset = y[0].copy()
    y = y - offset  # at rest before the grid: work with deviations
    size = y.shape[0]
    pulse = np.zeros(size)
    pulse[0] = 1.0
    impulse = control.forced_response(loop, T=np.arange(size) * loop.dt, U=pulse).outputs.ravel()
    h = scipy.linalg.toeplitz(impulse, np.zeros(size))
    d = np.eye(size) - np.eye(size, k=-1)
    # normal equations (HᵀH + σ² DᵀD) r = Hᵀ y: symmetric positive definite for σ > 0
    normal = h.T @ h + smoothing**2 * (d.T @ d)
    try:
        r = scipy.linalg.cho_solve(scipy.linalg.cho_factor(normal), h.T @ y)
    except np.linalg.LinAlgError:  # σ = 0 and a singular H: fall back to least squares
        r, *_ = np.linalg.lstsq(h, y, rcond=None)
    r = r[:size - settle] + offset
    return r[:, 0] if single else r
