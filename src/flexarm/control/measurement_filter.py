"""Low-pass filtering of the measured angles, as on the paper's rig (6.2.3).

The paper's mass-angle readings (a Selspot camera) were "very noisy" and filtered at
100 rad/s before use. Without a filter, the tip PD's lead of the minimum-phase scheme
(``Gc(z)`` has a gain of about 3750 per rad at high frequency) turns 1 mrad of sensor
noise into more than 1 A of current noise: with a retuned, higher gain the amplifier
saturates and the loop is lost (docs/estimation.md).

:class:`MeasurementFilter` is a first-order low-pass ``y[k] = α y[k−1] + (1 − α) x[k]``,
``α = exp(−ω_c T)`` (the exact pole of ``ω_c/(s + ω_c)`` at the sample time ``T``),
started on the first sample, on every channel: the motor angle and the mass angles.
The controllers use the filtered mass angles in their tip laws and the filtered angles —
motor *and* masses, filtered alike — in the payload estimator, so that every relation of
5.1, being linear and time-invariant in the angles, holds for the filtered signals as it
does for the raw ones: the filter's delay does not bias the estimate. The inner motor
loop keeps the raw encoder (its own loop is fast and the encoder is clean).
"""

from __future__ import annotations

import math

from ..errors import DesignError, describe
from ..jit import Block, Layout, inline

__all__ = ["MeasurementFilter", "filter_measurements"]

# design array
DESIGN = Layout("ALPHA ENABLED")
ALPHA, ENABLED = DESIGN
# state array: started, then the filtered channels (motor, mass1 … massN)
STATE = Layout("STARTED", tail="VALUES")
STARTED, VALUES = STATE


class MeasurementFilter(Block):
    """First-order low-pass at ``cutoff`` [rad/s] on ``n + 1`` channels (``None``: off).

    Parameters
    ----------
    cutoff
        Corner frequency ω_c [rad/s] (the paper's: 100), or ``None`` for no filter.
    period
        Sample time ``T`` [s].
    n
        Number of mass angles.
    """

    def __init__(self, cutoff: float | None, *, period: float, n: int) -> None:
        if cutoff is not None and (isinstance(cutoff, bool) or not isinstance(cutoff, (int, float))
                                   or not math.isfinite(cutoff) or cutoff <= 0):
            raise DesignError(f"measurement_filter: expected a corner frequency > 0 in rad/s or "
                              f"None, got {describe(cutoff)}")
        self.cutoff = None if cutoff is None else float(cutoff)
        d = DESIGN.zeros()
        if cutoff is not None:
            d[ALPHA], d[ENABLED] = math.exp(-cutoff * period), 1.0
        self.parameters = d
        self.state = STATE.zeros(n + 1)

    @property
    def alpha(self) -> float | None:
        """The pole ``e^{−ω_c T}`` of the discrete filter, or ``None`` when off."""
        return None if self.cutoff is None else float(self.parameters[ALPHA])

    def reset(self) -> None:
        self.state[:] = 0.0


@inline
def filter_measurements(d, s, motor_angle, masses):
    """Filter one sample in place in the state; returns the filtered channels
    ``(θm, θ1 … θn)`` (a view), or the raw values copied there when the filter is off."""
    values = s[VALUES:]
    n = masses.size
    if d[ENABLED] == 0.0 or s[STARTED] == 0.0:
        values[0] = motor_angle
        for i in range(n):
            values[1 + i] = masses[i]
        s[STARTED] = 1.0
        return values
    alpha = d[ALPHA]
    values[0] = alpha * values[0] + (1.0 - alpha) * motor_angle
    for i in range(n):
        values[1 + i] = alpha * values[1 + i] + (1.0 - alpha) * masses[i]
    return values
