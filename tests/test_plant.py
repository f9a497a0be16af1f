"""Plant and simulator accuracy: exact solutions, stick–slip, delay, saturation.

Stated accuracy: with the default step (0.25 ms) the integrator reproduces the exact
(matrix-exponential) solution of the linear special case to 1e-9 rad and halving the
step changes a closed-loop run by less than 1e-9 rad.
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.errors import SimulationError
from flexarm.sim.plant import SLIP, STICK, Plant
from flexarm.sim.sensors import Sensors
from plant_runs import Schedule


def _frictionless(arm):
    motor = dataclasses.replace(arm.motor, coulomb_friction=0.0, current_limit=1e6)
    return arm.with_motor(motor)


def _decoupled(arm):
    """The single-mass arm with no coupling torque: the motor is a rigid inertia."""
    beam = dataclasses.replace(arm.beam, coupling=[0.0], coupling_motor=0.0)
    return dataclasses.replace(arm, beam=beam)


def _exact_zoh(arm, currents, period):
    """Independent exact solution: x_{k+1} = e^{F T} x_k + Γ u_k, u_k = command_{k-1}."""
    n = arm.n
    m, motor = arm.beam.masses, arm.motor
    size = 2 * n + 2
    f = np.zeros((size, size))
    f[0, 1] = 1.0
    f[1, 1] = -motor.viscous_friction / motor.inertia
    f[1, 0] = -arm.beam.coupling_motor / motor.inertia
    f[1, 2:2 + n] = -arm.beam.coupling / motor.inertia
    f[2:2 + n, 2 + n:] = np.eye(n)
    f[2 + n:, 2:2 + n] = arm.beam.stiffness / m[:, None]
    f[2 + n:, 0] = arm.beam.input / m
    g = np.zeros(size)
    g[1] = motor.torque_constant / motor.inertia
    big = np.zeros((size + 1, size + 1))
    big[:size, :size], big[:size, size] = f, g
    e = scipy.linalg.expm(big * period)
    phi, gamma = e[:size, :size], e[:size, size]
    x = np.zeros(size)
    states = [x]
    applied = np.concatenate([[0.0], currents[:-1]])
    for u in applied[:-1]:
        x = phi @ x + gamma * u
        states.append(x)
    return np.array(states)


@pytest.mark.parametrize("name", ["single-mass", "two-mass"])
def test_linear_special_case_matches_matrix_exponential(name):
    arm = _frictionless(flexarm.load_arm(name))
    rng = np.random.default_rng(1)
    currents = np.repeat(rng.uniform(-0.5, 0.5, 40), 5)  # 200 samples, 0.6 s
    result = flexarm.simulate(arm, Schedule(currents), duration=0.597, sensors=Sensors.ideal())
    exact = _exact_zoh(arm, currents, 0.003)
    assert_allclose(result.motor_angle, exact[:, 0], atol=1e-9, rtol=0)
    assert_allclose(result.mass_angles, exact[:, 2:2 + arm.n], atol=1e-9, rtol=0)
    assert_allclose(result.motor_velocity, exact[:, 1], atol=1e-7, rtol=0)


def test_halving_the_step_converges_on_a_closed_loop_run(single_mass):
    runs = []
    for step in (2.5e-4, 1.25e-4):
        ctrl = flexarm.build_controller(single_mass, "adaptive")
        runs.append(flexarm.simulate(single_mass.with_tip_mass(0.142), ctrl, seed=3,
                                     sensors=Sensors.ideal(), max_step=step))
    a, b = runs
    assert len(a.events) > 0  # friction events happen and are located consistently
    assert np.max(np.abs(a.mass_angles - b.mass_angles)) < 1e-9
    assert np.max(np.abs(a.motor_angle - b.motor_angle)) < 1e-9
    assert abs(a.payload_estimate - b.payload_estimate) < 1e-9


def test_motor_below_breakaway_really_sticks(single_mass):
    arm = _decoupled(single_mass)
    below = 0.95 * arm.motor.breakaway_torque / arm.motor.torque_constant
    result = flexarm.simulate(arm, Schedule([below] * 400), duration=1.2, sensors=Sensors.ideal())
    assert_array_equal(result.motor_angle, 0.0)  # no creeping, however long
    assert result.stuck.all()
    assert result.events == ()


def test_sliding_motor_matches_analytic_solution(single_mass):
    arm = _decoupled(single_mass)
    motor = arm.motor
    current = 0.5
    result = flexarm.simulate(arm, Schedule([current] * 400), duration=0.9, sensors=Sensors.ideal())
    t = result.t - 0.003  # the first command acts from the second sample on
    t = np.maximum(t, 0.0)
    rate = motor.viscous_friction / motor.inertia
    terminal = (motor.torque_constant * current - motor.coulomb_friction) / motor.viscous_friction
    omega = terminal * (1 - np.exp(-rate * t))
    theta = terminal * (t - (1 - np.exp(-rate * t)) / rate)
    assert_allclose(result.motor_velocity, omega, rtol=1e-10, atol=1e-12)
    assert_allclose(result.motor_angle, theta, rtol=1e-10, atol=1e-13)
    assert result.events[0] == (pytest.approx(0.003, abs=1e-12), "slip+")


def test_coasting_motor_stops_at_the_analytic_time_and_stays(single_mass):
    arm = _decoupled(single_mass)
    motor = arm.motor
    on = 100  # commands 0..99 at 0.5 A → applied over [0.003, 0.303)
    currents = [0.5] * on + [0.0] * 300
    result = flexarm.simulate(arm, Schedule(currents), duration=1.2, sensors=Sensors.ideal())
    rate = motor.viscous_friction / motor.inertia
    terminal = (motor.torque_constant * 0.5 - motor.coulomb_friction) / motor.viscous_friction
    t_off = 0.003 * (on + 1)
    tau = t_off - 0.003
    w0 = terminal * (1 - math.exp(-rate * tau))
    th0 = terminal * (tau - (1 - math.exp(-rate * tau)) / rate)
    c = motor.coulomb_friction / motor.viscous_friction
    t_stop = math.log(1 + w0 / c) / rate
    th_stop = th0 + (w0 + c) * (1 - math.exp(-rate * t_stop)) / rate - c * t_stop
    sticks = [t for t, kind in result.events if kind == "stick"]
    assert sticks == [pytest.approx(t_off + t_stop, abs=1e-9)]
    after = result.t > t_off + t_stop
    assert_allclose(result.motor_angle[after], th_stop, rtol=1e-10)
    assert np.ptp(result.motor_angle[after]) == 0.0  # exactly at rest
    assert_array_equal(result.motor_velocity[after], 0.0)


def test_beam_vibrates_about_a_stuck_motor(single_mass):
    plant = Plant(single_mass)
    delta = 0.1  # C·δ = 7.6e-3 N·m < CF = 3.26e-2 N·m: the motor stays stuck
    state = plant.initial_state(0.0, mass_angles=[delta])
    omega = math.sqrt(43.75)
    for k in range(1, 301):
        plant.advance(state, 0.0, 0.003)
        assert state.mode == STICK
        assert_allclose(state.x[2], delta * math.cos(omega * 0.003 * k), atol=1e-10)
    assert state.x[0] == 0.0


def test_large_deflection_breaks_the_motor_loose(single_mass):
    plant = Plant(single_mass)
    events = []
    state = plant.initial_state(0.0, mass_angles=[0.5])  # C·δ = 0.038 N·m > CF
    plant.advance(state, 0.0, 0.003, events)
    assert state.mode == SLIP and state.direction == 1
    assert events[0][1] == "slip+"


def test_computational_delay_and_saturation(single_mass):
    rng = np.random.default_rng(2)
    currents = rng.uniform(-6, 6, 100)
    result = flexarm.simulate(single_mass, Schedule(currents), duration=0.297)
    limit = single_mass.motor.current_limit
    assert result.current[0] == 0.0
    assert_array_equal(result.current[1:], np.clip(result.current_command[:-1], -limit, limit))
    assert np.max(np.abs(result.current)) == limit


def test_sensors_quantise_and_add_seeded_noise():
    sensors = Sensors(motor_resolution=1e-3, motor_noise=0.0, mass_resolution=0.0, mass_noise=2e-4)
    rng = np.random.default_rng(5)
    readings = [sensors.measure(rng, 0.12345, np.array([0.3, 0.4])) for _ in range(4000)]
    motor = np.array([r[0] for r in readings])
    masses = np.array([r[1] for r in readings])
    assert_array_equal(motor, 0.123)
    assert_allclose(masses.mean(axis=0), [0.3, 0.4], atol=2e-5)
    assert_allclose(masses.std(axis=0), 2e-4, rtol=0.05)
    again = np.random.default_rng(5)
    assert_array_equal(sensors.measure(again, 0.12345, np.array([0.3, 0.4]))[1], readings[0][1])


def test_same_seed_same_run_other_seed_other_noise(single_mass):
    def run(seed):
        ctrl = flexarm.build_controller(single_mass, "adaptive")
        return flexarm.simulate(single_mass, ctrl, seed=seed, duration=0.5)

    a, b, c = run(7), run(7), run(8)
    assert_array_equal(a.mass_angles, b.mass_angles)
    assert_array_equal(a.current, b.current)
    assert not np.array_equal(a.measured_mass_angles, c.measured_mass_angles)


def test_simulator_rejects_bad_settings(single_mass):
    with pytest.raises(SimulationError, match="duration"):
        flexarm.simulate(single_mass, Schedule([0.0]), duration=-1.0)
    with pytest.raises(SimulationError, match="duration: not given"):
        flexarm.simulate(single_mass, Schedule([0.0]))
    with pytest.raises(SimulationError, match="max_step"):
        flexarm.simulate(single_mass, Schedule([0.0]), duration=0.1, max_step=0.0)

    class Broken(Schedule):
        def step(self, t, motor_angle, mass_angles):
            return float("nan")

    with pytest.raises(SimulationError, match="finite current"):
        flexarm.simulate(single_mass, Broken([0.0]), duration=0.1)


def test_stiff_distributed_beam_stays_accurate():
    """40 lumps: the fastest mode is ~1.4e4 rad/s; the step shrinks to keep ρh ≤ 0.05
    (regression: a fixed 0.25 ms step diverged). Motor held by friction, beam ringing."""
    from flexarm.model.geometry import lumped_distributed_beam
    from flexarm.model.presets import paper_motor

    beam, _ = lumped_distributed_beam(0.75, 0.1, 0.2, 0.06, 40)
    motor = dataclasses.replace(paper_motor(), coulomb_friction=10.0)  # stays stuck
    arm = flexarm.Arm("stiff", beam, motor)
    plant = Plant(arm)
    assert plant.spectral_radius * plant.max_step <= 0.05 + 1e-12
    deflection = 0.001 * np.linspace(0.05, 1.0, 40) ** 2
    state = plant.initial_state(0.0, mass_angles=deflection)
    for _ in range(10):
        plant.advance(state, 0.0, 0.003)
    assert state.mode == STICK
    a, _ = arm.beam_matrices()
    big = np.block([[np.zeros((40, 40)), np.eye(40)], [a, np.zeros((40, 40))]])
    exact = scipy.linalg.expm(big * 0.03) @ np.concatenate([deflection, np.zeros(40)])
    assert_allclose(state.x[2:42], exact[:40], atol=1e-9)


def test_non_finite_measurements_never_reach_the_amplifier(single_mass):
    from flexarm.control.motor_loop import MotorLoop
    loop = MotorLoop(single_mass)
    with pytest.raises(SimulationError, match="non-finite input"):
        loop.step(0.1, float("nan"), np.array([0.0]))
    with pytest.raises(SimulationError, match="mass_angles: expected 1 angles"):
        loop.step(0.1, 0.0, np.array([0.0, 0.0]))
