"""Issue 12: the payload estimate of a reduced design model measuring a distributed beam.

The reduced model's tip relation (19) holds for a massless beam between the measured
points; :func:`~flexarm.model.reduction.tip_relation` adds back the beam's inertia there
(Guyan's consistent mass) and its modal damping. Checked here on motions computed
independently of flexarm's simulator and controllers: the linear plant
(:meth:`~flexarm.model.arm.Arm.plant_matrices`, frictionless) driven by a known current,
discretised exactly with ``scipy.linalg.expm``, sampled at the points, and fed to a
:class:`~flexarm.adapt.payload_estimator.PayloadEstimator` on the reduced model. The
estimate is judged against the true tip mass.
"""

import dataclasses

import numpy as np
import pytest
import scipy.linalg

import flexarm
from flexarm.adapt.payload_estimator import PayloadEstimator
from flexarm.errors import DesignError
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.reduction import reduce_arm, tip_relation

EXAMPLE = "examples/distributed-beam.toml"
L, EI, RHO, TIP = 0.5, 0.1, 0.12, 0.054
PERIOD, START = 3e-3, 0.05


def beam_arm(lumps, payload, damping):
    """The example beam (``lumps`` lumps) carrying ``payload`` at its tip."""
    arm = flexarm.load_arm(EXAMPLE)
    beam, _ = lumped_distributed_beam(L, EI, RHO, payload, lumps)
    return dataclasses.replace(arm, beam=dataclasses.replace(beam, damping=damping),
                               controller_options={})


def samples(arm, indices, duration=0.5):
    """``(t, θm, Θ at indices)`` of the frictionless linear plant from rest under a
    smooth current doublet ``2 A·sin(2πτ)·sin²(πτ)``, ``τ = (t − START)/0.15 s`` (then 0),
    held over each sample (ZOH, exact: expm of the augmented matrix), sampled every
    PERIOD from START on."""
    f, g = arm.plant_matrices()
    size = f.shape[0]
    augmented = np.zeros((size + 1, size + 1))
    augmented[:size, :size], augmented[:size, size] = f, g
    step = scipy.linalg.expm(augmented * PERIOD)
    phi, gamma = step[:size, :size], step[:size, size]
    t = START + PERIOD * np.arange(int(round(duration / PERIOD)) + 1)
    x = np.zeros(size)
    rows = []
    for time in t:
        rows.append(x.copy())
        tau = (time - START) / 0.15
        current = 2.0 * np.sin(2 * np.pi * tau) * np.sin(np.pi * tau) ** 2 if tau < 1 else 0.0
        x = phi @ x + gamma * current
    states = np.array(rows)
    n = arm.n
    return t, states[:, 0], states[:, 2:2 + n][:, indices]


def estimate(reduction, t, motor, masses, *, corrected, release_after):
    """The released estimate of the full arm's tip mass [kg]."""
    estimator = PayloadEstimator(reduction.arm, period=PERIOD, start=START,
                                 release_after=release_after, max_uncertainty=0.0,
                                 reduction=reduction if corrected else None)
    for time, angle, angles in zip(t, motor, masses):
        estimator.update(time, angle, angles)
    assert estimator.estimate is not None
    return reduction.full_tip_mass(estimator.estimate)


@pytest.mark.parametrize("damping", [0.0, 0.005])
@pytest.mark.parametrize("payload", [0.018, 0.054, 0.162])
def test_corrected_relation_estimates_the_tip_mass_of_the_distributed_beam(payload, damping):
    """40 lumps, points at 0.25 m and the tip: the corrected (19) finds the tip mass to
    1 % after 0.15 s and 0.3 s of motion (measured −0.65 to −0.17 %: the second order of
    the inertia between the points is left out); the reduced model's own relation is
    15-41 % off (its massless beam), which is what the correction removes."""
    nominal = beam_arm(40, TIP, damping)
    reduction = reduce_arm(nominal, 2, positions=[0.25, 0.5])
    plant = beam_arm(40, payload, damping)
    t, motor, masses = samples(plant, reduction.indices)
    for release_after in (0.15, 0.3):
        corrected = estimate(reduction, t, motor, masses, corrected=True,
                             release_after=release_after)
        assert abs(corrected / plant.tip_mass - 1.0) < 0.01
        plain = estimate(reduction, t, motor, masses, corrected=False,
                         release_after=release_after)
        assert abs(plain / plant.tip_mass - 1.0) > 0.10


