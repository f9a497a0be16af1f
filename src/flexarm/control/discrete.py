"""A causal discrete filter run one sample at a time (direct form II transposed).

Built from a python-control discrete ``TransferFunction`` so that designs made with
``control.c2d`` run unchanged inside the controllers' ``step()``.
"""

from __future__ import annotations

import control
import numpy as np

from ..errors import DesignError, describe
from ..jit import inline

__all__ = ["DiscreteFilter", "filter_step"]


class DiscreteFilter:
    """``y[k]`` from ``u[k]`` for ``Y(z)/U(z) = (b0 + b1 z⁻¹ + …)/(1 + a1 z⁻¹ + …)``.

    Parameters
    ----------
    numerator, denominator
        Coefficients in powers of ``z⁻¹`` (``denominator[0]`` is normalised to 1).
    """

    def __init__(self, numerator, denominator=(1.0,)) -> None:
        b = np.atleast_1d(np.asarray(numerator, dtype=float))
        a = np.atleast_1d(np.asarray(denominator, dtype=float))
        if a[0] == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise DesignError(f"filter: expected finite coefficients with a[0] != 0, got b={b}, a={a}")
        size = max(a.size, b.size)
        self.b = np.pad(b, (0, size - b.size)) / a[0]
        self.a = np.pad(a, (0, size - a.size)) / a[0]
        self._z = np.zeros(size - 1)

    @classmethod
    def from_tf(cls, tf: control.TransferFunction) -> "DiscreteFilter":
        """From a proper SISO discrete-time python-control transfer function."""
        if not control.isdtime(tf, strict=True):
            raise DesignError(f"filter: expected a discrete-time transfer function, got {describe(tf)}")
        num = np.asarray(tf.num[0][0], dtype=float)
        den = np.asarray(tf.den[0][0], dtype=float)
        if num.size > den.size:
            raise DesignError("filter: the transfer function is not proper (not causal)")
        num = np.pad(num, (den.size - num.size, 0))  # same degree → powers of z⁻¹
        return cls(num, den)

    def reset(self, value: float = 0.0) -> None:
        """Clear the state; with ``value`` start in steady state for a constant input."""
        self._z[:] = 0.0
        if value and self._z.size:
            dc = self.b.sum() / self.a.sum()
            y = dc * value
            # steady state of DF2T: z_i = Σ_{j>i} (b_j u − a_j y)
            for i in range(self._z.size):
                self._z[i] = np.sum(self.b[i + 1:] * value - self.a[i + 1:] * y)

    def step(self, u: float) -> float:
        """Advance one sample with input ``u``; return the output."""
        return filter_step(self.b, self.a, self._z, float(u))

    @property
    def dc_gain(self) -> float:
        return float(self.b.sum() / self.a.sum())


@inline
def filter_step(b, a, z, u):
    """One sample of ``(b0 + b1 z⁻¹ + …)/(1 + a1 z⁻¹ + …)`` in direct form II transposed
    (state ``z``, one shorter than ``b`` and ``a``): returns ``y`` and updates ``z``."""
    order = z.size
    y = b[0] * u + (z[0] if order else 0.0)
    for i in range(order - 1):
        z[i] = z[i + 1] + b[i + 1] * u - a[i + 1] * y
    if order:
        z[order - 1] = b[order] * u - a[order] * y
    return y
