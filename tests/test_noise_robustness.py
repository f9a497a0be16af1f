"""The adaptive minimum-phase controller under realistic sensor noise (issue 11): the
current noise the loop makes from mass-angle noise (a linear analysis checked against
the simulator), the gain limit it implies, and stability of the default controller at
1 and 3 mrad on fixed seeds (docs/estimation.md has the 20-seed table)."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import run_record
from flexarm.control.discrete import DiscreteFilter
from flexarm.control.minimum_phase import noise_limited_gain
from flexarm.control.sampled_loop import current_noise_gain

ALPHA_100 = math.exp(-100.0 * 0.003)  # the paper's 100 rad/s filter at T = 3 ms


def _linear_arm(payload):
    """The single-mass arm without Coulomb friction or current limit: the loop is linear."""
    arm = flexarm.load_arm("single-mass").with_tip_mass(payload)
    return dataclasses.replace(arm, motor=dataclasses.replace(arm.motor, coulomb_friction=0.0,
                                                              current_limit=1e3))


@pytest.mark.parametrize("payload, cutoff", [(0.054, None), (0.054, 100.0), (0.142, 100.0)])
def test_the_current_noise_gain_is_the_noise_the_simulator_shows(payload, cutoff):
    """The steady-state current std of the discrete Lyapunov analysis against the
    simulator's, 1 mrad of white noise on the mass angle, frictionless, unsaturated and
    with an exact encoder so that both describe the same linear loop: within 5 % (the
    simulated std of 4 × 667 samples in the last 2 s has about ±2 % sampling error)."""
    arm = _linear_arm(payload)
    ctrl = flexarm.build_controller(arm, "nominal", measurement_filter=cutoff)
    gc = DiscreteFilter.from_tf(ctrl.gc)
    predicted = 1e-3 * current_noise_gain(arm, design=ctrl.motor_loop.design, gc_filter=gc,
                                          gain=payload, filter_alpha=ctrl.measurement_filter.alpha)
    stds = []
    for seed in range(4):
        result = flexarm.simulate(arm, ctrl, seed=seed, duration=4.0,   # mass noise only:
                                  sensors=flexarm.Sensors(mass_noise=1e-3, motor_resolution=0.0))
        late = result.t > 2.0                  # the move (to 1.1 s) and its tail are over
        stds.append(result.current[late].std())
    assert_allclose(np.mean(stds), predicted, rtol=0.05)
    # the filter is what cuts it: the analysis without it is ~3x off (the check can fail)
    if cutoff is not None:
        unfiltered = 1e-3 * current_noise_gain(arm, design=ctrl.motor_loop.design, gc_filter=gc,
                                               gain=payload)
        assert unfiltered > 2.5 * np.mean(stds)


def test_an_unstable_loop_has_no_finite_noise_gain():
    """Nominal gain 54 g on 15.73 g: the loop Fig. 14 shows unstable."""
    arm = _linear_arm(0.01573)
    ctrl = flexarm.build_controller(arm.with_tip_mass(0.054), "nominal", measurement_filter=None)
    gc = DiscreteFilter.from_tf(ctrl.gc)
    assert current_noise_gain(arm, design=ctrl.motor_loop.design, gc_filter=gc,
                              gain=0.054) == math.inf


def test_the_noise_limited_gain_is_the_largest_mass_within_the_budget():
    masses = np.array([0.01, 0.02, 0.04, 0.08, 0.16])
    gains = 10.0 * masses * 1e3            # A per rad: 0.1 A/mrad at 10 g, linear in the mass
    noise = 1e-3
    # within the budget: the estimate itself
    assert noise_limited_gain(masses, gains, 0.05, noise, 1.0)[0] == 0.05
    gain, predicted = noise_limited_gain(masses, gains, 0.12, noise, 1.0)
    assert_allclose(predicted, 1.2)        # 10 A/(kg·mrad) × 0.12 kg × 1 mrad
    assert_allclose(gain, 0.10)            # 1.0 A / (10 A/(kg·mrad) × 1 mrad), interpolated
    # nothing within the budget: the table's smallest mass; no noise measured: no limit
    assert noise_limited_gain(masses, gains, 0.12, noise, 0.01)[0] == 0.01
    assert noise_limited_gain(masses, gains, 0.12, math.nan, 1.0)[0] == 0.12
    assert noise_limited_gain(masses[:0], gains[:0], 0.12, noise, 1.0)[0] == 0.12


def _runs(payload, noise, seeds, kind="adaptive", **options):
    nominal = flexarm.load_arm("single-mass")
    ctrl = flexarm.build_controller(nominal, kind, **options)
    out = []
    for seed in seeds:
        result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=seed,
                                  sensors=flexarm.Sensors(mass_noise=noise))
        record = run_record(result, experiment="", figure=None, controller=kind)
        out.append((record, result))
    return out


@pytest.mark.parametrize("payload", [0.01573, 0.142])
def test_the_default_adaptive_controller_is_stable_at_1_mrad(payload):
    """Issue 11: at 1 mrad every adaptive run stable — 15.73 g (nominal tuning unstable,
    Fig. 14) and 142 g (retuned gain 2.6x the nominal) were 6/10 and 13/20 before."""
    for record, result in _runs(payload, 1e-3, range(6)):
        assert record["stable"], record
        assert abs(result.payload_estimate / payload - 1) < 0.15
        assert record["rms_tip_error_rad"] < 0.02


def test_the_papers_conditions_are_not_stable_at_1_mrad():
    """The same seeds with the paper's estimation (released at 0.15 s, no filter, no gain
    limit): some runs at 15.73 g diverge — what the defaults above change."""
    paper = dict(regression="mass", max_uncertainty=0.0, release_after=0.15,
                 measurement_filter=None, noise_budget=None)
    stable = [record["stable"] for record, _ in _runs(0.01573, 1e-3, range(6), **paper)]
    assert not all(stable)


@pytest.mark.slow
def test_at_3_mrad_the_gain_is_limited_and_the_runs_stay_stable():
    """142 g at 3 mrad: the full retuned gain would make ~3.4 A of current noise (std)
    with a 3 A amplifier; the default limits it (event "gain-limited"), every run is
    stable and tracks better than the nominal controller, and the amplifier saturates
    less than without the limit (measured 15 % of the samples against 25 %)."""
    def saturated(result):
        return float(np.mean(np.abs(result.current) >= 0.999 * 3.0))

    limited = _runs(0.142, 3e-3, range(4))
    nominal = _runs(0.142, 3e-3, range(4), kind="nominal")
    for (record, result), (fixed, _) in zip(limited, nominal):
        kinds = [event[1] for event in result.controller_events]
        assert "gain-limited" in kinds
        assert record["stable"], record
        assert record["rms_tip_error_rad"] < fixed["rms_tip_error_rad"]
    unlimited = _runs(0.142, 3e-3, range(4), noise_budget=None)
    assert (np.mean([saturated(result) for _, result in limited])
            < 0.8 * np.mean([saturated(result) for _, result in unlimited]))
