"""The general scheme of section 4.2 with the four-phase adaptive experiment of 6.2.3.

Measured on the "two-mass" preset (designed for 54 g), seed 0, default sensors:

=========  ===========  =================  ================  =====================
payload    estimate     MOVE RMS adaptive  MOVE RMS nominal  max |e|, last 0.3 s
=========  ===========  =================  ================  =====================
18 g       18.2 g       1.3 mrad           124 mrad          0.4 mrad (nominal 4.4 rad)
30 g       30.2 g       1.8 mrad           52 mrad           0.2 mrad
54 g       54.2 g       0.6 mrad           0.39 mrad         0.4 mrad
90 g       89.8 g       3.2 mrad           38 mrad           0.8 mrad
133 g      131.4 g      5.1 mrad           64 mrad           0.8 mrad
162 g      158.7 g      6.0 mrad           75 mrad           1.2 mrad
=========  ===========  =================  ================  =====================

Seeds 1–3 give the same picture (adaptive MOVE RMS ≤ 6.9 mrad, final error ≤ 1.4 mrad,
estimates within 3 %). The bounds below keep a margin of about two on these numbers.
"""

import functools

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.adapt import PayloadEstimator
from flexarm.adapt.supervisor import Phase, SupervisorSettings
from flexarm.control.feedback import closed_loop_poles
from flexarm.control.feedforward import filter_response
from flexarm.control.general import GeneralController
from flexarm.control.motor_inverse import preview_command
from flexarm.control.motor_loop import PAPER_MOTOR_LOOP, MotorLoop
from flexarm.errors import DesignError

ARM = flexarm.load_arm("two-mass")
NOMINAL = 0.054
PERIOD = 0.003
MOVE, HOLD = float(Phase.MOVE), float(Phase.HOLD)


def _run(kind, payload, seed=0, retune="poles", duration=None):
    """(controller, result) of one run on the two-mass arm carrying ``payload`` kg
    (cached: the tests only read them)."""
    return _cached_run(kind, payload, seed, retune, duration)


@functools.lru_cache(maxsize=None)
def _cached_run(kind, payload, seed, retune, duration):
    ctrl = flexarm.build_controller(ARM, kind, retune=retune)
    result = flexarm.simulate(ARM.with_tip_mass(payload), ctrl, seed=seed, duration=duration)
    return ctrl, result


def _move_rms(result):
    phase = result.signals["phase"]
    error = result.tip_error[phase == MOVE]
    assert error.size > 100  # the MOVE phase is 0.5 s long
    return float(np.sqrt(np.mean(error**2)))


def _final_error(result, window=0.3):
    """Largest |θnr − θn| over the last ``window`` seconds."""
    return float(np.max(np.abs(result.tip_error[result.t > result.t[-1] - window])))


def _estimator(**kw):
    """The estimator ``build_controller`` gives the general scheme."""
    kw.setdefault("release_after", 0.15)
    return PayloadEstimator(ARM, period=PERIOD, start=0.1, method="acceleration",
                            release="consistent", max_time=0.3, **kw)


def _controller(*, adaptive=True, estimator=None, **kw):
    """``GeneralController`` built from the same pieces as ``build_controller``."""
    reference = flexarm.build_controller(ARM, "adaptive")
    if adaptive and estimator is None:
        estimator = _estimator()
    return GeneralController(ARM, reference.profile, MotorLoop(ARM), reference.feedback,
                             start=0.1, adaptive=adaptive, estimator=estimator, **kw)


def _open_loop_index(result, phase):
    """Samples of ``phase`` and their index on the feedforward's inner grid."""
    samples = np.nonzero(result.signals["phase"] == float(phase))[0]
    assert samples.size
    tau = result.t[samples] - result.t[samples[0]]
    return samples, tau, np.round(tau / PERIOD).astype(int)


# -- (1) interface ------------------------------------------------------------------------
def test_dispatch_and_periods():
    ctrl = flexarm.build_controller(ARM, "adaptive")
    assert isinstance(ctrl, GeneralController)
    assert ctrl.period == pytest.approx(0.003)
    assert ctrl.outer_period == pytest.approx(0.006)
    assert ctrl.adaptive and ctrl.estimator.release == "consistent"
    assert not flexarm.build_controller(ARM, "nominal").adaptive


