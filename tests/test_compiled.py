"""The compiled simulation path against the reference path (the specification).

Tolerance: 1e-9 rad on every angle of the run, every scheme. The sensors here are
analog (noise, no encoder quantisation): with a quantised encoder the closed loop is
sensitive to the last bit — the reference path itself moves by 1e-5–1e-3 rad when the tip
mass changes by 1e-14 relative (``test_quantised_encoder_makes_the_loop_sensitive``) — so
there the two paths are compared by their run records instead.
"""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.metrics import run_record
from flexarm.sim.compiled import (CompiledPathUnsupported, _first_root, plant_tables,
                                  simulate_compiled, supports)
from flexarm.sim.plant import Plant
from flexarm.sim.sensors import Sensors

ANALOG = Sensors(motor_resolution=0.0, motor_noise=2e-5, mass_noise=1e-4)
ANGLE_TOL = 1e-9


def _assert_same_run(ref, com, *, atol=ANGLE_TOL):
    assert_allclose(com.t, ref.t, rtol=0, atol=0)
    assert_allclose(com.motor_angle, ref.motor_angle, rtol=0, atol=atol)
    assert_allclose(com.mass_angles, ref.mass_angles, rtol=0, atol=atol)
    assert_allclose(com.measured_mass_angles, ref.measured_mass_angles, rtol=0, atol=atol)
    assert_allclose(com.motor_velocity, ref.motor_velocity, rtol=0, atol=1e3 * atol)
    assert_allclose(com.current_command, ref.current_command, rtol=0, atol=1e3 * atol)
    assert np.array_equal(com.stuck, ref.stuck)
    assert list(com.signals) == list(ref.signals)
    for name in ref.signals:
        assert_allclose(com.signals[name], ref.signals[name], rtol=1e-9, atol=atol,
                        equal_nan=True, err_msg=name)
    assert [kind for _, kind in com.events] == [kind for _, kind in ref.events]
    assert_allclose([t for t, _ in com.events], [t for t, _ in ref.events], rtol=0, atol=atol)
    assert [e[1] for e in com.controller_events] == [e[1] for e in ref.controller_events]
    assert_allclose([e[0] for e in com.controller_events], [e[0] for e in ref.controller_events],
                    rtol=0, atol=1e-12)
    if atol <= ANGLE_TOL:  # the details print the estimate to 4 digits
        assert [e[2] for e in com.controller_events] == [e[2] for e in ref.controller_events]
    if ref.payload_estimate is None:
        assert com.payload_estimate is None
    else:
        assert_allclose(com.payload_estimate, ref.payload_estimate, rtol=1e-9)


def _both(arm, ctrl, **kwargs):
    ref = flexarm.simulate(arm, ctrl, **kwargs)
    com = simulate_compiled(arm, ctrl, fallback=False, **kwargs)
    return ref, com


CASES = [
    ("single-mass", "nominal", 0.054, {}),
    ("single-mass", "nominal", 0.142, {}),
    ("single-mass", "adaptive", 0.142, {}),                                  # (19)
    ("single-mass", "adaptive", 0.020, {"estimator": "acceleration"}),       # (18)
    ("single-mass", "adaptive", 0.100, {"estimator": "intermediate"}),
    ("two-mass", "nominal", 0.054, {}),
    ("two-mass", "nominal", 0.133, {}),
    ("two-mass", "adaptive", 0.133, {}),                                     # (18), poles
    ("two-mass", "adaptive", 0.090, {"retune": "law"}),                      # (35)-(36)
    ("two-mass", "adaptive", 0.160, {"estimator": "double-integration"}),    # (19)
]


@pytest.mark.parametrize("arm_name, kind, payload, options", CASES)
def test_every_scheme_matches_the_reference(arm_name, kind, payload, options):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, kind, **options)
    assert supports(ctrl)
    ref, com = _both(nominal.with_tip_mass(payload), ctrl, seed=3, sensors=ANALOG)
    _assert_same_run(ref, com)
    assert len(ref.events) > 20  # the friction really sticks and slips in these runs
    if kind == "adaptive":
        assert com.payload_estimate is not None
        assert [e[1] for e in com.controller_events] == ["estimate-released"]


