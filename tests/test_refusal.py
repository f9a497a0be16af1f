"""The design refusal says what is wrong and only what was checked to help
(flexarm.control.refusal, issue 29). The undamped beam: tests/test_reduction.py."""

from __future__ import annotations

import dataclasses

import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.control.design import running_loop_poles
from flexarm.control.minimum_phase import PAPER_TIP_PD
from flexarm.control.refusal import Remedy, UnstableDesignError, smallest_damping
from flexarm.errors import DesignError


def _refused(**arguments):
    with pytest.raises(UnstableDesignError) as info:
        flexarm.build_controller(**arguments)
    return info.value


def _each_remedy_helps(error, arguments):
    assert error.remedies
    for remedy in error.remedies:
        assert remedy.text in str(error)
        ctrl = flexarm.build_controller(**remedy.apply(arguments))
        slowest = running_loop_poles(ctrl).real.max()
        assert slowest < 0
        assert_allclose(slowest, remedy.slowest_pole, rtol=1e-9)


def test_given_gains_refused_name_the_default_feedback():
    arguments = {"arm": flexarm.load_arm("two-mass"), "controller": "nominal",
                 "feedback": [50.0, 50.0, 0.0, 0.0]}
    error = _refused(**arguments)
    assert isinstance(error, DesignError)
    assert "Cause: the feedback asked for" in str(error)
    assert [dict(r.changes) for r in error.remedies] == [{"feedback": "auto"}]
    _each_remedy_helps(error, arguments)
    assert "damping" not in str(error)  # the paper's undamped arm: not the cause here


@pytest.mark.parametrize("gain, remedies", [(2, [None, "halved"]), (4, [None])])
def test_a_tip_pd_of_too_high_gain_gets_the_changes_that_help(gain, remedies):
    """Minimum-phase scheme: Kp of (27) ×2 — the default PD and half the gain both help;
    ×4 — half the gain does not (×2 the paper's is still unstable), only the default."""
    pd = dataclasses.replace(PAPER_TIP_PD, kp=PAPER_TIP_PD.kp * gain)
    arguments = {"arm": flexarm.load_arm("single-mass"), "controller": "nominal", "pd": pd,
                 "measurement_filter": None}
    error = _refused(**arguments)
    found = [r.changes["pd"] for r in error.remedies]
    assert [None if p is None else "halved" for p in found] == remedies
    for p in found:
        if p is not None:
            assert_allclose(p.kp, pd.kp / 2, rtol=1e-12)
    _each_remedy_helps(error, arguments)
    assert "damping" not in str(error)


def test_no_remedy_found_says_what_was_tried():
    """A design that refuses every change: nothing is offered, and the message lists
    what was tried (the inner loop designed for the motor, the PD halved, then the damping
    up to 5 %)."""
    def never(arguments):
        raise DesignError("refused")

    error = UnstableDesignError("arm 'x': no stable design found.",
                                controller=flexarm.build_controller(flexarm.load_arm("single-mass"),
                                                                    "nominal"))
    from flexarm.control.refusal import diagnosed

    told = diagnosed(error, {"arm": flexarm.load_arm("single-mass"), "controller": "nominal",
                             "pd": None}, never)
    assert told.remedies == ()
    assert str(told).startswith("arm 'x': no stable design found. No single change tried helped "
                                "on this arm (tried: the inner loop designed for this arm's "
                                "motor: motor_loop=\"designed\"")
    assert ", a tip PD of half the gain: pd=LeadPD(" in str(told)
    assert "beam damping up to 5 %" in str(told) and "Change" not in str(told)


def test_smallest_damping_brackets_a_known_threshold():
    """A synthetic design that succeeds from ζ = 3.3e-4 on: found within the bracket
    (factor 1.075), rounded up to two digits, never below the threshold."""
    arm = flexarm.load_arm("two-mass")
    calls = []

    def design(arguments):
        zeta = arguments["arm"].beam.damping
        calls.append(zeta)
        if zeta < 3.3e-4:
            raise DesignError("refused")
        return flexarm.build_controller(arguments["arm"], "nominal")

    damping, pole = smallest_damping(design, {"arm": arm, "controller": "nominal"})
    assert 3.3e-4 <= damping <= 3.3e-4 * 1.075 * 1.04
    assert damping == float(f"{damping:.2g}")
    assert pole < 0 and len(calls) <= 9
    assert smallest_damping(lambda a: (_ for _ in ()).throw(DesignError("no")),
                            {"arm": arm}) is None


def test_remedy_is_frozen_and_applies_its_changes():
    remedy = Remedy("x", {"feedback": "auto"}, -1.0)
    assert remedy.apply({"feedback": "lqr", "arm": 1}) == {"feedback": "auto", "arm": 1}
    with pytest.raises(TypeError):
        remedy.changes["feedback"] = "lqr"
