"""Payload estimators (18), (19) and the intermediate form, section 5.1."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.adapt import PayloadEstimator
from flexarm.errors import DesignError
from flexarm.sim.sensors import Sensors

EI = 2.3625  # single-mass arm, (24) in SI


def _feed(estimator, mass, *, theta0=0.0, v0=0.0, start=0.1, stop=0.4, period=0.003):
    """Exact signals of (1): θ1 = θ0 + v0 τ + c τ² + d τ³, θm = θ1 + m θ1''/EI."""
    for t in np.arange(0.0, stop, period):
        tau = max(t - start, 0.0)
        c, d = 0.6, -0.8
        tip = theta0 + v0 * tau + c * tau**2 + d * tau**3 if t >= start else theta0 + v0 * (t - start)
        acc = 2 * c + 6 * d * tau if t >= start else 0.0
        estimator.update(t, tip + mass * acc / EI, np.array([tip]))
    return estimator


@pytest.mark.parametrize("method, rtol", [("double-integration", 1e-4), ("acceleration", 5e-3),
                                          ("intermediate", 1e-2)])
@pytest.mark.parametrize("theta0, v0", [(0.0, 0.0), (0.7, 0.0), (-0.3, 0.05)])
def test_exact_signals_give_the_mass(single_mass, method, rtol, theta0, v0):
    est = PayloadEstimator(single_mass, period=0.003, start=0.1, method=method)
    _feed(est, 0.142, theta0=theta0, v0=v0)
    assert est.released_at == pytest.approx(0.25, abs=0.003)
    assert_allclose(est.estimate, 0.142, rtol=rtol)


def test_estimate_outside_the_physical_range_is_rejected(single_mass):
    est = PayloadEstimator(single_mass, period=0.003, start=0.1, mass_range=(0.01, 0.1))
    _feed(est, 0.142)
    assert est.estimate is None
    assert "outside the physical range" in est.rejected


def test_no_motion_is_rejected(single_mass):
    est = PayloadEstimator(single_mass, period=0.003, start=0.1)
    for t in np.arange(0.0, 0.4, 0.003):
        est.update(t, 0.0, np.array([0.0]))
    assert est.estimate is None and "no motion" in est.rejected


def test_estimator_validation(single_mass):
    with pytest.raises(DesignError, match="estimator.window"):
        PayloadEstimator(single_mass, period=0.003, start=0.1, window=4)
    with pytest.raises(DesignError, match="estimator.mass_range"):
        PayloadEstimator(single_mass, period=0.003, start=0.1, mass_range=(0.1, 0.01))


# (18) and the intermediate form lag behind their 100 rad/s signal filter and parabola fit:
# at 18 g, under the nominal gain 3x too high until the release, 6.2 % (intermediate)
@pytest.mark.parametrize("method, rtol", [("double-integration", 0.01), ("intermediate", 0.07),
                                          ("acceleration", 0.07)])
@pytest.mark.parametrize("payload", [0.018, 0.054, 0.142])
def test_closed_loop_estimates_with_exact_sensors(single_mass, method, rtol, payload):
    ctrl = flexarm.build_controller(single_mass, "adaptive", estimator=method)
    result = flexarm.simulate(single_mass.with_tip_mass(payload), ctrl, duration=0.4,
                              sensors=Sensors.ideal())
    assert_allclose(result.payload_estimate, payload, rtol=rtol)


@pytest.mark.parametrize("payload", [0.018, 0.054, 0.142])
def test_double_integration_with_noisy_sensors_and_offset_start(single_mass, payload):
    for seed in range(3):
        ctrl = flexarm.build_controller(single_mass, "adaptive", initial_angle=0.5)
        result = flexarm.simulate(single_mass.with_tip_mass(payload), ctrl, seed=seed,
                                  duration=0.4, initial_motor_angle=0.5)
        assert_allclose(result.payload_estimate, payload, rtol=0.05)


def test_adaptive_gain_is_nominal_then_retuned(single_mass):
    """m̂_n is the nominal 54 g until the release, the released estimate until it is
    refined (its standard deviation within 2 %), then the refined one."""
    ctrl = flexarm.build_controller(single_mass, "adaptive")
    result = flexarm.simulate(single_mass.with_tip_mass(0.142), ctrl, duration=0.5)
    gain = result.signals["gain_kg"]
    (released, kind, text), (refined, kind2, _) = result.controller_events
    assert (kind, kind2) == ("estimate-released", "estimate-refined")
    assert 0.1 + 0.05 <= released < refined <= 0.1 + 0.4
    before = result.t < released - 1e-9
    between = ~before & (result.t < refined - 1e-9)
    assert_allclose(gain[before], 0.054)
    assert_allclose(gain[between], float(text.split(" g")[0]) / 1e3, rtol=1e-3)
    assert_allclose(gain[~before & ~between], result.payload_estimate)
    assert abs(result.payload_estimate / 0.142 - 1) < 0.03
    nominal = flexarm.build_controller(single_mass, "nominal")
    assert nominal.payload_estimate is None
    assert_allclose(flexarm.simulate(single_mass, nominal, duration=0.5).signals["gain_kg"], 0.054)
