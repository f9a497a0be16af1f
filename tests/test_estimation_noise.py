"""Payload estimates under realistic sensor noise (issue 11): the relation solved for
1/m (the default) is unbiased where the paper's form is attenuated, and its stated
standard deviation matches the spread it has. Fixed seeds; the margins are stated
beside each check (docs/estimation.md has the 20-seed table)."""

import numpy as np
import pytest

import flexarm

SEEDS = range(10)


def _estimates(arm_name, payload, noise, **options):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, "adaptive", **options)
    estimates, spreads = [], []
    for seed in SEEDS:
        result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=seed,
                                  sensors=flexarm.Sensors(mass_noise=noise),
                                  duration=ctrl.minimum_duration)
        assert result.payload_estimate is not None
        estimates.append(result.payload_estimate)
        spreads.append(result.payload_estimate_std / result.payload_estimate)
    return np.array(estimates) / payload - 1, np.array(spreads)


@pytest.mark.parametrize("arm_name, payload", [("single-mass", 0.142), ("two-mass", 0.133)])
def test_one_mrad_of_noise_leaves_the_default_estimate_unbiased(arm_name, payload):
    errors, spreads = _estimates(arm_name, payload, 1e-3)
    assert abs(errors.mean()) < 0.03             # |bias| < 3 % (issue 11's target)
    assert errors.std() < 0.07                   # spread < 7 % over 10 seeds (measured 5.1, 2.5 %)
    assert np.all(spreads <= 0.05 + 1e-12)       # nothing released above 5 %
    # the stated standard deviation is the spread the estimates have (within a factor 2)
    assert 0.5 < errors.std() / np.median(spreads) < 2.0


@pytest.mark.parametrize("arm_name, payload", [("single-mass", 0.142), ("two-mass", 0.133)])
def test_the_papers_form_is_biased_low_under_the_same_noise(arm_name, payload):
    """The same data through the paper's form: attenuated (errors in variables) — the
    check above can fail."""
    errors, _ = _estimates(arm_name, payload, 1e-3, regression="mass", max_uncertainty=0.0)
    assert errors.mean() < -0.02
    if arm_name == "single-mass":
        assert errors.mean() < -0.4              # measured −52 %


@pytest.mark.parametrize("arm_name, payload, offset", [
    ("single-mass", 0.142, 2e-3), ("two-mass", 0.133, (2e-3, 0.0)), ("two-mass", 0.133, (0.0, 2e-3))])
def test_a_calibration_offset_of_2_mrad_keeps_released_estimates_within_15_percent(
        arm_name, payload, offset):
    """Issue 11's target with 1 mrad of noise on top: every released estimate within
    15 % (measured: −7 % … +5 %); none is released far off."""
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, "adaptive")
    sensors = flexarm.Sensors(mass_noise=1e-3, mass_offset=offset)
    released = 0
    for seed in range(5):
        result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=seed,
                                  sensors=sensors, duration=ctrl.minimum_duration)
        assert np.all(np.abs(result.measured_mass_angles - result.mass_angles
                             - np.asarray(offset)).max(axis=0) < 6e-3)   # the offset is there
        if result.payload_estimate is not None:
            released += 1
            assert abs(result.payload_estimate / payload - 1) < 0.15
    assert released >= 4


def test_the_calibration_offset_fault_equals_the_sensor_offset(single_mass):
    """``CalibrationOffset`` (a fault from ``start`` on) and ``Sensors(mass_offset=…)``
    (a property of the sensor) are the same offset when the fault starts at 0 (an analog
    encoder: a quantised one turns the last bit of difference into µrad)."""
    from flexarm.sim import CalibrationOffset

    ctrl = flexarm.build_controller(single_mass, "adaptive")
    a = flexarm.simulate(single_mass, ctrl, seed=1,
                         sensors=flexarm.Sensors(motor_resolution=0.0, mass_offset=2e-3))
    b = flexarm.simulate(single_mass, ctrl, seed=1, sensors=flexarm.Sensors(motor_resolution=0.0),
                         faults=[CalibrationOffset("tip", 2e-3)])
    np.testing.assert_allclose(a.measured_mass_angles, b.measured_mass_angles, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.current_command, b.current_command, rtol=0, atol=1e-9)


@pytest.mark.parametrize("offset, message", [
    ("2mrad", "sensors.mass_offset: expected a finite angle in rad, or one per mass, got '2mrad'"),
    (float("nan"), "sensors.mass_offset: expected a finite angle in rad, or one per mass, got nan"),
    (True, "sensors.mass_offset: expected a finite angle in rad, or one per mass, got True"),
])
def test_bad_calibration_offsets_are_named(offset, message):
    from flexarm.errors import SimulationError

    with pytest.raises(SimulationError) as caught:
        flexarm.Sensors(mass_offset=offset)
    assert str(caught.value) == message


def test_one_offset_per_mass_or_one_for_all(two_mass):
    from flexarm.errors import SimulationError

    ctrl = flexarm.build_controller(two_mass, "nominal")
    with pytest.raises(SimulationError, match=r"^sensors.mass_offset: expected one offset, or 2 "
                                              r"\(one per mass\), got 3$"):
        flexarm.simulate(two_mass, ctrl, sensors=flexarm.Sensors(mass_offset=(0.0, 0.0, 1e-3)))


def test_the_papers_measurement_filter_keeps_the_retuned_single_mass_loop_stable():
    """1 mrad of noise at 142 g: without a filter (and without the gain limit) the retuned
    tip PD's lead turns the noise into saturated currents and some runs are lost; with
    the paper's 100 rad/s filter on the angles the tip law uses (the default), every run
    is stable and the estimate (fed the raw angles) stays unbiased."""
    from flexarm.analysis.metrics import run_record

    nominal = flexarm.load_arm("single-mass")
    verdicts = {}
    for cutoff in (None, 100.0):
        ctrl = flexarm.build_controller(nominal, "adaptive", measurement_filter=cutoff,
                                        noise_budget=None)
        verdicts[cutoff] = []
        for seed in range(10):
            result = flexarm.simulate(nominal.with_tip_mass(0.142), ctrl, seed=seed,
                                      sensors=flexarm.Sensors(mass_noise=1e-3))
            record = run_record(result, experiment="", figure=None, controller="adaptive")
            verdicts[cutoff].append((record["stable"], result.payload_estimate / 0.142 - 1))
    assert not all(stable for stable, _ in verdicts[None])
    assert all(stable for stable, _ in verdicts[100.0])
    errors = np.array([error for _, error in verdicts[100.0]])
    assert abs(errors.mean()) < 0.03 and errors.std() < 0.05


def test_the_default_filter_is_the_papers_on_the_minimum_phase_scheme_only(single_mass, two_mass):
    """``measurement_filter="auto"``: 100 rad/s on the minimum-phase scheme, none on the
    general one (whose LQR is designed without it) — bit-identical to saying so."""
    def currents(arm, **options):
        ctrl = flexarm.build_controller(arm, "adaptive", **options)
        return flexarm.simulate(arm.with_tip_mass(0.1), ctrl, seed=3, duration=0.8).current_command

    np.testing.assert_array_equal(currents(single_mass), currents(single_mass, measurement_filter=100.0))
    assert not np.array_equal(currents(single_mass), currents(single_mass, measurement_filter=None))
    np.testing.assert_array_equal(currents(two_mass), currents(two_mass, measurement_filter=None))
    with pytest.raises(flexarm.errors.DesignError, match=r"^measurement_filter: expected a corner "
                                                         r"frequency > 0 in rad/s or None, got -1"):
        flexarm.build_controller(single_mass, "adaptive", measurement_filter=-1.0)
