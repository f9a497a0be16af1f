"""Fault injection (sim/faults.py, simulate(faults=...)), the standard fault set
(analysis/faults.py) and ``flexarm faults``.

Outcomes asserted here are those of docs/robustness.md (seed 0, default sensors). The
single-mass runs are shortened to 1.6 s (the motion ends at 1.1 s; the stability window
is the last 0.3 s), except where the fault lies later.
"""

import functools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.analysis.faults import (ENCODER_WRAP_RAD, FAULT_COLUMNS, run_fault_set,
                                     standard_faults, summarise_events)
from flexarm.analysis.metrics import tip_metrics
from flexarm.cli import main
from flexarm.errors import FlexarmTypeError, FlexarmValueError, SimulationError
from flexarm.sim.faults import (AmplifierSaturation, EncoderQuantisation, FrictionScale,
                                NoiseBurst, PayloadChange, SampleJitter, SensorDropout,
                                SensorGlitch, StuckSensor)

PERIOD = 0.003
SHORT = 1.6


@functools.lru_cache(maxsize=None)
def _design(arm_name, kind):
    return flexarm.build_controller(flexarm.load_arm(arm_name), kind)


def _run(faults=(), *, arm_name="single-mass", kind="nominal", duration=SHORT, seed=0, arm=None):
    nominal = flexarm.load_arm(arm_name)
    return flexarm.simulate(nominal if arm is None else arm, _design(arm_name, kind),
                            duration=duration, seed=seed, faults=faults)


@functools.lru_cache(maxsize=None)
def _fault_free(arm_name="single-mass", kind="nominal", duration=SHORT):
    return _run(arm_name=arm_name, kind=kind, duration=duration)


def _window(result, start, duration):
    return (result.t >= start - 1e-9) & (result.t < start + duration - 1e-9)


def _non_bad_events(result):
    return [e for e in result.controller_events if e[1] != "bad-sample"]


# ---------------------------------------------------------------------------- validation

@pytest.mark.parametrize("make, message", [
    (lambda: SensorDropout("elbow", 0.5, 0.03),
     r"^SensorDropout\.channel: expected one of motor, tip, masses, all or 'mass1', 'mass2', …, got 'elbow'$"),
    (lambda: SensorDropout("mass0", 0.5, 0.03), r"^SensorDropout\.channel: .*got 'mass0'$"),
    (lambda: SensorDropout("tip", -0.1, 0.03), r"^SensorDropout\.start: expected a finite number >= 0 s, got -0\.1$"),
    (lambda: SensorDropout("tip", 0.5, 0.0), r"^SensorDropout\.duration: expected a finite number > 0 s, got 0\.0$"),
    (lambda: SensorDropout("tip", 0.5, math.inf), r"^SensorDropout\.duration: .*got inf$"),
    (lambda: SensorDropout("tip", "0.5", 0.03), r"^SensorDropout\.start: expected a finite number >= 0 s, got '0\.5'$"),
    (lambda: NoiseBurst("masses", 0.1, 0.3, -1e-3), r"^NoiseBurst\.std: expected a finite number > 0 rad, got -0\.001$"),
    (lambda: StuckSensor("tip", math.nan), r"^StuckSensor\.start: .*got nan$"),
    (lambda: StuckSensor("tip", 0.5, -1.0), r"^StuckSensor\.duration: expected a finite number > 0 s, got -1\.0$"),
    (lambda: SensorGlitch("motor", 0.5, 0.01, 0.0), r"^SensorGlitch\.offset: expected a finite non-zero angle in rad, got 0\.0$"),
    (lambda: SensorGlitch("motor", 0.5, 0.01, math.inf), r"^SensorGlitch\.offset: .*got inf$"),
    (lambda: EncoderQuantisation(0.0), r"^EncoderQuantisation\.resolution: expected a finite number > 0 rad, got 0\.0$"),
    (lambda: EncoderQuantisation(True), r"^EncoderQuantisation\.resolution: .*got True$"),
    (lambda: SampleJitter(0.5), r"^SampleJitter\.fraction: expected a number in \(0, 0\.5\), got 0\.5$"),
    (lambda: SampleJitter(0.0), r"^SampleJitter\.fraction: expected a finite number > 0, got 0\.0$"),
    (lambda: FrictionScale(-3.0), r"^FrictionScale\.factor: expected a finite number >= 0, got -3\.0$"),
    (lambda: FrictionScale(3.0, start=None), r"^FrictionScale\.start: .*got None$"),
    (lambda: PayloadChange(0.0, 0.5), r"^PayloadChange\.tip_mass: expected a finite number > 0 kg, got 0\.0$"),
    (lambda: PayloadChange("142g", 0.5), r"^PayloadChange\.tip_mass: .*got '142g'$"),
    (lambda: AmplifierSaturation(-1.0), r"^AmplifierSaturation\.current_limit: expected a finite number > 0 A, got -1\.0$"),
])
def test_bad_fault_fields_name_the_field_value_and_expectation(make, message):
    with pytest.raises(SimulationError, match=message):
        make()