def test_supervisor_phases_match_including_a_return_timeout(two_mass):
    """A heavy tip: (18) releases, the return phase times out (3 s), then move, hold."""
    ctrl = flexarm.build_controller(two_mass, "adaptive")
    ref, com = _both(two_mass.with_tip_mass(0.54), ctrl, seed=1, sensors=ANALOG)
    _assert_same_run(ref, com)
    phases = com.signals["phase"]
    assert set(np.unique(phases)) == {0.0, 1.0, 2.0, 3.0, 4.0}
    assert np.array_equal(np.nonzero(np.diff(phases))[0], np.nonzero(np.diff(ref.signals["phase"]))[0])


def test_rejected_estimate_keeps_the_nominal_tuning(two_mass):
    """mass_range excludes the true payload: the estimate is rejected in both paths."""
    ctrl = flexarm.build_controller(two_mass, "adaptive")
    ctrl.estimator.mass_range = (0.01, 0.05)  # tip carries 133 g
    ref, com = _both(two_mass.with_tip_mass(0.133), ctrl, seed=0, sensors=ANALOG)
    assert ref.payload_estimate is None and com.payload_estimate is None
    _assert_same_run(ref, com)
    assert [e[1] for e in com.controller_events] == ["estimate-rejected"]
    assert "outside the physical range" in com.controller_events[0][2]
    assert np.all(com.signals["tip_mass_model_kg"] == two_mass.tip_mass)


def test_time_release_and_rest_force_options(single_mass):
    ctrl = flexarm.build_controller(single_mass, "adaptive", estimator="intermediate",
                                    release_after=0.2)
    ctrl.estimator.subtract_rest_force = True
    ref, com = _both(single_mass.with_tip_mass(0.08), ctrl, seed=5, sensors=ANALOG,
                     initial_motor_angle=0.0)
    _assert_same_run(ref, com)


def test_ideal_sensors_and_other_run_settings(two_mass):
    ctrl = flexarm.build_controller(two_mass, "nominal")
    ref, com = _both(two_mass, ctrl, seed=None, sensors=Sensors.ideal(), duration=1.2,
                     max_step=1e-4, initial_motor_angle=0.02)
    _assert_same_run(ref, com)
    assert com.t[-1] == pytest.approx(1.2)


@pytest.mark.slow
def test_sampled_retuning_matches_to_its_optimiser_tolerance(two_mass):
    """``retune="sampled"`` runs an optimiser on the estimate: a 1e-15 difference in the
    estimate moves its gains by ~1e-9, the run by ~1e-8 rad — the path is still exact."""
    ctrl = flexarm.build_controller(two_mass, "adaptive", retune="sampled")
    ref, com = _both(two_mass.with_tip_mass(0.12), ctrl, seed=3, sensors=ANALOG)
    _assert_same_run(ref, com, atol=1e-6)


def test_same_seed_gives_bit_identical_compiled_runs(single_mass):
    ctrl = flexarm.build_controller(single_mass, "adaptive")
    a = simulate_compiled(single_mass.with_tip_mass(0.1), ctrl, seed=7)
    b = simulate_compiled(single_mass.with_tip_mass(0.1), ctrl, seed=7)
    c = simulate_compiled(single_mass.with_tip_mass(0.1), ctrl, seed=8)
    assert np.array_equal(a.mass_angles, b.mass_angles)
    assert np.array_equal(a.measured_mass_angles, b.measured_mass_angles)
    assert not np.array_equal(a.measured_mass_angles, c.measured_mass_angles)


def test_quantised_encoder_makes_the_loop_sensitive(single_mass):
    """Why the default sensors are compared by records: the reference path itself is
    sensitive to the last bit once the encoder is quantised, and not without it."""
    ctrl = flexarm.build_controller(single_mass, "nominal")
    arm = single_mass.with_tip_mass(0.054)
    nudged = single_mass.with_tip_mass(0.054 * (1 + 1e-14))
    quantised = Sensors()
    a = flexarm.simulate(arm, ctrl, seed=3, sensors=quantised)
    b = flexarm.simulate(nudged, ctrl, seed=3, sensors=quantised)
    assert np.max(np.abs(a.mass_angles - b.mass_angles)) > 1e-6
    a = flexarm.simulate(arm, ctrl, seed=3, sensors=ANALOG)
    b = flexarm.simulate(nudged, ctrl, seed=3, sensors=ANALOG)
    assert np.max(np.abs(a.mass_angles - b.mass_angles)) < 1e-12


@pytest.mark.parametrize("arm_name, kind, payload", [("single-mass", "adaptive", 0.142),
                                                      ("two-mass", "adaptive", 0.133)])
