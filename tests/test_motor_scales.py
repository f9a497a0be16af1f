"""Issue 31: the inner loop designed for the arm's own motor (motor_loop_for, posed in the
motor's scales), motors given by datasheet and gearbox, [controller] motor_loop/period,
the design report's inner-loop checks and ``flexarm design --write-loop``."""

import dataclasses
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.design_report import design_report, format_report
from flexarm.cli import main
from flexarm.control.motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from flexarm.control.motor_loop_design import (MotorScales, arm_motor_loop, designed_loop,
                                               inner_loop_check, is_paper_motor, motor_loop_for,
                                               period_advice)
from flexarm.errors import DesignError, ModelError, ModelTypeError
from flexarm.model.arm import Arm, LoopCoefficients, Maneuver, Motor
from flexarm.model.arm_file import format_arm_file, parse_arm, read_arm_file, with_motor_loop
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.presets import paper_motor

EXAMPLES = Path(__file__).parents[1] / "examples"


def _motor(inertia, specific_torque, limit=3.0):
    """``J``, ``K = (K/J) J``, the paper motor's ``V/J = 2.2 1/s``."""
    return Motor(inertia=inertia, viscous_friction=2.2 * inertia,
                 torque_constant=specific_torque * inertia, coulomb_friction=0.0,
                 current_limit=limit)


#: the issue's two motors and the corners of its range (1e-5..0.1 kg m^2, K/J 30..5000)
MOTORS = {
    "heavy hub": Motor(inertia=0.1, viscous_friction=0.02, torque_constant=1.0,
                       coulomb_friction=0.1, current_limit=5.0),
    "small motor": Motor(inertia=2e-5, viscous_friction=4.4e-5, torque_constant=0.03,
                         coulomb_friction=1.2e-3, current_limit=2.0),
    "1e-5, K/J 30": _motor(1e-5, 30.0),
    "0.1, K/J 5000": _motor(0.1, 5000.0),
}


def _independent_step(design, motor, amplitude, duration):
    """The sampled loop of Fig. 3 around J θ'' + V θ' = K i, each held current integrated
    in closed form (not the module's matrix exponential): θ at the samples."""
    a, b = motor.viscous_friction / motor.inertia, motor.torque_constant / motor.inertia
    T = design.period
    decay = math.exp(-a * T)
    samples = int(round(duration / T)) + 1
    theta = omega = theta_prev = w_prev = applied = 0.0
    out = np.empty(samples)
    for k in range(samples):
        out[k] = theta
        w = amplitude - (design.b0 * theta + design.b1 * theta_prev)
        demand = min(max(design.a0 * w + design.a1 * w_prev, -motor.current_limit),
                     motor.current_limit)
        w_prev, theta_prev = w, theta
        terminal = b * applied / a            # the speed the held current tends to
        theta += terminal * T + (omega - terminal) * (1.0 - decay) / a
        omega = terminal + (omega - terminal) * decay
        applied = demand
    return out


def _settling(y, target, T, band=0.01):
    outside = np.flatnonzero(np.abs(y - target) > band * abs(target))
    return 0.0 if outside.size == 0 else (outside[-1] + 1) * T


@pytest.fixture(scope="module")
def designs():
    return {name: motor_loop_for(motor) for name, motor in MOTORS.items()}


# ------------------------------------------------------------------ the design


@pytest.mark.parametrize("name", list(MOTORS))
def test_designed_loop_meets_the_targets_on_an_independent_simulation(name, designs):
    """Overshoot <= 1 % and settling within 0.3 s, on every design step, simulated
    independently; the linear step also matches python-control's closed loop."""
    motor, result = MOTORS[name], designs[name]
    design = result.design
    for amplitude, settling in zip(result.amplitudes, result.settling_times):
        y = _independent_step(design, motor, amplitude, 0.6)
        assert np.max(y - amplitude) / amplitude <= 0.01
        assert _settling(y, amplitude, design.period) == pytest.approx(settling, abs=1e-12)
        assert settling <= 0.3
    small = result.amplitudes[0]               # σ/10: the amplifier never saturates
    t = np.arange(201) * design.period
    _, linear = control.step_response(design.closed_loop(SimpleNamespace(motor=motor)), T=t)
    assert_allclose(_independent_step(design, motor, small, 0.6),
                    small * np.asarray(linear).ravel(), rtol=0, atol=1e-9 * small)