def test_the_damping_correction_is_needed_on_a_damped_beam():
    """With 0.5 % damping, 0.1 s into the motion, the relation corrected for the inertia
    only (the undamped beam's) is 8-14 % off; with the damping's correction 1-2.6 %
    (measured; 3 % asserted)."""
    for payload in (0.018, 0.054, 0.162):
        plant = beam_arm(40, payload, 0.005)
        damped = reduce_arm(beam_arm(40, TIP, 0.005), 2, positions=[0.25, 0.5])
        undamped = reduce_arm(beam_arm(40, TIP, 0.0), 2, positions=[0.25, 0.5])
        t, motor, masses = samples(plant, damped.indices)
        value = estimate(damped, t, motor, masses, corrected=True, release_after=0.1)
        assert abs(value / plant.tip_mass - 1.0) < 0.03
        value = estimate(undamped, t, motor, masses, corrected=True, release_after=0.1)
        assert abs(value / plant.tip_mass - 1.0) > 0.05


def test_tip_relation_of_the_arm_itself_is_empty_and_bad_input_is_refused():
    arm = beam_arm(10, TIP, 0.005)
    whole = reduce_arm(arm, arm.n)
    relation = tip_relation(whole, (0.01, 0.1))
    assert not relation.inertia.any() and not relation.damping.any()
    assert relation.mass_offset == 0.0
    reduction = reduce_arm(arm, 2)
    other = PayloadEstimator(reduction.arm, period=PERIOD, start=START, method="acceleration",
                             reduction=reduction)
    assert other.relation is None and other.tip_offset == reduction.tip_offset
    with pytest.raises(DesignError, match="ReducedModel"):
        PayloadEstimator(reduction.arm, period=PERIOD, start=START, reduction="beam")


def test_damping_table_follows_the_tip_mass():
    """The damping force on the tip grows with the tip mass (the first mode slows and
    carries more of the tip): the table is monotone over the range and zero undamped."""
    reduction = reduce_arm(beam_arm(40, TIP, 0.005), 2, positions=[0.25, 0.5])
    relation = tip_relation(reduction, (0.01, 0.5))
    assert relation.masses[0] >= 0.01 and relation.masses[-1] == pytest.approx(0.5)
    assert np.all(np.diff(relation.damping[:, -1]) > 0)
    undamped = reduce_arm(beam_arm(40, TIP, 0.0), 2, positions=[0.25, 0.5])
    assert not tip_relation(undamped, (0.01, 0.5)).damping.any()


def test_four_phases_on_a_reduced_model_refine_the_estimate_through_phase_2():
    """The example beam (10 lumps, 0.1 mrad of sensor noise) at 18 g, seed 3: released
    0.15-0.2 s into the motion the estimate is 3-4 % low; refined through phase 2 (up to
    0.4 s after the start) it is within 1.5 % when phase 3 starts, and phase 3's
    feedforward (21) uses it. With ``refine_to=0`` the released estimate stays (the
    paper's four phases), 3-4 % low; the paper's two-mass arm keeps its four phases as
    they were."""
    arm = flexarm.load_arm(EXAMPLE)
    share = arm.tip_mass - TIP
    plant = arm.with_tip_mass(share + 0.018)
    refined = flexarm.build_controller(arm, "adaptive")
    assert refined.refines_in_return
    result = flexarm.simulate(plant, refined, seed=3, duration=refined.horizon)
    kinds = [event.kind for event in result.controller_events]
    assert kinds.count("estimate-released") == 1 and kinds.count("estimate-refined") == 1
    refined_event = next(event for event in result.controller_events
                         if event.kind == "estimate-refined")
    at = refined_event.time
    # the events give the full arm's tip mass, the design model's beside it
    assert refined_event.detail.startswith(f"{result.payload_estimate * 1e3:.4g} g ± ")
    assert "the design model's tip mass" in refined_event.detail
    phase = result.signals["phase"]
    move = result.t[np.flatnonzero(phase == float(flexarm.adapt.supervisor.Phase.MOVE))[0]]
    assert at == pytest.approx(move, abs=PERIOD)
    assert abs(result.payload_estimate / plant.tip_mass - 1.0) < 0.015
    model = result.signals["tip_mass_model_kg"][result.t > at]   # the full arm's tip mass
    assert np.all(model == result.payload_estimate)
    released = flexarm.build_controller(arm, "adaptive", refine_to=0.0)
    assert not released.refines_in_return
    result = flexarm.simulate(plant, released, seed=3, duration=released.horizon)
    assert "estimate-refined" not in [event.kind for event in result.controller_events]
    assert abs(result.payload_estimate / plant.tip_mass - 1.0) > 0.025
    assert not flexarm.build_controller(flexarm.load_arm("two-mass"), "adaptive").refines_in_return


