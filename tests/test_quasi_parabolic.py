"""QuasiParabolicProfile: smoothed bang–bang acceleration (section 4.2.1, Fig. 6)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexarm.control.profiles import ParabolicProfile, QuasiParabolicProfile
from flexarm.errors import DesignError, DesignTypeError

# σ'(u) = 140 u³(1−u)³, max at u = 1/2; σ''(u) = 420 u²(1−u)²(1−2u)
JERK_PEAK = 140.0 / 64.0
_U = np.linspace(0.0, 1.0, 200001)
SNAP_PEAK = float(np.max(np.abs(420.0 * _U**2 * (1 - _U) ** 2 * (1 - 2 * _U))))

CASES = [
    dict(distance=0.2, duration=0.4, transition=0.1),
    dict(distance=0.2, duration=0.4, transition=0.4 / 3),      # no plateaus
    dict(distance=-3.0, duration=7.0, transition=0.01, start=0.3, initial=-0.1),
]


def _dense(p, k, points=20001):
    return np.asarray(p.evaluate(p.start + np.linspace(0.0, 1.0, points) * p.duration, k))


def _central(f, t, h):
    """Fourth-order central difference (error ~ h⁴ f⁽⁵⁾/30)."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


@pytest.mark.parametrize("kwargs", CASES)
def test_final_value_is_exact(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    assert p.evaluate(p.end) == p.final
    assert p.evaluate(p.end + 5.0) == p.final
    assert p.evaluate(p.start) == p.initial
    assert p.evaluate(p.start - 1.0) == p.initial
    # the polynomial itself reaches the target (not only the clamp after the end)
    assert abs(p.evaluate(p.end - 1e-9 * p.duration) - p.final) <= 1e-14 * abs(p.distance) + 1e-15


@pytest.mark.parametrize("kwargs", CASES)
def test_level_formula(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    a = 4.0 * p.distance / (p.duration - p.transition) ** 2
    assert p.acceleration_level == pytest.approx(a, rel=1e-15)
    if p.transition < p.duration / 3:  # on the plateau the acceleration is exactly ±a
        assert p.evaluate(p.start + 0.5 * (p.transition + 0.5 * p.duration - 0.5 * p.transition), 2) \
            == pytest.approx(a, rel=1e-12)


@pytest.mark.parametrize("kwargs", CASES)
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_derivatives_match_finite_differences(kwargs, order):
    """Each analytic derivative equals a 4th-order central difference of the order below
    at interior points, to 1e-7 of its peak (step 1e-4 × transition)."""
    p = QuasiParabolicProfile(**kwargs)
    t = p.start + np.linspace(0.001, 0.999, 2001) * p.duration
    h = 1e-4 * p.transition
    fd = _central(lambda x: p.evaluate(x, order - 1), t, h)
    exact = p.evaluate(t, order)
    assert np.max(np.abs(fd - exact)) <= 1e-7 * np.max(np.abs(_dense(p, order)))


@pytest.mark.parametrize("kwargs", CASES)
def test_bounded(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    a, tr = abs(p.acceleration_level), p.transition
    assert np.max(np.abs(_dense(p, 1))) <= abs(p.distance) * 2 / (p.duration - tr) * (1 + 1e-12)
    assert np.max(np.abs(_dense(p, 2))) <= a * (1 + 1e-12)
    jerk = np.max(np.abs(_dense(p, 3)))
    snap = np.max(np.abs(_dense(p, 4)))
    assert jerk <= 2 * a * JERK_PEAK / tr * (1 + 1e-9)            # middle switch: Δa = 2a
    assert jerk == pytest.approx(2 * a * JERK_PEAK / tr, rel=1e-6)
    assert snap <= 2 * a * SNAP_PEAK / tr**2 * (1 + 1e-6)


@pytest.mark.parametrize("kwargs", CASES)
def test_rest_at_start_and_end(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    for k in (1, 2, 3, 4):
        for t in (p.start - 1.0, p.start, p.end, p.end + 1.0):
            assert p.evaluate(t, k) == 0.0
        # and the formula itself goes to zero continuously
        eps = 1e-6 * p.transition
        scale = np.max(np.abs(_dense(p, k)))
        assert abs(p.evaluate(p.start + eps, k)) <= 1e-9 * scale
        assert abs(p.evaluate(p.end - eps, k)) <= 1e-9 * scale


@pytest.mark.parametrize("kwargs", CASES)
def test_continuous_at_breakpoints(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    assert p.breakpoints[0] == p.start and p.breakpoints[-1] == p.end
    for k in range(5):
        scale = np.max(np.abs(_dense(p, k))) + abs(p.initial)
        for b in p.breakpoints:
            eps = 1e-10 * p.duration
            assert abs(p.evaluate(b + eps, k) - p.evaluate(b - eps, k)) <= 1e-7 * scale


@pytest.mark.parametrize("kwargs", CASES)
def test_symmetry(kwargs):
    p = QuasiParabolicProfile(**kwargs)
    tau = np.linspace(0.0, 1.0, 1001) * p.duration
    fwd, back = p.start + tau, p.start + p.duration - tau
    for k in range(5):
        sign = (-1) ** (k + 1)  # position/acc/snap antisymmetric, vel/jerk symmetric
        scale = np.max(np.abs(_dense(p, k))) + abs(p.initial)
        left, right = p.evaluate(fwd, k), p.evaluate(back, k)
        if k == 0:
            assert np.max(np.abs(left + right - (p.initial + p.final))) <= 1e-12 * scale
        else:
            assert np.max(np.abs(left - sign * right)) <= 1e-9 * scale


def test_scalar_and_array_shapes():
    p = QuasiParabolicProfile(0.2, 0.4, 0.05)
    assert isinstance(p.evaluate(0.1), float)
    assert isinstance(p.evaluate(np.float64(0.1), 3), float)
    grid = np.linspace(0, 0.4, 12).reshape(3, 4)
    for k in range(5):
        out = p.evaluate(grid, k)
        assert out.shape == (3, 4)
        assert np.allclose(out.ravel(), [p.evaluate(x, k) for x in grid.ravel()], rtol=0, atol=1e-15)


def test_tends_to_parabolic_profile():
    """With a short transition the profile is close to the parabolic one of duration D − T
    delayed by T/2 (same level; the position differs by O(a·T²) only near the switches)."""
    p = QuasiParabolicProfile(0.2, 0.4, 0.004)
    q = ParabolicProfile(0.2, 0.4 - 0.004, start=0.002)
    t = np.linspace(0.0, 0.4, 401)
    assert p.acceleration_level == pytest.approx(q.acceleration_level, rel=1e-14)
    assert np.max(np.abs(p.evaluate(t) - q.evaluate(t))) < 0.1 * p.acceleration_level * 0.004**2
    assert p.evaluate(0.4) == q.evaluate(0.4)


@pytest.mark.parametrize("kwargs, field, error", [
    (dict(distance=0.0, duration=1.0, transition=0.1), "distance", DesignError),
    (dict(distance=1.0, duration=0.0, transition=0.1), "duration", DesignError),
    (dict(distance=1.0, duration=1.0, transition=0.0), "transition", DesignError),
    (dict(distance=1.0, duration=1.0, transition=0.34), "transition", DesignError),
    (dict(distance=1.0, duration=1.0, transition=math.nan), "transition", DesignError),
    (dict(distance="1", duration=1.0, transition=0.1), "distance", DesignTypeError),
])
def test_validation(kwargs, field, error):
    with pytest.raises(error, match=f"profile.{field}"):
        QuasiParabolicProfile(**kwargs)


def test_order_validation():
    p = QuasiParabolicProfile(1.0, 1.0, 0.1)
    for order, error in ((5, DesignError), (-1, DesignError), (1.5, DesignError),
                         (True, DesignTypeError)):
        with pytest.raises(error, match="order"):
            p.evaluate(0.5, order)


@settings(max_examples=50, deadline=None)
@given(
    distance=st.floats(1e-3, 10.0) | st.floats(-10.0, -1e-3),
    duration=st.floats(0.01, 100.0),
    fraction=st.floats(0.01, 1.0),
    start=st.floats(-10.0, 10.0),
    initial=st.floats(-5.0, 5.0),
)
def test_property_random_profiles(distance, duration, fraction, start, initial):
    p = QuasiParabolicProfile(distance, duration, fraction * duration / 3, start=start, initial=initial)
    assert p.evaluate(p.end) == p.final
    assert abs(p.evaluate(p.end - 1e-9 * duration) - p.final) <= 1e-12 * (abs(distance) + abs(initial))
    mid = p.evaluate(p.start + 0.5 * duration)
    assert mid == pytest.approx(initial + 0.5 * distance, rel=1e-10, abs=1e-12 * abs(distance))
    a = abs(p.acceleration_level)
    assert np.max(np.abs(_dense(p, 2, 2001))) <= a * (1 + 1e-12)
    assert p.evaluate(p.end, 1) == 0.0 and p.evaluate(p.start, 2) == 0.0
    # velocity is the derivative of the position (central difference, interior points)
    t = p.start + np.linspace(0.05, 0.95, 37) * duration
    h = 1e-4 * p.transition
    fd = _central(lambda x: p.evaluate(x, 0), t, h)
    vmax = np.max(np.abs(_dense(p, 1, 2001)))
    assert np.max(np.abs(fd - p.evaluate(t, 1))) <= 1e-6 * vmax + 1e-12 * abs(initial) / h
