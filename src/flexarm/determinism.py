"""One BLAS thread for the design computations: the same inputs, the same bits.

numpy's BLAS (OpenBLAS) splits large products over threads, and the order in which the
partial sums are added then depends on the number of threads: a controller designed
with two threads differs in the last bits from one designed with one. With the default
quantised encoder the closed loop turns a last-bit difference into micro-radians (a
two-mass run at 133 g moved its RMS error by 4 %), so results depended on
``OPENBLAS_NUM_THREADS``. Every design entry point runs under :func:`one_blas_thread`;
the matrices are small, so nothing is lost.
"""

from __future__ import annotations

import functools

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_CONTROLLER: ThreadpoolController | None = None  # found once: scanning costs 0.2 ms


def _limits():
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def one_blas_thread(function):
    """Decorate ``function`` to run with the BLAS libraries limited to one thread."""

    @functools.wraps(function)
    def limited(*args, **kwargs):
        with _limits():
            return function(*args, **kwargs)

    return limited
