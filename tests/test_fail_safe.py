"""The fail-safe controller of issue 6: measurement screening (control/guard.py), hold,
fallback, non-finite internals and the estimate's events — on the controllers directly
and through short simulations."""

import functools
import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import flexarm
from flexarm.control.guard import MeasurementGuard, SafetySettings
from flexarm.errors import DesignError, SimulationError
from flexarm.sim.faults import NoiseBurst, SensorDropout

PERIOD = 0.003


@functools.lru_cache(maxsize=None)
def _design(arm_name, kind, safety=None):
    """A controller for the preset (cached: every user resets it first)."""
    return flexarm.build_controller(flexarm.load_arm(arm_name), kind, safety=safety)


def _controller(arm, kind, safety=None):
    ctrl = _design(arm.name, kind, safety)
    ctrl.reset()
    return ctrl


def _twin_runs(arm, kind, values, *, safety=None):
    """Feed the sequence of (t, motor, masses) to the reset controller; its currents."""
    ctrl = _controller(arm, kind, safety)
    return ctrl, [ctrl.step(t, m, np.array(x, dtype=float)) for t, m, x in values]


def _rest_trajectory(arm, steps=120):
    """Measurements of an arm resting at 0.01 rad with a small tip wobble."""
    rng = np.random.default_rng(1)
    values = []
    for k in range(steps):
        masses = 0.01 + 1e-4 * rng.standard_normal(arm.n)
        values.append((k * PERIOD, 0.01 + 1e-5 * k, masses.tolist()))
    return values


# ---------------------------------------------------------------------------- settings

@pytest.mark.parametrize("field, value, message", [
    ("max_speed", 0.0, r"safety\.max_speed: expected a finite number > 0 rad/s, got 0\.0"),
    ("max_speed", -5, r"safety\.max_speed: expected a finite number > 0 rad/s, got -5"),
    ("max_speed", math.inf, r"safety\.max_speed: expected a finite number > 0 rad/s, got inf"),
    ("max_speed", "50", r"safety\.max_speed: expected a finite number > 0 rad/s, got '50'"),
    ("max_speed", None, r"safety\.max_speed: .* got None"),
    ("max_bad_samples", 0, r"safety\.max_bad_samples: expected an integer >= 1, got 0"),
    ("max_bad_samples", 2.5, r"safety\.max_bad_samples: expected an integer >= 1, got 2\.5"),
    ("max_bad_samples", True, r"safety\.max_bad_samples: expected an integer >= 1, got True"),
    ("fallback", "stop", r"safety\.fallback: expected one of rest, nominal, got 'stop'"),
    ("mass_range", (0.1, 0.05), r"safety\.mass_range: expected 0 < low < high, finite, in kg, got \(0\.1, 0\.05\)"),
    ("mass_range", (0.0, 1.0), r"safety\.mass_range: expected 0 < low < high"),
    ("mass_range", (0.01, math.inf), r"safety\.mass_range: expected 0 < low < high"),
    ("mass_range", "heavy", r"safety\.mass_range: expected \(low, high\) in kg, got 'heavy'"),
])
def test_bad_safety_settings_name_the_field(field, value, message):
    with pytest.raises(DesignError, match=message):
        SafetySettings(**{field: value})


def test_safety_defaults_and_build_controller_checks_its_type(single_mass):
    s = SafetySettings()
    assert (s.max_speed, s.max_bad_samples, s.fallback, s.mass_range) == (2000.0, 20, "rest", None)
    assert SafetySettings(max_bad_samples=np.int64(3)).max_bad_samples == 3
    with pytest.raises(DesignError, match=r"^safety: expected a SafetySettings or None, got 'rest'$"):
        flexarm.build_controller(single_mass, "nominal", safety="rest")
    ctrl = flexarm.build_controller(single_mass, "adaptive", safety=SafetySettings(mass_range=(0.02, 0.2)))
    assert ctrl.estimator.mass_range == (0.02, 0.2)
    assert ctrl.safety.mass_range == (0.02, 0.2)