def test_the_paper_loop_fails_the_same_check_on_the_heavy_hub():
    """The counterpart: the check above fails for the paper's loop on the heavy hub (the
    issue's 77 % overshoot), and the design fixes it."""
    motor = MOTORS["heavy hub"]
    y = _independent_step(PAPER_MOTOR_LOOP, motor, 0.3, 0.6)
    assert np.max(y - 0.3) / 0.3 > 0.5                # 76 %
    assert _settling(y, 0.3, 0.003) > 0.3


def test_the_design_depends_on_the_motor_only_through_its_scales():
    """Motor 2 has 4× the K/J, 2× the V/J and runs at half the period: the same g = K T²/J,
    β = V T/J and σ, so the same compensators and every settling time halved. A third
    motor with another current limit (σ differs) gets another design."""
    one = _motor(1e-3, 100.0)
    two = dataclasses.replace(_motor(1e-3, 400.0), viscous_friction=4.4e-3)
    s1, s2 = MotorScales.of(one, 0.003), MotorScales.of(two, 0.0015)
    assert_allclose([s2.gain, s2.damping, s2.saturation], [s1.gain, s1.damping, s1.saturation],
                    rtol=1e-12)
    r1 = motor_loop_for(one, duration=0.6)
    r2 = motor_loop_for(two, period=0.0015, duration=0.3, tie_break=2.0)
    d1, d2 = r1.design, r2.design
    assert_allclose([d2.a0, d2.a1, d2.b0], [d1.a0, d1.a1, d1.b0], rtol=1e-6)
    assert_allclose(r2.settling_times, np.array(r1.settling_times) / 2, rtol=1e-9)
    three = motor_loop_for(_motor(1e-3, 100.0, limit=10.0), duration=0.6).design
    assert abs(three.a0 / d1.a0 - 1) > 0.05


def test_the_interpreted_kernel_measures_as_the_compiled_one():
    """step_metrics runs the kernel interpreted for a few steps, the optimisers compiled:
    the same numbers, bit for bit (every operation is IEEE in both)."""
    from flexarm.control.motor_loop_response import DEFAULT_AMPLITUDES, _metrics, _zoh

    motor, design = MOTORS["heavy hub"], PAPER_MOTOR_LOOP
    args = (_zoh(motor, 0.003), (design.a0, design.a1, design.b0, design.b1),
            DEFAULT_AMPLITUDES, 201, 0.003, motor.current_limit, 0.01)
    assert _metrics(*args, compiled=False) == _metrics(*args, compiled=True)


def test_paper_motor_recognised_within_ten_percent():
    """The paper's motor within 10 % (and as flexarm identify finds it from the 40-lump
    beam: J 8.7 % high, V 3.5x) keeps the paper's loop; 15 % off, or V 6x, does not."""
    motor = paper_motor()
    assert is_paper_motor(motor)
    assert is_paper_motor(dataclasses.replace(motor, inertia=motor.inertia * 1.087,
                                              viscous_friction=motor.viscous_friction * 3.5))
    assert not is_paper_motor(dataclasses.replace(motor, inertia=motor.inertia * 1.15))
    assert not is_paper_motor(dataclasses.replace(motor,
                                                  viscous_friction=motor.viscous_friction * 6))
    assert not is_paper_motor(motor, 0.002)            # same motor, another period
    assert arm_motor_loop(motor) is PAPER_MOTOR_LOOP
    assert arm_motor_loop(motor, "designed") != PAPER_MOTOR_LOOP
    with pytest.raises(DesignError, match="period: the paper's motor_loop runs at 0.003 s"):
        arm_motor_loop(motor, "paper", 0.002)
    with pytest.raises(DesignError, match="motor_loop: expected one of auto, paper, designed"):
        arm_motor_loop(motor, "fast")


# ------------------------------------------------------------------ geared motors


GEARED = """name = "geared"
[motor]
rotor_inertia = "1.2e-5 kg*m^2"
torque_constant = "0.03 N*m/A"
gear_ratio = 20
gear_efficiency = 0.8
hub_inertia = "2e-3 kg*m^2"
viscous_friction = "0.015 N*m*s/rad"
coulomb_friction = "0.03 N*m"
[beam]
flexural_rigidity = "0.2 N*m^2"
positions = ["0.3 m"]
masses = ["80 g"]
"""


