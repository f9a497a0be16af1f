"""Issue 12, part 2: designs are checked on the loop that runs (the exact sampled-data
loop: inner loop with its delay, outer sampling, (17)); an unstable one is refused."""

import json
import math
import re
import tomllib

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.design_report import stable_range
from flexarm.cli import main
from flexarm.control.design import STABILITY_MARGIN, running_loop_poles
from flexarm.control.sampled_loop import general_scheme_matrices, general_scheme_poles
from flexarm.errors import DesignError
from flexarm.model.arm_file import parse_arm

EXAMPLE = "examples/distributed-beam.toml"


def three_lumps() -> str:
    """The example beam lumped into 3 masses, undamped, default sensors (the issue's case)."""
    text = open(EXAMPLE).read()
    text = text.replace("lumps = 10", "lumps = 3").replace("damping = 0.005", "")
    return text.replace('positions = ["0.25 m", "0.5 m"]', "")


@pytest.fixture(scope="module")
def beam():
    return parse_arm(tomllib.loads(three_lumps()))


@pytest.fixture
def beam_file(tmp_path):
    path = tmp_path / "beam3.toml"
    path.write_text(three_lumps())
    return str(path)


def test_the_paper_lqr_on_the_distributed_beam_is_unstable_where_it_runs(beam):
    """The issue's finding: LQR (13)-(14) on the 3-lump beam, stable in the design model,
    has poles near +3.76 ± 68.8j and +0.59 ± 160j in the loop that runs."""
    with pytest.raises(DesignError, match=r"no stable design found.*unstable on the nominal "
                                          r"arm.*Cause: the feedback asked for.*Change .*"
                                          r"feedback=\"auto\"") as info:
        flexarm.build_controller(beam, "nominal", feedback="lqr")
    # every suggestion was checked: applied, the design succeeds
    assert info.value.remedies
    for remedy in info.value.remedies:
        ctrl = flexarm.build_controller(**remedy.apply({"arm": beam, "controller": "nominal",
                                                        "feedback": "lqr"}))
        assert running_loop_poles(ctrl).real.max() < 0
    lqr = flexarm.control.feedback.lqr_design(beam, [1, 1, 2, 0, 0, 0], 1.0)
    assert lqr.poles.real.max() < 0
    design = flexarm.control.PAPER_MOTOR_LOOP
    poles = general_scheme_poles(beam, lqr.gains, design=design)
    unstable = np.sort_complex(poles[(poles.real > 0) & (poles.imag > 0)])
    assert_allclose(unstable, [0.5886 + 160.2j, 3.763 + 68.76j], rtol=2e-3)


def test_default_design_is_stable_where_it_runs(beam):
    ctrl = flexarm.build_controller(beam, "adaptive")
    assert ctrl.feedback.tuning == "sampled"          # "auto" re-tuned the LQR
    poles = running_loop_poles(ctrl)
    assert poles.real.max() <= -STABILITY_MARGIN
    # designed on the first 2 modes (the third, 167 rad/s, is above the inner loop's
    # 139 rad/s bandwidth), measured at the 1st and 3rd masses of the full arm (0.167 m and the tip)
    reduction = ctrl.reduction
    assert reduction.modes == 2 and reduction.indices.tolist() == [0, 2]
    assert ctrl.feedback.gains.size == 4
    # the step matrices of the full loop, multiplied out sample by sample
    update, hold = general_scheme_matrices(beam, ctrl.feedback.gains,
                                           design=ctrl.motor_loop.design,
                                           outer_ratio=ctrl.outer_ratio, model=ctrl.arm,
                                           measurement=reduction.measurement)
    mu = np.linalg.eigvals(hold @ update)
    direct = np.log(mu[np.abs(mu) > 1e-6].astype(complex)) / ctrl.outer_period
    slow = np.sort_complex(poles[np.abs(np.exp(poles * ctrl.outer_period)) > 1e-6])
    assert_allclose(slow, np.sort_complex(direct), rtol=1e-7)


