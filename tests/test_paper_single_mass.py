"""Section 6.1.3 reproduced in simulation: the qualitative results, asserted."""

import numpy as np
import pytest

import flexarm
from flexarm.analysis.metrics import run_record

NOMINAL = 0.054


def _record(arm, payload, controller, seed=0):
    ctrl = flexarm.build_controller(arm, controller)
    result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=seed)
    return run_record(result, experiment="test", figure=None, controller=controller)


@pytest.fixture(scope="module")
def records():
    arm = flexarm.load_arm("single-mass")
    return {(m, c): _record(arm, m, c) for m in (0.054, 0.142, 0.01573)
            for c in ("nominal", "adaptive")}


def test_fig11_nominal_tracks_at_54g(records):
    rec = records[(0.054, "nominal")]
    assert rec["stable"]
    assert rec["rms_tip_error_rad"] < 2e-3      # < 0.7 % of the 300 mrad move
    assert rec["final_tip_error_rad"] < 1e-3


def test_fig12_adaptive_at_54g_estimates_within_10_percent(records):
    rec = records[(0.054, "adaptive")]
    assert rec["stable"]
    assert abs(rec["payload_estimate_kg"] / NOMINAL - 1) < 0.10
    # retuning to a correct estimate costs nothing
    assert rec["rms_tip_error_rad"] < 1.2 * records[(0.054, "nominal")]["rms_tip_error_rad"]


def test_fig13_adaptive_tracks_clearly_better_at_142g(records):
    nominal, adaptive = records[(0.142, "nominal")], records[(0.142, "adaptive")]
    assert adaptive["stable"]
    assert adaptive["rms_tip_error_rad"] < 0.5 * nominal["rms_tip_error_rad"]
    assert abs(adaptive["payload_estimate_kg"] / 0.142 - 1) < 0.10


def test_fig14_nominal_unstable_adaptive_tracks_at_15_73g(records):
    nominal, adaptive = records[(0.01573, "nominal")], records[(0.01573, "adaptive")]
    assert not nominal["stable"]
    assert nominal["max_tip_error_rad"] > 1.0         # it really goes away, not a wobble
    assert adaptive["stable"]
    assert adaptive["rms_tip_error_rad"] < 1e-2


@pytest.mark.slow
@pytest.mark.parametrize("payload", [0.018, 0.025, 0.040, 0.080, 0.120, 0.162])
@pytest.mark.parametrize("seed", [0, 1])
def test_adaptive_across_the_papers_range(payload, seed):
    """1/3 to 3 times nominal: adaptive stable, tracking at least as well as nominal."""
    arm = flexarm.load_arm("single-mass")
    adaptive = _record(arm, payload, "adaptive", seed)
    nominal = _record(arm, payload, "nominal", seed)
    assert adaptive["stable"]
    assert abs(adaptive["payload_estimate_kg"] / payload - 1) < 0.10
    assert adaptive["rms_tip_error_rad"] <= 1.1 * nominal["rms_tip_error_rad"] or not nominal["stable"]
