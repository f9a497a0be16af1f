"""Issue 12: the reduced design model (first k modes, static gain and tip kept), beam
damping, and a reduced design run on (and checked against) the full arm."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.control.design import default_state_weight, running_loop_poles
from flexarm.control.feedback import lqr_design
from flexarm.errors import DesignError, ModelError
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.reduction import reduce_arm
from plant_runs import assert_same_run as _assert_same_run
from plant_runs import example_beam_file
from plant_runs import run_with_tables as _with_tables

EXAMPLE = "examples/distributed-beam.toml"
L, EI, RHO, TIP = 0.5, 0.1, 0.12, 0.054


def beam_arm(lumps, damping=0.0):
    """The example beam with ``lumps`` lumps and ``damping``, default sensor positions."""
    arm = flexarm.load_arm(EXAMPLE)
    beam, _ = lumped_distributed_beam(L, EI, RHO, TIP, lumps)
    return dataclasses.replace(arm, beam=dataclasses.replace(beam, damping=damping),
                               controller_options={})


def compliance(x):
    """Cantilever compliance c_ij = x_i²(3x_j − x_i)/(6EI), x_i <= x_j (independent)."""
    lo, hi = np.minimum.outer(x, x), np.maximum.outer(x, x)
    return lo**2 * (3 * hi - lo) / (6 * EI)


@pytest.mark.parametrize("lumps, modes", [(10, 2), (40, 3)])
def test_reduced_model_keeps_modes_static_gain_and_tip(lumps, modes):
    full = beam_arm(lumps)
    reduced = reduce_arm(full, modes)
    model = reduced.arm
    assert model.n == modes and reduced.positions[-1] == pytest.approx(L)
    assert_allclose(model.natural_frequencies(), full.natural_frequencies()[:modes], rtol=1e-10)
    # the massless beam between the points is exact: its transverse stiffness at the
    # points inverts the cantilever compliance there (Kc = -X EI*A X^-1)
    x = reduced.positions
    kc = -(x[:, None] * model.beam.stiffness) / x[None, :]
    # to the rounding of condensing the full stiffness: 10 eps cond(EI*A), 2.7e-8 at 40
    # lumps (measured 1.3e-9; 3e-12 at 10 lumps)
    rounding = 10 * np.finfo(float).eps * np.linalg.cond(full.beam.stiffness)
    assert_allclose(kc @ compliance(x), np.eye(modes), atol=rounding)
    # static gain theta_i/theta_m = 1 (a rigid rotation), coupling identities exact
    assert_allclose(-np.linalg.solve(model.beam.stiffness, model.beam.input), np.ones(modes),
                    rtol=1e-10)
    assert abs(model.beam.coupling.sum() + model.beam.coupling_motor) < 1e-10 * abs(
        model.beam.coupling_motor)
    # the payload enters both tip masses alike
    assert_allclose(reduced.reduced_tip_mass(full.tip_mass), model.tip_mass, rtol=1e-12)


def test_reduced_first_mode_follows_the_payload():
    """The tip mass is the model's parameter: its first mode follows the full arm's from
    1/3 to 3 times the payload (0.3 %); the second within 6 % (stated, not exact)."""
    full = beam_arm(40)
    reduced = reduce_arm(full, 2)
    for payload in (0.018, 0.162):
        tip = full.tip_mass - TIP + payload
        w_full = full.with_tip_mass(tip).natural_frequencies()[:2]
        w_model = reduced.arm.with_tip_mass(reduced.reduced_tip_mass(tip)).natural_frequencies()
        assert_allclose(w_model[0], w_full[0], rtol=3e-3)
        assert_allclose(w_model[1], w_full[1], rtol=6e-2)


def test_reduced_designs_converge_as_lumps_grow():
    """LQR (13)-(14) on the reduced model at 40 and 100 lumps: gains within 0.1 %."""
    gains = [lqr_design(reduce_arm(beam_arm(n), 2).arm, default_state_weight(2)).gains
             for n in (40, 100)]
    assert_allclose(gains[0], gains[1], rtol=1e-3)
    coarse = lqr_design(reduce_arm(beam_arm(3), 2).arm, default_state_weight(2)).gains
    assert np.max(np.abs(coarse / gains[1] - 1)) > 1e-3   # the check can fail


def test_retuned_designs_converge_as_lumps_grow():
    """Issue 12 target: the gains re-tuned on the loop that runs (the LQR cost (13) on it
    with a degree of stability of 1/s, continued from the LQR gains) at 40 and 100 lumps
    differ by < 1 % of the largest gain (measured: 0.05 %); deterministic; the 3-lump
    design, whose full arm differs, is not within 1 % (the check can fail)."""
    designs = {n: flexarm.build_controller(beam_arm(n, damping=0.005), "nominal")
               for n in (3, 40, 100)}
    assert all(c.feedback.tuning == "sampled" for c in designs.values())
    g40, g100 = designs[40].feedback.gains, designs[100].feedback.gains
    scale = np.abs(g100).max()
    assert_allclose(g40, g100, rtol=0, atol=0.01 * scale)
    assert np.abs(designs[3].feedback.gains - g100).max() > 0.01 * scale
    again = flexarm.build_controller(beam_arm(100, damping=0.005), "nominal")
    assert np.array_equal(again.feedback.gains, g100)
    for ctrl in designs.values():
        assert running_loop_poles(ctrl).real.max() <= -1.0


def test_modal_plant_gives_the_full_loop_that_runs():
    """The plant a reduced design is tuned on: the hub and the full arm's clamped modes to
    3x the inner loop's Nyquist frequency give the slow poles of the loop that runs on
    the full 40-lump arm to 0.01 1/s (measured 1e-4), at any tip mass; an 8-mass reduced arm (masses fitted to the frequencies
    only, the previous tuning plant) misplaces them by more than 1 1/s."""
    from flexarm.control.sampled_loop import general_scheme_poles
    from flexarm.model.reduction import modal_plant

    full = beam_arm(40, damping=0.005)
    reduced = reduce_arm(full, 2)
    gains = lqr_design(reduced.arm, default_state_weight(2)).gains
    design = flexarm.control.PAPER_MOTOR_LOOP

    def slow(plant, measurement):
        poles = general_scheme_poles(plant, gains, design=design, model=reduced.arm,
                                     measurement=measurement)
        poles = poles[np.argsort(-poles.real)][:6]
        return poles[np.argsort(poles.imag)]

    exact = slow(full, reduced.measurement)
    plant = modal_plant(full, 3 * np.pi / design.period)
    assert plant.n == 10 and plant.f.shape == (22, 22)
    assert_allclose(slow(plant, reduced.measurement), exact, atol=1e-2)
    # another tip mass: its own modes (1/3 and 3 times the payload)
    for tip in (full.tip_mass - 0.036, full.tip_mass + 0.108):
        assert_allclose(slow(plant.with_tip_mass(tip), reduced.measurement),
                        slow(full.with_tip_mass(tip), reduced.measurement), atol=1e-2)
    # every mode kept: the plant (2)-(3)-(1) itself, to rounding
    whole = modal_plant(full, np.inf)
    eig = [np.sort_complex(np.linalg.eigvals(f)) for f in (whole.f, full.plant_matrices()[0])]
    assert_allclose(eig[0], eig[1], rtol=0, atol=1e-9 * np.abs(eig[1]).max())
    eight = reduce_arm(full, 8)
    points = np.zeros((2, 8))
    points[[0, 1], np.searchsorted(eight.indices, reduced.indices)] = 1.0
    assert np.abs(slow(eight.arm, points).real - exact.real).max() > 1.0


def test_sensor_positions_must_be_mass_radii():
    full = beam_arm(10)
    reduced = reduce_arm(full, 2, [0.25, 0.5])
    assert reduced.indices.tolist() == [4, 9]
    with pytest.raises(ModelError, match=r"0.26 m is not the radius of a mass"):
        reduce_arm(full, 2, [0.26, 0.5])
    with pytest.raises(ModelError, match=r"the last the tip"):
        reduce_arm(full, 2, [0.1, 0.25])


def test_modal_damping_gives_each_clamped_mode_its_ratio():
    """With the motor held (θm = ωm = 0) the beam block of F has eigenvalues
    −ζω ± jω√(1−ζ²) for the undamped clamped frequencies ω; a rigid rotation is not
    damped (no acceleration, no torque)."""
    zeta = 0.02
    arm = beam_arm(6, damping=zeta)
    f, _ = arm.plant_matrices()
    n = arm.n
    eig = np.linalg.eigvals(f[2:, 2:])
    omega = beam_arm(6).natural_frequencies()
    expected = np.concatenate([-zeta * omega + 1j * omega * np.sqrt(1 - zeta**2),
                               -zeta * omega - 1j * omega * np.sqrt(1 - zeta**2)])
    assert_allclose(np.sort_complex(eig), np.sort_complex(expected), rtol=1e-9)
    rigid = np.concatenate([[0.3, 2.0], np.full(n, 0.3), np.full(n, 2.0)])
    rate = f @ rigid
    assert_allclose(rate[2 + n:], 0.0, atol=1e-9 * np.abs(f).max())       # no acceleration
    assert_allclose(rate[1], -arm.motor.viscous_friction / arm.motor.inertia * 2.0,
                    rtol=1e-9)                                             # no coupling torque
    undamped, _ = beam_arm(6).plant_matrices()
    assert np.abs(f - undamped).max() > 1.0                              # ζ does act


def test_damping_and_sensors_are_read_from_the_arm_file(tmp_path):
    arm = flexarm.load_arm(EXAMPLE)
    assert arm.beam.damping == 0.005
    assert arm.controller_options["sensor_positions"] == [0.25, 0.5]
    ctrl = flexarm.build_controller(arm, "nominal")
    assert_allclose(ctrl.reduction.positions, [0.25, 0.5])
    path = tmp_path / "d.toml"
    path.write_text(open(EXAMPLE).read().replace("damping = 0.005", "damping = 1.5"))
    with pytest.raises(ModelError, match=r"\[beam\] damping: expected a modal damping ratio"):
        flexarm.load_arm(str(path))


@pytest.mark.slow
def test_undamped_many_lump_beam_is_refused_with_advice():
    """The paper's inner loop with its delayed coupling compensation destabilises the
    undamped beam's 4th mode (≈ 390 rad/s) whatever the outer gains: refused, and the
    message says so and gives the damping from which the design succeeds — checked here:
    applied, the design succeeds; at 15 % less (the bisection's bracket is 7.5 %, the
    rounding up 4 % at most) it is refused."""
    from flexarm.control.refusal import UnstableDesignError

    arm = beam_arm(40)
    with pytest.raises(UnstableDesignError, match=r"no stable design found.*Cause: the beam has "
                                                  r"no structural damping.*set \[beam\] damping = "
                       ) as info:
        flexarm.build_controller(arm, "nominal")
    remedies = info.value.remedies
    assert [list(r.changes) for r in remedies] == [["arm"]]  # R2, design_modes: no help
    damping = remedies[0].changes["arm"].beam.damping
    assert f"damping = {damping:.2g} or more" in str(info.value)
    assert 1e-4 < damping < 1e-3
    ctrl = flexarm.build_controller(**remedies[0].apply({"arm": arm, "controller": "nominal"}))
    assert_allclose(running_loop_poles(ctrl).real.max(), remedies[0].slowest_pole, rtol=1e-9)
    assert remedies[0].slowest_pole < 0
    less = dataclasses.replace(arm, beam=dataclasses.replace(arm.beam, damping=damping * 0.85))
    with pytest.raises(DesignError, match="no stable design found"):
        flexarm.build_controller(less, "nominal")


@pytest.mark.parametrize("lumps", [10, 40, 100])
def test_damped_beam_design_is_stable_on_the_full_arm(lumps):
    ctrl = flexarm.build_controller(beam_arm(lumps, damping=0.005), "adaptive")
    assert ctrl.reduction.modes == 2 and ctrl.arm.n == 2
    assert running_loop_poles(ctrl).real.max() <= -1.0


def test_reduced_controller_runs_on_the_full_arm():
    """The simulator measures the full arm at the reduced model's points; the nominal
    run holds 5 s after the move and stays within 1 mrad of the target."""
    arm = beam_arm(10, damping=0.005)
    ctrl = flexarm.build_controller(arm, "nominal")
    result = flexarm.simulate(arm, ctrl, duration=ctrl.start + arm.maneuver.duration + 5.0)
    assert result.measured_mass_angles.shape[1] == 2
    assert result.mass_angles.shape[1] == 10
    late = result.t > result.t[-1] - 1.0
    assert np.abs(result.tip_error[late]).max() < 1e-3
    with pytest.raises(flexarm.errors.SimulationError, match="10-mass arm"):
        flexarm.simulate(beam_arm(6), ctrl, duration=0.1)


def test_run_log_of_a_reduced_design_holds_what_its_sensors_measured(tmp_path):
    """`flexarm simulate --log` of a reduced design: the measured angles are the 2 the
    controller takes, the true ones all 10 (it crashed with an IndexError before)."""
    from flexarm.analysis.run_log import write_run_log

    arm = flexarm.load_arm(EXAMPLE)
    ctrl = flexarm.build_controller(arm, "nominal")
    result = flexarm.simulate(arm, ctrl, duration=0.3)
    path = tmp_path / "run.csv"
    write_run_log(result, path)
    header = path.read_text().splitlines()
    columns = next(line for line in header if line.startswith("t_s")).split(",")
    assert [c for c in columns if c.startswith("mass")] == ["mass1_angle_rad", "mass2_angle_rad"]
    assert sum(c.startswith("true_mass") for c in columns) == 10


@pytest.mark.parametrize("exact", [False, True])
def test_jumps_over_quiet_steps_change_nothing_but_rounding(exact, monkeypatch):
    """On a stiff arm (147 Taylor steps per sample; 96 exact steps) the stepwise
    intervals (those with friction events) jump over runs of quiet steps with composed
    maps of 2^b steps: against single steps everywhere (the composed tables switched
    off), the same events and the same trajectory to 1e-12 rad."""
    assert plant_steps(EXAMPLE, exact) == (96 if exact else 147)
    arm = flexarm.load_arm(EXAMPLE)
    _assert_same_run(_with_tables(monkeypatch, arm, 3.0, exact),
                     _with_tables(monkeypatch, arm, 3.0, exact, composed=False), 1e-12, 50)


@pytest.mark.slow
def test_a_40_lump_beam_jumps_to_its_stops_as_single_steps_do(tmp_path, monkeypatch):
    """The example beam in 40 lumps (2422 Taylor steps per sample): the jumps, with their
    rounding-bound velocity margin, go up to each stop of a slowly slipping motor; against
    single steps everywhere the same events (to 1e-8 s) and trajectory (to 1e-8 rad)."""
    path = example_beam_file(tmp_path, 40)
    assert plant_steps(path, False) == 2422
    arm = flexarm.load_arm(path)
    slow = _with_tables(monkeypatch, arm, 1.4, composed=False)
    _assert_same_run(_with_tables(monkeypatch, arm, 1.4), slow, 1e-8, 10)
    # the comparison sees jumps that ignore the velocity (a margin of -inf): stops missed
    with pytest.raises(AssertionError):
        _assert_same_run(_with_tables(monkeypatch, arm, 1.4, jump_margin_v=-np.inf), slow,
                         1e-8, 10)


def plant_steps(preset, exact) -> int:
    from flexarm.sim.plant import Plant
    return Plant(flexarm.load_arm(preset), exact=exact).tables(0.003).steps


def test_adaptive_run_of_a_reduced_design_on_the_full_arm():
    """The example beam (10 lumps, 0.5 % damping, sensors at 0.25 m and the tip) carrying
    three times its payload, 5 s hold: stable, the estimate — a tip mass of the full arm —
    within 10 %, and the tip within 1 mrad of the target at the end (measured: 154.6 g
    of payload for 162 g, 0.46 mrad)."""
    arm = flexarm.load_arm(EXAMPLE)
    share = arm.tip_mass - TIP
    plant = arm.with_tip_mass(share + 3 * TIP)
    ctrl = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(plant, ctrl, seed=0, duration=ctrl.horizon + 4.0)
    assert result.t[-1] - ctrl.horizon > 3.9
    assert abs(result.payload_estimate - share - 3 * TIP) < 0.1 * 3 * TIP
    assert result.payload_estimate == ctrl.payload_estimate == pytest.approx(
        ctrl.reduction.full_tip_mass(ctrl.model_payload_estimate))
    late = result.t > result.t[-1] - 1.0
    assert np.abs(result.tip_error[late]).max() < 1e-3
    # the recorded tip-mass signals speak of the full arm too: the nominal before the
    # release, the estimate after it (the step's reduced-model values plus the offset)
    model = result.signals["tip_mass_model_kg"]
    assert model[0] == arm.tip_mass
    assert model[-1] == pytest.approx(result.payload_estimate, rel=1e-12)
    assert result.signals["payload_estimate_kg"][-1] == pytest.approx(
        result.payload_estimate, rel=0.02)
    offset = ctrl.reduction.tip_offset
    assert offset != 0.0 and ctrl.signal_offsets()["tip_mass_model_kg"] == offset
    assert ctrl.signals()["tip_mass_model_kg"] == pytest.approx(model[-1], rel=1e-12)


def test_a_full_arm_state_weight_is_restricted_to_the_reduced_models_points():
    """R1 given for the full arm's 2n states (as an arm file's [controller] state_weight
    naturally is) weighs the kept points' angles and rates: the same design as R1 given
    for the reduced model's 2k states; a weight of neither size is refused by name."""
    arm = beam_arm(10, damping=0.005)
    reference = flexarm.build_controller(arm, "nominal")
    reduction = reference.reduction
    assert reduction is not None and reduction.modes < arm.n
    # distinct position weights around the default's (the mapping shows), no rate weights
    full = np.concatenate([np.linspace(0.5, 2.0, arm.n), np.zeros(arm.n)])
    kept = np.concatenate([reduction.indices, arm.n + reduction.indices])
    by_full = flexarm.build_controller(arm, "nominal", state_weight=full)
    by_reduced = flexarm.build_controller(arm, "nominal", state_weight=full[kept])
    assert_allclose(by_full.feedback.gains, by_reduced.feedback.gains, rtol=1e-12)
    assert_allclose(np.diag(by_full.feedback.state_weight), full[kept])
    reversed_positions = np.concatenate([full[:arm.n][::-1], full[arm.n:]])
    other = flexarm.build_controller(arm, "nominal", state_weight=reversed_positions)
    assert np.max(np.abs(other.feedback.gains / by_full.feedback.gains - 1)) > 1e-3
    with pytest.raises(DesignError, match=rf"^state_weight: the design is on a reduced model of "
                                          rf"{reduction.modes} of the arm's 10 masses; expected "
                                          rf"{2 * reduction.modes} entries \(its states\) or 20"):
        flexarm.build_controller(arm, "nominal", state_weight=np.ones(7))


