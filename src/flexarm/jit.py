"""The one decorator of flexarm's compiled blocks.

Every block of the closed loop (plant, sensors, faults, motor loop, tip laws, payload
estimator, supervisor, measurement guard) is written once, as a function of explicit
arrays decorated with :data:`jit`: ``numba.njit`` with the compilation cached on disk
(``__pycache__`` beside each module) and numpy's floating-point error model (a division
by zero gives ``inf``/``NaN`` as in numpy, never an exception).

``NUMBA_DISABLE_JIT=1`` in the environment turns every block back into the plain
Python function it is written as (for debugging and coverage); results are the same to
rounding.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["jit", "inline", "pack", "part"]

#: ``numba.njit(cache=True, error_model="numpy")``.
jit = numba.njit(cache=True, error_model="numpy")
#: The same, inlined into its callers (numba IR inlining): for the few-line helpers on
#: every sample's path, whose call would cost more than their work.
inline = numba.njit(cache=True, error_model="numpy", inline="always")


# ---------------------------------------------------------------------------------------
# the calling convention: a block's design and state are packed 1-D float arrays
# ---------------------------------------------------------------------------------------
def pack(*parts) -> tuple[np.ndarray, list[np.ndarray]]:
    """One float64 array holding ``parts`` (1-D arrays, copied), and views of each.

    The array starts with a header of ``(start, stop)`` pairs, so that a compiled block
    finds part ``i`` with :func:`part` (a view, no copy). A packed array may itself be a
    part of another (its header is relative to itself). Packing a controller's blocks
    into one design and one state array lets ``step()`` cross from Python into compiled
    code with three arrays, whatever the number of blocks.
    """
    arrays = [np.ascontiguousarray(p, dtype=float).ravel() for p in parts]
    header = 2 * len(arrays)
    out = np.empty(header + sum(a.size for a in arrays))
    views = []
    start = header
    for i, a in enumerate(arrays):
        stop = start + a.size
        out[2 * i], out[2 * i + 1] = start, stop
        out[start:stop] = a
        views.append(out[start:stop])
        start = stop
    return out, views


@inline
def part(a, i):
    """Part ``i`` of an array made by :func:`pack` (a view)."""
    return a[int(a[2 * i]):int(a[2 * i + 1])]