def test_an_observer_whose_loop_is_slow_is_abandoned_at_the_release():
    """The slender example beam (20 lumps, a 3-mode design). The return and hold fed by
    the observer of the reduced model are checked at the release on the loop's slowest
    pole (``GeneralSchemeLoop.observer_poles`` on the tuning plant): at 33 and 100 g it is
    slower than −1 1/s (measured −0.54 and −0.82), so the controller abandons the
    observer there (event ``observer-abandoned``), plays the planned return and then
    feeds back the measured angles and (17); at 300 g (−1.02 1/s) it keeps it. Either
    way phase 2 ends at rest, not by its timeout, and the hold ends within 1 mrad
    (measured 1.0, 0.42 and 0.06 mrad over the last second)."""
    arm = flexarm.load_arm("examples/slender-beam.toml")
    ctrl = flexarm.build_controller(arm, "adaptive")
    for payload, kept in ((0.033, False), (0.1, False), (0.3, True)):
        plant = arm.with_tip_mass(arm.tip_mass - 0.1 + payload)
        result = flexarm.simulate(plant, ctrl, seed=0, duration=ctrl.horizon + 4.0)
        abandoned = [event for event in result.controller_events
                     if event.kind == "observer-abandoned"]
        assert (not abandoned) == kept, payload
        if abandoned:
            assert len(abandoned) == 1
            assert abandoned[0].time == pytest.approx(ctrl.estimator.released_at)
            assert ctrl.observer_slowest > -1.0
        else:
            assert ctrl.observer_slowest <= -1.0
        reasons = [reason for *_, reason in ctrl.supervisor.transitions]
        assert "back at rest at the initial position" in reasons
        assert not any("timed out" in reason for reason in reasons)
        late = result.t > result.t[-1] - 1.0
        assert np.abs(result.tip_error[late]).max() < 1.1e-3, payload


def test_the_observer_loop_holds_the_observer_error_poles():
    """Separation, checked on ``GeneralSchemeLoop.observer_poles``: with the observer's
    model the plant itself (the two-mass arm at 54 g), every eigenvalue ``μ`` of the
    observer's error map (the state block of :func:`~flexarm.control.replanning.observer_map`)
    is a pole of the loop (as ``μ^R`` over the outer period) within 1e-4 — not exactly:
    the observer's beam is driven by the motor angle interpolated linearly between samples,
    the plant's by the motor's true motion (measured 5e-5); with the observer designed
    for 133 g on the 54 g plant some are 1e-2 away (more than 5e-3 asserted)."""
    from flexarm.control import replanning
    from flexarm.control.sampled_loop import GeneralSchemeLoop

    arm = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(arm, "adaptive")
    design, ratio = ctrl.motor_loop.design, ctrl.outer_ratio
    loop = GeneralSchemeLoop(arm, design=design, outer_ratio=ratio, model=arm)

    def distances(observed):
        model = replanning.loop_model(observed, design, model=arm)
        observer = replanning.observer_map(model, ctrl.plan_settings)
        poles = loop.observer_poles(ctrl.feedback.gains, observer)
        mu = np.linalg.eigvals(observer[:, :model.plant_size])
        monodromy = np.exp(poles * ratio * design.period)
        return np.array([np.min(np.abs(monodromy - m**ratio)) for m in mu])

    assert distances(arm).max() < 1e-4
    assert distances(arm.with_tip_mass(0.133)).max() > 5e-3
    with pytest.raises(DesignError, match="observer"):
        loop.observer_poles(ctrl.feedback.gains, np.eye(3))


def test_the_example_beam_keeps_its_observer():
    """The distributed example (2-mode design) returns on the observer and never abandons
    it (18 and 162 g, seed 0). With 3 mrad of sensor noise too, phase 2 ends at rest (the
    fitted rest test averages the noise; no timeout) and the hold ends within 1 mrad
    (measured 0.55 mrad). Its observer-fed loop is checked at each retuning: slowest
    pole ≤ −1 1/s (measured −1.31 and −1.24 at 18 and 162 g)."""
    arm = flexarm.load_arm(EXAMPLE)
    ctrl = flexarm.build_controller(arm, "adaptive")
    for payload in (0.018, 0.162):
        result = flexarm.simulate(arm.with_tip_mass(arm.tip_mass - TIP + payload), ctrl,
                                  seed=0, duration=ctrl.horizon)
        kinds = [event.kind for event in result.controller_events]
        assert "observer-abandoned" not in kinds and "estimate-refined" in kinds
        assert ctrl.observer_slowest <= -1.0
    result = flexarm.simulate(arm.with_tip_mass(arm.tip_mass - TIP + 0.162), ctrl, seed=0,
                              duration=ctrl.horizon + 4.0,
                              sensors=flexarm.Sensors(mass_noise=3e-3))
    reasons = [reason for *_, reason in ctrl.supervisor.transitions]
    assert "back at rest at the initial position" in reasons
    assert not any("timed out" in reason for reason in reasons)
    assert "observer-abandoned" not in [event.kind for event in result.controller_events]
    late = result.t > result.t[-1] - 1.0
    assert np.abs(result.tip_error[late]).max() < 1e-3