def ctrl_target():
    return flexarm.build_controller(ARM, "nominal").target


def test_outer_loop_updates_every_second_step_in_closed_loop_phases():
    # driven directly at rest (REST phase) with a different measurement every step
    ctrl = flexarm.build_controller(ARM, "nominal")
    ctrl.reset()
    rng = np.random.default_rng(1)
    references = []
    for k in range(30):  # t < start = 0.1 s
        ctrl.step(k * PERIOD, 0.0, rng.normal(0.0, 1e-2, ARM.n))
        assert ctrl.phase == Phase.REST
        references.append(ctrl.signals()["motor_reference"])
    references = np.array(references)
    assert_array_equal(references[1::2], references[0::2])     # held over odd steps
    assert np.all(np.diff(references[0::2]) != 0)              # updated on even ones

    # and in a simulation: REST and HOLD change θmr only at even samples; phase 2's
    # planned return, and after it the plan's regulator holding the rest state, at every
    # (inner) sample
    _, result = _run("adaptive", 0.133)
    phase, reference = result.signals["phase"], result.signals["motor_reference"]
    changes = np.nonzero(np.diff(reference) != 0)[0] + 1
    closed = np.isin(phase, [Phase.REST, Phase.HOLD])
    closed &= result.signals["tip_reference"] == np.where(phase == Phase.HOLD, ctrl_target(), 0.0)
    outer = changes[closed[changes] & closed[changes - 1]]
    assert outer.size > 300
    assert np.all(outer % 2 == 0)
    returning = phase == Phase.RETURN
    inner = changes[returning[changes] & returning[changes - 1]]
    assert np.any(inner % 2 == 1) and np.any(inner % 2 == 0)


def test_reset_gives_identical_runs():
    ctrl = flexarm.build_controller(ARM, "adaptive")
    arm = ARM.with_tip_mass(0.133)
    first = flexarm.simulate(arm, ctrl, seed=3, duration=0.6)   # past the retuning (0.25 s)
    assert ctrl.retuned_gains is not None and ctrl.phase == Phase.RETURN
    second = flexarm.simulate(arm, ctrl, seed=3, duration=0.6)  # same object, reset inside
    fresh = flexarm.simulate(arm, flexarm.build_controller(ARM, "adaptive"), seed=3,
                             duration=0.6)
    for other in (second, fresh):
        assert_array_equal(other.current_command, first.current_command)
        assert_array_equal(other.mass_angles, first.mass_angles)
        assert other.signals.keys() == first.signals.keys()
        for name in first.signals:
            assert_array_equal(other.signals[name], first.signals[name])
        assert other.payload_estimate == first.payload_estimate

    ctrl.reset()
    assert ctrl.phase == Phase.REST and ctrl.supervisor.transitions == []
    assert ctrl.payload_estimate is None and ctrl.retuned_gains is None
    assert ctrl.tip_mass_model == NOMINAL
    assert_array_equal(ctrl.gains, ctrl.feedback.gains)
    signals = ctrl.signals()
    assert signals["motor_reference"] == ctrl.initial and signals["phase"] == 0.0
    assert np.isnan(signals["payload_estimate_kg"])


def test_validation():
    reference = flexarm.build_controller(ARM, "adaptive")
    args = (ARM, reference.profile, MotorLoop(ARM), reference.feedback)
    with pytest.raises(DesignError, match="outer_ratio"):
        GeneralController(*args, outer_ratio=0)
    with pytest.raises(DesignError, match="retune"):
        GeneralController(*args, retune_method="gradient")
    with pytest.raises(DesignError, match="estimator is required"):
        GeneralController(*args, adaptive=True)
    single = flexarm.load_arm("single-mass")
    with pytest.raises(DesignError, match="feedback gains"):
        GeneralController(single, reference.profile, MotorLoop(single), reference.feedback)


# -- (2), (3) open-loop phases use the precomputed feedforward (21) ------------------------
@functools.lru_cache(maxsize=None)
def _unpreviewed():
    ctrl = _controller(motor_loop_preview=None)
    return ctrl, flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=0)


