"""The stability verdict and the metric windows, on constructed results."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import RUN_RECORD_FIELDS, run_record, tip_metrics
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
