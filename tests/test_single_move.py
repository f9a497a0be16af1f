"""Issue 13: the planned return of the four phases, the single-move adaptation, its
observer and planner, and the beyond-the-paper comparison (two-mass arm, nominal 54 g,
200 mrad in 0.4 s)."""

import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.adapt.supervisor import Phase, SupervisorSettings, adaptation_options
from flexarm.analysis.metrics import motion_metrics, tip_metrics
from flexarm.cli import main
from flexarm.control import replanning
from flexarm.errors import DesignError
from flexarm.experiments import single_move
from flexarm.report.single_move import comparison_figure

ARM = flexarm.load_arm("two-mass")
PERIOD = 0.003
LIMIT = ARM.motor.current_limit


@functools.lru_cache(maxsize=None)
def _controller(kind):
    if kind == "four-phase-step":
        return flexarm.build_controller(ARM, "adaptive",
                                        supervisor=SupervisorSettings(planned_return=False))
    if kind == "nominal":
        return flexarm.build_controller(ARM, "nominal")
    return flexarm.build_controller(ARM, "adaptive", **adaptation_options(kind))


@functools.lru_cache(maxsize=None)
def _run(kind, payload, seed=0, noise=None, duration=2.0):
    ctrl = _controller(kind)
    sensors = None if noise is None else flexarm.Sensors(mass_noise=noise)
    result = flexarm.simulate(ARM.with_tip_mass(payload), ctrl, seed=seed, sensors=sensors,
                              duration=duration if kind != "four-phase" else None)
    return result, ctrl.plan


# -- the planned return of phase 2 ----------------------------------------------------------
@pytest.mark.parametrize("payload", [0.054, 0.133])
def test_phase_2_is_a_smooth_planned_return(payload):
    result, _ = _run("four-phase", payload)
    reference = result.tip_reference
    # the reference moves continuously (θnr moves at most 4.7 mrad per 3 ms sample)
    assert np.max(np.abs(np.diff(reference))) < 5e-3
    returning = result.signals["phase"] == Phase.RETURN
    assert np.max(np.abs(result.tip_error[returning])) < 0.06
    # and the arm is back and moving again before the paper's 2.5-3.7 s (measured 1.99 s
    # at 54 g, 2.31 s at 133 g: phase 2's rest test spans a period of the slowest
    # closed-loop oscillation, 0.85 s, so that the move starts from rest; 1.2-1.6 s with
    # the 0.1 s test alone, rest_periods=0)
    assert motion_metrics(result).settling_time_s < 2.4
    assert tip_metrics(result).stable


def test_the_papers_step_back_is_what_the_planned_return_removes():
    # the same checks fail on the paper's phase 2 (the reference steps back to the start)
    result, _ = _run("four-phase-step", 0.054, duration=None)
    assert np.max(np.abs(np.diff(result.tip_reference))) > 0.03
    returning = result.signals["phase"] == Phase.RETURN
    assert np.max(np.abs(result.tip_error[returning])) > 0.1
    assert motion_metrics(result).settling_time_s > 2.0


# -- observer and planner -------------------------------------------------------------------
def test_observer_follows_the_true_motor_velocity():
    ctrl = _controller("single-move")

    class Recorder:  # the same kernel through the Python loop, reading x̂ every sample
        period = ctrl.period

        def reset(self):
            ctrl.reset()
            self.states = []

        def step(self, t, motor, masses):
            current = ctrl.step(t, motor, masses)
            self.states.append(ctrl.observer_state)
            return current

    recorder = Recorder()
    result = flexarm.simulate(ARM.with_tip_mass(0.133), recorder, seed=0, duration=0.8)
    x = np.array(recorder.states)
    moving = (result.t > 0.1) & (result.t < 0.7)
    error = x[moving, 1] - result.motor_velocity[moving]
    swing = np.max(np.abs(result.motor_velocity[moving]))
    # within 1 % of the velocity swing (the backward difference (17) of the encoder alone
    # is off by up to a count per sample, 0.2 rad/s)
    assert np.sqrt(np.mean(error**2)) < 0.01 * swing
    # positions within 2 mrad (it is designed for 1 mrad sensor noise; before the switch
    # its model carries the nominal 54 g, not the true 133 g)
    assert_allclose(x[moving, 2:4], result.mass_angles[moving], atol=2e-3)