def _parse(text):
    import tomllib

    return parse_arm(tomllib.loads(text))


def test_a_geared_motor_is_reflected_to_the_joint():
    """J = J_hub + N² J_rotor = 2e-3 + 400 × 1.2e-5 = 6.8e-3 kg m²; K = N η K_t = 20 × 0.8 ×
    0.03 = 0.48 N m/A (by hand); direct drive (N = η = 1, no hub) is the motor itself."""
    motor = _parse(GEARED).motor
    assert_allclose([motor.inertia, motor.torque_constant], [6.8e-3, 0.48], rtol=1e-12)
    assert_allclose([motor.viscous_friction, motor.coulomb_friction], [0.015, 0.03], rtol=1e-12)
    direct = Motor.from_gearbox(rotor_inertia=1.2e-5, torque_constant=0.03,
                                viscous_friction=0.0, coulomb_friction=0.0)
    assert (direct.inertia, direct.torque_constant) == (1.2e-5, 0.03)
    # the counterpart: without the square, or with η on the inertia, the numbers differ
    assert not np.isclose(motor.inertia, 2e-3 + 20 * 1.2e-5)
    assert not np.isclose(motor.torque_constant, 20 * 0.03)
    example = read_arm_file(EXAMPLES / "geared-motor.toml").motor
    assert_allclose([example.inertia, example.torque_constant], [6.8e-3, 0.48], rtol=1e-12)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('hub_inertia', 'inertia = "1 kg*m^2"\nhub_inertia'),
     r"\[motor\] inertia: given with gear_efficiency"),
    (lambda t: t.replace("gear_efficiency = 0.8", "gear_efficiency = 1.2"),
     r"\[motor\] gear_efficiency: expected a fraction in \(0, 1\], got 1.2"),
    (lambda t: t.replace("gear_ratio = 20", "gear_ratio = 0"),
     r"\[motor\] gear_ratio: expected a finite number > 0, got 0"),
    (lambda t: t.replace('rotor_inertia = "1.2e-5 kg*m^2"\n', ""),
     r"\[motor\] rotor_inertia: missing"),
    (lambda t: t.replace('hub_inertia = "2e-3 kg*m^2"', 'hub_inertia = "-1 kg*m^2"'),
     r"\[motor\] hub_inertia: expected a finite number >= 0"),
])
def test_geared_motor_errors_name_the_field(edit, message):
    with pytest.raises(ModelError, match=message):
        _parse(edit(GEARED))


# ------------------------------------------------------------------ arm files and builds


def test_controller_motor_loop_and_period_read_and_write_back():
    design = MotorLoopDesign(a0=21.213, a1=-5.484, b0=6.887, b1=-5.887, period=0.002)
    arm = _parse(GEARED)
    arm = dataclasses.replace(arm, controller_options={"motor_loop": design})
    text = format_arm_file(arm)
    assert 'period = "0.002 s"' in text
    again = _parse(text)
    options = again.controller_options
    assert options["motor_loop"] == LoopCoefficients(a0=21.213, a1=-5.484, b0=6.887, b1=-5.887)
    assert options["period"] == 0.002
    assert arm_motor_loop(again.motor, options["motor_loop"], options["period"]) == design
    import pickle

    assert pickle.loads(pickle.dumps(again)).controller_options == options
    chosen = _parse(GEARED + '[controller]\nmotor_loop = "paper"\nperiod = "3 ms"\n')
    assert chosen.controller_options == {"motor_loop": "paper", "period": 0.003}


@pytest.mark.parametrize("value, message", [
    ('"fast"', r"\[controller\] motor_loop: expected one of auto, paper, designed"),
    ("{a0 = 1.0, a1 = 0.0, b0 = 2.0}", r"\[controller\] motor_loop.b1: missing"),
    ("{a0 = 1.0, a1 = 0.0, b0 = 2.0, b1 = 0.0}", r"\[controller\] motor_loop: expected B\(1\)"),
    ("{a0 = 1.0, a1 = 0.0, b0 = 2.0, b1 = -1.0, c = 1}", r"unknown key for the motor_loop form"),
    ("3", r"\[controller\] motor_loop: expected one of"),
])
def test_bad_motor_loop_names_the_field(value, message):
    with pytest.raises((ModelError, ModelTypeError), match=message):
        _parse(GEARED + f"[controller]\nmotor_loop = {value}\n")