def test_open_loop_phases_send_the_feedforward_without_preview():
    ctrl, result = _unpreviewed()
    estimate = result.payload_estimate
    assert estimate == pytest.approx(0.133, rel=0.15)
    ff = ctrl.feedforward
    assert_allclose(ff.times, np.arange(ff.times.size) * PERIOD, atol=1e-12)
    # IDENTIFY: nominal tip mass; MOVE: the estimate, (21) at the inner grid
    for phase, mass in ((Phase.IDENTIFY, NOMINAL), (Phase.MOVE, estimate)):
        samples, tau, k = _open_loop_index(result, phase)
        assert k.max() <= ff.times.size - 1
        expected = ff.motor_reference(None, mass)[k]
        assert_allclose(result.signals["motor_reference"][samples], expected, rtol=0, atol=1e-12)
        assert_allclose(result.signals["motor_feedforward"][samples], expected, rtol=0, atol=1e-12)
        assert_allclose(result.signals["tip_reference"][samples], ff.tip_reference[k], atol=1e-12)
        # (21) θ̂'mr + m θ̂''mr is the optimal filter ĝn (11) of an arm carrying m
        direct = filter_response(ff.filters.motor_filter(mass), ctrl.profile, tau)
        assert_allclose(result.signals["motor_reference"][samples], direct, rtol=0, atol=1e-9)
    # θnr (Q(0) = 1) has nearly reached the target when HOLD takes over: its stable tail
    # (poles at −b = −35.7 rad/s) leaves 0.06 mrad after the 0.1 s move_tail
    samples, _, _ = _open_loop_index(result, Phase.MOVE)
    assert result.signals["tip_reference"][samples[-1]] == pytest.approx(ctrl.target, abs=2e-4)


def test_preview_is_applied_to_both_components_of_21():
    ctrl, result = _run("adaptive", 0.133)
    assert ctrl.motor_loop_preview == 0.1
    estimate = result.payload_estimate
    samples, _, k = _open_loop_index(result, Phase.MOVE)
    desired = ctrl.feedforward.motor_reference(None, estimate)
    command = preview_command(PAPER_MOTOR_LOOP.closed_loop(ARM), desired, smoothing=0.1)
    assert_allclose(result.signals["motor_reference"][samples], command[k], rtol=0, atol=1e-9)
    assert_allclose(result.signals["motor_feedforward"][samples], desired[k], rtol=0, atol=1e-12)
    # the preview is not the identity here: commands differ by up to ~0.1 rad
    assert np.max(np.abs(command - desired)) > 0.01


def test_preview_reduces_the_move_error():
    # measured at 133 g: 4.8 mrad with the preview, 11.7 mrad without
    _, previewed = _run("adaptive", 0.133)
    _, plain = _unpreviewed()
    assert _move_rms(previewed) < 0.6 * _move_rms(plain)


@pytest.mark.parametrize("payload", [0.054, 0.133])
def test_decomposition_21_uses_the_estimate_after_retuning(payload):
    ctrl, result = _run("adaptive", payload)
    phase, model = result.signals["phase"], result.signals["tip_mass_model_kg"]
    estimate = result.payload_estimate
    assert estimate is not None and estimate == ctrl.payload_estimate
    assert np.all(model[phase <= Phase.IDENTIFY] == NOMINAL)
    assert np.all(model[phase >= Phase.RETURN] == estimate)
    assert np.all(result.signals["payload_estimate_kg"][phase >= Phase.RETURN] == estimate)
    assert ctrl.tip_mass_model == estimate


def test_feedback_law_with_retuned_gains_in_return_and_hold():
    # θmr = Θr + Λ'(Θr − Θ, −Θ') at each outer sample, Θ' by the backward difference (17):
    # the paper's scheme (a step back to the start, no observer)
    ctrl = flexarm.build_controller(ARM, "adaptive",
                                    supervisor=SupervisorSettings(planned_return=False))
    result = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=0)
    measured, phase = result.measured_mass_angles, result.signals["phase"]
    reference = result.signals["motor_reference"]
    for which, rest in ((Phase.RETURN, ctrl.initial), (Phase.HOLD, ctrl.target)):
        samples = np.nonzero(phase == float(which))[0]
        ticks = samples[samples % 2 == 0][1:]
        assert ticks.size > 100
        velocity = (measured[ticks] - measured[ticks - 2]) / 0.006
        error = np.concatenate([rest - measured[ticks], -velocity], axis=1)
        assert_allclose(reference[ticks], rest + error @ ctrl.retuned_gains, rtol=0, atol=1e-12)
        assert np.all(result.signals["tip_reference"][samples] == rest)