# ---------------------------------------------------------------------------- the rule

def _guard(max_speed=2.0, period=0.5, n=2, **kw):
    """L = max_speed · period = 1.0 rad exactly."""
    return MeasurementGuard(SafetySettings(max_speed=max_speed, **kw), period=period, n=n)


def test_first_sample_only_needs_to_be_finite():
    g = _guard()
    assert g.screen(0.0, 1e6, np.array([-1e6, 3.0])) is False  # first sample: slow path
    assert g.bad_samples == 0 and g.ready
    assert g.screen(0.5, 1e6 + 1.0, np.array([-1e6, 3.0])) is True  # |Δ| = L: good


def test_a_jump_bigger_than_max_speed_times_period_is_held():
    g = _guard()
    g.screen(0.0, 0.0, np.array([0.0, 0.0]))
    assert g.screen(0.5, 1.0, np.array([-1.0, 0.5])) is True         # exactly L: good
    assert g.screen(1.0, 1.0, np.array([-1.0, 0.5 + 1.0000001])) is False
    assert g.mass_angles.tolist() == [-1.0, 0.5] and g.motor_angle == 1.0
    assert g.bad_samples == 1 and g.channel_bad_samples == [0, 0, 1]
    t, kind, detail = g.events[-1]
    assert (t, kind) == (1.0, "bad-sample") and detail.startswith("mass2 read 1.5000001, held 0.5")
    # two samples since the last good value: 2 L allowed
    assert g.screen(1.5, 1.0, np.array([-1.0, 2.5])) is False  # back to the fast path next
    assert g.bad_samples == 1 and g.mass_angles.tolist() == [-1.0, 2.5]
    assert g.screen(2.0, 1.0, np.array([-1.0, 2.5])) is True


def test_allowed_change_grows_with_the_samples_since_the_last_good_value():
    g = _guard()
    g.screen(0.0, 0.0, np.array([0.0, 0.0]))
    for k in range(1, 4):
        g.screen(0.5 * k, 0.0, np.array([math.nan, 0.0]))
    # k_c = 4 now: |Δ| = 4 L is good, a hair more is not
    assert g.screen(2.0, 0.0, np.array([4.0000001, 0.0])) is False
    assert g.bad_samples == 4
    assert g.screen(2.5, 0.0, np.array([5.0, 0.0])) is False  # 5 L with k_c = 5: good
    assert g.bad_samples == 4 and g.mass_angles[0] == 5.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_held_and_counted(bad):
    g = _guard()
    g.screen(0.0, 0.2, np.array([0.1, 0.3]))
    assert g.screen(0.5, bad, np.array([0.1, bad])) is False
    assert g.motor_angle == 0.2 and g.mass_angles.tolist() == [0.1, 0.3]
    assert g.bad_samples == 1 and g.channel_bad_samples == [1, 0, 1]
    assert g.consecutive == 1 and g.motor_consecutive == 1 and not g.motor_good


def test_wrong_number_of_masses_is_a_caller_error():
    g = _guard()
    with pytest.raises(SimulationError, match=r"^mass_angles: expected 2 angles, got shape \(3,\)$"):
        g.screen(0.0, 0.0, np.zeros(3))


def test_fallback_after_max_bad_samples_in_a_row_and_not_before():
    g = _guard(max_bad_samples=3)
    g.screen(0.0, 0.0, np.zeros(2))
    g.screen(0.5, 0.0, np.array([math.nan, 0.0]))
    g.screen(1.0, 0.0, np.array([math.nan, 0.0]))
    g.screen(1.5, 0.0, np.zeros(2))                  # a good sample resets the run
    assert g.mode == "normal" and g.consecutive == 0
    for k in range(3):
        g.screen(2.0 + 0.5 * k, 0.0, np.array([0.0, math.nan]))
    assert g.mode == "rest" and g.fallback_time == 3.0
    assert [e[1] for e in g.events].count("fallback") == 1
    assert g.events[-1][2] == "rest: 3 bad samples in a row; the motor held at 0 rad"
    g.reset()
    assert (g.mode, g.events, g.bad_samples) == ("normal", [], 0)


