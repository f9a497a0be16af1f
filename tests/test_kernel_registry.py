"""The kernel registry (issue 24): a controller's kernel comes from its class.

A throwaway controller kind defined here — its own layout, its own compiled kernel — runs
in :func:`flexarm.simulate`'s compiled loop without any other module knowing of it; a
code no class is registered under, a class without a kernel and a kernel of the wrong
result type each raise instead of some other kernel running.
"""

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.control.controller import (D_MOTOR, D_OWN, S_MOTOR, S_OWN, Controller,
                                        compiled_kernel)
from flexarm.control.guard import MeasurementGuard, SafetySettings
from flexarm.control.measurement_filter import MeasurementFilter
from flexarm.control.motor_loop import MotorLoop, motor_loop_step
from flexarm.errors import SimulationError
from flexarm.jit import Layout, part

# the throwaway controller's own scalars: design (start, target), state (the two signals)
OWN_DESIGN = Layout("START TARGET")
START, TARGET = OWN_DESIGN
OWN_STATE = Layout("REFERENCE CURRENT")
REFERENCE, CURRENT = OWN_STATE


@numba.njit
def _hold_step(d, s, log, t, motor_angle, masses):
    """The motor loop of Fig. 3 servoing the motor to ``target`` from ``start`` on."""
    own_d, own = part(d, D_OWN), part(s, S_OWN)
    reference = own_d[TARGET] if t >= own_d[START] else 0.0
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), reference, motor_angle,
                              masses)
    own[REFERENCE], own[CURRENT] = reference, current
    return current, 0


class _HoldController(Controller):
    """A set-point controller: the inner loop alone, holding the motor at an angle."""

    kernel = staticmethod(_hold_step)
    SIGNALS = ("motor_reference", "current_A")

    def __init__(self, arm, *, start, target):
        self.arm, self.estimator = arm, None
        self.motor_loop = MotorLoop(arm)
        self.period = self.motor_loop.period
        self.guard = MeasurementGuard(SafetySettings(), period=self.period, n=arm.n)
        self.measurement_filter = MeasurementFilter(None, period=self.period, n=arm.n)
        own = OWN_DESIGN.zeros()
        own[START], own[TARGET] = start, target
        self._assemble(own, OWN_STATE.zeros(), signal_indices=(REFERENCE, CURRENT))
        self.reset()

    def reset(self):
        self.motor_loop.reset()
        self.guard.reset()
        self._own[:] = 0.0


def test_a_controller_kind_defined_here_runs_in_the_compiled_loop(single_mass):
    ctrl = _HoldController(single_mass, start=0.1, target=0.2)
    # a code of its own (codes follow the order classes are defined in)
    assert ctrl.kernel_code != flexarm.build_controller(single_mass, "nominal").kernel_code
    result = flexarm.simulate(single_mass, ctrl, duration=2.0, seed=3)
    # its kernel ran: its own signals, the reference switching at `start`
    reference = result.signals["motor_reference"]
    assert_array_equal(reference, np.where(result.t >= 0.1, 0.2, 0.0))
    assert_array_equal(result.signals["current_A"], result.current_command)
    # the very kernel step() calls, sample by sample
    ctrl.reset()
    replay = [ctrl.step(k * result.period, result.measured_motor_angle[k],
                        result.measured_mass_angles[k]) for k in range(result.t.size)]
    assert_array_equal(replay, result.current_command)
    # and it does what the motor loop does: B(1) = 1 settles the motor on its reference
    # (to within the encoder's 0.6 mrad and the friction's dead band)
    assert_allclose(result.motor_angle[-50:], 0.2, atol=2e-3)


def test_an_unknown_kernel_code_raises():
    for code in (-1, 10_000, 1.0, "0", True):
        with pytest.raises(SimulationError, match="kernel code: expected a registered"):
            compiled_kernel(code)


def test_a_class_without_a_kernel_or_with_a_wrong_one_raises(single_mass):
    class NoKernel(_HoldController):
        kernel = None

    with pytest.raises(SimulationError, match="NoKernel: no compiled kernel"):
        flexarm.simulate(single_mass, NoKernel(single_mass, start=0.1, target=0.2), duration=0.1)

    @numba.njit
    def float_status(d, s, log, t, motor_angle, masses):
        return 0.0, 0.0

    class WrongResult(_HoldController):
        kernel = staticmethod(float_status)

    with pytest.raises(SimulationError, match=r"WrongResult.kernel: .*returns.*float64"):
        compiled_kernel(WrongResult.kernel_code)
