"""The four-phase state machine of section 6.2.3 and the ``release="consistent"`` rule.

Pure tests: the supervisor is driven with synthetic inputs on a 6 ms grid (the outer
period of the general scheme) and the estimator with exact synthetic signals of the tip
equation ``m·θn'' = f`` of the single-mass arm, ``f = EI (θm − θ1)``.
"""

import math

import numpy as np
import pytest

from flexarm.adapt import PayloadEstimator
from flexarm.adapt.supervisor import FourPhaseSupervisor, Phase, SupervisorSettings
from flexarm.errors import DesignError

DT = 0.006  # outer period [s]
EI = 2.3625  # single-mass arm, (24) in SI


def _drive(sup, until, *, done=lambda t: False, rest=lambda t: False):
    """Call ``update`` on the grid ``k·DT`` up to ``until``; return (times, phases)."""
    times, phases = [], []
    for k in range(int(round(until / DT)) + 1):
        t = k * DT
        phases.append(sup.update(t, estimator_done=done(t), at_initial_rest=rest(t)))
        times.append(t)
    return np.array(times), np.array(phases)


def _first(times, phases, phase):
    """Time of the first sample in ``phase``."""
    hits = np.nonzero(phases == phase)[0]
    assert hits.size, f"phase {phase!r} never reached"
    return times[hits[0]]


def _supervisor(adaptive=True, **settings):
    return FourPhaseSupervisor(SupervisorSettings(**settings), start=0.102, motion_time=0.4,
                               adaptive=adaptive)


# -- the state machine --------------------------------------------------------------------
def test_rest_until_start_then_identify():
    sup = _supervisor()
    assert sup.phase == Phase.REST and sup.transitions == []
    times, phases = _drive(sup, 0.3)
    assert np.all(phases[times < 0.102 - 1e-9] == Phase.REST)
    assert np.all(phases[times >= 0.102 - 1e-9] == Phase.IDENTIFY)
    assert sup.phase_start == pytest.approx(0.102)
    assert len(sup.transitions) == 1
    t, before, after, reason = sup.transitions[0]
    assert (before, after) == (Phase.REST, Phase.IDENTIFY)
    assert t == pytest.approx(0.102) and "identification" in reason


def test_identify_waits_for_the_estimator_only():
    # at rest all the time and far beyond any timeout: without the estimator, no switch
    sup = _supervisor(return_timeout=0.05, rest_time=0.0)
    times, phases = _drive(sup, 5.0, rest=lambda t: True)
    assert sup.phase == Phase.IDENTIFY
    assert np.all(phases[times >= 0.102 - 1e-9] == Phase.IDENTIFY)

    sup = _supervisor()
    times, phases = _drive(sup, 1.0, done=lambda t: t >= 0.3 - 1e-9)
    assert _first(times, phases, Phase.RETURN) == pytest.approx(0.30)
    assert np.all(phases[(times >= 0.102 - 1e-9) & (times < 0.3 - 1e-9)] == Phase.IDENTIFY)


def test_return_ends_after_rest_time_of_continuous_rest():
    sup = _supervisor(rest_time=16 * DT, return_timeout=3.0, rest_test="window")   # 0.096 s
    done = lambda t: t >= 0.3 - 1e-9          # RETURN from 0.3 s
    rest = lambda t: t >= 0.6 - 1e-9          # at rest from 0.6 s on
    times, phases = _drive(sup, 2.0, done=done, rest=rest)
    assert _first(times, phases, Phase.RETURN) == pytest.approx(0.3)
    assert _first(times, phases, Phase.MOVE) == pytest.approx(0.6 + 16 * DT, abs=1e-9)
    t, before, after, reason = sup.transitions[2]
    assert (before, after) == (Phase.RETURN, Phase.MOVE)
    assert "rest" in reason and "timed out" not in reason


def test_rest_window_spans_a_period_of_the_slowest_oscillation():
    """The window test: it lasts max(rest_time, rest_periods·2π/ω) of the design's
    slowest closed-loop oscillation ω; rest_periods = 0 (the paper's) or no oscillation:
    rest_time alone."""
    omega = 2 * math.pi / (50 * DT)                       # a period of 0.3 s
    done = lambda t: t >= 0.3 - 1e-9
    rest = lambda t: t >= 0.6 - 1e-9
    for periods, window in ((1.0, 50 * DT), (2.0, 100 * DT), (0.0, 16 * DT), (0.1, 16 * DT)):
        sup = FourPhaseSupervisor(SupervisorSettings(rest_time=16 * DT, rest_periods=periods,
                                                     rest_test="window"),
                                  start=0.102, motion_time=0.4, oscillation=omega)
        assert sup.rest_window == pytest.approx(window)
        times, phases = _drive(sup, 3.0, done=done, rest=rest)
        assert _first(times, phases, Phase.MOVE) == pytest.approx(0.6 + window, abs=1e-9)
    sup = FourPhaseSupervisor(SupervisorSettings(rest_time=16 * DT, rest_test="window"),
                              start=0.102, motion_time=0.4)
    assert sup.rest_window == pytest.approx(16 * DT)
    sup = FourPhaseSupervisor(SupervisorSettings(rest_time=16 * DT), start=0.102,
                              motion_time=0.4, oscillation=omega)
    assert sup.rest_window == 0.0          # the fit's verdict covers its own samples
    with pytest.raises(DesignError, match="oscillation"):
        FourPhaseSupervisor(SupervisorSettings(), start=0.1, motion_time=0.4, oscillation=-1.0)


