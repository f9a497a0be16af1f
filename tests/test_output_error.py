"""The output-error payload estimator (issue 13): a bank of beam models (14) over the tip
mass, driven by the measured motor angle, fitted to the measured mass angles. Checked on
the simulator's runs (its plant integrates the full arm, not the bank's first-order-hold
beam), against the Cramér–Rao bound of the sensors
(:func:`flexarm.experiments.single_move.estimate_bound`) and against the tip relation (19)."""

import dataclasses
import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.adapt import PayloadEstimator
from flexarm.cli import main as cli_main
from flexarm.errors import DesignError
from flexarm.experiments.single_move import estimate_bound
from flexarm.model.arm import Arm, Maneuver
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.presets import paper_motor
from flexarm.model.reduction import reduce_arm

TWO = flexarm.load_arm("two-mass")
START = 0.1


@functools.lru_cache(maxsize=None)
def _nominal(name):
    return flexarm.build_controller(flexarm.load_arm(name), "nominal")


def _estimate(arm, payload, sensors, *, model=None, seed=0, stop=0.4, times=(),
              method="output-error", **options):
    """Feed the nominal move's measured angles to an estimator on ``model`` (default the
    nominal arm); ``(estimator, {time after the start: running estimate})``."""
    ctrl = _nominal(arm.name)
    result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=seed, sensors=sensors,
                              duration=stop)
    estimator = PayloadEstimator(arm if model is None else model, period=ctrl.period,
                                 start=START, method=method, release_after=stop - START - 0.01,
                                 max_time=10.0, max_uncertainty=0.0, **options)
    running = {}
    for t, motor, masses in zip(result.t, result.measured_motor_angle,
                                result.measured_mass_angles):
        estimator.update(t, motor, masses)
        for when in times:
            if abs(t - START - when) < 0.5 * ctrl.period:
                running[when] = (estimator.running, estimator.uncertainty)
    return estimator, running


@pytest.mark.parametrize("name, payload", [("two-mass", 0.018), ("two-mass", 0.054),
                                           ("two-mass", 0.133), ("two-mass", 0.3),
                                           ("single-mass", 0.142)])
def test_exact_sensors_give_the_mass(name, payload):
    # the plant's motion, measured exactly, 0.29 s of it: within 0.2 % (measured 0.01-0.10 %)
    arm = flexarm.load_arm(name)
    estimator, _ = _estimate(arm, payload, flexarm.Sensors.ideal())
    assert_allclose(estimator.estimate, payload, rtol=2e-3)
    assert estimator.uncertainty < 1e-3


@pytest.mark.parametrize("payload", [0.054, 0.133])
def test_a_wrong_beam_model_shows(payload):
    # the check above can fail: a bank whose beam is 5 % too stiff is 2.8-6.7 % off
    stiff = dataclasses.replace(TWO, beam=dataclasses.replace(
        TWO.beam, stiffness=TWO.beam.stiffness * 1.05, input=TWO.beam.input * 1.05,
        coupling=TWO.beam.coupling * 1.05, coupling_motor=TWO.beam.coupling_motor * 1.05))
    estimator, _ = _estimate(TWO, payload, flexarm.Sensors.ideal(), model=stiff)
    assert abs(estimator.estimate / payload - 1) > 0.02


@pytest.mark.parametrize("damping", [0.005, 0.02])
def test_a_damped_beam_gives_the_mass_and_an_undamped_bank_would_not(damping):
    # the bank is the plant's beam, modal damping included: within 0.1 % (measured
    # 0.002-0.013 %); a bank without the damping is 1.2 % (0.5 %) and 4.7 % (2 %) low at 133 g
    arm = dataclasses.replace(TWO, beam=dataclasses.replace(TWO.beam, damping=damping))
    for payload in (0.054, 0.133):
        estimator, _ = _estimate(arm, payload, flexarm.Sensors.ideal())
        assert_allclose(estimator.estimate, payload, rtol=1e-3)
    undamped, _ = _estimate(arm, 0.133, flexarm.Sensors.ideal(), model=TWO)
    assert undamped.estimate / 0.133 - 1 < -0.01


def test_a_dropped_sample_keeps_the_bank_in_time():
    # a non-finite motor (or mass) angle carries no residual, but the models are stepped
    # through it: one bad sample 0.05 s into the move leaves the estimate within 0.1 %
    # (skipping the step left it 2.9 % low)
    ctrl = _nominal("two-mass")
    result = flexarm.simulate(TWO.with_tip_mass(0.133), ctrl, seed=0,
                              sensors=flexarm.Sensors.ideal(), duration=0.4)
    for bad in ("motor", "mass"):
        estimator = PayloadEstimator(TWO, period=ctrl.period, start=START,
                                     method="output-error", release_after=0.29,
                                     max_uncertainty=0.0)
        for k, (t, motor, masses) in enumerate(zip(result.t, result.measured_motor_angle,
                                                   result.measured_mass_angles)):
            if k == 50:
                motor, masses = ((np.nan, masses) if bad == "motor"
                                 else (motor, np.array([masses[0], np.nan])))
            estimator.update(t, motor, masses)
        assert_allclose(estimator.estimate, 0.133, rtol=1e-3)