def _simulate_model(model, z0, references, final, extra=100):
    z = np.array(z0, dtype=float)
    tips, currents = [], []
    for j in range(references.size + extra):
        r = references[j] if j < references.size else final
        currents.append(model.current[:-1] @ z + model.current[-1] * r)
        z = model.a @ z + model.b * r
        tips.append(z[1 + model.n])
    return np.array(tips), np.array(currents)


@pytest.mark.parametrize("mass", [0.054, 0.133])
def test_plan_from_rest_tracks_the_tip_reference_within_the_limit(mass):
    ctrl = _controller("nominal")
    model = replanning.loop_model(ARM.with_tip_mass(mass), ctrl.motor_loop.design, model=ARM)
    tip = ctrl.feedforward.tip_reference
    length = tip.size - 1
    settings = replanning.PlanSettings(bumpless_weight=1e-9)   # tracking only
    references, predicted = replanning.plan_move(model, np.zeros(model.a.shape[0]), 0.0,
                                                 tip[1:], ctrl.target, LIMIT, settings)
    tips, currents = _simulate_model(model, np.zeros(model.a.shape[0]), references, ctrl.target)
    desired = np.concatenate([tip[1:], np.full(100, ctrl.target)])
    assert np.sqrt(np.mean((tips - desired) ** 2)) < 2e-3      # 200 mrad move
    assert abs(tips[-1] - ctrl.target) < 1e-3
    # the bumpless weight keeps the first current increments small (here from rest)
    _, smooth = replanning.plan_move(model, np.zeros(model.a.shape[0]), 0.0, tip[1:],
                                     ctrl.target, LIMIT, replanning.PlanSettings())
    first = slice(0, 5)
    assert (np.max(np.abs(np.diff(np.r_[0.0, smooth])[first]))
            < 0.5 * np.max(np.abs(np.diff(np.r_[0.0, predicted])[first])))
    # the predicted currents are the model's, and they respect the margin (soft) and limit
    assert_allclose(predicted[:length], currents[:length], atol=1e-9)
    assert np.max(np.abs(currents)) <= LIMIT
    # a tighter margin lowers the peak current: the constraint acts
    tight = replanning.PlanSettings(current_margin=0.5)
    _, lowered = replanning.plan_move(model, np.zeros(model.a.shape[0]), 0.0, tip[1:],
                                      ctrl.target, LIMIT, tight)
    assert np.max(np.abs(lowered)) < 0.9 * np.max(np.abs(currents))


def test_return_trajectory_boundary_conditions():
    t = np.linspace(0.0, 0.6, 601)
    p = replanning.return_trajectory(0.04, 0.5, 0.0, 0.6, t)
    assert p[0] == pytest.approx(0.04) and p[-1] == pytest.approx(0.0, abs=1e-15)
    v = np.gradient(p, t)
    assert v[0] == pytest.approx(0.5, rel=1e-2) and abs(v[-1]) < 1e-3


def test_plan_settings_validation():
    with pytest.raises(DesignError, match="plan.smoothing"):
        replanning.PlanSettings(smoothing=-1.0)
    with pytest.raises(DesignError, match="current_margin"):
        replanning.PlanSettings(current_margin=1.5)
    with pytest.raises(DesignError, match="adaptation"):
        SupervisorSettings(adaptation="one-move")