def test_faults_are_frozen_and_normalised():
    fault = SensorDropout("tip", 1, 0.03)
    assert fault.start == 1.0 and isinstance(fault.start, float)
    with pytest.raises(AttributeError):
        fault.start = 2.0
    assert StuckSensor("mass2", 0.5).duration is None


@pytest.mark.parametrize("faults, message", [
    (SensorDropout("tip", 0.5, 0.03), r"^faults: expected a sequence of faults, got a single SensorDropout \(wrap it in a list\)$"),
    ("dropout", r"^faults: expected a sequence of faults, got 'dropout'$"),
    (3, r"^faults: expected a sequence of faults, got 3$"),
    ([SampleJitter(0.1), "noise"], r"^faults\[1\]: expected a fault of flexarm\.sim\.faults \(e\.g\. SensorDropout\), got 'noise'$"),
    ([SampleJitter(0.1), SampleJitter(0.2)], r"^faults: expected at most one SampleJitter, got 2$"),
    ([SensorDropout("mass2", 0.5, 0.03)],
     r"^faults\[0\] \(SensorDropout\)\.channel: 'mass2', but the arm has 1 mass; expected mass1 … mass1, tip, masses, motor or all$"),
])
def test_simulate_rejects_bad_fault_lists(faults, message):
    with pytest.raises(SimulationError, match=message):
        _run(faults, duration=0.1)


# ---------------------------------------------------------------------------- on top

def test_an_empty_or_inactive_fault_list_changes_nothing():
    reference = _fault_free()
    for faults in ((), [SensorDropout("tip", 10.0, 0.03)], [PayloadChange(0.142, 10.0)]):
        result = _run(faults)
        assert_array_equal(result.mass_angles, reference.mass_angles)
        assert_array_equal(result.current_command, reference.current_command)
        assert_array_equal(result.measured_mass_angles, reference.measured_mass_angles)
        assert result.controller_events == ()
    assert reference.faults == () and _run([SensorDropout("tip", 10.0, 0.03)]).faults[0].start == 10.0


def test_noise_burst_draws_from_its_own_generator():
    """Outside its window the measurements are the fault-free run's until the burst
    changes the motion; inside, the extra noise has about the stated std."""
    start, duration, std = 1.2, 0.3, 2e-3
    reference = _fault_free()
    result = _run([NoiseBurst("masses", start, duration, std)])
    before = result.t < start - 1e-9
    assert_array_equal(result.measured_mass_angles[before], reference.measured_mass_angles[before])
    inside = _window(result, start, duration)
    extra = result.measured_mass_angles[inside, 0] - result.mass_angles[inside, 0]
    assert 0.8 * std < np.std(extra) < 1.2 * std          # 100 samples: ±20 % is ~3 sigma
    again = _run([NoiseBurst("masses", start, duration, std)])
    assert_array_equal(again.measured_mass_angles, result.measured_mass_angles)
    other = _run([NoiseBurst("masses", start, duration, std)], seed=1)
    assert not np.array_equal(other.measured_mass_angles[inside], result.measured_mass_angles[inside])


# ---------------------------------------------------------------------------- each fault

def test_short_tip_dropout_in_the_hold_is_held_through():
    """30 ms (10 samples) of NaN on the tip sensor 0.2 s after the motion: held, no
    fallback, stable, tracking as without the fault."""
    start = 1.3
    result = _run([SensorDropout("tip", start, 0.03)])
    inside = _window(result, start, 0.03)
    assert inside.sum() == 10 and np.all(np.isnan(result.measured_mass_angles[inside]))
    assert result.bad_samples == 10 and _non_bad_events(result) == []
    metrics = tip_metrics(result)
    assert metrics.stable
    assert metrics.max_tip_error_rad < 1.2 * tip_metrics(_fault_free()).max_tip_error_rad
    assert np.all(np.abs(result.current_command) <= 3.0)


