"""The stability verdict and the metric windows, on constructed results."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import RUN_RECORD_FIELDS, motion_metrics, run_record, tip_metrics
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


def test_settled_run_is_stable():
    m = tip_metrics(_result(0.01 * np.exp(-5 * T) * np.sin(20 * T)))
    assert m.stable and m.settled


def test_decaying_but_not_yet_settled_run_is_stable():
    m = tip_metrics(_result(5.0 * np.exp(-3 * T) * np.sin(40 * T)))
    assert not m.settled and m.decaying and m.stable


@pytest.mark.parametrize("error", [0.02 * np.sin(30 * T),             # limit cycle above tolerance
                                   1e-4 * np.exp(4 * T) * np.sin(30 * T),  # diverging
                                   0.05 + 0 * T])                      # stuck off target
def test_limit_cycles_divergence_and_offsets_are_not_stable(error):
    assert not tip_metrics(_result(error)).stable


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