def test_a_break_in_the_rest_resets_the_timer():
    sup = _supervisor(rest_time=16 * DT, return_timeout=3.0, rest_test="window")   # 0.096 s
    done = lambda t: t >= 0.3 - 1e-9
    # at rest from 0.6 s, except one sample at 0.69 s (0.09 s into the rest, < rest_time)
    broken = lambda t: t >= 0.6 - 1e-9 and abs(t - 0.69) > 1e-9
    times, phases = _drive(sup, 2.0, done=done, rest=broken)
    # the timer restarts at 0.696 s: MOVE at 0.792 s, not at 0.696 s
    assert _first(times, phases, Phase.MOVE) == pytest.approx(0.696 + 16 * DT, abs=1e-9)
    assert np.all(phases[(times > 0.3) & (times < 0.79)] == Phase.RETURN)


def test_return_times_out():
    sup = _supervisor(rest_time=0.1, return_timeout=84 * DT, rest_test="window")   # 0.504 s
    # never at rest long enough: alternating rest flags
    flicker = lambda t: int(round(t / DT)) % 2 == 0
    times, phases = _drive(sup, 2.0, done=lambda t: t >= 0.3 - 1e-9, rest=flicker)
    assert _first(times, phases, Phase.MOVE) == pytest.approx(0.3 + 84 * DT, abs=1e-9)
    t, before, after, reason = sup.transitions[2]
    assert (before, after) == (Phase.RETURN, Phase.MOVE)
    assert "timed out" in reason and "0.504 s" in reason


def test_move_lasts_motion_time_plus_tail_then_hold():
    sup = _supervisor(rest_time=0.0, move_tail=0.1)
    times, phases = _drive(sup, 3.0, done=lambda t: t >= 0.3 - 1e-9, rest=lambda t: True)
    move = _first(times, phases, Phase.MOVE)
    assert move == pytest.approx(0.3)  # rest_time 0: immediately back at rest
    hold = _first(times, phases, Phase.HOLD)
    assert hold == pytest.approx(move + 0.4 + 0.1, abs=DT)
    assert hold - move >= 0.5 - 1e-9
    assert np.all(phases[times >= hold - 1e-12] == Phase.HOLD)  # HOLD is final


def test_full_adaptive_sequence_and_transitions():
    sup = _supervisor(rest_time=0.1, return_timeout=3.0, move_tail=0.1, rest_test="window")
    times, phases = _drive(sup, 3.0, done=lambda t: t >= 0.252 - 1e-9,
                           rest=lambda t: t >= 0.9 - 1e-9)
    assert np.all(np.diff(phases) >= 0)
    assert [int(p) for p in np.unique(phases)] == [0, 1, 2, 3, 4]
    steps = [(before, after) for _, before, after, _ in sup.transitions]
    assert steps == [(Phase.REST, Phase.IDENTIFY), (Phase.IDENTIFY, Phase.RETURN),
                     (Phase.RETURN, Phase.MOVE), (Phase.MOVE, Phase.HOLD)]
    stamps = [t for t, *_ in sup.transitions]
    assert stamps == pytest.approx([0.102, 0.252, 1.002, 1.506], abs=1e-9)
    assert all(isinstance(reason, str) and reason for *_, reason in sup.transitions)
    assert sup.phase == Phase.HOLD and sup.phase_start == pytest.approx(1.506)

    sup.reset()
    assert sup.phase == Phase.REST and sup.transitions == []


def test_nominal_goes_rest_move_hold():
    sup = _supervisor(adaptive=False, move_tail=0.1)
    # the estimator and rest inputs are irrelevant for the nominal sequence
    times, phases = _drive(sup, 1.5, done=lambda t: True, rest=lambda t: True)
    assert [int(p) for p in np.unique(phases)] == [0, 3, 4]
    steps = [(before, after) for _, before, after, _ in sup.transitions]
    assert steps == [(Phase.REST, Phase.MOVE), (Phase.MOVE, Phase.HOLD)]
    assert [t for t, *_ in sup.transitions] == pytest.approx([0.102, 0.606], abs=1e-9)


@pytest.mark.parametrize("name", ["rest_position_tolerance", "rest_time", "rest_periods",
                                  "return_timeout", "move_tail", "rest_tolerance",
                                  "ring_tolerance", "rest_confidence"])
@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, "0.1", None])
def test_settings_validation_names_the_field(name, value):
    with pytest.raises(DesignError, match=rf"supervisor\.{name}"):
        SupervisorSettings(**{name: value})


def test_settings_accept_zero_and_defaults():
    assert SupervisorSettings(rest_time=0, move_tail=0.0).rest_time == 0
    s = SupervisorSettings()
    assert (s.rest_position_tolerance, s.rest_time, s.rest_periods, s.return_timeout,
            s.move_tail) == (5e-3, 0.1, 1.0, 2.5, 0.1)
    assert (s.rest_test, s.rest_tolerance, s.ring_tolerance, s.rest_confidence) == \
        ("fit", 0.02, 0.0075, 2.0)