def test_long_tip_dropout_falls_back_to_rest_and_stays_bounded():
    """0.3 s of NaN: the 20th bad sample latches the rest mode; the current stays finite
    and within 3 A, the motor is held at its last angle, the run stays stable."""
    start = 1.3
    result = _run([SensorDropout("tip", start, 0.3)], duration=2.1)
    (t, kind, detail), = _non_bad_events(result)
    assert kind == "fallback" and detail.startswith("rest: 20 bad samples in a row")
    first = np.nonzero(_window(result, start, 0.3))[0][0]
    assert t == pytest.approx(result.t[first + 19])
    assert result.bad_samples == 100
    after = result.t >= t - 1e-9
    assert np.all(np.isfinite(result.current_command)) and np.max(np.abs(result.current_command)) <= 3.0
    assert np.ptp(result.signals["motor_reference"][after]) == 0.0
    assert_allclose(result.signals["motor_reference"][after], result.measured_motor_angle[first + 19])
    assert tip_metrics(result).stable


def test_motor_encoder_dropout_mid_motion_is_held():
    result = _run([SensorDropout("motor", 0.6, 0.015)])
    assert result.bad_samples == 5 and _non_bad_events(result) == []
    assert tip_metrics(result).stable
    assert tip_metrics(result).max_tip_error_rad < 1.2 * tip_metrics(_fault_free()).max_tip_error_rad


def test_encoder_counter_wrap_is_rejected_as_an_impossible_jump():
    """+2^15 counts (20.6 rad) for 3 samples: more than 2000 rad/s · T · k for k ≤ 3."""
    result = _run([SensorGlitch("motor", 0.6, 0.009, ENCODER_WRAP_RAD)])
    assert result.bad_samples == 3
    details = [e[2] for e in result.controller_events]
    assert all(d.startswith("motor read ") for d in details)
    assert tip_metrics(result).stable
    assert tip_metrics(result).max_tip_error_rad < 1.2 * tip_metrics(_fault_free()).max_tip_error_rad


def test_stuck_tip_sensor_mid_motion_is_not_detected_and_destabilises_the_single_mass_arm():
    """The stated limitation: a stuck sensor reads plausible values, the guard sees
    nothing, and on the single-mass arm the tip loop (7) runs away."""
    start, duration = 0.6, 0.2
    result = _run([StuckSensor("tip", start, duration)], duration=2.1)
    inside = _window(result, start, duration)
    frozen = result.measured_mass_angles[inside, 0]
    assert np.ptp(frozen) == 0.0 and frozen[0] != result.measured_mass_angles[np.nonzero(inside)[0][0] - 1, 0]
    assert result.bad_samples == 0 and result.controller_events == ()
    metrics = tip_metrics(result)
    assert not metrics.stable and metrics.max_tip_error_rad > 1.0


def test_stuck_tip_sensor_on_the_two_mass_arm_stays_stable():
    result = _run([StuckSensor("tip", 0.3, 0.2)], arm_name="two-mass")
    assert result.bad_samples == 0
    assert tip_metrics(result).stable


def test_coarse_encoder_quantisation_stays_stable():
    resolution = 2 * math.pi / 500
    result = _run([EncoderQuantisation(resolution)])
    counts = result.measured_motor_angle / resolution
    assert_allclose(counts, np.round(counts), atol=1e-9)
    assert len(set(np.round(counts).tolist())) > 20
    metrics = tip_metrics(result)
    # 500 counts per turn cost less than 0.5 mrad of the fault-free maximum error
    assert metrics.stable
    assert metrics.max_tip_error_rad < tip_metrics(_fault_free()).max_tip_error_rad + 0.5e-3


def test_sample_time_jitter_is_bounded_reproducible_and_stable():
    result = _run([SampleJitter(0.2)])
    nominal = np.arange(result.t.size) * PERIOD
    offset = result.t - nominal
    assert offset[0] == 0.0 and np.max(np.abs(offset)) <= 0.2 * PERIOD
    assert np.std(offset) > 0.05 * PERIOD and np.all(np.diff(result.t) > 0)
    # the controller believes it samples at k·T: its reference is the profile at k·T
    profile = _design("single-mass", "nominal").profile
    assert_array_equal(result.signals["tip_reference"][400], profile.evaluate(float(nominal[400]), 0))
    again = _run([SampleJitter(0.2)])
    assert_array_equal(again.t, result.t)
    assert_array_equal(again.mass_angles, result.mass_angles)
    assert not np.array_equal(_run([SampleJitter(0.2)], seed=1).t, result.t)
    assert tip_metrics(result).stable