def example_beam(lumps):
    """The example beam (0.5 % damping, sensors at 0.25 m and the tip) with ``lumps``."""
    arm = flexarm.load_arm(EXAMPLE)
    beam, _ = lumped_distributed_beam(L, EI, RHO, TIP, lumps)
    return dataclasses.replace(arm, beam=dataclasses.replace(beam, damping=arm.beam.damping))


def move_start(result):
    return int(np.nonzero(result.signals["phase"] == 3)[0][0])


def test_the_move_starts_from_rest():
    """Phase 2's rest test (the fit of the beam's state, the default) lets the move start
    only with the beam at rest. With the return left to the feedback (no planned return,
    so that the test alone decides when phase 3 starts): the tip within the ring
    tolerance, 1.5 mrad, of its initial position (measured 0.98 mrad at 18 g). Told that
    a 10 mrad ring is rest (``ring_tolerance`` 5 % of the move) it starts the move at
    1.07 s with the beam still ringing, 4.5 mrad off."""
    from flexarm.adapt.supervisor import SupervisorSettings

    arm = flexarm.load_arm(EXAMPLE)
    plant = arm.with_tip_mass(arm.tip_mass - TIP + 0.018)
    for tolerances, within in (({}, True), ({"ring_tolerance": 0.05, "rest_tolerance": 0.1}, False)):
        settings = SupervisorSettings(planned_return=False, **tolerances)
        ctrl = flexarm.build_controller(arm, "adaptive", supervisor=settings)
        result = flexarm.simulate(plant, ctrl, seed=0, duration=ctrl.horizon)
        assert (abs(result.tip_error[move_start(result)]) < 1.5e-3) == within


