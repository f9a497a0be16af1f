"""The motor's Coulomb friction estimated at the switch (flexarm.adapt.friction_estimate).

The unit tests drive the estimator with a motor integrated here by scipy's solve_ivp
(its own stick–slip: a zero-velocity event each time the motor stops), sampled by a
0.63 mrad encoder with the current held over each period and one period's delay, as the
arm's record is; the system tests run the two-mass arm's adaptive four phases on a plant
whose friction is not the model's."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexarm
from flexarm.adapt.friction_estimate import coulomb_friction
from flexarm.adapt.supervisor import Phase
from flexarm.analysis.metrics import motion_metrics
from flexarm.control.replanning import PlanSettings
from flexarm.errors import DesignError

ARM = flexarm.load_arm("two-mass")
PERIOD = 0.003
RESOLUTION = 2 * math.pi / 10_000        # the two-mass arm's encoder


def rigid_motor_record(friction, currents, *, seed=0, mass_noise=1e-3):
    """``(acting currents, measured θm, measured Θ)`` of the two-mass arm's motor with the
    Coulomb friction ``friction`` [N·m] and the beam rigid (``Θ = θm``, so the coupling
    torque is zero), ``currents[k]`` held over ``[kT, (k+1)T)``."""
    motor = ARM.motor
    j, v, k = motor.inertia, motor.viscous_friction, motor.torque_constant

    def moving(direction, torque):
        def rate(_t, x):
            return [x[1], (torque - v * x[1] - friction * direction) / j]
        return rate

    theta, omega = 0.0, 0.0
    angles = [theta]
    for current in currents:
        t, end, torque = 0.0, PERIOD, k * current
        while t < end - 1e-15:
            if omega == 0.0:
                if abs(torque) <= friction:        # stuck for the rest of the period
                    break
                direction = math.copysign(1.0, torque)
            else:
                direction = math.copysign(1.0, omega)
            def stops(_t, x):
                return x[1]
            stops.terminal = True
            stops.direction = -direction          # the velocity crossing zero against the motion
            solution = solve_ivp(moving(direction, torque), (t, end), [theta, omega],
                                 events=stops, rtol=1e-10, atol=1e-12)
            theta, omega = solution.y[0, -1], solution.y[1, -1]
            t = solution.t[-1]
            if solution.status == 1:             # stopped inside the period
                omega = 0.0
        angles.append(theta)
    angles = np.array(angles)
    rng = np.random.default_rng(seed)
    measured = RESOLUTION * np.round(angles / RESOLUTION)
    masses = angles[:, None] + rng.normal(0.0, mass_noise, (angles.size, ARM.n))
    acting = np.r_[0.0, currents]                  # acting[k]: over [(k−1)T, kT)
    return acting, measured, masses


def swinging_currents(samples=60):
    """A current that swings the motor one way and back (a reversal with sticking)."""
    t = np.arange(samples) * PERIOD
    return 0.9 * np.cos(2 * math.pi * 5.0 * t)


@pytest.mark.parametrize("scale", [0.5, 0.8, 1.0, 1.5, 2.5])
def test_the_estimate_follows_the_motors_friction(scale):
    """150 ms of a swinging motor (a reversal, sticking in it) give CF within 2 % for
    friction from 0.5 to 2.5 times the model's, with 1 mrad on the mass sensors."""
    friction = scale * ARM.motor.coulomb_friction
    acting, measured, masses = rigid_motor_record(friction, swinging_currents(50))
    estimate = coulomb_friction(ARM, acting, measured, masses, period=PERIOD)
    assert estimate is not None and estimate.samples >= 30
    np.testing.assert_allclose(estimate.value, friction, rtol=0.02)


def test_a_wrong_inertia_biases_the_estimate():
    """The counterpart: the same record read with the motor's inertia 1.3× too large is
    off by more than 10 % (the fit does depend on the motor equation (3))."""
    friction = ARM.motor.coulomb_friction
    acting, measured, masses = rigid_motor_record(friction, swinging_currents(50))
    heavier = ARM.with_motor(dataclasses.replace(ARM.motor, inertia=1.3 * ARM.motor.inertia))
    estimate = coulomb_friction(heavier, acting, measured, masses, period=PERIOD)
    assert abs(estimate.value / friction - 1.0) > 0.10


