"""Input shapers against the published closed forms (Singer & Seering; Singhose et al.),
and their residual vibration on a rigid-plus-one-mode model simulated independently
(scipy.signal.lsim, exact zero-order hold: every switch of the acceleration is on the
grid)."""

import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from flexarm.control.input_shaping import (InputShaper, ei_band, ei_shaper, residual_vibration,
                                           shaper, zv_shaper, zvd_shaper)
from flexarm.errors import DesignError

DT = 1e-3


def _design(damping):
    """A mode whose damped period is exactly 1 s."""
    return 2.0 * math.pi / math.sqrt(1.0 - damping**2)


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
def test_zv_and_zvd_equal_the_closed_forms(zeta):
    omega = _design(zeta)
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    zv = zv_shaper(omega, zeta)
    assert_allclose(zv.amplitudes, [1 / (1 + k), k / (1 + k)], rtol=1e-14)
    assert_allclose(zv.times, [0.0, 0.5], rtol=1e-14)
    zvd = zvd_shaper(omega, zeta)
    assert_allclose(zvd.amplitudes, [1 / (1 + 2 * k + k * k), 2 * k / (1 + 2 * k + k * k),
                                     k * k / (1 + 2 * k + k * k)], rtol=1e-14)
    assert_allclose(zvd.times, [0.0, 0.5, 1.0], rtol=1e-14)


def test_undamped_values_by_hand():
    # K = 1: ZV halves, ZVD 1/4 1/2 1/4; EI at 5 %: 0.2625, 0.475, 0.2625
    assert_allclose(zv_shaper(2 * math.pi).amplitudes, [0.5, 0.5], rtol=1e-15)
    assert_allclose(zvd_shaper(2 * math.pi).amplitudes, [0.25, 0.5, 0.25], rtol=1e-15)
    ei = ei_shaper(2 * math.pi, 0.0, 0.05)
    assert_allclose(ei.amplitudes, [0.2625, 0.475, 0.2625], rtol=1e-14)
    assert_allclose(ei.times, [0.0, 0.5, 1.0], rtol=1e-14)
    assert_allclose(ei_band(0.05), (0.800275, 1.199725), atol=1e-6)   # ±20 %


def test_bad_designs_are_refused():
    with pytest.raises(DesignError, match="undamped"):
        ei_shaper(10.0, 0.05)
    with pytest.raises(DesignError, match="damping"):
        zv_shaper(10.0, 1.0)
    with pytest.raises(DesignError, match="frequency"):
        zvd_shaper(-1.0)
    with pytest.raises(DesignError, match="zv, zvd, ei"):
        shaper("zvdd", 10.0)
    with pytest.raises(DesignError, match="summing to 1"):
        InputShaper([0.5, 0.6], [0.0, 1.0])


def _residual_amplitude(shaper_, omega, zeta, *, duration=1.3, end=3.0):
    """Residual vibration amplitude of ``q'' + 2ζω q' + ω² q = −r''`` after a shaped
    bang-bang move ``r`` (rigid body + one mode, base driven), at ``end``, divided by the
    decay ``exp(−ζω(end − t_N))`` — i.e. at the last impulse."""
    t = np.arange(0.0, end + DT / 2, DT)
    a = 4.0 / duration**2
    accel = np.zeros_like(t)
    for amplitude, ti in zip(shaper_.amplitudes, shaper_.times):
        local = np.round((t - ti) / DT).astype(int)
        half = int(round(duration / 2 / DT))
        full = int(round(duration / DT))
        accel += amplitude * a * (((local >= 0) & (local < half)).astype(float)
                                  - ((local >= half) & (local < full)).astype(float))
    system = scipy.signal.StateSpace([[0.0, 1.0], [-omega**2, -2 * zeta * omega]],
                                     [[0.0], [-1.0]], np.eye(2), np.zeros((2, 1)))
    _, _, x = scipy.signal.lsim(system, accel, t, interp=False)
    q, dq = x[-1]
    wd = omega * math.sqrt(1 - zeta**2)
    amplitude = math.hypot(q, (dq + zeta * omega * q) / wd)
    return amplitude * math.exp(zeta * omega * (end - duration - shaper_.duration))


@pytest.mark.parametrize("kind", ["zv", "zvd"])
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_zero_residual_vibration_at_the_design_frequency(kind, zeta):
    omega = _design(zeta)
    unshaped = _residual_amplitude(InputShaper([1.0], [0.0]), omega, zeta)
    shaped = _residual_amplitude(shaper(kind, omega, zeta), omega, zeta)
    assert unshaped > 1e-3
    assert shaped < 1e-9 * unshaped
    # the formula agrees with the simulation off the design frequency (10 % low)
    ratio = (_residual_amplitude(shaper(kind, omega, zeta), 0.9 * omega, zeta)
             / _residual_amplitude(InputShaper([1.0], [0.0]), 0.9 * omega, zeta))
    assert_allclose(ratio, residual_vibration(shaper(kind, omega, zeta), 0.9 * omega, zeta),
                    rtol=1e-6)
    assert ratio > 0.02


def test_shaper_for_the_wrong_frequency_leaves_vibration():
    """Perturbation: a ZV shaper designed 25 % high leaves 31 % of the vibration."""
    omega = _design(0.0)
    wrong = zv_shaper(1.25 * omega)
    ratio = _residual_amplitude(wrong, omega, 0.0) / _residual_amplitude(
        InputShaper([1.0], [0.0]), omega, 0.0)
    assert_allclose(ratio, abs(math.cos(math.pi / 2 / 1.25)), rtol=1e-6)
    assert ratio > 0.3


def test_ei_within_its_tolerance_over_its_band():
    omega = _design(0.0)
    ei = ei_shaper(omega, 0.0, 0.05)
    low, high = ei_band(0.05)
    inside = np.linspace(low + 1e-3, high - 1e-3, 9) * omega
    unshaped = [_residual_amplitude(InputShaper([1.0], [0.0]), w, 0.0) for w in inside]
    shaped = [_residual_amplitude(ei, w, 0.0) for w in inside]
    ratios = np.array(shaped) / np.array(unshaped)
    assert np.all(ratios <= 0.05 + 1e-9)
    assert_allclose(ratios[4], 0.05, rtol=1e-6)       # V = V_tol at the design frequency
    assert_allclose(ratios, residual_vibration(ei, inside), rtol=1e-6)
    # just outside the band it exceeds the tolerance; ZVD does at 0.85
    for r in (low - 0.02, high + 0.02):
        assert residual_vibration(ei, r * omega) > 0.05
    assert residual_vibration(zvd_shaper(omega), 0.85 * omega) > 0.05


def test_two_mode_shaper_cancels_both():
    both = zv_shaper(6.0).convolve(zvd_shaper(40.0))
    assert_allclose(both.amplitudes.sum(), 1.0, rtol=1e-14)
    assert residual_vibration(both, 6.0) < 1e-12
    assert residual_vibration(both, 40.0) < 1e-12
    assert_allclose(both.duration, math.pi / 6.0 + 2 * math.pi / 40.0, rtol=1e-12)
