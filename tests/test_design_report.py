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


@pytest.mark.parametrize("payload", [0.020, 0.060, 0.180])
def test_three_mass_example_end_to_end(payload):
    """n = 3, two non-minimum-phase pairs, 1/3 to 3 times the nominal tip mass: general
    scheme with the file's [controller] settings (feedback tuned on the sampled loop,
    estimator (19)), retuning. Measured (seed 0): estimates within 1 %, move RMS
    1-3 mrad, settled within 1.6 mrad."""
    from flexarm.analysis.metrics import phase_rms_tip_error, run_record
    arm = flexarm.load_arm("examples/three-mass.toml")
    assert arm.controller_options["feedback"] == "sampled"
    ctrl = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=0)
    record = run_record(result, experiment="test", figure=None, controller="adaptive")
    assert record["stable"]
    assert abs(record["payload_estimate_kg"] / payload - 1) < 0.05
    assert ctrl.retuned_gains is not None and ctrl.retuned_gains.size == 6
    assert phase_rms_tip_error(result) < 0.008


def test_lqr_feedback_is_poorly_damped_on_the_three_mass_arm():
    """Why the example asks for feedback = "sampled": the paper's LQR, designed for an
    ideal inner loop, leaves a 52 rad/s pair at Re ≈ −0.23 in the loop that runs."""
    from flexarm.control.sampled_loop import general_scheme_poles
    arm = flexarm.load_arm("examples/three-mass.toml")
    lqr = flexarm.build_controller(arm, "nominal", feedback="lqr")
    tuned = flexarm.build_controller(arm, "nominal")
    design = lqr.motor_loop.design
    slow_lqr = general_scheme_poles(arm, lqr.feedback.gains, design=design).real.max()
    slow_tuned = general_scheme_poles(arm, tuned.feedback.gains, design=design).real.max()
    assert -0.5 < slow_lqr < 0
    assert slow_tuned < 4 * slow_lqr


def test_the_report_says_which_feedback_tuning_is_in_effect(two_mass):
    """Issue 16: the report said "LQR (13)-(14)" with feedback="sampled" in effect."""
    import flexarm
    from flexarm.analysis.design_report import design_report

    plain = design_report(two_mass, flexarm.build_controller(two_mass, "nominal"))
    sampled = design_report(two_mass, flexarm.build_controller(two_mass, "nominal", feedback="sampled"))
    assert plain["feedback_form"].startswith("LQR (13)-(14): ")
    assert sampled["feedback_form"].startswith('LQR (13)-(14) re-tuned on the sampled loop (feedback="sampled")')
