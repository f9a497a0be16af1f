"""One implementation of the closed loop (issue 10).

``ctrl.step()`` and :func:`flexarm.simulate` run the same compiled kernels, so a
controller fed, sample by sample, what the simulator's sensors measured must return
exactly (bit for bit) the currents the simulation applied — for every scheme, with
faults, with the pause for retuning. A user's controller (any object with ``period``,
``reset()``, ``step()``) runs in a Python loop around the same plant, sensor and fault
kernels, and a thin wrapper around a flexarm controller gives the very run of the
compiled loop. The plant's two integration paths (composed intervals, step by step) and
its event root finder are checked against each other and against ``numpy.roots``; the
trajectories themselves are checked against an independent plant in
``test_independent_plant.py`` and against exact solutions in ``test_plant.py``.
"""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
from flexarm.control.controller import Controller
from flexarm.sim.faults import NoiseBurst, PayloadChange, SampleJitter, SensorDropout, StuckSensor
from flexarm.sim.plant import Plant, advance, advance_by, first_root, work_arrays
from flexarm.sim.sensors import Sensors

CASES = [
    ("single-mass", "nominal", 0.054, {}),
    ("single-mass", "adaptive", 0.142, {}),                                  # (19)
    ("single-mass", "adaptive", 0.020, {"estimator": "acceleration"}),       # (18)
    ("single-mass", "adaptive", 0.100, {"estimator": "intermediate"}),
    ("two-mass", "nominal", 0.133, {}),
    ("two-mass", "adaptive", 0.133, {}),                                     # (18), poles
    ("two-mass", "adaptive", 0.090, {"retune": "law"}),                      # (35)-(36)
    ("two-mass", "adaptive", 0.160, {"estimator": "double-integration"}),    # (19)
]


def _replay(ctrl, result):
    """``ctrl.step()`` fed what the simulation's controller read, sample by sample."""
    ctrl.reset()
    clock = np.arange(result.t.size) * result.period
    return np.array([ctrl.step(clock[k], result.measured_motor_angle[k],
                               result.measured_mass_angles[k]) for k in range(clock.size)])


@pytest.mark.parametrize("arm_name, kind, payload, options", CASES)
def test_step_is_the_code_the_simulation_runs(arm_name, kind, payload, options):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, kind, **options)
    result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=2)
    estimate, events = result.payload_estimate, result.controller_events
    assert_array_equal(_replay(ctrl, result), result.current_command)
    assert ctrl.payload_estimate == estimate
    assert tuple(tuple(e) for e in ctrl.events) == events
    if kind == "adaptive":
        # the minimum-phase scheme refines its estimate; the general scheme's four phases
        # fit the motor's friction at the switch (the event just before the release's)
        kinds = [e[1] for e in events if e[1] != "friction-estimated"]
        assert kinds[0] == "estimate-released" and set(kinds[1:]) <= {"estimate-refined"}
        if arm_name == "two-mass":
            assert [e[1] for e in events][0] == "friction-estimated"
        assert estimate == pytest.approx(payload, rel=0.15)


def test_the_replay_check_can_fail(single_mass):
    """A 1 µrad offset on the encoder moves the currents: the bit-for-bit equality above
    is a real check."""
    ctrl = flexarm.build_controller(single_mass, "adaptive")
    result = flexarm.simulate(single_mass.with_tip_mass(0.142), ctrl, seed=2)
    ctrl.reset()
    replay = [ctrl.step(k * result.period, result.measured_motor_angle[k] + 1e-6,
                        result.measured_mass_angles[k]) for k in range(result.t.size)]
    assert np.max(np.abs(np.array(replay) - result.current_command)) > 1e-5


@pytest.mark.parametrize("faults", [
    (SensorDropout("tip", 0.5, 0.2),),
    (SensorDropout("motor", 0.5, 0.2),),
    (NoiseBurst("masses", 0.2, 0.1, 2e-3), StuckSensor("tip", 0.6, 0.05)),
], ids=["tip-dropout", "encoder-dropout", "burst-and-stuck"])
def test_faults_run_inside_the_loop_and_step_agrees(two_mass, faults):
    ctrl = flexarm.build_controller(two_mass, "adaptive")
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), ctrl, seed=1, faults=faults)
    seen = np.abs(np.nan_to_num(result.measured_mass_angles, nan=1.0) - result.mass_angles)
    seen = max(seen.max(), np.abs(np.nan_to_num(result.measured_motor_angle, nan=1.0)
                                  - result.motor_angle).max())
    assert seen > 1e-3                   # the fault acted (default noise: 0.1 mrad)
    assert_array_equal(_replay(ctrl, result), result.current_command)
    assert np.all(np.isfinite(result.current_command))
    assert np.all(np.abs(result.current_command) <= two_mass.motor.current_limit)