def test_rejected_estimate_keeps_the_nominal_tuning():
    ctrl = _controller(estimator=_estimator(mass_range=(0.2, 1.0)))  # 133 g is outside
    result = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=0, duration=0.6)
    assert "outside the physical range" in ctrl.estimator.rejected
    assert result.payload_estimate is None and ctrl.retuned_gains is None
    assert ctrl.phase == Phase.RETURN  # the experiment goes on, untuned
    assert np.all(result.signals["tip_mass_model_kg"] == NOMINAL)
    assert_array_equal(ctrl.gains, ctrl.feedback.gains)


# -- (4) phase sequences ------------------------------------------------------------------
@pytest.mark.parametrize("kind, payload, phases", [
    ("adaptive", 0.054, [0, 1, 2, 3, 4]), ("adaptive", 0.133, [0, 1, 2, 3, 4]),
    ("nominal", 0.054, [0, 3, 4]), ("nominal", 0.133, [0, 3, 4])])
def test_phase_sequence(kind, payload, phases):
    ctrl, result = _run(kind, payload)
    phase = result.signals["phase"]
    assert np.all(np.diff(phase) >= 0)                       # in order, never back
    assert [int(p) for p in np.unique(phase)] == phases      # each reached
    assert phase[-1] == HOLD
    assert [int(after) for _, _, after, _ in ctrl.supervisor.transitions] == phases[1:]
    # the MOVE phase lasts the profile plus the tail: 0.5 s on the 6 ms grid
    move = result.t[phase == MOVE]
    assert move[-1] - move[0] == pytest.approx(0.5, abs=0.007)
    # and HOLD is long enough to judge the final error
    assert np.sum(phase == HOLD) * PERIOD > 0.5


# -- (5) the acceptance criteria of issue 3 -----------------------------------------------
def test_adaptive_at_133_g_estimates_and_halves_the_move_error():
    _, adaptive = _run("adaptive", 0.133)
    _, nominal = _run("nominal", 0.133)
    assert adaptive.payload_estimate == pytest.approx(0.133, rel=0.15)   # measured 131.4 g
    assert _move_rms(adaptive) <= 0.5 * _move_rms(nominal)               # 4.9 vs 64 mrad
    # the measured margin is much larger than the criterion
    assert _move_rms(adaptive) < 10e-3 and _move_rms(nominal) > 30e-3


def test_adaptive_at_the_nominal_54_g():
    _, adaptive = _run("adaptive", 0.054)
    _, nominal = _run("nominal", 0.054)
    assert adaptive.payload_estimate == pytest.approx(0.054, rel=0.15)   # measured 54.2 g
    assert _move_rms(nominal) < 1e-3                                     # 0.39 mrad
    assert _move_rms(adaptive) < 2e-3                                    # 0.62 mrad
    assert _final_error(adaptive) < 3e-3 and _final_error(nominal) < 3e-3


# -- (6) the paper's payload range --------------------------------------------------------
def _compare_over_payload(payload, seed):
    ctrl, adaptive = _run("adaptive", payload, seed)
    _, nominal = _run("nominal", payload, seed)
    assert adaptive.payload_estimate == pytest.approx(payload, rel=0.15)
    assert np.all(np.isfinite(adaptive.mass_angles))
    assert _final_error(adaptive) < 3e-3                # measured ≤ 1.4 mrad
    assert _move_rms(adaptive) < 12e-3                  # measured ≤ 6.9 mrad
    assert _move_rms(adaptive) <= _move_rms(nominal) or _final_error(nominal) > 0.1


@pytest.mark.parametrize("payload", [0.018, 0.030, 0.090, 0.162])
def test_adaptive_over_the_payload_range(payload):
    _compare_over_payload(payload, 0)