# -- the single move ------------------------------------------------------------------------
def test_single_move_has_no_return_and_a_bumpless_switch():
    result, plan = _run("single-move", 0.133)
    phases = set(np.unique(result.signals["phase"]).astype(int))
    assert phases == {Phase.REST, Phase.MOVE, Phase.HOLD}
    assert plan is not None
    # two switches: the early, rough release, then its refinement (replanned again)
    kinds = [e.kind for e in result.controller_events]
    assert kinds == ["estimate-released", "estimate-refined"]
    released, refined = (e.time for e in result.controller_events)
    assert released - 0.1 < 0.06 < refined - 0.1       # motion starts at 0.1 s
    model = result.signals["tip_mass_model_kg"]
    # the refined estimate, certain to 3 % (130 g here), replaces the rough one (226 g ± 32 %)
    before, after = model[int(round(refined / PERIOD)) - 1], model[int(round(refined / PERIOD)) + 1]
    assert after == pytest.approx(0.133, rel=0.06) and before != after
    steps = np.abs(np.diff(result.current_command))
    moving = (result.t[1:] > 0.1) & (result.t[1:] < 0.6)
    # the current's increments around each switch are those of the move, not a jump
    for switch in (released, refined):
        k = int(round(switch / PERIOD))
        assert np.max(steps[k - 1:k + 3]) <= np.percentile(steps[moving], 95)
    # the tip reference is θnr throughout (payload-free), then the target
    nominal, _ = _run("nominal", 0.054)
    assert_allclose(result.tip_reference, nominal.tip_reference, atol=1e-15)


TARGET_PAYLOADS = [0.018, 0.030, 0.054, 0.090, 0.133, 0.162]


@pytest.mark.parametrize("payload", TARGET_PAYLOADS)
def test_single_move_settles_fast_on_seed_0(payload):
    result, _ = _run("single-move", payload)
    metrics = motion_metrics(result)
    assert metrics.settling_time_s <= (1.0 if payload < 0.02 else 0.8)
    assert metrics.saturated_fraction <= 0.05
    assert tip_metrics(result).stable
    # four phases need 1.2-1.6 s with the planned return (2.5-3.7 s with the paper's)
    four, _ = _run("four-phase", payload)
    assert motion_metrics(four).settling_time_s > metrics.settling_time_s + 0.5


@pytest.mark.slow
@pytest.mark.parametrize("noise", [None, 1e-3])
@pytest.mark.parametrize("payload", TARGET_PAYLOADS)
def test_single_move_targets_met_on_10_seeds(payload, noise):
    for seed in range(10):
        result, _ = _run("single-move", payload, seed=seed, noise=noise)
        metrics = motion_metrics(result)
        assert metrics.settling_time_s is not None
        assert metrics.settling_time_s <= (1.0 if payload < 0.02 else 0.8), seed
        assert metrics.saturated_fraction <= 0.05, seed
        assert tip_metrics(result).stable, seed


@pytest.mark.parametrize("payload", TARGET_PAYLOADS)
def test_target_max_tip_error_60_mrad_on_seed_0(payload):
    # default sensors (0.1 mrad): 32, 17, 1.6, 15, 23, 31 mrad at worst over 10 seeds
    result, _ = _run("single-move", payload)
    assert motion_metrics(result).motion_max_tip_error_rad <= 0.060


@pytest.mark.slow
@pytest.mark.parametrize("payload", TARGET_PAYLOADS)
def test_target_max_tip_error_60_mrad_on_10_seeds(payload):
    for seed in range(10):
        result, _ = _run("single-move", payload, seed=seed)
        assert motion_metrics(result).motion_max_tip_error_rad <= 0.060, seed


def test_max_tip_error_without_the_early_release_misses_60_mrad():
    # the check above can fail: the tip relation (19) released at 5 % uncertainty with no
    # refinement (the first defaults) leaves 64 mrad at 133 g on seed 0
    ctrl = flexarm.build_controller(ARM, "adaptive", adaptation="single-move",
                                    estimator="double-integration", release_after=0.06,
                                    max_uncertainty=0.05, refine_to=0.0)
    result = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=0, duration=2.0)
    assert motion_metrics(result).motion_max_tip_error_rad > 0.060