class _Wrapper:
    """A Python object around a flexarm controller: not a ``Controller``, so the
    simulator runs its Python loop."""

    def __init__(self, inner):
        self.inner = inner
        self.period = inner.period
        self.horizon = inner.horizon

    def reset(self):
        self.inner.reset()

    def step(self, t, motor_angle, mass_angles):
        return self.inner.step(t, motor_angle, mass_angles)

    def signals(self):
        return self.inner.signals()

    @property
    def payload_estimate(self):
        return self.inner.payload_estimate

    @property
    def events(self):
        return self.inner.events


@pytest.mark.parametrize("faults", [(), (SampleJitter(0.2), PayloadChange(0.09, 0.8))],
                         ids=["clean", "jitter-and-payload-change"])
def test_python_loop_and_compiled_loop_give_the_same_run(two_mass, faults):
    arm = two_mass.with_tip_mass(0.133)
    ctrl = flexarm.build_controller(two_mass, "adaptive")
    compiled = flexarm.simulate(arm, ctrl, seed=4, faults=faults)
    python = flexarm.simulate(arm, _Wrapper(flexarm.build_controller(two_mass, "adaptive")),
                              seed=4, faults=faults)
    for name in ("t", "motor_angle", "mass_angles", "measured_mass_angles", "current",
                 "current_command", "stuck"):
        assert_array_equal(getattr(python, name), getattr(compiled, name), err_msg=name)
    assert list(python.signals) == list(compiled.signals)
    for name in compiled.signals:
        assert_array_equal(python.signals[name], compiled.signals[name])
    assert python.events == compiled.events and len(compiled.events) > 20
    assert python.controller_events == compiled.controller_events
    assert python.payload_estimate == compiled.payload_estimate


def test_a_users_own_controller_runs_in_the_python_loop(single_mass):
    """A PD on the motor angle written here: holds the motor at 0.1 rad; the run obeys the
    one-sample delay and the amplifier's limit."""

    class MotorPD:
        period = 0.003

        def reset(self):
            self.previous = None

        def step(self, t, motor_angle, mass_angles):
            velocity = 0.0 if self.previous is None else (motor_angle - self.previous) / self.period
            self.previous = motor_angle
            return 40.0 * (0.1 - motor_angle) - 1.0 * velocity

    assert not isinstance(MotorPD(), Controller)
    result = flexarm.simulate(single_mass, MotorPD(), duration=3.0, sensors=Sensors.ideal())
    assert result.current[0] == 0.0                                     # nothing computed yet
    assert_array_equal(result.current[1:],
                       np.clip(result.current_command[:-1], -3.0, 3.0))  # one sample later
    assert result.motor_angle[-1] == pytest.approx(0.1, abs=2e-3)        # Coulomb dead band
    assert result.signals == {} and result.payload_estimate is None


def test_same_seed_gives_bit_identical_runs(single_mass):
    ctrl = flexarm.build_controller(single_mass, "adaptive")
    a = flexarm.simulate(single_mass.with_tip_mass(0.1), ctrl, seed=7)
    b = flexarm.simulate(single_mass.with_tip_mass(0.1), ctrl, seed=7)
    c = flexarm.simulate(single_mass.with_tip_mass(0.1), ctrl, seed=8)
    assert np.array_equal(a.mass_angles, b.mass_angles)
    assert np.array_equal(a.measured_mass_angles, b.measured_mass_angles)
    assert not np.array_equal(a.measured_mass_angles, c.measured_mass_angles)


def test_quantised_encoder_makes_the_loop_sensitive(single_mass):
    """Why runs with the default (quantised) encoder are compared by records, never by
    trajectories: a 1e-14 change of the tip mass moves the run by more than 1 µrad, and
    by less than 1e-12 rad with an analog encoder."""
    ctrl = flexarm.build_controller(single_mass, "nominal")
    arm = single_mass.with_tip_mass(0.054)
    nudged = single_mass.with_tip_mass(0.054 * (1 + 1e-14))
    a = flexarm.simulate(arm, ctrl, seed=3)
    b = flexarm.simulate(nudged, ctrl, seed=3)
    assert np.max(np.abs(a.mass_angles - b.mass_angles)) > 1e-6
    analog = Sensors(motor_resolution=0.0, motor_noise=2e-5, mass_noise=1e-4)
    a = flexarm.simulate(arm, ctrl, seed=3, sensors=analog)
    b = flexarm.simulate(nudged, ctrl, seed=3, sensors=analog)
    assert np.max(np.abs(a.mass_angles - b.mass_angles)) < 1e-12


# --------------------------------------------------------------------------- the plant
def test_composed_intervals_match_step_by_step_integration(two_mass):
    """``advance`` (one affine map per quiet interval) against ``advance_by`` (every step
    from its Taylor polynomial, events located), through stick and slip."""
    arm = two_mass.with_tip_mass(0.133)
    plant = Plant(arm)
    tables = plant.tables(0.003)
    assert tables.composed
    rng = np.random.default_rng(1)
    currents = np.repeat(rng.uniform(-1.5, 1.5, 60), 8) * (rng.random(480) > 0.3)
    size = 2 * arm.n + 2
    x1, x2 = np.zeros(size), np.zeros(size)
    r1, r2 = np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
    e1, e2 = np.zeros((10_000, 2)), np.zeros((10_000, 2))
    c1, c2 = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
    work = work_arrays(size)
    for k, current in enumerate(currents):
        assert advance(tables, x1, r1, current, k * 0.003, e1, c1, work)
        assert advance_by(tables, x2, r2, current, 0.003, k * 0.003, e2, c2, work)
        assert_allclose(x1, x2, rtol=0, atol=1e-9)
        assert (r1[0], r1[1]) == (r2[0], r2[1])
    assert c1[0] == c2[0] > 20
    assert_allclose(e1[:c1[0]], e2[:c2[0]], rtol=0, atol=1e-12)


