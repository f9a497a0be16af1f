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
    return design_report(arm, flexarm.build_controller(arm, "adaptive", retune="poles"))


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


def test_the_default_retuning_is_judged_on_the_loop_that_runs(two_mass):
    """retune="auto" (the default) redesigns the LQR for heavy estimates: its poles leave
    the nominal design's in the design model above ~80 g (so the 20 % range is no longer
    the whole scan, unlike pole placement above), but its sampled loop stays stable over
    the scan, and it is what the report says it uses."""
    r = design_report(two_mass, flexarm.build_controller(two_mass, "adaptive"))
    assert r["retune"] == "auto"
    assert not r["payload_range_kg"]["retuned_whole_scan"]
    low, high = r["stable_payload_range_kg"]["retuned"]
    assert low <= 0.018 and high >= 0.162


def test_single_mass_report():
    arm = flexarm.load_arm("single-mass")
    r = design_report(arm, flexarm.build_controller(arm, "adaptive", measurement_filter=None))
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


def test_the_default_tip_pd_is_retuned_for_the_measurement_filter(single_mass):
    """With the default 100 rad/s filter the paper's Gc would leave the loop that runs with
    ζ ≈ 0.11 (its slowest pair); Kp scaled by ≈ 0.75 gives back the unfiltered design's
    ζ ≈ 0.25, and the report shows the gains the controller runs."""
    from flexarm.control.discrete import DiscreteFilter
    from flexarm.control.sampled_loop import minimum_phase_scheme_poles

    def damping(ctrl, alpha):
        poles = minimum_phase_scheme_poles(single_mass, design=ctrl.motor_loop.design,
                                           gc_filter=DiscreteFilter.from_tf(ctrl.gc),
                                           gain=single_mass.tip_mass, filter_alpha=alpha)
        pair = poles[poles.imag > 0]
        slowest = pair[np.argmax(pair.real)]
        return -slowest.real / abs(slowest)

    paper = flexarm.build_controller(single_mass, "adaptive", measurement_filter=None)
    default = flexarm.build_controller(single_mass, "adaptive")
    alpha = default.measurement_filter.alpha
    assert_allclose(damping(paper, None), 0.246, atol=0.005)
    assert damping(paper, alpha) < 0.12                       # the paper's Gc behind the filter
    assert_allclose(damping(default, alpha), damping(paper, None), rtol=1e-6)
    assert_allclose(default.pd.kp / paper.pd.kp, 0.749, atol=0.002)
    assert (default.pd.td, default.pd.tau) == (paper.pd.td, paper.pd.tau)
    r = design_report(single_mass, default)
    assert_allclose(r["feedback_gains"][0], default.pd.kp)
