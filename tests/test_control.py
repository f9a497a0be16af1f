"""Inner loop, tip PD, profiles and the minimum-phase law against independent results."""

import dataclasses

import control
import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

import flexarm
from flexarm.control.discrete import DiscreteFilter
from flexarm.control.general import GeneralController
from flexarm.control.minimum_phase import PAPER_TIP_PD, LeadPD, MinimumPhaseController
from flexarm.control.motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign
from flexarm.control.profiles import ParabolicProfile
from flexarm.errors import DesignError
from flexarm.sim.sensors import Sensors


def test_gc_is_the_tustin_image_of_the_analog_pd_27():
    gc = PAPER_TIP_PD.discrete(0.003)
    b = np.asarray(gc.num[0][0], float)
    a = np.asarray(gc.den[0][0], float)
    assert_allclose([b[0] / a[0], -b[1] / b[0], -a[1] / a[0]], [3281.25, 0.987, 0.74], rtol=1e-9)
    # the analog design behind (27), docs/paper-notes.md §3
    assert_allclose([PAPER_TIP_PD.kp, PAPER_TIP_PD.td, PAPER_TIP_PD.tau],
                    [164.1, 0.229, 0.010], rtol=4e-3)
    # independent check of the Tustin map with scipy
    bz, az = scipy.signal.bilinear([PAPER_TIP_PD.kp * PAPER_TIP_PD.td, PAPER_TIP_PD.kp],
                                   [PAPER_TIP_PD.tau, 1.0], fs=1 / 0.003)
    assert_allclose(b / a[0], bz / az[0], rtol=1e-9)
    assert_allclose(a / a[0], az / az[0], rtol=1e-9)


def test_discrete_filter_matches_lfilter():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(300)
    for num, den in (([17.442, -2.442], [1.0]), ([3281.25, -3238.59], [1.0, -0.74]),
                     ([0.2, 0.1, 0.05], [1.0, -0.5, 0.2])):
        filt = DiscreteFilter(num, den)
        ours = np.array([filt.step(x) for x in u])
        assert_allclose(ours, scipy.signal.lfilter(num, den, u), rtol=1e-12, atol=1e-12)
    gc = DiscreteFilter.from_tf(PAPER_TIP_PD.discrete(0.003))
    assert_allclose(gc.dc_gain, PAPER_TIP_PD.kp, rtol=1e-12)
    with pytest.raises(DesignError, match="discrete-time"):
        DiscreteFilter.from_tf(PAPER_TIP_PD.analog())


class MotorStep:
    """Inner loop alone, following a step of the motor reference."""

    def __init__(self, arm, amplitude):
        self.loop = MotorLoop(arm)
        self.period = self.loop.period
        self.amplitude = amplitude

    def reset(self):
        self.loop.reset()

    def step(self, t, motor_angle, mass_angles):
        return self.loop.step(self.amplitude, motor_angle, mass_angles)


def test_motor_loop_in_the_simulator_matches_python_control(single_mass):
    # frictionless motor, no coupling: the loop is exactly the linear one of Fig. 3
    beam = dataclasses.replace(single_mass.beam, coupling=[0.0], coupling_motor=0.0)
    motor = dataclasses.replace(single_mass.motor, coulomb_friction=0.0, current_limit=1e6)
    arm = dataclasses.replace(single_mass, beam=beam, motor=motor)
    result = flexarm.simulate(arm, MotorStep(arm, 0.1), duration=0.3, sensors=Sensors.ideal())
    loop = PAPER_MOTOR_LOOP.closed_loop(arm)
    expected = control.step_response(loop, T=result.t).outputs.ravel() * 0.1
    assert_allclose(result.motor_angle, expected, atol=1e-10)
    # the paper's A(z), B(z): unit DC gain; with our reading of Fig. 3 a 6.7 % overshoot
    assert_allclose(control.dcgain(loop), 1.0, rtol=1e-9)
    assert_allclose(expected.max() / 0.1, 1.0670, atol=5e-4)


