"""The linear sampled-data model against the simulator, and what it predicts."""

import dataclasses

import numpy as np
from numpy.testing import assert_allclose

import flexarm
from flexarm.adapt.retune import retune
from flexarm.control.sampled_loop import (general_scheme_matrices, general_scheme_poles,
                                           minimum_phase_scheme_poles)
from flexarm.control.discrete import DiscreteFilter
from flexarm.sim.sensors import Sensors


def _frictionless(arm):
    return arm.with_motor(dataclasses.replace(arm.motor, coulomb_friction=0.0, current_limit=1e6))


def test_model_reproduces_the_simulator_sample_by_sample(two_mass):
    """Frictionless motor, exact sensors, no saturation: the hold loop is linear, and the
    model's state sequence must equal the simulated one (integrator accuracy)."""
    arm = _frictionless(two_mass)
    ctrl = flexarm.build_controller(arm, "nominal", start=10.0)  # stays in REST: feedback to 0
    result = flexarm.simulate(arm, ctrl, duration=0.6, sensors=Sensors.ideal(),
                              initial_motor_angle=0.01)
    update, hold = general_scheme_matrices(arm, ctrl.feedback.gains, design=ctrl.motor_loop.design)
    n = arm.n
    z = np.zeros(update.shape[0])
    z[0] = 0.01
    z[2:2 + n] = 0.01
    z[2 * n + 3] = 0.01           # θm[k−1] = θm[0] on the first call
    z[2 * n + 6:] = 0.01          # no velocity on the first outer sample
    states = []
    for k in range(result.t.size):
        states.append(z[:2 * n + 2].copy())
        z = (update if k % 2 == 0 else hold) @ z
    states = np.array(states)
    assert_allclose(result.motor_angle, states[:, 0], atol=1e-9)
    assert_allclose(result.mass_angles, states[:, 2:2 + n], atol=1e-9)


def test_it_predicts_the_instabilities_seen_in_simulation(single_mass, two_mass):
    design = flexarm.build_controller(single_mass, "nominal")
    gc = DiscreteFilter.from_tf(design.gc)
    light = single_mass.with_tip_mass(0.01573)
    # Fig. 14: the nominal gain is unstable at 15.73 g, the retuned one is not
    assert minimum_phase_scheme_poles(light, design=design.motor_loop.design, gc_filter=gc,
                                      gain=0.054).real.max() > 0
    assert minimum_phase_scheme_poles(light, design=design.motor_loop.design, gc_filter=gc,
                                      gain=0.01573).real.max() < 0
    ctrl = flexarm.build_controller(two_mass, "nominal")
    gains, loop = ctrl.feedback.gains, ctrl.motor_loop.design
    heavy = two_mass.with_tip_mass(0.133)
    # (35)-(36) at 133 g is unstable in the sampled loop; pole placement is not
    assert general_scheme_poles(heavy, retune(two_mass, gains, 0.133, "law"), design=loop).real.max() > 0
    assert general_scheme_poles(heavy, retune(two_mass, gains, 0.133, "poles"), design=loop).real.max() < 0
    # the nominal gains are unstable with an 18 g tip
    assert general_scheme_poles(two_mass.with_tip_mass(0.018), gains, design=loop).real.max() > 0


def test_sampled_loop_is_less_damped_than_the_design(two_mass):
    ctrl = flexarm.build_controller(two_mass, "nominal")
    poles = general_scheme_poles(two_mass, ctrl.feedback.gains, design=ctrl.motor_loop.design)
    slowest = poles[np.argmax(poles.real)]
    assert -4.0 < slowest.real < -1.0                 # design: −3.79 and −6.61
    assert 40 < abs(slowest.imag) < 55                # the secondary pair, lightly damped