# Targets of the issue not met (docs/single-move.md): strict, so that meeting them shows.
@pytest.mark.xfail(strict=True, reason="with 1 mrad mass-angle noise 5 of the 60 runs at 18-162 g "
                                       "exceed 60 mrad (3 of 10 at 162 g, up to 87 mrad on seed "
                                       "4): even with the true mass the switch must come by "
                                       "0.09 s (59.9 mrad), when no estimate from these sensors "
                                       "is better than ±22 % (the Cramér–Rao bound), and a plan "
                                       "that must serve ±2 of those standard deviations leaves "
                                       "78 mrad or more at every switch 0.06-0.09 s "
                                       "(docs/single-move.md)")
def test_target_max_tip_error_60_mrad_at_162_g_with_1_mrad():
    result, _ = _run("single-move", 0.162, seed=4, noise=1e-3)
    assert motion_metrics(result).motion_max_tip_error_rad <= 0.060


@pytest.mark.xfail(strict=True, reason="RMS over the first 1 s is 7.6-12.8x the oracle's at "
                                       "18 g (met at 54, 90, 133 and 162 g: 1.0x, 1.4-2.6x, "
                                       "1.2-1.8x, 0.9-1.5x; 3.5-5.9x at 30 g; up to 17x with "
                                       "1 mrad): a switch 0.035 s into "
                                       "the move with the true mass and state, within 3 A, "
                                       "already leaves 4.5 mrad RMS at 18 g, 2.7x the "
                                       "1.6 mrad of 3x the oracle's (docs/single-move.md)")
def test_target_rms_within_3x_the_oracle_at_18_g():
    result, _ = _run("single-move", 0.018)
    oracle = flexarm.simulate(ARM.with_tip_mass(0.018),
                              single_move.comparison_controller("oracle", 0.018), seed=0,
                              duration=2.0)
    ours = motion_metrics(result, window=1.0).motion_rms_tip_error_rad
    assert ours <= 3 * motion_metrics(oracle, window=1.0).motion_rms_tip_error_rad


def _rms_1s(result):
    return motion_metrics(result, window=1.0).motion_rms_tip_error_rad


def _oracle_rms_1s(payload, seed=0, noise=None):
    sensors = None if noise is None else flexarm.Sensors(mass_noise=noise)
    oracle = flexarm.simulate(ARM.with_tip_mass(payload),
                              single_move.comparison_controller("oracle", payload), seed=seed,
                              sensors=sensors, duration=2.0)
    return _rms_1s(oracle)


def test_target_rms_within_3x_the_oracle_at_133_g():
    # met with the output-error estimate (1.3x on seed 0; 1.2-1.8x on seeds 0-9) ...
    result, _ = _run("single-move", 0.133)
    assert _rms_1s(result) <= 3 * _oracle_rms_1s(0.133)
    # ... and not with the tip relation (19) and its own rough release (3.6x)
    ctrl = flexarm.build_controller(ARM, "adaptive", **adaptation_options(
        "single-move", estimator="double-integration"))
    relation = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=0, duration=2.0)
    assert _rms_1s(relation) > 3 * _oracle_rms_1s(0.133)


@pytest.mark.slow
@pytest.mark.parametrize("payload", [0.090, 0.133, 0.162])
def test_target_rms_within_3x_the_oracle_on_10_seeds(payload):
    # default sensors: 1.4-2.6x at 90 g, 1.2-1.8x at 133 g, 0.9-1.5x at 162 g
    # (docs/single-move.md)
    for seed in range(10):
        result, _ = _run("single-move", payload, seed=seed)
        assert _rms_1s(result) <= 3 * _oracle_rms_1s(payload, seed=seed), seed