def test_motor_loop_compensates_friction_and_coupling(single_mass):
    """With (4) the real, stuck, coupled motor follows a step about as the linear loop does."""
    result = flexarm.simulate(single_mass, MotorStep(single_mass, 0.1), duration=0.3,
                              sensors=Sensors.ideal())
    uncompensated = MotorLoop(single_mass, compensate_friction=False, compensate_coupling=False)

    class Raw(MotorStep):
        def __init__(self):
            super().__init__(single_mass, 0.1)
            self.loop = uncompensated

    raw = flexarm.simulate(single_mass, Raw(), duration=0.3, sensors=Sensors.ideal())
    late = result.t > 0.2
    assert np.max(np.abs(result.motor_angle[late] - 0.1)) < 0.01 * 0.1
    # without compensation the motor sticks short of the reference by a friction band
    assert np.max(np.abs(raw.motor_angle[late] - 0.1)) > 3 * np.max(np.abs(result.motor_angle[late] - 0.1))


def test_motor_loop_design_validation():
    with pytest.raises(DesignError, match="B\\(1\\)"):
        MotorLoopDesign(a0=17.0, a1=-2.0, b0=6.0, b1=-4.0)
    with pytest.raises(DesignError, match="friction_sign"):
        MotorLoop(flexarm.load_arm("single-mass"), friction_sign="sometimes")


def test_parabolic_profile_derivatives_are_exact():
    profile = ParabolicProfile(distance=0.3, duration=1.0, start=0.1, initial=0.2)
    t = np.linspace(0.0, 1.5, 30001)
    dt = t[1] - t[0]
    pos, vel, acc = (profile.evaluate(t, k) for k in range(3))
    assert_allclose(pos[0], 0.2)
    assert_allclose(pos[-1], 0.5, rtol=1e-15)
    assert_allclose(profile.evaluate(0.6, 0), 0.35)  # half way at the midpoint
    assert_allclose(np.gradient(pos, dt)[1:-1], vel[1:-1], atol=2e-4)
    interior = (np.abs(t - 0.1) > 1e-3) & (np.abs(t - 0.6) > 1e-3) & (np.abs(t - 1.1) > 1e-3)
    assert_allclose(np.gradient(vel, dt)[interior], acc[interior], atol=1e-6)
    assert_allclose(np.max(acc), 4 * 0.3 / 1.0**2)
    assert profile.evaluate(2.0, 1) == 0.0 and profile.evaluate(2.0, 2) == 0.0
    with pytest.raises(DesignError, match="profile.duration"):
        ParabolicProfile(distance=0.3, duration=0.0)


def test_law_7_is_the_corrected_26(single_mass):
    """For (24), (7) is θmr = η/2362.5 + θ1 (g units) — not '− θm' as printed in (26)."""
    ctrl = flexarm.build_controller(single_mass, "nominal")
    ctrl.reset()
    theta1 = 0.0123
    ctrl.step(0.5, 0.01, np.array([theta1]))
    signals = ctrl.signals()
    assert_allclose(signals["motor_reference"], signals["eta"] / 2.3625 + theta1, rtol=1e-12)


def test_minimum_phase_loop_makes_the_tip_a_double_integrator(single_mass):
    """Closed on an ideal inner loop, (7) + Fig. 4 gives e'' + Gc e = 0 (python-control)."""
    gc = PAPER_TIP_PD.analog()
    s = control.tf("s")
    error_loop = control.feedback(1 / s**2 * gc, 1)  # rigid body (8) with m̂ = m
    poles = np.sort_complex(error_loop.poles())
    expected = np.sort_complex(np.roots([PAPER_TIP_PD.tau, 1.0, PAPER_TIP_PD.kp * PAPER_TIP_PD.td,
                                         PAPER_TIP_PD.kp]))
    assert_allclose(poles, expected, rtol=1e-9)
    assert np.all(poles.real < 0)


def test_minimum_phase_controller_refuses_non_minimum_phase_arms(two_mass):
    with pytest.raises(DesignError, match="right half-plane zeros"):
        MinimumPhaseController(two_mass, ParabolicProfile(0.2, 0.4), MotorLoop(two_mass))
    # build_controller picks the general scheme (4.2) instead
    assert isinstance(flexarm.build_controller(two_mass, "adaptive"), GeneralController)


def test_lead_pd_validation():
    with pytest.raises(DesignError, match="tip PD.kp"):
        LeadPD(kp=-1.0, td=0.2, tau=0.01)


def test_build_controller_validation(single_mass):
    with pytest.raises(DesignError, match="controller: expected one of nominal, adaptive"):
        flexarm.build_controller(single_mass, "clever")
    with pytest.raises(DesignError, match="estimator"):
        flexarm.build_controller(single_mass, "adaptive", estimator="guess")