def _numpy_first_root(poly, h):
    """The smallest root in [0, h] by ``numpy.roots`` (roots within 1e-9 h before 0
    count as 0), or None."""
    roots = np.roots(poly[::-1])
    real = roots[np.abs(roots.imag) <= 1e-9 * (1.0 + np.abs(roots.real))].real
    real = real[(real > -1e-9 * h) & (real <= h * (1 + 1e-12))]
    return max(float(real.min()), 0.0) if real.size else None


def test_event_root_finder_agrees_with_numpy_roots():
    rng = np.random.default_rng(4)
    h = 2.5e-4
    checked = 0
    for _ in range(3000):
        roots = rng.uniform(-0.5 * h, 1.5 * h, 4)
        poly = np.poly(roots)[::-1] * rng.uniform(-3, 3)  # ascending coefficients
        if rng.random() < 0.3:
            poly[4] = 0.0  # cubic
        expected = _numpy_first_root(poly, h)
        got = first_root(poly, h)
        if expected is None:
            assert got == -1.0
        else:
            assert got == pytest.approx(expected, abs=1e-9 * h)
            checked += 1
    assert checked > 1500
    assert first_root(np.zeros(5), h) == -1.0  # numpy.roots gives no root for zero


# --------------------------------------------------------------------------- plain Python
@pytest.mark.slow
def test_numba_disable_jit_runs_the_same_code_as_plain_python(tmp_path):
    """``NUMBA_DISABLE_JIT=1``: every block runs as the Python it is written in, with the
    same results to rounding."""
    script = textwrap.dedent("""
        import sys, numpy as np, flexarm
        arm = flexarm.load_arm("two-mass")
        ctrl = flexarm.build_controller(arm, "adaptive")
        r = flexarm.simulate(arm.with_tip_mass(0.133), ctrl, seed=1, duration=0.9,
                             sensors=flexarm.Sensors(motor_resolution=0.0))
        np.save(sys.argv[1], np.column_stack([r.motor_angle, r.mass_angles, r.current_command]))
        print(r.payload_estimate)
    """)
    outputs = []
    for disable in ("1", "0"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable)
        path = tmp_path / f"run{disable}.npy"
        done = subprocess.run([sys.executable, "-c", script, str(path)], env=env,
                              capture_output=True, text=True, timeout=900, check=True)
        outputs.append((np.load(path), float(done.stdout)))
    (plain, plain_estimate), (compiled, compiled_estimate) = outputs
    assert_allclose(plain, compiled, rtol=0, atol=1e-9)
    assert plain_estimate == pytest.approx(compiled_estimate, rel=1e-12)


def test_the_kernel_cache_is_keyed_by_every_source_of_the_package(tmp_path):
    """numba keys a cached function by its own file; a block inlined or called from
    another file would go stale after an edit. flexarm's kernels carry the hash of the
    whole package instead, which any edit of any module changes."""
    import shutil

    from flexarm import jit
    from flexarm.control.general import general_step
    from flexarm.control.minimum_phase import minimum_phase_step

    for kernel in (minimum_phase_step, general_step):
        assert kernel._cache._impl.locator.get_source_stamp() == jit._STAMP
    copy = tmp_path / "flexarm"
    shutil.copytree(jit._PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = jit._stamp(str(copy))
    assert jit._stamp(str(copy)) == before and len(before) == 64
    guard = copy / "control" / "guard.py"
    guard.write_text(guard.read_text() + "\n# an edit\n")
    assert jit._stamp(str(copy)) != before


@pytest.mark.parametrize("arm_name", ["single-mass", "two-mass"])
def test_a_copied_or_pickled_controller_keeps_its_blocks_on_its_arrays(arm_name):
    """Copies (``copy.deepcopy``, pickling for a worker process) would leave the blocks
    with copies of their views; the controller points them back at its arrays."""
    import copy
    import pickle

    arm = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(arm, "adaptive")
    heavy = arm.with_tip_mass(0.133)
    expected = flexarm.simulate(heavy, ctrl, seed=5)
    for twin in (copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
        result = flexarm.simulate(heavy, twin, seed=5)
        assert_array_equal(result.current_command, expected.current_command)
        assert twin.estimator.estimate == twin.payload_estimate == expected.payload_estimate
        assert twin.guard.bad_samples == 0 and np.shares_memory(twin.guard.state, twin.state_array)