@pytest.mark.parametrize("noise", [None, 1e-3])
def test_target_no_worse_than_nominal_at_54_g(noise):
    # no payload change: the rough early estimate is not clearly off the nominal, and the
    # refined one is within the paper's 10 % of the nominal 54 g, so the nominal tuning
    # and feedforward are kept, and said so
    result, _ = _run("single-move", 0.054, noise=noise)
    nominal, _ = _run("nominal", 0.054, noise=noise)
    assert _rms_1s(result) <= 1.2 * _rms_1s(nominal)
    assert_allclose(result.tip_angle, nominal.tip_angle, rtol=0, atol=0)   # its very run
    (event,) = [e for e in result.controller_events if e.kind == "estimate-released"]
    assert "nominal tuning and feedforward kept, the move not replanned" in event.detail
    # a true payload change is still adapted to (30 g, 90 g: 44 %, 67 % off the nominal)
    for payload in (0.030, 0.090):
        moved, plan = _run("single-move", payload, noise=noise)
        assert plan is not None
        assert "gains retuned" in [e for e in moved.controller_events
                                   if e.kind == "estimate-released"][0].detail


def test_replanning_at_54_g_would_miss_the_nominal_target():
    # the check above can fail: replanning for every estimate (keep_nominal_within=0) makes
    # the 54 g move 0.6-5.2x the nominal RMS (docs/single-move.md), here 2.2x on seed 0
    ctrl = flexarm.build_controller(ARM, "adaptive", adaptation="single-move",
                                    supervisor=SupervisorSettings(keep_nominal_within=0.0))
    result = flexarm.simulate(ARM.with_tip_mass(0.054), ctrl, seed=0, duration=2.0)
    nominal, _ = _run("nominal", 0.054)
    assert ctrl.plan is not None
    assert _rms_1s(result) > 1.2 * _rms_1s(nominal)


@pytest.mark.slow
@pytest.mark.parametrize("noise", [None, 1e-3])
def test_target_no_worse_than_nominal_at_54_g_on_10_seeds(noise):
    for seed in range(10):
        result, _ = _run("single-move", 0.054, seed=seed, noise=noise)
        nominal, _ = _run("nominal", 0.054, seed=seed, noise=noise)
        assert _rms_1s(result) <= 1.2 * _rms_1s(nominal), seed


# -- CLI and the reproduce entry ------------------------------------------------------------
def test_cli_single_move(capsys):
    assert main(["simulate", "two-mass", "--payload", "133g", "--adaptation", "single-move",
                 "--duration", "2s"]) == 0
    out = capsys.readouterr().out
    settling = float(next(line.split()[1] for line in out.splitlines()
                          if line.startswith("settling_time_s")))
    assert settling <= 0.8
    assert main(["simulate", "two-mass", "--controller", "nominal",
                 "--adaptation", "single-move"]) == 2
    assert "needs --controller adaptive" in capsys.readouterr().err
    assert main(["simulate", "single-mass", "--adaptation", "single-move"]) == 2
    assert "minimum-phase" in capsys.readouterr().err


def test_comparison_rows_and_figure(tmp_path):
    runs = single_move.run_comparison((0.133,), duration=2.0)
    rows = [single_move.comparison_row(kind, payload, result) for kind, payload, result in runs]
    assert [r["controller"] for r in rows] == list(single_move.CONTROLLERS)
    assert all(tuple(r) == single_move.TABLE_COLUMNS for r in rows)
    by = {r["controller"]: r for r in rows}
    assert by["oracle"]["estimate_g"] is None
    assert by["single-move"]["settling_time_s"] < by["four-phase"]["settling_time_s"]
    table = single_move.markdown_table(rows)
    assert table.count("\n") == 2 + len(rows)
    fig = comparison_figure([(k, r) for k, _, r in runs], title="test")
    path = tmp_path / "fig.png"
    fig.savefig(path)
    assert path.stat().st_size > 10_000