@pytest.mark.slow
@pytest.mark.parametrize("lumps", [10, 40, 100])
def test_adaptive_runs_of_the_example_beam_as_its_lumps_grow(lumps):
    """Issue 12 targets at 18, 54, 162 g, sensors at 0.25 m and the tip, 0.5 % damping,
    5 s hold: stable (the tip within 1 mrad of the target over the last second), the
    payload estimate within 10 % (or 3 g) — here within 2 % (measured −1.1 to −0.25 %:
    (19) corrected for the beam between the points, refined through phase 2) — and the
    move's RMS tip error within 2x that of a controller designed for the true tip mass
    (measured 1.01-1.35x on this seed at 10, 40 and 100 lumps, 0.57-1.41x over seeds 0-3;
    it was 4.7-5.1x with the reduced model's own
    relation, whose estimate was 2-7 % low: this beam's open-loop feedforward doubles its
    RMS error per 2 % of tip-mass error, docs/distributed-beams.md). 100 lumps: about 4 s
    per adaptive run with the exact steps of stiff arms (173 s of CPU per 5.9 s before)."""
    from flexarm.analysis.metrics import phase_rms_tip_error

    arm = example_beam(lumps)
    share = arm.tip_mass - TIP
    ctrl = flexarm.build_controller(arm, "adaptive")
    for payload in (0.018, 0.054, 0.162):
        plant = arm.with_tip_mass(share + payload)
        result = flexarm.simulate(plant, ctrl, seed=0, duration=ctrl.horizon + 4.0)
        assert result.t[-1] - ctrl.horizon > 3.9
        late = result.t > result.t[-1] - 1.0
        assert np.abs(result.tip_error[late]).max() < 1e-3
        estimate = result.payload_estimate - share
        assert abs(estimate - payload) <= 0.02 * payload
        truth = flexarm.build_controller(plant, "nominal")
        reference = flexarm.simulate(plant, truth, seed=0, duration=truth.horizon)
        assert phase_rms_tip_error(result) < 2.0 * phase_rms_tip_error(reference)


