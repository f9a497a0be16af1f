"""The stability verdict and the metric windows, on constructed results."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import (DECAY_BOUND, DECAY_RATIO, RUN_RECORD_FIELDS, SETTLE_TOLERANCE,
                                     motion_metrics, run_record, tip_metrics)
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


# -- whole-motion metrics (issue 13) -------------------------------------------------------
def _moving(tip_offset, *, phase=None, current=None):
    """A 0.3 rad ramp over 1 s starting at t = 0.5 s, the tip off it by ``tip_offset``."""
    t = np.linspace(0.0, 3.0, 1001)
    reference = np.clip((t - 0.5) / 1.0, 0.0, 1.0) * 0.3
    tip = reference - tip_offset(t)
    arm = flexarm.load_arm("single-mass")
    signals = {"tip_reference": reference}
    if phase is not None:
        signals["phase"] = phase(t)
    return SimulationResult(
        arm=arm, period=t[1] - t[0], seed=0, t=t, motor_angle=tip, motor_velocity=0 * t,
        mass_angles=tip[:, None], measured_motor_angle=tip, measured_mass_angles=tip[:, None],
        current=np.zeros_like(t) if current is None else current, current_command=0 * t,
        stuck=np.zeros(t.size, bool), signals=signals)


def test_settling_time_from_the_motion_start():
    # error 0.1·e^{-(t-1.5)/0.2} after the ramp: within 2 % (6 mrad) once e^{-x/0.2} ≤ 0.06
    def offset(t):
        return np.where(t > 1.5, 0.1 * np.exp(-(t - 1.5) / 0.2), 0.0)
    m = motion_metrics(_moving(offset))
    expected = 1.5 + 0.2 * np.log(0.1 / 0.006) - 0.5       # from the motion start (0.5 s)
    assert m.motion_start_s == pytest.approx(0.5, abs=3e-3 + 1e-12)
    assert m.settling_time_s == pytest.approx(expected, abs=4e-3)
    # a tighter band settles later: the check can fail
    assert motion_metrics(_moving(offset), band=0.01).settling_time_s > expected + 0.1


def test_not_settled_at_the_end_is_none_and_phase_defines_the_start():
    m = motion_metrics(_moving(lambda t: np.where(t > 1.5, 0.05, 0.0)))
    assert m.settling_time_s is None
    # with a phase signal the motion starts when the phase leaves REST (0)
    m = motion_metrics(_moving(lambda t: 0 * t, phase=lambda t: np.where(t >= 0.25, 1.0, 0.0)))
    assert m.motion_start_s == pytest.approx(0.252, abs=3e-3)


def test_whole_motion_error_and_saturation():
    def offset(t):
        return np.where((t > 0.9) & (t < 1.1), 0.02, 0.0)
    current = np.zeros(1001)
    current[:50] = 3.0                                   # the single-mass arm's limit
    m = motion_metrics(_moving(offset, current=current))
    inside = np.linspace(0.0, 3.0, 1001) >= m.motion_start_s - 1e-12
    count = np.count_nonzero((np.linspace(0.0, 3.0, 1001) > 0.9)
                             & (np.linspace(0.0, 3.0, 1001) < 1.1))
    assert_allclose(m.motion_max_tip_error_rad, 0.02)
    assert_allclose(m.motion_rms_tip_error_rad, 0.02 * np.sqrt(count / inside.sum()))
    assert_allclose(m.saturated_fraction, 50 / 1001)
    windowed = motion_metrics(_moving(offset, current=current), window=0.3)
    assert windowed.motion_max_tip_error_rad == 0.0      # the error comes after 0.8 s
    record = run_record(_moving(offset, current=current), experiment="x", figure=None,
                        controller="nominal")
    assert record["saturated_fraction"] == m.saturated_fraction
    assert record["settling_time_s"] == m.settling_time_s
