"""The stability verdict and the metric windows, on constructed results."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import (DECAY_BOUND, DECAY_RATIO, RUN_RECORD_FIELDS, SETTLE_TOLERANCE,
                                     run_record, tip_metrics)
from flexarm.errors import SimulationError
from flexarm.sim.simulate import SimulationResult


def _result(error, current=None, t_end=2.0):
    t = np.linspace(0.0, t_end, error.size)
    reference = np.clip(t / 1.0, 0.0, 1.0) * 0.3
    tip = reference - error
    arm = flexarm.load_arm("single-mass")
    return SimulationResult(
        arm=arm, period=t[1] - t[0], seed=0, t=t, motor_angle=tip, motor_velocity=0 * t,
        mass_angles=tip[:, None], measured_motor_angle=tip, measured_mass_angles=tip[:, None],
        current=np.zeros_like(t) if current is None else current, current_command=0 * t,
        stuck=np.zeros(t.size, bool), signals={"tip_reference": reference})


T = np.linspace(0.0, 2.0, 667)
MOVE = 0.3                                 # the reference of _result moves 300 mrad
TOLERANCE = SETTLE_TOLERANCE * MOVE       # 6 mrad: settled
BOUND = DECAY_BOUND * MOVE                 # 30 mrad: decaying must stay within
WINDOW = T >= T[-1] - 0.3                  # the final window (default 0.3 s)


def _oscillation(peak_first, ratio, omega=60.0):
    """A square-wave oscillation over the final window: peak ``peak_first`` at the
    window's start, shrinking geometrically so that the second half's peak is ``ratio``
    times the first half's (exactly: the envelope is sampled at each half's first
    sample), zero before the window."""
    t0 = T[WINDOW][0]
    half_start = T[WINDOW][WINDOW.sum() // 2]
    rate = -np.log(ratio) / (half_start - t0)
    envelope = peak_first * np.exp(-rate * (T - t0))
    wave = np.where(np.sin(omega * (T - t0) + np.pi / 2) >= 0, 1.0, -1.0)
    return np.where(WINDOW, envelope * wave, 0.0)


def test_settled_run_is_stable():
    m = tip_metrics(_result(0.01 * np.exp(-5 * T) * np.sin(20 * T)))
    assert m.stable and m.settled


def test_decaying_small_run_is_stable():
    """Not settled (20 mrad > 6 mrad) but shrinking fast and within 10 % of the move."""
    m = tip_metrics(_result(_oscillation(0.02, 0.64)))
    assert not m.settled and m.decaying and m.stable


@pytest.mark.parametrize("name, error", [
    ("growing", 1e-4 * np.exp(4 * T) * np.sin(30 * T)),
    ("limit cycle", 0.02 * np.sin(30 * T)),                         # above 2 %, not shrinking
    ("saturation limit cycle", np.clip(3.0 * np.sin(25 * T), -0.8, 0.8)),
    ("large slow decay", 2.0 * np.exp(-0.5 * T) * np.sin(12 * T)),  # ~0.85 rad, shrinking
    ("large fast decay", _oscillation(0.6, 0.64)),                  # shrinks, still 0.6 rad
    ("stuck off target", 0.05 + 0 * T)])
def test_oscillating_growing_offset_and_large_errors_are_not_stable(name, error):
    m = tip_metrics(_result(error))
    assert not m.stable and not m.settled and not m.decaying, name


def test_large_shrinking_oscillation_was_the_old_rules_blind_spot():
    """Issue 14: a saturated 0.5-1 rad oscillation whose peaks shrink (here by 0.7 per
    0.15 s) passed the ratio test alone; the size limit rejects it."""
    error = _oscillation(1.0, 0.7)
    window = np.abs(error[WINDOW])
    half = window.size // 2
    assert window[half:].max() <= DECAY_RATIO * window[:half].max()   # shrinking ...
    assert not tip_metrics(_result(error)).stable                      # ... but not small


# -- perturbations: each side of each threshold ---------------------------------------------
@pytest.mark.parametrize("scale, stable", [(0.95, True), (1.05, False)])
def test_size_limit_of_a_decaying_run(scale, stable):
    m = tip_metrics(_result(_oscillation(scale * BOUND, 0.64)))
    assert not m.settled and m.stable is stable


@pytest.mark.parametrize("ratio, stable", [(0.75, True), (0.85, False)])
def test_decay_ratio_of_a_small_run(ratio, stable):
    m = tip_metrics(_result(_oscillation(0.5 * BOUND, ratio)))
    assert not m.settled and m.stable is stable


@pytest.mark.parametrize("scale, stable", [(0.95, True), (1.05, False)])
def test_settle_tolerance_of_a_sustained_oscillation(scale, stable):
    m = tip_metrics(_result(_oscillation(scale * TOLERANCE, 1.0)))
    assert not m.decaying and m.settled is stable and m.stable is stable


def test_explicit_bounds_and_their_validation():
    error = _oscillation(0.02, 0.64)
    assert not tip_metrics(_result(error), decay_bound=0.015).stable
    assert tip_metrics(_result(error), settle_tolerance=0.025).settled
    with pytest.raises(SimulationError, match="decay_bound"):
        tip_metrics(_result(error), decay_bound=-1.0)


def test_non_finite_is_not_stable():
    error = 0.001 * np.ones_like(T)
    error[-5] = np.nan
    assert not tip_metrics(_result(error)).stable


def test_windows():
    error = np.zeros_like(T)
    error[100] = -0.004
    error[-1] = 0.002
    current = np.zeros_like(T)
    current[50] = -2.5
    m = tip_metrics(_result(error, current))
    assert_allclose(m.max_tip_error_rad, 0.004)
    assert_allclose(m.final_tip_error_rad, 0.002)
    assert_allclose(m.rms_tip_error_rad, np.sqrt((0.004**2 + 0.002**2) / T.size))
    assert_allclose(m.max_current_A, 2.5)


def test_run_record_fields_exactly():
    record = run_record(_result(0 * T), experiment="x", figure=11, controller="nominal")
    assert tuple(record) == RUN_RECORD_FIELDS
    assert record["payload_estimate_kg"] is None
    assert record["duration_s"] == 2.0