def test_the_damping_table_is_the_exact_rows_to_a_fraction_of_a_percent():
    """The table is a cubic spline in log m through 8 exact solves: at its 33 masses it is
    within 0.3 % of the rows solved exactly (of the largest entry, the tip's at the
    heaviest mass; measured 0.1 %); with the spline replaced by straight lines through
    the 8 solves, 1 % off (more than 0.5 % asserted)."""
    from flexarm.model.reduction import tip_damping_row

    reduction = reduce_arm(beam_arm(100, TIP, 0.005), 2, positions=[0.25, 0.5])
    mass_range = (reduction.arm.tip_mass / 20, reduction.arm.tip_mass * 20)
    relation = tip_relation(reduction, mass_range)
    exact = np.array([tip_damping_row(reduction, m) for m in relation.masses])
    scale = np.abs(exact).max()
    assert np.abs(relation.damping - exact).max() < 3e-3 * scale
    coarse = tip_relation(reduction, mass_range, grid=8, solves=8)
    lines = np.array([[np.interp(np.log(m), np.log(coarse.masses), coarse.damping[:, j])
                       for j in range(2)] for m in relation.masses])
    assert np.abs(lines - exact).max() > 5e-3 * scale


def test_the_design_report_shows_the_observer_loop():
    """``flexarm design`` reports the observer-fed loop at 1/3, 1 and 3 times the tip
    mass: used on the example beam (slowest −1.31 to −1.25 1/s), on the slender beam only
    at 3 times (−0.45, −0.70, −1.02 1/s: the criterion is −1 1/s), absent from the
    minimum-phase scheme (no observer)."""
    from flexarm.analysis.design_report import design_report, format_report

    for path, used in ((EXAMPLE, [True] * 3), ("examples/slender-beam.toml", [False, False, True])):
        arm = flexarm.load_arm(path)
        report = design_report(arm, flexarm.build_controller(arm, "adaptive"))
        assert report["observer_loop"]["used"] == used
        slowest = np.array(report["observer_loop"]["slowest_real_part_per_s"])
        np.testing.assert_array_equal(slowest <= -1.0, used)
        assert "return and hold on the observer's state" in format_report(report)
    arm = flexarm.load_arm("single-mass")
    assert "observer_loop" not in design_report(arm, flexarm.build_controller(arm, "adaptive"))


def test_the_offline_estimate_of_a_beam_run_is_the_runs(tmp_path):
    """``flexarm estimate`` on a run log of the example beam (its two measured angles)
    gives the run's estimate, a
    tip mass of the full arm (the estimator's value plus its ``tip_offset``), to 1e-9;
    without the offset it would be 8.8 g off (10 lumps)."""
    from flexarm.analysis.run_log import (estimate_from_log, offline_estimator, read_run_log,
                                          write_run_log)

    arm = flexarm.load_arm(EXAMPLE)
    ctrl = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(arm.with_tip_mass(arm.tip_mass - TIP + 0.162), ctrl, seed=0,
                              duration=ctrl.horizon)
    path = write_run_log(result, tmp_path / "beam.csv")
    estimator, period = offline_estimator(arm)
    log = read_run_log(path, ctrl.arm.n, period=period)
    outcome = estimate_from_log(estimator, log)
    assert outcome.estimate == pytest.approx(result.payload_estimate, rel=1e-9, abs=0)
    assert abs(estimator.tip_offset) > 0.008
    assert outcome.running[-1] == pytest.approx(estimator.running + estimator.tip_offset)
    # the command line reads the log's measured angles (2, not the arm's 10 masses)
    import json

    from flexarm.cli import main

    assert main(["estimate", EXAMPLE, str(path), "--json", str(tmp_path / "e.json")]) == 0
    report = json.loads((tmp_path / "e.json").read_text())
    assert report["estimate_kg"] == pytest.approx(result.payload_estimate, rel=1e-9, abs=0)