def test_the_one_sample_delay_matters():
    """The counterpart of the current's timing: read one period early, the estimate of
    the same record is off by more than 10 %."""
    friction = ARM.motor.coulomb_friction
    acting, measured, masses = rigid_motor_record(friction, swinging_currents(50))
    early = coulomb_friction(ARM, np.r_[acting[1:], 0.0], measured, masses, period=PERIOD)
    assert abs(early.value / friction - 1.0) > 0.10


def test_no_motion_gives_no_estimate():
    """A motor held by its friction (0.1 A, 0.025 N·m < CF) never moves: no estimate."""
    acting, measured, masses = rigid_motor_record(ARM.motor.coulomb_friction,
                                                  np.full(50, 0.1))
    assert np.ptp(measured) == 0.0
    assert coulomb_friction(ARM, acting, measured, masses, period=PERIOD) is None


def test_bad_records_are_refused():
    with pytest.raises(DesignError, match="mass angles"):
        coulomb_friction(ARM, np.zeros(10), np.zeros(10), np.zeros((10, 3)), period=PERIOD)
    with pytest.raises(DesignError, match="period"):
        coulomb_friction(ARM, np.zeros(10), np.zeros(10), np.zeros((10, 2)), period=0.0)


def four_phases(scale, *, payload=0.133, noise=1e-3, seed=0, plan=None):
    plant = ARM.with_tip_mass(payload)
    if scale != 1.0:
        plant = plant.with_motor(plant.motor.with_friction_scale(scale))
    controller = flexarm.build_controller(ARM, "adaptive", plan=plan)
    result = flexarm.simulate(plant, controller, seed=seed,
                              sensors=flexarm.Sensors(mass_noise=noise))
    returning = np.flatnonzero(result.signals["phase"] == Phase.RETURN)
    last = result.t >= result.t[-1] - 1.0
    return dict(
        controller=controller, plant=plant,
        kinds=[event.kind for event in result.controller_events],
        phase2=float(result.t[returning[-1]] - result.t[returning[0]]) + controller.period,
        travel=float(np.ptp(result.motor_angle[last])),
        rms=motion_metrics(result).motion_rms_tip_error_rad)


@pytest.mark.parametrize("scale", [0.8, 1.5])
@pytest.mark.parametrize("payload", [0.054, 0.162])
def test_four_phases_with_the_friction_not_the_models(scale, payload):
    """Issue 23: with the real Coulomb friction 0.8× or 1.5× the model's (1 mrad), the
    estimate at the switch is within 8 % of it, phase 2 ends within its 1 mrad bound
    (1.35 s, tests/test_phase2.py) with the observer kept, the hold does not hunt (the
    motor within 4 mrad over the last second; 30–36 mrad without the estimate) and the
    RMS over the move is within 1.2× of the matched-friction run."""
    matched = four_phases(1.0, payload=payload)
    run = four_phases(scale, payload=payload)
    estimate = run["controller"].friction_estimate
    np.testing.assert_allclose(estimate.value, run["plant"].motor.coulomb_friction, rtol=0.08)
    assert "friction-estimated" in run["kinds"] and "observer-abandoned" not in run["kinds"]
    assert run["phase2"] <= 1.35
    assert run["travel"] <= 4e-3
    assert run["rms"] <= 1.2 * matched["rms"]


@pytest.mark.slow
def test_without_the_estimate_the_hold_hunts():
    """The counterpart: the same 1.5× friction with ``estimate_friction=False`` — phase 2
    does not end within its bound (the observer is abandoned) and the hold hunts."""
    run = four_phases(1.5, payload=0.054, noise=1e-4,
                      plan=PlanSettings(estimate_friction=False))
    assert run["controller"].friction_estimate is None
    assert "observer-abandoned" in run["kinds"]
    assert run["phase2"] > 1.35 and run["travel"] > 10e-3