@pytest.mark.slow
def test_the_docs_table_is_what_reproduce_gives():
    # docs/single-move.md's results table is flexarm reproduce single-move's, cell for cell
    from pathlib import Path
    docs = (Path(__file__).resolve().parents[1] / "docs" / "single-move.md").read_text()
    rows = [single_move.comparison_row(kind, payload, result)
            for kind, payload, result in single_move.run_comparison()]
    assert single_move.markdown_table(rows) in docs


# -- the lower bound of a switch (why the two targets are not met) --------------------------
def test_switch_bound_is_zero_without_a_switch_delay_and_grows_with_it():
    bounds = [single_move.switch_bound(0.090, t) for t in (0.0, 0.05, 0.1)]
    assert bounds[0]["max_error_rad"] < 5e-4 and bounds[0]["rms_error_rad"] < 1e-4
    for key in ("max_error_rad", "rms_error_rad"):
        assert bounds[0][key] < bounds[1][key] < bounds[2][key]
    with pytest.raises(DesignError, match="switch_time"):
        single_move.switch_bound(0.090, -0.1)


def test_no_single_move_beats_the_bound_of_its_first_switch():
    # 133 g, seed 0: first switch 0.035 s into the move; the run (16.8 mrad, 3.8 mrad RMS)
    # is no better than the best any plan could do from there (11.6 mrad, 2.6 mrad RMS)
    result, _ = _run("single-move", 0.133)
    first = min(e.time for e in result.controller_events) - 0.1
    bound = single_move.switch_bound(0.133, first)
    assert motion_metrics(result).motion_max_tip_error_rad >= bound["max_error_rad"]
    assert _rms_1s(result) >= bound["rms_error_rad"]


def test_rms_target_is_out_of_reach_at_18_g():
    # even switching 0.035 s into the move (the earliest release, the estimate then
    # 13-19 % uncertain) with the true mass and state, the RMS over 1 s is 2.7x the
    # 3x-oracle target at 18 g (4.5 mrad against 1.6)
    oracle = flexarm.simulate(ARM.with_tip_mass(0.018),
                              single_move.comparison_controller("oracle", 0.018), seed=0,
                              duration=2.0)
    bound = single_move.switch_bound(0.018, 0.035)
    assert bound["rms_error_rad"] > 2.5 * 3 * _rms_1s(oracle)


# -- how much the sensors tell about the payload early in the move (Cramér–Rao) -------------
def _ml_spread_on_the_loop_model(payload, when, noise, draws, seed=0):
    """Standard deviation of ln(m̂/m) of the maximum-likelihood estimate (a fine grid in
    ln m, refined by a parabola) fitted to the loop model's mass angles under the nominal
    move plus white noise, over ``draws`` noise draws: what the Cramér–Rao bound must
    match where the estimate is nearly linear in the noise."""
    ctrl = flexarm.build_controller(ARM, "nominal")
    command = ctrl.open_loop_command(ARM.tip_mass)[:int(round(when / PERIOD))]

    def angles(mass):
        model = replanning.loop_model(ARM.with_tip_mass(mass), ctrl.motor_loop.design,
                                      model=ARM)
        z, out = np.zeros(model.a.shape[0]), []
        for r in command:
            z = model.a @ z + model.b * r
            out.append(z[2:2 + model.n])
        return np.concatenate(out)

    grid = np.linspace(-0.5, 0.5, 201)
    library = np.array([angles(payload * np.exp(g)) for g in grid])
    rng = np.random.default_rng(seed)
    data = angles(payload) + noise * rng.standard_normal((draws, library.shape[1]))
    costs = (np.sum(data**2, axis=1)[:, None] - 2 * data @ library.T
             + np.sum(library**2, axis=1)[None, :])
    j = np.clip(np.argmin(costs, axis=1), 1, grid.size - 2)
    rows = np.arange(draws)
    left, mid, right = costs[rows, j - 1], costs[rows, j], costs[rows, j + 1]
    estimates = grid[j] + 0.5 * (left - right) / (left - 2 * mid + right) * (grid[1] - grid[0])
    return float(np.std(estimates))