# ---------------------------------------------------------------------------- controllers

@pytest.mark.parametrize("arm_name", ["single-mass", "two-mass"])
@pytest.mark.parametrize("kind", ["nominal", "adaptive"])
def test_a_held_sample_gives_the_same_current_as_feeding_the_held_value(arm_name, kind):
    arm = flexarm.load_arm(arm_name)
    values = _rest_trajectory(arm)
    held = list(values)
    broken = list(values)
    for k in (30, 31, 70):  # NaN tip, a 30 rad jump of the motor
        t, motor, masses = values[k]
        last_t, last_motor, last_masses = held[k - 1]
        if k == 70:
            broken[k] = (t, motor + 30.0, masses)
            held[k] = (t, last_motor, masses)
        else:
            broken[k] = (t, motor, masses[:-1] + [math.nan])
            held[k] = (t, motor, masses[:-1] + [last_masses[-1]])
    ctrl, currents = _twin_runs(arm, kind, broken)
    bad = ctrl.bad_samples
    times = [e[0] for e in ctrl.events if e[1] == "bad-sample"]
    _, reference = _twin_runs(arm, kind, held)
    assert_array_equal(currents, reference)       # exactly: same values, same arithmetic
    assert bad == 3
    assert times == [values[k][0] for k in (30, 31, 70)]


@pytest.mark.parametrize("arm_name", ["single-mass", "two-mass"])
def test_the_guard_never_fires_on_good_measurements(arm_name):
    """A fault-free run gives the same result with a guard that can never fire."""
    arm = flexarm.load_arm(arm_name)
    a = flexarm.simulate(arm.with_tip_mass(0.09), _design(arm_name, "nominal"), duration=1.5)
    blind = _design(arm_name, "nominal", SafetySettings(max_speed=1e12))
    b = flexarm.simulate(arm.with_tip_mass(0.09), blind, duration=1.5)
    assert_array_equal(a.current_command, b.current_command)
    assert a.controller_events == () and a.bad_samples == 0


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("arm_name", ["single-mass", "two-mass"])
@pytest.mark.parametrize("kind", ["nominal", "adaptive"])
def test_step_never_raises_and_stays_within_the_current_limit(arm_name, kind):
    arm = flexarm.load_arm(arm_name)
    ctrl = _controller(arm, kind)
    rng = np.random.default_rng(3)
    garbage = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0]
    limit = arm.motor.current_limit
    for k in range(400):
        t = k * PERIOD
        motor = garbage[rng.integers(len(garbage))] if k % 3 else 0.0
        masses = [garbage[rng.integers(len(garbage))] for _ in range(arm.n)]
        current = ctrl.step(t, motor, np.array(masses))
        assert math.isfinite(current) and abs(current) <= limit
    assert ctrl.bad_samples > 100
    assert any(e[1] == "fallback" for e in ctrl.events)


def test_first_samples_bad_give_zero_current(single_mass):
    ctrl = _controller(single_mass, "nominal")
    assert ctrl.step(0.0, math.nan, np.array([0.0])) == 0.0
    assert ctrl.events == [(0.0, "bad-sample", "motor read nan, nothing to hold")]
    assert ctrl.step(0.003, 0.0, np.array([math.nan])) == 0.0  # mass held at 0, at rest
    assert ctrl.events[-1] == (0.003, "bad-sample", "mass1 read nan, held 0")


