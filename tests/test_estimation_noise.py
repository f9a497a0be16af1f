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