def test_one_answer_to_what_the_arm_carries(tmp_path):
    """On a reduced design (the distributed example, 2-mode model, 54 g tip), the
    controller's ``payload_estimate`` is the full arm's tip mass — the same number the
    simulation's result, the signals and the estimate events give, and the same when the
    controller is driven through ``step()`` over the run's log (as on a real arm): the
    design model's own estimate (``model_payload_estimate``) plus the reduction's tip
    offset, within 3 % of the true 54 g (the model's own value is 8.8 g off)."""
    from flexarm.analysis.run_log import write_run_log
    from flexarm.hardware.replay import replay

    arm = flexarm.load_arm(EXAMPLE)
    plant = arm.with_tip_mass(arm.tip_mass - TIP + 0.054)
    ctrl = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(plant, ctrl, seed=0)
    offset = ctrl.reduction.tip_offset
    assert abs(offset) > 5e-3                      # the two answers would differ visibly
    assert ctrl.payload_estimate == result.payload_estimate
    assert ctrl.payload_estimate == pytest.approx(ctrl.model_payload_estimate + offset, abs=1e-15)
    assert abs(ctrl.payload_estimate / plant.tip_mass - 1.0) < 0.03
    assert abs(ctrl.model_payload_estimate / plant.tip_mass - 1.0) > 0.1
    assert result.signals["payload_estimate_kg"][-1] == pytest.approx(ctrl.payload_estimate,
                                                                      rel=1e-12)
    last = [e for e in result.controller_events if e.kind.startswith("estimate-")][-1]
    assert last.detail.startswith(f"{ctrl.payload_estimate * 1e3:.4g} g")
    log = write_run_log(result, tmp_path / "run.csv")
    stepped = flexarm.build_controller(arm, "adaptive")
    replay(stepped, log)
    assert stepped.payload_estimate == pytest.approx(result.payload_estimate, rel=1e-12)