def test_the_fits_verdict_ends_the_return_at_once():
    """With the fitted rest test (the default) the verdict covers its own samples: the
    return ends at the first sample judged at rest, not ``rest_time`` later."""
    sup = _supervisor(rest_time=16 * DT, return_timeout=3.0)
    done = lambda t: t >= 0.3 - 1e-9
    rest = lambda t: t >= 0.6 - 1e-9
    times, phases = _drive(sup, 2.0, done=done, rest=rest)
    assert _first(times, phases, Phase.MOVE) == pytest.approx(0.6, abs=1e-9)


def test_rest_test_is_one_of_the_known():
    with pytest.raises(DesignError, match=r"supervisor\.rest_test: expected one of fit, window"):
        SupervisorSettings(rest_test="peaks")


# -- PayloadEstimator, release="consistent" -----------------------------------------------
def _feed(estimator, mass, *, start=0.1, stop=0.6, period=0.003, c=0.6, d=-0.8):
    """Exact signals of the tip equation with a (possibly time-varying) mass ``mass(τ)``:
    ``θ1 = c τ² + d τ³``, ``θm = θ1 + m(τ) θ1''/EI``. Returns the running estimates."""
    running = []
    for t in np.arange(0.0, stop, period):
        if estimator.done:
            break
        tau = max(t - start, 0.0)
        tip = c * tau**2 + d * tau**3
        acc = 2 * c + 6 * d * tau if t >= start else 0.0
        estimator.update(t, tip + mass(tau) * acc / EI, np.array([tip]))
        running.append(estimator.running)
    return running


def _consistent(arm, method="acceleration", **kw):
    kw.setdefault("release_after", 0.15)
    kw.setdefault("max_time", 0.4)
    return PayloadEstimator(arm, period=0.003, start=0.1, method=method, release="consistent",
                            **kw)


@pytest.mark.parametrize("method, rtol", [("acceleration", 5e-3), ("intermediate", 5e-3),
                                          ("double-integration", 1e-6)])
@pytest.mark.parametrize("release_after", [0.15, 0.25])
def test_consistent_release_at_release_after(single_mass, method, rtol, release_after):
    est = _consistent(single_mass, method, release_after=release_after)
    _feed(est, lambda tau: 0.142)
    assert est.rejected is None
    # consistent long before: released at the first sample ≥ release_after (3 ms grid)
    elapsed = est.released_at - 0.1
    assert release_after - 1e-9 <= elapsed <= release_after + 0.003 + 1e-9
    assert est.estimate == pytest.approx(0.142, rel=rtol)


@pytest.mark.parametrize("method", ["acceleration", "intermediate"])
def test_consistent_release_waits_for_consistency(single_mass, method):
    # release_after shorter than the parabola window + the consistency history: the
    # release comes later, once the last consistency_samples estimates agree
    est = _consistent(single_mass, method, release_after=0.01, consistency_samples=10,
                      consistency_tolerance=0.03)
    running = _feed(est, lambda tau: 0.142)
    assert est.estimate == pytest.approx(0.142, rel=0.02)
    elapsed = est.released_at - 0.1
    assert elapsed >= (9 + 10 - 2) * 0.003 - 1e-9  # window of 9, then 10 estimates
    last = np.array(running[-10:], dtype=float)
    assert np.all(np.abs(last / est.estimate - 1.0) <= 0.03)
    # and not one sample earlier: then the spread was too wide (or estimates missing)
    earlier = np.array(running[-11:-1], dtype=float)
    assert not (np.all(np.isfinite(earlier))
                and np.all(np.abs(earlier / running[-2] - 1.0) <= 0.03))


@pytest.mark.parametrize("mass", [lambda tau: 0.054 * math.exp(tau / 0.05),
                                  lambda tau: 0.054 * (1.0 + 50.0 * tau)],
                         ids=["exponential", "linear"])
def test_drifting_mass_is_rejected_as_not_consistent(single_mass, mass):
    # constant tip acceleration (d = 0): the least-squares estimate is the running mean
    # of m(τ), which keeps drifting by more than ±3 % per 10 samples
    est = _consistent(single_mass, "acceleration", release_after=0.15, max_time=0.4)
    _feed(est, mass, d=0.0, stop=1.0)
    assert est.estimate is None
    assert "not consistent" in est.rejected
    assert est.released_at - 0.1 == pytest.approx(0.4, abs=0.003 + 1e-9)
    assert est.done


def test_consistent_rejection_keeps_nothing_after_reset(single_mass):
    est = _consistent(single_mass, "acceleration")
    _feed(est, lambda tau: 0.054 * math.exp(tau / 0.05), d=0.0, stop=1.0)
    assert est.rejected is not None
    est.reset()
    assert est.rejected is None and est.estimate is None and not est.done
    _feed(est, lambda tau: 0.142)
    assert est.estimate == pytest.approx(0.142, rel=5e-3)
