"""When the payload estimate is released, refined or rejected (the release rules).

``release="time"`` releases ``release_after`` s after the start, ``"consistent"`` once
the running estimate has settled (:func:`_consistent`); either waits for the
uncertainty (:func:`_certain`), and at ``max_time`` rejects (module docstring of
:mod:`flexarm.adapt.payload_estimator`).
"""

from __future__ import annotations

import math

from ..conventions import TIME_SLACK
from ..jit import jit, part
from .estimator_layout import (REJECT_INCONSISTENT, REJECT_NO_MOTION, REJECT_RANGE, REJECT_UNCERTAIN, START,
                               RELEASE_AFTER, LOW, HIGH, TIME_RELEASE, CONSISTENCY_SAMPLES, TOLERANCE,
                               MAX_TIME, MAX_UNCERTAINTY, REFINE_TO, D_SCALARS, ESTIMATE, RUNNING,
                               RELEASED_AT, HAS_ESTIMATE, HAS_RUNNING, REJECTED, REJECTED_VALUE, HISTORY_N,
                               UNCERTAINTY, RESIDUAL_STD, FINAL, REFINED_AT, S_SCALARS, S_HISTORY)

__all__ = ['estimator_conclude', '_conclude_sample']


@jit
def _consistent(p, s, history):
    """The last ``consistency_samples`` running estimates lie within ±tolerance of the
    current one."""
    samples = int(p[CONSISTENCY_SAMPLES])
    if s[HISTORY_N] < samples or s[HAS_RUNNING] == 0.0:
        return False
    running = s[RUNNING]
    if running <= 0:
        return False
    worst = 0.0
    for i in range(samples):
        value = history[i]
        if not math.isfinite(value):
            return False
        worst = max(worst, abs(value / running - 1.0))
    return worst <= p[TOLERANCE]


@jit
def _release(p, s, t):
    value = s[RUNNING]
    if s[HAS_RUNNING] == 0.0 or not math.isfinite(value):
        s[REJECTED] = REJECT_NO_MOTION
    elif not (p[LOW] <= value <= p[HIGH]):
        s[REJECTED] = REJECT_RANGE
        s[REJECTED_VALUE] = value
    else:
        s[ESTIMATE] = value
        s[HAS_ESTIMATE] = 1.0
    s[RELEASED_AT] = t
    if p[REFINE_TO] == 0.0 or s[HAS_ESTIMATE] == 0.0:
        s[FINAL] = 1.0


@jit
def _refine(p, s, t, elapsed):
    """After a release with ``refine_to``: the running estimate replaces the released one
    once its relative standard deviation is within ``refine_to``, or at ``max_time``
    (if it is then within the range; :func:`estimator_conclude` ends it earlier)."""
    value = s[RUNNING]
    certain = s[HAS_RUNNING] != 0.0 and s[UNCERTAINTY] <= p[REFINE_TO]
    if not certain and elapsed < p[MAX_TIME] - TIME_SLACK:
        return
    if s[HAS_RUNNING] != 0.0 and math.isfinite(value) and p[LOW] <= value <= p[HIGH]:
        s[ESTIMATE] = value
        s[REFINED_AT] = t
    s[FINAL] = 1.0


@jit
def estimator_conclude(d, state, t):
    """End a refinement at ``t``: the running estimate replaces the released one if it is
    valid and within the range (:func:`_refine`'s rule at its deadline). Nothing to do
    unless an estimate has been released and is not final."""
    p = part(d, D_SCALARS)
    s = part(state, S_SCALARS)
    if s[HAS_ESTIMATE] == 0.0 or s[FINAL] != 0.0:
        return
    value = s[RUNNING]
    if s[HAS_RUNNING] != 0.0 and math.isfinite(value) and p[LOW] <= value <= p[HIGH]:
        s[ESTIMATE] = value
        s[REFINED_AT] = t
    s[FINAL] = 1.0


@jit
def _certain(p, s):
    """The running estimate's relative standard deviation is within the allowed one
    (always, without a limit)."""
    if p[MAX_UNCERTAINTY] == 0.0:
        return True
    return s[HAS_RUNNING] != 0.0 and s[UNCERTAINTY] <= p[MAX_UNCERTAINTY]


@jit
def _conclude_sample(p, s, state, t, running, uncertainty, residual_std, ok):
    """Record a sample's running estimate, its relative standard deviation and the
    residuals' standard deviation, and apply the release (or refinement) rule."""
    ok = ok and math.isfinite(running)
    s[RUNNING] = running
    s[HAS_RUNNING] = 1.0 if ok else 0.0
    s[UNCERTAINTY] = uncertainty if ok else math.inf
    s[RESIDUAL_STD] = residual_std if ok else math.nan
    start = p[START]
    history = part(state, S_HISTORY)
    samples = int(p[CONSISTENCY_SAMPLES])
    if s[HISTORY_N] < samples:  # oldest first; short, so shifted rather than a ring
        history[int(s[HISTORY_N])] = running if ok else math.nan
        s[HISTORY_N] += 1
    else:
        for i in range(samples - 1):
            history[i] = history[i + 1]
        history[samples - 1] = running if ok else math.nan
    elapsed = t - start
    if s[HAS_ESTIMATE] != 0.0:
        _refine(p, s, t, elapsed)
        return
    if elapsed < p[RELEASE_AFTER] - TIME_SLACK:
        return
    agreed = p[TIME_RELEASE] != 0.0 or _consistent(p, s, history)
    if agreed and (_certain(p, s) or (p[TIME_RELEASE] != 0.0 and s[HAS_RUNNING] == 0.0)):
        _release(p, s, t)  # (the time rule rejects "no motion" at once: waiting won't help)
    elif elapsed >= p[MAX_TIME] - TIME_SLACK:
        if s[HAS_RUNNING] == 0.0:
            s[REJECTED] = REJECT_NO_MOTION
        elif not agreed:
            s[REJECTED] = REJECT_INCONSISTENT
        else:
            s[REJECTED] = REJECT_UNCERTAIN
            s[REJECTED_VALUE] = s[UNCERTAINTY]
        s[RELEASED_AT] = t