def test_default_sensors_give_the_same_run_record(arm_name, kind, payload):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, kind)
    ref, com = _both(nominal.with_tip_mass(payload), ctrl, seed=0)
    a = run_record(ref, experiment="x", figure=None, controller=kind)
    b = run_record(com, experiment="x", figure=None, controller=kind)
    assert a["stable"] == b["stable"]
    assert_allclose(b["payload_estimate_kg"], a["payload_estimate_kg"], rtol=0.01)
    assert_allclose(b["rms_tip_error_rad"], a["rms_tip_error_rad"], rtol=0.1)
    assert_allclose(b["max_tip_error_rad"], a["max_tip_error_rad"], rtol=0.1)


def test_unsupported_controller_falls_back_to_the_reference(single_mass):
    class Hold:
        period = 0.003

        def reset(self):
            pass

        def step(self, t, motor, masses):
            return 0.5 * (0.01 - motor)

    with pytest.raises(CompiledPathUnsupported, match="controller"):
        simulate_compiled(single_mass, Hold(), duration=0.3, fallback=False)
    ref = flexarm.simulate(single_mass, Hold(), duration=0.3, seed=2)
    com = simulate_compiled(single_mass, Hold(), duration=0.3, seed=2)
    assert np.array_equal(ref.mass_angles, com.mass_angles)


def test_a_run_the_guard_acts_on_is_left_to_the_reference(single_mass):
    """A loop driven to non-finite values: the controller's guard (flexarm.control.guard)
    would hold values and fall back to rest; the kernels do not transcribe that, so they
    stop and the reference path runs the whole run."""
    unlimited = single_mass.with_motor(dataclasses.replace(single_mass.motor, current_limit=1e300))
    ctrl = flexarm.build_controller(unlimited, "nominal")
    ctrl._nominal_mass = 1e250          # an absurd tip-loop gain, and no current limit
    with pytest.raises(CompiledPathUnsupported, match="exact domain"):
        simulate_compiled(unlimited, ctrl, duration=0.5, sensors=Sensors.ideal(), fallback=False)
    ref = flexarm.simulate(unlimited, ctrl, duration=0.5, sensors=Sensors.ideal())
    com = simulate_compiled(unlimited, ctrl, duration=0.5, sensors=Sensors.ideal())
    assert np.array_equal(ref.current_command, com.current_command, equal_nan=True)
    assert np.all(np.isfinite(com.current_command))


def test_plant_kernel_matches_plant_advance_through_stick_slip(two_mass):
    from flexarm.sim.compiled import _advance, _work

    arm = two_mass.with_tip_mass(0.133)
    plant = Plant(arm)
    tables = plant_tables(plant, 0.003)
    rng = np.random.default_rng(1)
    currents = np.repeat(rng.uniform(-1.5, 1.5, 60), 8) * (rng.random(480) > 0.3)
    state = plant.initial_state(0.0)
    events = []
    x = np.zeros(2 * arm.n + 2)
    regime = np.zeros(2, dtype=np.int64)
    buffer, count = np.zeros((10_000, 2)), np.zeros(1, dtype=np.int64)
    work = _work(x.size)
    for k, current in enumerate(currents):
        plant.advance(state, current, 0.003, events, k * 0.003)
        assert _advance(tables, x, regime, current, k * 0.003, buffer, count, work)
        assert_allclose(x, state.x, rtol=0, atol=1e-9)
        assert (regime[0], regime[1]) == (state.mode, state.direction)
    assert count[0] == len(events) > 20
    assert_allclose(buffer[:count[0], 0], [t for t, _ in events], rtol=0, atol=1e-12)


def test_event_root_finder_agrees_with_numpy_roots():
    """The kernel's root finder (derivative chain + safeguarded Newton) against the
    reference's ``numpy.roots`` on random quartics with roots in the step."""
    rng = np.random.default_rng(4)
    h = 2.5e-4
    checked = 0
    for _ in range(3000):
        roots = rng.uniform(-0.5 * h, 1.5 * h, 4)
        poly = np.poly(roots)[::-1] * rng.uniform(-3, 3)  # ascending coefficients
        if rng.random() < 0.3:
            poly[4] = 0.0  # cubic
        expected = Plant._first_root(poly, h)
        got = _first_root(poly, h)
        if expected is None:
            assert got == -1.0
        else:
            assert got == pytest.approx(expected, abs=1e-9 * h)
            checked += 1
    assert checked > 1500
    assert _first_root(np.zeros(5), h) == -1.0  # numpy.roots gives no root for zero
