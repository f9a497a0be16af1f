"""The baselines of issue 15: input shaping on the motor loop, the robust fixed design,
the oracle, and ``flexarm compare``.

The shaped controller runs in the compiled loop (``ctrl.step()`` replays a simulation
bit for bit). Its residual vibration on the single-mass arm (rigid motor + one clamped
mode; no friction, exact sensors) is judged against the shaper's formula
``V(ω)`` at the actual clamped frequency, relative to the same motor loop driven by the
unshaped profile: the motor loop is linear, so the ratio of the two residual amplitudes
is ``|S(jω)| = V(ω)`` — up to the coupling compensation (4), which acts on the angles
one sample late (observed: within 0.0012 of ``V``; tolerance 0.002 + 2 %).
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.analysis.batch import Scenario, run_scenario
from flexarm.analysis.compare import compare_figure, compare_summary
from flexarm.cli import main
from flexarm.control.design import build_controller, running_loop_poles
from flexarm.control.input_shaping import InputShaper, residual_vibration
from flexarm.control.minimum_phase import MinimumPhaseController
from flexarm.control.shaped import ShapedMotorController
from flexarm.errors import DesignError
from flexarm.sim.sensors import Sensors


def _replay(ctrl, result):
    ctrl.reset()
    clock = np.arange(result.t.size) * result.period
    return np.array([ctrl.step(clock[k], result.measured_motor_angle[k],
                               result.measured_mass_angles[k]) for k in range(clock.size)])


@pytest.mark.parametrize("arm_name, kind", [("single-mass", "zvd"), ("two-mass", "ei"),
                                            ("two-mass", "zv")])
def test_shaped_step_is_the_code_the_simulation_runs(arm_name, kind):
    nominal = flexarm.load_arm(arm_name)
    ctrl = build_controller(nominal, kind)
    assert isinstance(ctrl, ShapedMotorController) and ctrl.shaper.name == kind
    result = flexarm.simulate(nominal.with_tip_mass(0.1), ctrl, seed=3)
    assert_array_equal(_replay(ctrl, result), result.current_command)
    # the motor follows the shaped reference to the end and the tip reference is Pp
    assert_allclose(result.signals["motor_reference"][-1], ctrl.profile.final, rtol=1e-12)
    assert_allclose(result.tip_reference, ctrl.profile.evaluate(result.t), rtol=0, atol=1e-12)


def _frictionless(arm):
    return arm.with_motor(arm.motor.with_friction_scale(0.0))


def _residual(nominal, ctrl, payload, hold=1.0):
    arm = nominal.with_tip_mass(payload)
    result = flexarm.simulate(arm, ctrl, sensors=Sensors.ideal(), duration=ctrl.horizon + hold)
    late = result.t >= result.t[-1] - hold
    return float(np.max(np.abs(result.tip_angle[late] - ctrl.profile.final)))


@pytest.mark.parametrize("payload", [0.054, 0.162, 0.018, 0.07])
@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
def test_residual_vibration_of_the_shaped_arm_is_the_shapers(kind, payload):
    nominal = _frictionless(flexarm.load_arm("single-mass"))
    shaped = build_controller(nominal, kind)
    plain = ShapedMotorController(nominal, shaped.profile, shaped.motor_loop,
                                  InputShaper([1.0], [0.0]))
    omega = float(nominal.with_tip_mass(payload).natural_frequencies()[0])
    expected = residual_vibration(shaped.shaper, omega)
    ratio = _residual(nominal, shaped, payload) / _residual(nominal, plain, payload)
    if expected < 1e-6:     # ZV, ZVD at the design frequency
        assert ratio < 0.002   # observed ~1e-3
    else:                  # observed within 0.0012 of V
        assert_allclose(ratio, expected, rtol=0.02, atol=0.002)


def test_the_residual_check_can_fail():
    """A shaper designed 25 % off the arm's mode leaves vibration the nominal one does
    not."""
    nominal = _frictionless(flexarm.load_arm("single-mass"))
    good = build_controller(nominal, "zvd")
    bad = build_controller(nominal.with_tip_mass(0.054 * 1.25**2), "zvd")
    assert _residual(nominal, bad, 0.054) > 20 * _residual(nominal, good, 0.054)


def test_robust_design_has_the_best_worst_case():
    arm = flexarm.load_arm("single-mass")
    robust = build_controller(arm, "robust")
    nominal = build_controller(arm, "nominal")
    assert isinstance(robust, MinimumPhaseController) and robust.pd == nominal.pd
    mass = robust.robust_design["design_mass_kg"]
    payloads = np.geomspace(0.018, 0.162, 9)

    def worst(ctrl):
        return max(running_loop_poles(ctrl, tip_mass=p).real.max() for p in payloads)

    assert_allclose(worst(robust), robust.robust_design["worst_slowest_pole_per_s"], rtol=1e-9)
    assert worst(robust) < 0.0 < worst(nominal)     # the nominal design fails at 18 g
    for factor in (0.8, 1.25):   # perturbed design masses are worse in the worst case
        other = build_controller(arm.with_tip_mass(mass * factor), "nominal", pd=nominal.pd)
        assert worst(other) > worst(robust)


def test_oracle_is_the_nominal_design_for_the_true_payload():
    record = run_scenario(Scenario("single-mass", 0.018, "oracle", seed=1))
    nominal = run_scenario(Scenario("single-mass", 0.018, "nominal", seed=1))
    assert record["error"] is None and record["stable"]
    assert not nominal["stable"]
    arm = flexarm.load_arm("single-mass").with_tip_mass(0.018)
    direct = flexarm.simulate(arm, build_controller(arm, "nominal"), seed=1)
    assert_allclose(record["rms_tip_error_rad"],
                    math.sqrt(np.mean(direct.tip_error**2)), rtol=1e-12)


def test_hold_gives_the_residual_vibration():
    record = run_scenario(Scenario("single-mass", 0.162, "zvd", hold_s=1.0))
    assert record["hold_s"] == 1.0
    assert record["residual_vibration_rad"] > 0.05      # far outside the ZVD's band
    assert math.isnan(run_scenario(Scenario("single-mass", 0.054, "zvd"))["residual_vibration_rad"])


def test_ei_refuses_a_damped_mode():
    arm = flexarm.load_arm("single-mass")
    damped = arm.__class__(**{**{f: getattr(arm, f) for f in arm.__dataclass_fields__},
                              "beam": type(arm.beam)(**{**{f: getattr(arm.beam, f) for f in
                                                           arm.beam.__dataclass_fields__},
                                                        "damping": 0.02})})
    with pytest.raises(DesignError, match="undamped"):
        build_controller(damped, "ei")
    assert isinstance(build_controller(damped, "zvd"), ShapedMotorController)


def test_compare_summary_and_figure_from_a_batch():
    from flexarm.analysis.batch import run_batch
    from flexarm.analysis.compare import compare_scenarios

    scenarios = compare_scenarios("single-mass", [0.018, 0.054], ["nominal", "ei"], seeds=(0, 1))
    assert {s.hold_s for s in scenarios} == {1.0}
    table = run_batch(scenarios, workers=1)
    rows = compare_summary(table)
    assert list(rows["controller"]) == ["nominal", "ei"] * 2 and set(rows["runs"]) == {2}
    first = table[(table["payload_kg"] == 0.054) & (table["controller"] == "ei")]
    assert_allclose(rows.iloc[3]["residual_vibration_rad"], first["residual_vibration_rad"].mean())
    assert rows.iloc[0]["stable_fraction"] == 0.0 and math.isnan(rows.iloc[0]["settling_time_s"])
    figure = compare_figure(rows)
    assert [ax.get_xlabel() for ax in figure.axes] == ["tip mass (payload included) [g]"] * 3


@pytest.mark.slow
def test_compare_command_writes_table_summary_and_figure(tmp_path, capsys):
    out, summary, plot = tmp_path / "c.csv", tmp_path / "s.csv", tmp_path / "c.png"
    code = main(["compare", "single-mass", "--payload", "18g,162g", "--controller",
                 "nominal,zvd,oracle", "--workers", "1", "--no-progress", "--out", str(out),
                 "--summary", str(summary), "--plot", str(plot)])
    assert code == 0
    table = flexarm.analysis.sweep.read_sweep(out)
    assert len(table) == 6 and set(table["hold_s"]) == {1.0}
    rows = compare_summary(table)
    assert list(rows["controller"]) == ["nominal", "zvd", "oracle"] * 2
    assert plot.stat().st_size > 0 and summary.stat().st_size > 0
    assert not rows.iloc[0]["stable_fraction"] and rows.iloc[2]["stable_fraction"] == 1.0
    compare_figure(rows)


def test_compare_command_rejects_bad_input(capsys):
    assert main(["compare", "single-mass", "--payload", "54g", "--controller", "lqg"]) == 2
    assert "--controller" in capsys.readouterr().err
    assert main(["compare", "single-mass", "--payload", "54g", "--hold", "-1s"]) == 2
    assert "--hold" in capsys.readouterr().err


def test_two_mass_robust_feedback_is_tuned_for_the_whole_range():
    """General scheme: the gains of (14) are tuned for the worst case over 1/3-3x the
    payload (multi-model), better than the LQR family's best design mass alone, and a
    local optimum of that worst case (perturbing any gain makes it worse)."""
    arm = flexarm.load_arm("two-mass")
    robust = build_controller(arm, "robust")
    mass = robust.robust_design["design_mass_kg"]
    payloads = np.geomspace(0.018, 0.162, 9)

    def worst(ctrl):
        return max(running_loop_poles(ctrl, tip_mass=p).real.max() for p in payloads)

    assert robust.feedback.tuning == "given"
    assert_allclose(worst(robust), robust.robust_design["worst_slowest_pole_per_s"], rtol=1e-9)
    family = build_controller(arm.with_tip_mass(mass), "nominal")   # LQR for m̂ only
    assert worst(robust) < -2.5 and worst(family) > -1.0
    gains = robust.feedback.gains
    for i in range(gains.size):
        for factor in (0.95, 1.05):
            other = gains.copy()
            other[i] *= factor
            moved = build_controller(arm.with_tip_mass(mass), "nominal", feedback=other)
            assert worst(moved) > worst(robust)


def test_feedback_gains_can_be_given():
    arm = flexarm.load_arm("two-mass")
    gains = [-0.9, 0.6, 0.1, 0.15]
    ctrl = build_controller(arm, "nominal", feedback=gains)
    assert_allclose(ctrl.feedback.gains, gains, rtol=0)
    assert ctrl.feedback.tuning == "given"
    with pytest.raises(DesignError, match=r"feedback: expected .* 4 finite numbers for the 2-mass"):
        build_controller(arm, "nominal", feedback=[1.0, 2.0])
    with pytest.raises(DesignError, match=r"feedback: gains Lambda are for the general scheme"):
        build_controller(flexarm.load_arm("single-mass"), "nominal", feedback=[1.0])
    with pytest.raises(DesignError, match=r"no stable design found: with the feedback \(the given"):
        build_controller(arm, "nominal", feedback=[50.0, 50.0, 0.0, 0.0])


def test_compare_summary_and_figure_of_two_arms():
    from flexarm.analysis.batch import run_batch
    from flexarm.analysis.compare import compare_scenarios

    scenarios = (compare_scenarios("single-mass", [0.054, 0.1], ["nominal"])
                 + compare_scenarios("two-mass", [0.054, 0.1], ["nominal"]))
    table = run_batch(scenarios, workers=1)
    rows = compare_summary(table)
    assert list(rows["arm"]) == ["single-mass"] * 2 + ["two-mass"] * 2
    two = table[table["arm"] == "two-mass"]
    assert_allclose(rows.iloc[2]["rms_tip_error_rad"], two["rms_tip_error_rad"].iloc[0])
    figure = compare_figure(rows)
    assert len(figure.axes) == 6
    assert [figure.axes[i].get_title() for i in (1, 4)] == ["single-mass", "two-mass"]
    assert all(ax.get_xlabel() == "tip mass (payload included) [g]" for ax in figure.axes)


@pytest.mark.slow
def test_compare_command_takes_both_arms_in_one_call(tmp_path, capsys):
    out, plot = tmp_path / "both.parquet", tmp_path / "both.png"
    code = main(["compare", "single-mass", "two-mass", "--payload", "54g,133g", "--controller",
                 "nominal,zvd", "--no-progress", "--out", str(out), "--plot", str(plot)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "\nsingle-mass:\n" in printed and "\ntwo-mass:\n" in printed
    table = flexarm.analysis.sweep.read_sweep(out)
    assert list(dict.fromkeys(table["arm"])) == ["single-mass", "two-mass"] and len(table) == 8
    alone = flexarm.analysis.batch.run_batch(
        [Scenario("two-mass", 0.133, "zvd", hold_s=1.0)], workers=1)
    assert_allclose(table.iloc[-1]["rms_tip_error_rad"], alone.iloc[0]["rms_tip_error_rad"],
                    rtol=0, atol=0)
    assert plot.stat().st_size > 0


def test_compare_refuses_two_arms_of_one_name(tmp_path, capsys):
    with open("examples/three-mass.toml", encoding="utf-8") as handle:
        text = handle.read()
    for name in ("a.toml", "b.toml"):
        (tmp_path / name).write_text(text)
    assert main(["compare", str(tmp_path / "a.toml"), str(tmp_path / "b.toml"),
                 "--payload", "54g"]) == 2
    assert "distinct names" in capsys.readouterr().err


def test_comparison_tables_in_the_docs_are_those_of_its_data():
    """docs/comparison.md's tables are generated from docs/data/comparison.csv
    (compare_markdown); a changed number in either fails here."""
    import pandas as pd
    from pathlib import Path
    from flexarm.analysis.compare import compare_markdown

    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "comparison.md").read_text()
    summary = pd.read_csv(root / "docs" / "data" / "comparison.csv")
    for arm in ("single-mass", "two-mass"):
        assert compare_markdown(summary, arm, [0.018, 0.050, 0.098, 0.162]) in text
    beam = pd.read_csv(root / "docs" / "data" / "comparison_beam.csv")
    assert compare_markdown(beam, "distributed beam", [0.018, 0.050, 0.098, 0.162]) in text
    changed = summary.copy()
    changed.loc[0, "rms_tip_error_rad"] *= 1.01
    assert compare_markdown(changed, "single-mass", [0.018, 0.050, 0.098, 0.162]) not in text