def test_three_times_the_friction_is_felt_but_stays_stable_on_the_single_mass_arm():
    result = _run([FrictionScale(3.0)])
    metrics = tip_metrics(result)
    assert metrics.stable
    # felt in the RMS error (+21 %); the maximum is the move's ringing, not the friction
    assert metrics.rms_tip_error_rad > 1.15 * tip_metrics(_fault_free()).rms_tip_error_rad


def test_three_times_the_friction_gives_a_stick_slip_cycle_on_the_two_mass_arm():
    """The compensation (4) cancels only the nominal CF: in the hold the motor hunts."""
    result = _run([FrictionScale(3.0)], arm_name="two-mass")
    assert result.bad_samples == 0
    assert not tip_metrics(result).stable
    last = result.t > result.t[-1] - 0.3
    assert np.ptp(result.motor_angle[last]) > 0.02       # the motor keeps slipping
    assert result.stuck[last].any() and not result.stuck[last].all()


def test_payload_change_mid_motion_takes_effect_then_and_the_arm_stays_stable():
    reference = _fault_free()
    result = _run([PayloadChange(0.135, 0.6)])
    before = result.t < 0.6 - 1e-9
    assert_array_equal(result.mass_angles[before], reference.mass_angles[before])
    assert not np.array_equal(result.mass_angles[~before][:20], reference.mass_angles[~before][:20])
    metrics = tip_metrics(result)
    assert metrics.stable and metrics.max_tip_error_rad > 2 * tip_metrics(reference).max_tip_error_rad
    assert result.arm.tip_mass == 0.054  # the result keeps the arm given


def test_payload_change_equals_carrying_the_payload_from_the_start():
    """A change at t = 0 is the same run as simulating the heavier arm."""
    arm = flexarm.load_arm("single-mass")
    changed = _run([PayloadChange(0.142, 0.0)], duration=0.6)
    direct = _run(arm=arm.with_tip_mass(0.142), duration=0.6)
    assert_array_equal(changed.mass_angles, direct.mass_angles)


def test_amplifier_saturation_limits_the_applied_current():
    result = _run([AmplifierSaturation(0.41)])
    assert np.max(np.abs(result.current)) <= 0.41
    assert np.max(np.abs(result.current_command)) > 0.41     # the limit binds
    assert tip_metrics(result).stable


def test_same_seed_same_faults_bit_identical():
    faults = [SampleJitter(0.2), NoiseBurst("masses", 0.3, 0.2, 1e-3), SensorDropout("tip", 1.3, 0.03)]
    a, b = _run(faults), _run(faults)
    for name in ("t", "motor_angle", "mass_angles", "measured_mass_angles", "current_command"):
        assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.controller_events == b.controller_events and a.bad_samples == 10


# ---------------------------------------------------------------------------- fault set

def test_summarise_events():
    events = ((0.25, "estimate-released", "53.8 g; gain m̂_n retuned"),
              (1.3, "bad-sample", "mass1 read nan, held 0.3"),
              (1.303, "bad-sample", "motor read nan, held 0.3; mass1 read nan, held 0.3"),
              (1.31, "fallback", "rest: 20 bad samples in a row; the motor held at 0.3 rad"),
              (1.4, "non-finite-output", "current was nan"))
    assert summarise_events(events) == ("held 2 bad samples (mass1, motor); estimate 53.8 g at 0.250 s; "
                                        "fell back to rest at 1.310 s; 1 non-finite output not used")
    assert summarise_events(()) == "nothing detected"
    rejected = ((0.25, "estimate-rejected", "estimate 2 g outside …; nominal tuning kept (54 g)"),)
    assert summarise_events(rejected) == ("estimate rejected at 0.250 s (estimate 2 g outside …; "
                                          "nominal tuning kept (54 g))")