def test_paper_presets_keep_the_paper_design(two_mass):
    """"auto" keeps the LQR (34) of the two-mass arm: its loop that runs is at −2.34."""
    ctrl = flexarm.build_controller(two_mass, "nominal")
    assert ctrl.feedback.tuning == "lqr"
    assert_allclose(ctrl.feedback.gains, [0.4428, 0.5572, 0.0534, 0.1828], atol=6e-5)
    assert_allclose(running_loop_poles(ctrl).real.max(), -2.338, atol=2e-3)


def test_stable_range_bisects_the_boundary(two_mass):
    """A synthetic loop stable for masses in [20 g, 150 g]: the range ends there to the
    bisection's tolerance, not on the scan grid; unstable at nominal -> None."""
    def poles(mass):
        return np.array([(mass - 0.150) * (mass - 0.020) * 100 + 0.5j])

    lo, hi = stable_range(two_mass, poles)
    assert_allclose([lo, hi], [0.020, 0.150], rtol=3e-3)
    assert stable_range(two_mass, lambda m: np.array([0.1 + 1j])) is None
    # stable everywhere: the scan's ends
    lo, hi = stable_range(two_mass, lambda m: np.array([-1.0]))
    assert_allclose([lo, hi], [0.0054, 0.54], rtol=1e-12)


def test_design_cli_reports_grams_not_nan(tmp_path, capsys, beam_file):
    out = tmp_path / "d.json"
    assert main(["design", beam_file, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert not re.search(r"\bnan\b", text)
    report = json.loads(out.read_text())
    assert report["running_loop"]["stable"]
    assert report["running_loop"]["slowest_real_part_per_s"] <= -STABILITY_MARGIN
    for key in ("retuned", "unadapted"):
        lo, hi = report["stable_payload_range_kg"][key]
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= 0.064 <= hi
    # the payload ranges of a sampled design compare the poles of the loop that runs
    assert report["payload_range_kg"]["model"].startswith("loop that runs")
    lo, hi = report["payload_range_kg"]["retuned"]
    assert lo < 0.064 < hi


def test_design_cli_refuses_an_unstable_design(tmp_path, capsys):
    text = three_lumps() + '\n[controller]\nfeedback = "lqr"\ndesign_modes = 3\n'
    path = tmp_path / "lqr.toml"
    path.write_text(text)
    assert main(["design", str(path)]) == 2
    err = capsys.readouterr().err
    assert "no stable design found" in err and "Traceback" not in err


def test_design_cli_exits_non_zero_on_an_unstable_running_loop(tmp_path, capsys, monkeypatch):
    """Should an unstable design get past build_controller's check (here: the check
    switched off), `flexarm design` still prints it, says so, and exits with 1."""
    import flexarm.control.design as design

    def unchecked(controller, reduction):
        controller.reduction = reduction
        return controller

    monkeypatch.setattr(design, "checked", unchecked)
    path = tmp_path / "lqr.toml"
    path.write_text(three_lumps() + '\n[controller]\nfeedback = "lqr"\ndesign_modes = 3\n')
    assert main(["design", str(path)]) == 1
    captured = capsys.readouterr()
    assert "-- UNSTABLE" in captured.out
    assert "the loop that runs is unstable on the nominal arm" in captured.err
    assert "none (unstable at the nominal tip mass)" in captured.out


def test_design_plot_draws_the_spillover(tmp_path, capsys):
    from flexarm.analysis.design_report import tip_frequency_response

    arm = flexarm.load_arm(EXAMPLE)
    # the state-space response against the tip transfer function (6), off resonance
    w = np.array([2.0, 30.0, 120.0])
    tf = arm.tip_transfer_function()
    assert_allclose(tip_frequency_response(arm, w), tf(1j * w), rtol=1e-8)
    out = tmp_path / "spill.png"
    assert main(["design", EXAMPLE, "--plot", str(out)]) == 0
    assert out.stat().st_size > 10_000
