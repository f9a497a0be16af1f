"""`flexarm design`: the report's numbers against the paper and independent computations."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.design_report import design_report, payload_range
from flexarm.cli import main


@pytest.fixture(scope="module")
def two_mass_report():
    arm = flexarm.load_arm("two-mass")
    return design_report(arm, flexarm.build_controller(arm, "adaptive"))


def test_two_mass_report(two_mass_report):
    r = two_mass_report
    assert r["scheme"] == "general" and r["minimum_phase"] is False
    assert_allclose(r["natural_frequencies_rad_s"], [6.014, 40.0116], rtol=1e-4)
    assert_allclose(sorted(z[0] for z in r["tip_zeros"]), [-35.683, 35.683], rtol=1e-4)
    assert_allclose(r["feedback_gains"], [0.4428, 0.5572, 0.0534, 0.1828], atol=6e-5)
    moduli = sorted(abs(complex(*p)) for p in r["closed_loop_poles"])
    assert_allclose(moduli[::2], [abs(-3.79 + 7.375j), abs(-6.61 + 40.506j)], rtol=1e-3)
    rng = r["payload_range_kg"]
    assert rng["retuned_whole_scan"]                  # pole placement: exact in the model
    lo, hi = rng["unadapted"]
    assert lo < 0.054 < hi and hi < 0.1               # nominal gains tolerate little
    law_lo, law_hi = rng["law_35_36"]
    assert law_lo > 0.030                              # the law fails at 30 g (see docs)


def test_single_mass_report():
    arm = flexarm.load_arm("single-mass")
    r = design_report(arm, flexarm.build_controller(arm, "adaptive"))
    assert r["scheme"] == "minimum-phase" and r["tip_zeros"] == []
    assert_allclose(r["feedback_gains"], [164.06, 0.22927, 0.010038], rtol=1e-4)
    assert_allclose(r["gc_z"]["numerator"][0], 3281.25, rtol=1e-9)
    # closed loop of (8) with Gc: roots of τ s³ + s² + Kp Td s + Kp
    pd = flexarm.control.PAPER_TIP_PD
    expected = np.sort_complex(np.roots([pd.tau, 1, pd.kp * pd.td, pd.kp]))
    assert_allclose(np.sort_complex([complex(*p) for p in r["closed_loop_poles"]]), expected)
    assert_allclose(r["motor_loop"]["step_overshoot"], 0.0670, atol=5e-4)


def test_payload_range_scan_is_contiguous_around_nominal(two_mass):
    # a synthetic pole function: poles move linearly with log(mass); 20 % reached at ×/÷ e^0.2
    def poles(mass):
        shift = np.log(mass / two_mass.tip_mass)
        base = np.array([-4 + 7j, -4 - 7j])
        return base * (1 + abs(shift))
    lo, hi, whole = payload_range(two_mass, poles, tolerance=0.2)
    assert not whole
    assert_allclose([lo, hi], [0.054 * np.exp(-0.2), 0.054 * np.exp(0.2)], rtol=0.02)


def test_design_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["design", "examples/three-mass.toml", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scheme: general" in text and "payload range" in text
    report = json.loads(out.read_text())
    for key in ("natural_frequencies_rad_s", "tip_zeros", "closed_loop_poles", "minimum_phase",
                "scheme", "feedback_gains"):
        assert key in report
    assert len(report["tip_zeros"]) == 4 and len(report["feedback_gains"]) == 6
    assert all(len(p) == 2 for p in report["closed_loop_poles"])


@pytest.mark.parametrize("payload, settled_within", [(0.060, 0.010), (0.030, 0.004)])
def test_three_mass_example_end_to_end(payload, settled_within):
    """n = 3, two non-minimum-phase pairs: general scheme, (18), retuning.

    Measured (seed 0): estimates −7 % at 60 g and −1 % at 30 g; at 30 g the run settles
    (2 mrad); at the nominal 60 g the hold still oscillates by ~6 mrad after 5 s — the
    LQR designed on the ideal-inner-loop model is poorly damped in the sampled loop for
    this arm (see examples/README.md). Asserted: what holds, with margin.
    """
    from flexarm.analysis.metrics import phase_rms_tip_error
    arm = flexarm.load_arm("examples/three-mass.toml")
    ctrl = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=0)
    assert abs(result.payload_estimate / payload - 1) < 0.15
    assert ctrl.retuned_gains is not None and ctrl.retuned_gains.size == 6
    assert phase_rms_tip_error(result) < 0.015
    final = np.abs(result.tip_error[result.t > result.t[-1] - 0.3])
    assert final.max() < settled_within


def test_report_gives_the_sampled_loop_and_its_stable_range():
    arm = flexarm.load_arm("single-mass")
    r = design_report(arm, flexarm.build_controller(arm, "adaptive"))
    stable = r["stable_payload_range_kg"]
    # Fig. 14: 15.73 g is outside the nominal controller's stable range, inside the retuned one
    assert stable["unadapted"][0] > 0.01573
    assert stable["retuned"][0] < 0.01573
    assert all(p[0] < 0 for p in r["sampled_data_poles"])