def test_builds_keep_the_paper_loop_on_the_presets_and_examples(two_mass, single_mass):
    for arm in (two_mass, single_mass, flexarm.load_arm(EXAMPLES / "three-mass.toml")):
        assert flexarm.build_controller(arm, "nominal").motor_loop.design is PAPER_MOTOR_LOOP


def test_builds_design_the_loop_for_another_motor_and_take_the_period():
    arm = flexarm.load_arm(EXAMPLES / "heavy-hub.toml")
    ctrl = flexarm.build_controller(arm, "nominal")
    assert ctrl.motor_loop.design == designed_loop(arm.motor)
    assert ctrl.motor_loop.design != PAPER_MOTOR_LOOP
    slow = dataclasses.replace(arm, controller_options={"period": 0.006})
    ctrl = flexarm.build_controller(slow, "nominal")
    assert ctrl.period == 0.006 and ctrl.motor_loop.design == designed_loop(arm.motor, 0.006)
    with pytest.raises(DesignError, match="paper's motor_loop runs at 0.003 s"):
        flexarm.build_controller(slow, "nominal", motor_loop="paper")


# ------------------------------------------------------------------ the report


def test_report_warns_about_the_paper_loop_on_the_heavy_hub_and_not_about_its_own():
    arm = flexarm.load_arm(EXAMPLES / "heavy-hub.toml")
    paper = flexarm.build_controller(arm, "adaptive", motor_loop="paper")
    check = design_report(arm, paper)["motor_loop"]["move_check"]
    assert check["overshoot"] > 0.5 and len(check["warnings"]) == 2
    assert 'motor_loop = "designed"' in check["warnings"][0]
    own = design_report(arm, flexarm.build_controller(arm, "adaptive"))
    assert own["motor_loop"]["source"] == "designed"
    assert own["motor_loop"]["move_check"]["warnings"] == []
    assert own["motor_loop"]["move_check"]["overshoot"] <= 0.01
    assert "allow a slower period" in own["motor_loop"]["period_check"]["advice"]


def test_inner_loop_check_thresholds():
    """A move 4× the loop's settling time passes; one shorter than 4× warns (the boundary
    of the quarter rule), and the paper's loop warns about its 6.7 % overshoot."""
    motor = paper_motor()
    design = designed_loop(motor)
    settling = inner_loop_check(design, motor, distance=0.3, duration=1.0)["settling_time_s"]
    assert inner_loop_check(design, motor, distance=0.3,
                            duration=4 * settling * 1.01)["warnings"] == []
    late = inner_loop_check(design, motor, distance=0.3, duration=4 * settling * 0.99)
    assert len(late["warnings"]) == 1 and "settles in" in late["warnings"][0]
    paper = inner_loop_check(PAPER_MOTOR_LOOP, motor, distance=0.01, duration=1.0)
    assert paper["overshoot"] == pytest.approx(0.067, abs=5e-4) and paper["warnings"]


def test_period_advice():
    """The paper's motor sits at T_m = 3 ms (its balance of linear and saturated
    settling); fast modes ask for a shorter period, a weak motor allows a longer one."""
    motor = paper_motor()
    fits = period_advice(motor, 0.003, beam_frequency=40.0, outer_ratio=2)
    assert fits["motor_period_s"] == pytest.approx(0.003, rel=1e-4) and fits["advice"] is None
    assert fits["beam_period_s"] == pytest.approx(math.pi / 4 / 80.0)
    twice = period_advice(motor, 0.006, beam_frequency=6.6, outer_ratio=1)
    assert "settle faster at a shorter period, about 3 ms" in twice["advice"]
    assert period_advice(motor, 0.0055, beam_frequency=6.6, outer_ratio=1)["advice"] is None
    fast = period_advice(motor, 0.003, beam_frequency=200.0, outer_ratio=2)
    assert "need a faster period: at most 1.96 ms" in fast["advice"]
    strong = period_advice(_motor(1e-3, 5000.0, 10.0), 0.003, beam_frequency=6.0, outer_ratio=2)
    assert "settle faster at a shorter period, about 0.462 ms" in strong["advice"]
    weak = period_advice(_motor(1e-3, 30.0), 0.003, beam_frequency=6.0, outer_ratio=2)
    assert "allow a slower period, up to about 10.9 ms" in weak["advice"]