def test_long_dropout_falls_back_to_rest_at_the_last_good_motor_angle(single_mass):
    values = _rest_trajectory(single_mass, steps=60)
    for k in range(20, 60):
        t, motor, masses = values[k]
        values[k] = (t, motor, [math.nan])
    ctrl, currents = _twin_runs(single_mass, "nominal", values)
    fallback = [e for e in ctrl.events if e[1] == "fallback"]
    assert len(fallback) == 1
    t, _, detail = fallback[0]
    assert t == pytest.approx(39 * PERIOD)                       # the 20th bad sample
    assert detail.startswith("rest: 20 bad samples in a row; the motor held at ")
    assert ctrl.guard.rest_angle == values[39][1]               # the motor still read
    assert ctrl.signals()["motor_reference"] == values[39][1]
    assert ctrl.signals()["tip_reference"] == values[39][1]
    assert all(math.isfinite(c) and abs(c) <= 3.0 for c in currents)
    assert ctrl.bad_samples == 40


def test_motor_encoder_outage_gives_zero_current_even_with_nominal_fallback(single_mass):
    safety = SafetySettings(fallback="nominal", max_bad_samples=5)
    values = _rest_trajectory(single_mass, steps=40)
    for k in range(10, 30):
        t, motor, masses = values[k]
        values[k] = (t, math.nan, masses)
    ctrl, currents = _twin_runs(single_mass, "nominal", values, safety=safety)
    fallback = [e for e in ctrl.events if e[1] == "fallback"]
    assert [e[2].split(":")[0] for e in fallback] == ["rest"]
    assert "5 bad motor-encoder samples in a row" in fallback[0][2]
    assert currents[14:30] == [0.0] * 16
    assert ctrl.guard.rest_angle == values[30][1]              # held where it reads again


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_non_finite_internal_state_is_not_used(single_mass, two_mass):
    mp = _controller(single_mass, "nominal")
    mp.gain = math.nan                                         # a corrupt tuning
    current = mp.step(0.2, 0.01, np.array([0.01]))
    assert math.isfinite(current) and abs(current) <= 3.0
    kinds = [e[1] for e in mp.events]
    assert kinds == ["non-finite-output", "fallback"]
    assert mp.events[0][2] == "motor reference was nan; not used, the motor is brought to rest"
    general = _controller(two_mass, "nominal")
    general.gains = np.full(4, np.inf)
    assert general.step(0.0, 0.0, np.zeros(2)) == 0.0         # at rest: held at 0 rad
    assert [e[1] for e in general.events] == ["non-finite-output", "fallback"]
    assert general.signals()["motor_reference"] == 0.0


def test_nominal_fallback_restores_the_nominal_gain(single_mass):
    """Adaptive single-mass arm at 142 g: the estimate is released at 0.2 s (refined at
    0.24 s); a 0.2 s tip dropout from 0.5 s makes the ``nominal`` fallback put back 54 g."""
    ctrl = flexarm.build_controller(single_mass, "adaptive", safety=SafetySettings(fallback="nominal"))
    result = flexarm.simulate(single_mass.with_tip_mass(0.142), ctrl, duration=0.8,
                              faults=[SensorDropout("tip", 0.5, 0.2)])
    kinds = [e[1] for e in result.controller_events if e[1] != "bad-sample"]
    assert kinds == ["estimate-released", "estimate-refined", "fallback"]
    t_fallback = [e[0] for e in result.controller_events if e[1] == "fallback"][0]
    assert t_fallback == pytest.approx(0.5 + 19 * PERIOD, abs=PERIOD)
    gain = result.signals["gain_kg"]
    assert abs(gain[result.t < t_fallback - 1e-9][-1] / 0.142 - 1) < 0.05   # retuned
    assert_array_equal(gain[result.t >= t_fallback - 1e-9], 0.054)           # nominal again
    assert np.all(np.isfinite(result.current_command))


def test_general_nominal_fallback_in_identification_ends_it_with_nominal_tuning(two_mass):
    ctrl = _design("two-mass", "adaptive", SafetySettings(fallback="nominal"))
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), ctrl, duration=0.6,
                              faults=[SensorDropout("tip", 0.15, 0.1)])
    assert [e[1] for e in result.controller_events if e[1] != "bad-sample"] == ["fallback"]
    assert result.payload_estimate is None
    assert ctrl.supervisor.transitions[1][2] == flexarm.adapt.supervisor.Phase.RETURN
    assert_array_equal(ctrl.gains, ctrl.feedback.gains)
    assert ctrl.tip_mass_model == two_mass.tip_mass