@pytest.mark.parametrize("payload, when", [(0.133, 0.12), (0.018, 0.075)])
def test_estimate_bound_is_the_spread_of_the_best_estimator(payload, when):
    # the bound (Fisher information of the mass angles) against the Monte-Carlo spread of
    # the maximum-likelihood fit on the same data: 8.3 % at 133 g 0.12 s into the move,
    # 3.8 % at 18 g 0.075 s, with 1 mrad
    sensors = flexarm.Sensors(mass_noise=1e-3)
    bound = single_move.estimate_bound(payload, [when], sensors=sensors)["mass_angles"][0]
    spread = _ml_spread_on_the_loop_model(payload, when, 1e-3, draws=3000)
    assert_allclose(spread, bound, rtol=0.08)
    # the check can fail: the bound 30 ms later (less than the data carry then) is not
    # the spread
    later = single_move.estimate_bound(payload, [when + 0.03], sensors=sensors)["mass_angles"][0]
    assert abs(spread / later - 1) > 0.2


def test_estimate_bound_grows_with_the_mass_and_falls_with_time():
    sensors = flexarm.Sensors(mass_noise=1e-3)
    times = (0.0, 0.06, 0.09, 0.12)
    light, heavy = (single_move.estimate_bound(m, times, sensors=sensors) for m in (0.018, 0.133))
    assert np.isinf(light["mass_angles"][0])          # nothing moved yet: no information
    assert np.all(np.diff(heavy["mass_angles"][1:]) < 0)
    assert np.all(heavy["mass_angles"][1:] > light["mass_angles"][1:])
    # the motor encoder adds little: the inner loop and (4) decouple the motor from the beam
    assert np.all(heavy["with_motor"][1:] <= heavy["mass_angles"][1:])
    assert_allclose(heavy["with_motor"][1:], heavy["mass_angles"][1:], rtol=0.05)
    noiseless = single_move.estimate_bound(0.133, times, sensors=flexarm.Sensors.ideal())
    assert np.all(noiseless["with_motor"][1:] == 0)
    with pytest.raises(DesignError, match="times"):
        single_move.estimate_bound(0.133, [-0.1])
    with pytest.raises(DesignError, match="payload_kg"):
        single_move.estimate_bound(0.0, [0.1])


def test_tip_relation_does_not_beat_the_bound():
    # the estimator (19) the controllers run, fed the simulator's nominal move with 1 mrad
    # (12 seeds), spreads at least as much as the bound allows 0.12 s into the move at 133 g
    from flexarm.adapt.payload_estimator import PayloadEstimator
    ctrl = _controller("nominal")
    sensors = flexarm.Sensors(mass_noise=1e-3)
    ratios = []
    for seed in range(12):
        result = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=seed, sensors=sensors,
                                  duration=0.23)
        estimator = PayloadEstimator(ARM, period=PERIOD, start=0.1, release_after=10.0,
                                     max_time=20.0, max_uncertainty=0.0)
        for t, motor, masses in zip(result.t, result.measured_motor_angle,
                                    result.measured_mass_angles):
            estimator.update(t, motor, masses)
            if abs(t - 0.22) < 0.5 * PERIOD:
                ratios.append(estimator.running / 0.133)
    bound = single_move.estimate_bound(0.133, [0.12], sensors=sensors)["mass_angles"][0]
    assert np.std(np.log(ratios), ddof=1) > 0.7 * bound


@pytest.mark.slow
@pytest.mark.parametrize("payload, latest, times", [
    (0.133, 0.105, (0.06, 0.075, 0.09, 0.105)), (0.162, 0.090, (0.06, 0.075, 0.09))])