def test_preset_report_text_has_no_new_lines(two_mass):
    text = format_report(design_report(two_mass, flexarm.build_controller(two_mass, "adaptive")))
    assert "WARNING" not in text and "period:" not in text and "designed for" not in text


# ------------------------------------------------------------------ the command line


def test_design_write_loop_writes_the_loop_into_the_arm_file(tmp_path, capsys):
    path = tmp_path / "heavy.toml"
    shutil.copy(EXAMPLES / "heavy-hub.toml", path)
    before = path.read_text()
    assert main(["design", str(path), "--write-loop"]) == 0
    after = path.read_text()
    assert after.startswith(before.rstrip("\n")) and "motor_loop = {a0 = " in after
    written = read_arm_file(path)
    loop = arm_motor_loop(written.motor, written.controller_options["motor_loop"])
    assert loop == designed_loop(written.motor)
    capsys.readouterr()
    assert main(["design", str(path)]) == 0
    assert "designed for this motor" in capsys.readouterr().out
    assert main(["design", str(path), "--write-loop"]) == 0      # replaced, not added
    assert path.read_text().count("motor_loop") == 1
    assert main(["design", "two-mass", "--write-loop"]) == 2
    assert "--write-loop: 'two-mass' is a preset" in capsys.readouterr().err


def test_with_motor_loop_adds_to_an_existing_section():
    text = GEARED + '[controller]  # mine\nfeedback = "auto"\n\n[sensors]\npositions = ["0.3 m"]\n'
    edited = with_motor_loop(text, PAPER_MOTOR_LOOP)
    assert edited.count("[controller]") == 1
    assert arm_motor_loop(paper_motor(), _parse(edited).controller_options["motor_loop"]) \
        == PAPER_MOTOR_LOOP
    assert _parse(edited).controller_options["feedback"] == "auto"


# ------------------------------------------------------------------ adaptive runs


def _scaled_arm(inertia, specific_torque, length, damping, ratio=10.0):
    """As benchmarks/motor_range.py's table 2: a beam of mass equal to its tip mass, their
    inertia about the hub ``ratio`` J, first clamped mode 6 rad/s; 0.3 rad in 1 s."""
    motor = _motor(inertia, specific_torque)
    motor = dataclasses.replace(motor, coulomb_friction=0.02 * motor.torque_constant * 3.0)
    tip = 0.75 * ratio * inertia / length**2
    ei = 36.0 * length**3 * 1.24 * tip / 3.0
    beam, _ = lumped_distributed_beam(length, ei, tip / length, tip, 10)
    ei *= (6.0 / float(Arm("probe", beam, motor).natural_frequencies()[0])) ** 2
    beam, _ = lumped_distributed_beam(length, ei, tip / length, tip, 10)
    return Arm("scaled", dataclasses.replace(beam, damping=damping), motor,
               Maneuver(distance=0.3, duration=1.0))


@pytest.mark.slow
@pytest.mark.parametrize("inertia, specific_torque, length, damping", [
    (1e-5, 30.0, 1.0, 0.01), (0.1, 5000.0, 0.3, 0.005), (1e-3, 300.0, 0.5, 0.005)])
def test_adaptive_controller_on_the_designed_loop(inertia, specific_torque, length, damping):
    """1/3, 1 and 3× the tip mass, 1 mrad of mass-angle noise: stable, estimate within 5 %."""
    from flexarm.analysis.metrics import tip_metrics

    arm = _scaled_arm(inertia, specific_torque, length, damping)
    ctrl = flexarm.build_controller(arm, "adaptive")
    assert ctrl.motor_loop.design != PAPER_MOTOR_LOOP
    sensors = flexarm.Sensors(mass_noise=1e-3)
    for factor in (1 / 3, 1.0, 3.0):
        mass = arm.tip_mass * factor
        result = flexarm.simulate(arm.with_tip_mass(mass), ctrl, seed=0,
                                  duration=ctrl.horizon + 2.0, sensors=sensors)
        assert tip_metrics(result).stable, factor
        assert result.payload_estimate == pytest.approx(mass, rel=0.05), factor
