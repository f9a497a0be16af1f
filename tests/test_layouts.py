"""Array layouts declared once (issue 24): each block's slots are a
:class:`~flexarm.jit.Layout` whose indices the module unpacks into the plain-int constants
its kernels use; every controller's own parts start after the shared prefix.
"""

import importlib

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import flexarm
from flexarm.control.controller import DESIGN_PREFIX, STATE_PREFIX
from flexarm.jit import Layout, view

MODULES = ["flexarm.control.controller", "flexarm.control.motor_loop",
           "flexarm.control.minimum_phase", "flexarm.control.guard",
           "flexarm.control.measurement_filter", "flexarm.control.shaped",
           "flexarm.control.general", "flexarm.adapt.estimator_layout",
           "flexarm.adapt.rest_test", "flexarm.adapt.supervisor", "flexarm.sim.faults",
           "flexarm.sim.simulate"]
CONTROLLERS = ["flexarm.control.minimum_phase", "flexarm.control.shaped",
               "flexarm.control.general"]


def _layouts(module):
    """The layouts the module declares (not the prefixes it imports)."""
    imported = () if module.__name__ == "flexarm.control.controller" else (DESIGN_PREFIX,
                                                                           STATE_PREFIX)
    return {name: value for name, value in vars(module).items()
            if isinstance(value, Layout) and not any(value is p for p in imported)}


@pytest.mark.parametrize("name", MODULES)
def test_every_constant_is_its_layouts_index(name):
    """``A, B = LAYOUT`` in the module: each name of each layout is a module constant, a
    plain int (what numba freezes into the kernels), equal to its slot."""
    module = importlib.import_module(name)
    layouts = _layouts(module)
    assert layouts
    for layout_name, layout in layouts.items():
        for field, index in layout.fields.items():
            value = getattr(module, field, None)
            assert type(value) is int and value == index, (name, layout_name, field, value)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controllers_own_parts_follow_the_prefix(name):
    module = importlib.import_module(name)
    assert module.DESIGN.start == DESIGN_PREFIX.stop
    if hasattr(module, "STATE"):
        assert module.STATE.start == STATE_PREFIX.stop


def test_a_layout_counts_and_packs():
    prefix = Layout("P Q")
    own = Layout("X Y", after=prefix)
    tailed = Layout("A B", tail="REST")
    assert list(prefix) == [0, 1] and list(own) == [2, 3] and list(tailed) == [0, 1, 2]
    assert own.fields == {"X": 2, "Y": 3} and tailed.fields == {"A": 0, "B": 1, "REST": 2}
    assert tailed.zeros(5).shape == (7,) and own.zeros().shape == (4,)
    parts = {3: np.array([3.0]), 0: np.array([0.0, 0.5]), 2: np.array([2.0]), 1: np.zeros(0)}
    packed = own.pack(parts)
    for i, values in parts.items():
        assert_array_equal(view(packed, i), values)
    del parts[2]
    with pytest.raises(ValueError, match=r"missing \[2\]"):
        own.pack(parts)
    with pytest.raises(ValueError, match="tail"):
        Layout("Z", after=tailed)


def test_the_python_faces_read_named_views(single_mass):
    """The packed arrays hold each block where its layout says: the motor loop's, the
    guard's and the estimator's own arrays are the views at their prefix slots, and the
    controller's own parts are at its layout's slots."""
    from flexarm.control import minimum_phase as mp
    from flexarm.control.controller import D_GUARD, D_MOTOR, S_ESTIMATOR, S_GUARD

    ctrl = flexarm.build_controller(single_mass, "adaptive")
    d, s = ctrl.design_array, ctrl.state_array
    assert np.shares_memory(ctrl.motor_loop.parameters, view(d, D_MOTOR))
    assert np.shares_memory(ctrl.guard.parameters, view(d, D_GUARD))
    assert np.shares_memory(ctrl.guard.state, view(s, S_GUARD))
    assert np.shares_memory(ctrl.estimator.state, view(s, S_ESTIMATOR))
    assert_array_equal(view(d, mp.D_PROFILE), ctrl.profile.parameters)
    assert_array_equal(view(d, mp.D_GC_B), ctrl.gc.num[0][0] / ctrl.gc.den[0][0][0])
    assert view(d, mp.D_OWN)[mp.NOMINAL_MASS] == single_mass.tip_mass
    with pytest.raises(ValueError, match=r"missing \[7\]"):
        ctrl._assemble(view(d, mp.D_OWN), mp.OWN_STATE.zeros(),
                       design_parts={mp.D_PROFILE: ctrl.profile.parameters,
                                     mp.D_GC_A: view(d, mp.D_GC_A)})


def test_event_rows_are_read_where_they_are_written():
    """The event log's rows (guard.EVENT_HEADER and a layout per kind): each kind written
    by its compiled logger and read back into its text — every field in its place."""
    import math

    from flexarm.control import guard as g
    from flexarm.control.sampled_loop import STABILITY_MARGIN

    log = g.EventLog(2)
    assert log.array.shape[1] == max(7, 2 + 3 * 3)   # the widest row: gain-limited, 3 channels
    g.log_gain_limited(log.array, 1.0, 0.2, 0.15, 1e-3, 0.9, 0.8)
    g.log_observer_abandoned(log.array, 2.0, 1.5, math.nan)
    g.log_observer_abandoned(log.array, 2.5, math.nan, -3.0)
    g.log_refined(log.array, 3.0, 0.1, 0.02)
    assert log.drain() == [
        (1.0, "gain-limited", "m̂_n retuned to 150 g, not to the estimate 200 g: with the "
         "sensor noise the fit shows (1 mrad) the full gain would make 0.9 A of current "
         "noise (std), more than the 0.8 A allowed"),
        (2.0, "observer-abandoned", "phase 2 did not bring the arm to rest within 1.5 s on "
         "the observer's state (its model is not the arm's): the feedback (13) takes the "
         "measured angles and (17) from here on, and phase 2 starts again"),
        (2.5, "observer-abandoned", "the loop fed by the observer's state is too slow or "
         "unstable on the arm for the retuned gains (slowest pole -3 1/s; required "
         f"≤ −{STABILITY_MARGIN:g}): the feedback (13) takes the measured angles and (17) "
         "after the planned return"),
        (3.0, "estimate-refined", "100 g ± 2 %; retuned for the refined estimate")]