def test_a_mass_near_an_end_of_the_range_is_refined_not_rejected():
    # the bank reaches two steps beyond each end of mass_range: 133 g with the range
    # starting at 132.5 g is estimated, not rejected as outside it
    estimator, _ = _estimate(TWO, 0.133, flexarm.Sensors.ideal(), mass_range=(0.1325, 1.0))
    assert_allclose(estimator.estimate, 0.133, rtol=1e-3)
    estimator, _ = _estimate(TWO, 0.133, flexarm.Sensors.ideal(), mass_range=(0.02, 0.1335))
    assert_allclose(estimator.estimate, 0.133, rtol=1e-3)


@pytest.mark.parametrize("mass_range", [(1e-5, 100.0), (0.03, 0.3)])
def test_the_bank_is_as_fine_whatever_the_range(mass_range):
    # models every 4 % in ln m, however wide the range: within 0.1 % with exact sensors
    estimator, _ = _estimate(TWO, 0.133, flexarm.Sensors.ideal(), mass_range=mass_range)
    assert_allclose(estimator.estimate, 0.133, rtol=1e-3)


def test_calibration_offsets_are_fitted_away():
    # 2 and −1 mrad offsets on the mass sensors (0.1 mrad noise): within 0.5 % (measured
    # 0.18 and 0.34 %, as without the offsets)
    for payload in (0.054, 0.133):
        estimator, _ = _estimate(TWO, payload, flexarm.Sensors(mass_offset=(2e-3, -1e-3)))
        assert_allclose(estimator.estimate, payload, rtol=5e-3)


def test_spread_under_1_mrad_is_near_the_bound_and_stated():
    # 133 g, 1 mrad, 16 seeds, 0.12 s into the move: the spread of ln(m̂/m) is the
    # Cramér–Rao bound's (8.3 %) within 25 % (measured 0.080 over 20 seeds), and the
    # stated relative standard deviation is that spread within 40 %
    sensors = flexarm.Sensors(mass_noise=1e-3)
    logs, stated = [], []
    for seed in range(16):
        _, running = _estimate(TWO, 0.133, sensors, seed=seed, stop=0.23, times=(0.12,))
        value, uncertainty = running[0.12]
        logs.append(np.log(value / 0.133))
        stated.append(uncertainty)
    spread = np.std(logs, ddof=1)
    bound = estimate_bound(0.133, [0.12], sensors=sensors)["mass_angles"][0]
    assert 0.8 * bound < spread < 1.25 * bound
    assert 0.6 < np.median(stated) / spread < 1.4
    assert abs(np.mean(logs)) < 0.05


def test_early_estimates_are_far_tighter_than_the_tip_relations():
    # 133 g, 1 mrad, 0.075 s into the move (16 seeds): the middle 80 % of the estimates
    # span 0.81-1.72 of the true mass, against -1.0 to 3.96 for the tip relation (19)
    sensors = flexarm.Sensors(mass_noise=1e-3)
    ours, relation = [], []
    for seed in range(16):
        for method, out in (("output-error", ours), ("double-integration", relation)):
            _, running = _estimate(TWO, 0.133, sensors, seed=seed, stop=0.18, times=(0.075,),
                                   method=method)
            value = running[0.075][0]
            out.append(np.nan if value is None else value / 0.133)
    width = np.subtract(*np.nanpercentile(ours, [90, 10]))
    assert width < 1.0
    assert np.subtract(*np.nanpercentile(relation, [90, 10])) > 3 * width


def test_a_mass_beyond_the_bank_is_rejected_as_out_of_range():
    estimator, _ = _estimate(TWO, 0.3, flexarm.Sensors.ideal(), mass_range=(0.01, 0.2))
    assert estimator.estimate is None
    assert "outside the physical range" in estimator.rejected


def test_a_reduced_design_model_refuses_output_error():
    full_beam, _ = lumped_distributed_beam(length=1.0, flexural_rigidity=2.3625,
                                           linear_density=0.1, tip_mass=0.054, lumps=6)
    full = Arm(name="6-lump beam", motor=paper_motor(),
               beam=dataclasses.replace(full_beam, damping=0.005),
               maneuver=Maneuver(distance=0.3, duration=1.0))
    reduced = reduce_arm(full, 2, None)
    with pytest.raises(DesignError, match="output-error"):
        PayloadEstimator(reduced.arm, period=0.003, start=0.1, method="output-error",
                         reduction=reduced)


def test_offline_estimate_of_a_single_move_log(tmp_path, capsys):
    # flexarm estimate with the output-error fit on a run log of the single move at 133 g
    log = tmp_path / "run.csv"
    assert cli_main(["simulate", "two-mass", "--payload", "133g", "--controller", "adaptive",
                     "--adaptation", "single-move", "--duration", "1s", "--log", str(log)]) == 0
    capsys.readouterr()
    assert cli_main(["estimate", "two-mass", str(log), "--estimator", "output-error"]) == 0
    (line,) = [row for row in capsys.readouterr().out.splitlines() if row.startswith("estimate ")]
    assert abs(float(line.split()[1]) / 133 - 1) < 0.03      # 133.3 g


def test_no_motion_is_rejected_as_no_motion():
    # at rest every model fits alike: no estimate, and the rejection says why
    estimator = PayloadEstimator(TWO, period=0.003, start=START, method="output-error",
                                 release_after=0.15)
    rng = np.random.default_rng(0)
    for t in np.arange(0.0, 0.6, 0.003):
        estimator.update(t, 0.0, 1e-3 * rng.standard_normal(2))
    assert estimator.estimate is None and "no motion" in estimator.rejected