def test_nominal_is_unstable_with_a_light_payload():
    # 18 g: the nominal tuning loses the tip (final error of several rad); adaptive holds
    _, nominal = _run("nominal", 0.018)
    _, adaptive = _run("adaptive", 0.018)
    assert _final_error(nominal) > 0.5
    assert _final_error(adaptive) < 3e-3


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("payload", [0.018, 0.030, 0.090, 0.133, 0.162])
def test_adaptive_over_the_payload_range_other_seeds(payload, seed):
    _compare_over_payload(payload, seed)


# -- (7) current limit --------------------------------------------------------------------
@pytest.mark.parametrize("kind, payload", [("adaptive", 0.054), ("adaptive", 0.133),
                                           ("nominal", 0.133), ("nominal", 0.018)])
def test_current_within_the_limit(kind, payload):
    _, result = _run(kind, payload)
    limit = ARM.motor.current_limit
    assert np.max(np.abs(result.current_command)) <= limit
    assert np.max(np.abs(result.current)) <= limit


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_current_saturates_for_huge_errors(sign):
    ctrl = flexarm.build_controller(ARM, "nominal")
    ctrl.reset()
    limit = ARM.motor.current_limit
    currents = [ctrl.step(k * PERIOD, -sign * 50.0, np.full(ARM.n, -sign * 50.0))
                for k in range(400)]
    assert np.max(np.abs(currents)) <= limit
    assert sign * currents[5] == pytest.approx(limit)


# -- (8) retuning: adaptive law (35)–(36) or pole placement -------------------------------
def test_retune_method_selection():
    law_ctrl, law = _run("adaptive", 0.133, retune="law", duration=0.4)
    poles_ctrl, poles = _run("adaptive", 0.133, retune="poles", duration=0.4)
    estimate = law.payload_estimate
    assert estimate == poles.payload_estimate  # identification does not depend on it
    gains = np.asarray(law_ctrl.feedback.gains)
    n = ARM.n
    rho = estimate / NOMINAL
    assert_allclose(law_ctrl.retuned_gains[:n], rho * (1 + gains[:n]) - 1, rtol=1e-12)
    assert_allclose(law_ctrl.retuned_gains[n:], rho * gains[n:], rtol=1e-12)
    assert np.max(np.abs(law_ctrl.retuned_gains - poles_ctrl.retuned_gains)) > 0.05

    actual = ARM.with_tip_mass(estimate)
    assert_allclose(closed_loop_poles(actual, poles_ctrl.retuned_gains), poles_ctrl.feedback.poles,
                    rtol=1e-6)
    # the law keeps only the dominant imaginary part; its poles are measurably elsewhere
    law_poles = closed_loop_poles(actual, law_ctrl.retuned_gains)
    assert np.max(np.abs(law_poles - law_ctrl.feedback.poles) / np.abs(law_ctrl.feedback.poles)) > 0.1
    assert_array_equal(law_ctrl.gains, law_ctrl.retuned_gains)


# -- (9) inner-loop preview compensation --------------------------------------------------
@pytest.mark.parametrize("mass", [0.054, 0.133])
def test_preview_command_tracks_the_desired_motor_trajectory(mass):
    # measured: RMS tracking error 1.1 mrad (54 g) / 2.7 mrad (133 g) with the preview,
    # 56 / 140 mrad sending θ̂mr itself (ratio 0.019); peak 0.010 vs 0.175 rad at 54 g
    ctrl = flexarm.build_controller(ARM, "adaptive")
    loop = PAPER_MOTOR_LOOP.closed_loop(ARM)
    desired = ctrl.feedforward.motor_reference(None, mass)
    command = preview_command(loop, desired, smoothing=0.1)
    assert command.shape == desired.shape
    pad = 60  # let both responses settle at the final value
    t = np.arange(desired.size + pad) * PERIOD
    target = np.concatenate([desired, np.full(pad, desired[-1])])

    def response(u):
        u = np.concatenate([u, np.full(pad, u[-1])])
        return control.forced_response(loop, T=t, U=u).outputs.ravel()

    previewed = response(command) - target
    plain = response(desired) - target
    rms = lambda e: float(np.sqrt(np.mean(e**2)))
    assert rms(previewed) < 0.05 * rms(plain)
    assert np.max(np.abs(previewed)) < 0.1 * np.max(np.abs(plain))
    assert abs(previewed[-1]) < 1e-3  # settles on the final motor angle