def test_standard_fault_set_is_placed_on_the_motion(single_mass):
    faults = standard_faults(single_mass, motion_start=0.1, identification_start=0.1, peak_current=0.8)
    assert len(faults) == 12
    kinds = {type(f).__name__ for f in faults}
    assert kinds == {"SensorDropout", "SensorGlitch", "NoiseBurst", "StuckSensor", "EncoderQuantisation",
                     "SampleJitter", "FrictionScale", "PayloadChange", "AmplifierSaturation"}
    assert faults[0] == SensorDropout("tip", 1.3, 0.03)           # 0.2 s after the motion
    assert faults[5] == StuckSensor("tip", 0.6, 0.2)              # mid-motion
    assert faults[-1] == AmplifierSaturation(0.4)
    with pytest.raises(FlexarmValueError, match=r"^controller: expected one of nominal, adaptive, got 'clever'$"):
        run_fault_set(single_mass, "clever")
    with pytest.raises(FlexarmTypeError, match=r"^controller: expected one of nominal, adaptive, got 3$"):
        run_fault_set(single_mass, 3)
    with pytest.raises(FlexarmTypeError, match=r"^arm: expected an Arm .*got 'single-mass'$"):
        run_fault_set("single-mass")
    with pytest.raises(FlexarmValueError, match=r"^seed: expected an integer >= 0, got -1$"):
        run_fault_set(single_mass, seed=-1)
    with pytest.raises(FlexarmTypeError, match=r"^seed: expected an integer >= 0, got 1.5$"):
        run_fault_set(single_mass, seed=1.5)


#: docs/robustness.md: (stable, fallback) of every row, by arm and controller.
EXPECTED = {
    ("single-mass", "nominal"): ("yes yes yes yes yes yes NO yes yes yes yes NO yes",
                                 "- - rest - - - - - - - - - -"),
    ("single-mass", "adaptive"): ("yes yes yes yes yes yes NO yes yes yes yes NO yes",
                                  "- - rest - - - - - - - - - -"),
    # payload → 135 g: still oscillating beyond 10 % of the move at the end (metrics' size limit)
    ("two-mass", "nominal"): ("yes yes yes yes yes yes yes yes yes NO NO NO yes",
                              "- - rest - - - - - - - - - -"),
    # 300 ms tip dropout: the fallback to rest comes just after the move, the beam rings
    # about the held motor (no structural damping); payload → 135 g: settled within the
    # hold (the horizon covers two return timeouts); Coulomb friction x3: the friction
    # fitted at the switch is compensated, the hold does not hunt (the nominal one does)
    ("two-mass", "adaptive"): ("yes yes NO yes yes yes yes yes yes yes yes NO yes",
                               "- - rest - - - - - - - - - -"),
}


@pytest.mark.slow
@pytest.mark.parametrize("arm_name, kind", list(EXPECTED))
def test_fault_table_outcomes(arm_name, kind):
    table = run_fault_set(flexarm.load_arm(arm_name), kind, seed=0)
    assert tuple(table.columns) == FAULT_COLUMNS and table["fault"].iloc[0] == "none"
    stable, fallback = EXPECTED[(arm_name, kind)]
    assert " ".join("yes" if s else "NO" for s in table["stable"]) == stable
    assert " ".join(f or "-" for f in table["fallback"]) == fallback
    assert list(table["bad_samples"][:6]) == [0, 10, 100, 5, 3, 0]
    assert table["bad_samples"][6:].sum() == 0
    if kind == "adaptive":
        assert "estimate rejected" in table["controller_action"].iloc[11]   # 1/25 of the tip mass
        assert abs(table["payload_estimate_kg"].iloc[0] / 0.054 - 1) < 0.05
    assert np.all(np.isfinite(table["max_current_A"]))


# ---------------------------------------------------------------------------- CLI

@pytest.mark.parametrize("args, needle", [
    (["faults", "single-mass", "--out", "table.txt"], "--out: expected a .csv path, got 'table.txt'"),
    (["faults", "nine-mass"], "unknown preset 'nine-mass'"),
    (["faults", "single-mass", "--controller", "clever"], "--controller"),
    (["faults", "single-mass", "--seed", "-1"], "--seed"),
    (["faults"], "required"),
])
def test_faults_command_bad_arguments_give_one_line_and_status_2(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert needle in lines[0] and lines[0].startswith("flexarm: error:")
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_faults_command_prints_the_table_and_writes_csv(tmp_path, capsys):
    import pandas as pd

    out = tmp_path / "faults.csv"
    assert main(["faults", "single-mass", "--controller", "nominal", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0] == "single-mass arm, nominal controller, seed 0: 11 of 13 runs stable"
    assert lines[1].split("  ")[0] == "fault" and "what the controller did" in lines[1]
    assert lines[4].startswith("dropout 300 ms (tip, 1.3 s to 1.6 s)") and "fell back to rest" in lines[4]
    assert "[13/13]" in captured.err
    table = pd.read_csv(out)
    assert tuple(table.columns) == FAULT_COLUMNS and len(table) == 13