def test_estimate_outside_the_configured_range_is_rejected_and_reported(single_mass):
    safety = SafetySettings(mass_range=(0.03, 0.08))
    ctrl = flexarm.build_controller(single_mass, "adaptive", safety=safety)
    result = flexarm.simulate(single_mass.with_tip_mass(0.142), ctrl, duration=0.4)
    assert result.payload_estimate is None
    (t, kind, detail), = result.controller_events
    # rejected as soon as it is certain (5 %), 0.1 s after the start at the default noise
    assert kind == "estimate-rejected" and 0.1 + 0.05 <= t <= 0.1 + 0.15
    assert detail.startswith("estimate 0.14")   # 144.2 g, released 0.1 s after the start
    assert detail.endswith("kg outside the physical range [0.03, 0.08] kg; nominal tuning kept (54 g)")
    assert_array_equal(result.signals["gain_kg"], 0.054)


def test_general_scheme_reports_released_and_inconsistent_estimates(two_mass):
    ctrl = _design("two-mass", "adaptive")
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), ctrl, duration=0.5)
    friction, (t, kind, detail) = result.controller_events   # the motor's friction fitted too
    assert friction.kind == "friction-estimated" and friction.time == t
    assert kind == "estimate-released"
    assert detail.endswith("; gains retuned (auto: lqr, the least current noise)")
    assert abs(float(detail.split(" g")[0]) / 133 - 1) < 0.15
    spread = float(detail.split("± ")[1].split(" %")[0]) / 100
    assert spread == pytest.approx(result.payload_estimate_std / result.payload_estimate, rel=0.05)
    # the paper's (18), 10 mrad of extra noise on the mass sensors during the
    # identification: it never settles within ±3 % and is rejected 0.3 s after the start
    paper = flexarm.build_controller(two_mass, "adaptive", estimator="acceleration",
                                     regression="mass", max_uncertainty=0.0)
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), paper, duration=0.5,
                              faults=[NoiseBurst("masses", 0.1, 0.3, 1e-2)])
    (t, kind, detail), = result.controller_events
    assert kind == "estimate-rejected" and detail.startswith("not consistent within 0.3 s")
    assert t == pytest.approx(0.4, abs=PERIOD)
    assert detail.endswith("; nominal tuning kept (54 g)")
    assert_array_equal(paper.gains, paper.feedback.gains)
    assert result.payload_estimate is None


def test_an_uncertain_estimate_is_refused_not_released(two_mass):
    """8 mrad of noise on the tip during the identification: the default (19) fit
    settles, but its standard deviation stays above 5 % — rejected as uncertain at 0.3 s,
    the nominal tuning kept. Without the check the same data release an estimate."""
    burst = [NoiseBurst("tip", 0.1, 0.3, 8e-3)]
    unchecked = flexarm.build_controller(two_mass, "adaptive", max_uncertainty=0.0)
    released = flexarm.simulate(two_mass.with_tip_mass(0.133), unchecked, duration=0.5,
                                faults=burst)
    assert released.payload_estimate is not None
    ctrl = _design("two-mass", "adaptive")
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), ctrl, duration=0.5, faults=burst)
    (t, kind, detail), = result.controller_events
    assert kind == "estimate-rejected" and detail.startswith("not certain within 0.3 s")
    assert "exceeds the 5 % allowed" in detail
    assert result.payload_estimate is None and result.payload_estimate_std is None
    assert_array_equal(ctrl.gains, ctrl.feedback.gains)


def test_events_are_cleared_by_reset(single_mass):
    ctrl = _controller(single_mass, "nominal")
    ctrl.step(0.0, 0.0, np.array([0.0]))
    ctrl.step(0.003, math.nan, np.array([0.0]))
    assert ctrl.bad_samples == 1 and len(ctrl.events) == 1
    ctrl.reset()
    assert ctrl.bad_samples == 0 and ctrl.events == []