def test_max_error_target_with_1_mrad_needs_more_than_the_sensors_tell(payload, latest, times):
    # with 1 mrad: even with the true mass a switch must come by 0.105 s at 133 g (59.1
    # mrad) and 0.09 s at 162 g (59.9); a plan fixed at the switch that must serve the
    # mass within twice the bound's spread (what 95 % of estimates lie within) leaves more
    # than 60 mrad at every switch until then (65.8 mrad at best at 133 g, 78.1 at 162 g)
    sensors = flexarm.Sensors(mass_noise=1e-3)
    assert single_move.switch_bound(payload, latest)["max_error_rad"] < 0.060
    assert single_move.switch_bound(payload, latest + 0.003)["max_error_rad"] > 0.060
    for when in times:
        spread = single_move.estimate_bound(payload, [when], sensors=sensors)["mass_angles"][0]
        assert single_move.switch_bound(payload, when, spread=2 * spread)["max_error_rad"] > 0.060
    # the check can fail: with one standard deviation it is 46 mrad at 133 g, 0.075 s
    if payload == 0.133:
        spread = single_move.estimate_bound(payload, [0.075], sensors=sensors)["mass_angles"][0]
        assert single_move.switch_bound(payload, 0.075, spread=spread)["max_error_rad"] < 0.050


def test_switch_bound_with_an_uncertain_mass_is_larger():
    exact = single_move.switch_bound(0.133, 0.075)
    rough = single_move.switch_bound(0.133, 0.075, spread=0.2)
    for key in ("max_error_rad", "rms_error_rad"):
        assert rough[key] > 1.2 * exact[key]
    with pytest.raises(DesignError, match="spread"):
        single_move.switch_bound(0.133, 0.075, spread=1.0)


@pytest.mark.parametrize("gate", [True, False])
def test_the_tip_relations_noise_gate_keeps_54_g_nominal(gate, monkeypatch):
    # the single move on the tip relation (19) with 1 mrad: its early estimates are
    # biased, and the noise gate (NOISY_UNCERTAINTY, read when the controller is built)
    # holds the switch until they are certain to 12 %: at 54 g the nominal run, sample for
    # sample; without the gate it replans at a biased estimate, 15.5x the nominal RMS
    from flexarm.control import general
    if not gate:
        monkeypatch.setattr(general, "NOISY_UNCERTAINTY", float("inf"))
    ctrl = flexarm.build_controller(ARM, "adaptive", **adaptation_options(
        "single-move", estimator="double-integration"))
    sensors = flexarm.Sensors(mass_noise=1e-3)
    result = flexarm.simulate(ARM.with_tip_mass(0.054), ctrl, seed=0, sensors=sensors,
                              duration=2.0)
    nominal, _ = _run("nominal", 0.054, noise=1e-3)
    if gate:
        assert_allclose(result.tip_angle, nominal.tip_angle, rtol=0, atol=0)
    else:
        assert _rms_1s(result) > 1.2 * _rms_1s(nominal)


def test_the_plan_hedged_over_the_estimates_uncertainty_meets_the_rms_target_at_90_g():
    # 90 g, seed 4: the plan that also serves m̂(1 ∓ u) (PlanSettings.hedge_weight = 5)
    # is 2.5x the oracle's RMS; planned for the estimate alone (hedge_weight = 0) 3.9x
    import dataclasses
    oracle = _oracle_rms_1s(0.090, seed=4)
    default = replanning.PlanSettings().hedge_weight
    ratios = {}
    for hedge in (default, 0.0):
        ctrl = flexarm.build_controller(ARM, "adaptive", adaptation="single-move")
        ctrl.plan_settings = dataclasses.replace(ctrl.plan_settings, hedge_weight=hedge)
        result = flexarm.simulate(ARM.with_tip_mass(0.090), ctrl, seed=4, duration=2.0)
        ratios[hedge] = _rms_1s(result) / oracle
    assert ratios[default] <= 3.0 < ratios[0.0]
