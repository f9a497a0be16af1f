"""Issue 12: stiff, many-lump beams integrated with exact step maps between friction
events (:mod:`flexarm.sim.plant`, ``Plant(exact=...)``).

Stated accuracy: against the order-4 Taylor steps bounded by the fastest mode (the
path the paper's arms keep), the same friction events to 1e-8 s and the same trajectory
to 1e-8 rad (measured: 5e-10 s and 2e-12 rad at 10 lumps over 3 s, 5e-10 s and 4e-11 rad
at 40 lumps over 1.4 s); against the zero-order-hold solution of a frictionless 100-lump
arm (scipy's matrix exponential) 1e-9 rad.
"""

import dataclasses
import functools
import importlib

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose, assert_array_equal

import flexarm
import flexarm.sim.plant as plant_module
from flexarm.errors import SimulationError
from flexarm.sim import Sensors
from flexarm.sim.plant import SLIP, STICK, Plant, PlantState
from plant_runs import EXAMPLE, Schedule, assert_same_run, example_beam_file, run_with_tables


@pytest.fixture(scope="module")
def beams(tmp_path_factory):
    """The example beam in 40 and 100 lumps (the file's 10 lumps under key 10)."""
    folder = tmp_path_factory.mktemp("beams")
    arms = {lumps: flexarm.load_arm(example_beam_file(folder, lumps)) for lumps in (40, 100)}
    arms[10] = flexarm.load_arm(EXAMPLE)
    return arms


def test_only_stiff_arms_take_the_exact_path(beams):
    """The paper's arms (12 Taylor steps of 0.25 ms per 3 ms sample) and a mildly stiff
    one (16 Taylor steps of 0.05/ρ) keep the Taylor steps; an arm whose Taylor steps
    would outnumber the exact ones (0.05/ρ below max_step/8) gets 96 exact steps (8 per
    0.25 ms) and halvings down to ρ·h ≤ 0.05 for its events. Asked for, exact steps are
    never more than the Taylor ones."""
    from flexarm.model.geometry import lumped_distributed_beam
    from flexarm.model.presets import paper_motor

    for name in ("single-mass", "two-mass"):
        plant = Plant(flexarm.load_arm(name))
        assert not plant.stiff and not plant.exact
        tables = plant.tables(0.003)
        assert not tables.exact and tables.steps == 12 and tables.levels == 0
    beam, _ = lumped_distributed_beam(1.0, 2.3625, 0.1, 0.054, 3)
    chain = flexarm.Arm("3-lump chain", beam, paper_motor())
    plant = Plant(chain)
    assert not plant.stiff and not plant.exact and plant.tables(0.003).steps == 16
    tables = Plant(chain, exact=True).tables(0.003)
    assert tables.exact and tables.steps == 16 and tables.levels == 0
    for lumps, levels in ((10, 1), (40, 5), (100, 8)):
        plant = Plant(beams[lumps])
        assert plant.stiff and plant.exact
        tables = plant.tables(0.003)
        assert tables.exact and tables.steps == 96 and tables.levels == levels
        assert plant.spectral_radius * tables.h / 2**levels <= 0.05
        assert plant.spectral_radius * tables.h / 2**(levels - 1) > 0.05
    assert Plant(beams[10], exact=False).tables(0.003).steps == 147
    with pytest.raises(SimulationError, match="exact: expected None, True or False, got 'yes'"):
        Plant(beams[10], exact="yes")


def _frictionless(arm):
    motor = dataclasses.replace(arm.motor, coulomb_friction=0.0, static_friction=None,
                                current_limit=1e6)
    return arm.with_motor(motor)


@pytest.mark.parametrize("lumps, tolerance", [(10, 1e-12), (40, 1e-9), (100, 2e-8)])
def test_frictionless_beam_matches_the_matrix_exponential(beams, lumps, tolerance):
    """Without friction the plant is linear: the run must be the zero-order-hold solution
    ``x_{k+1} = e^{F T} x_k + Γ u_k`` (scipy's matrix exponential of the whole 3 ms
    sample, independent of the step maps), through the velocity reversals the kernels
    still treat as events; and the tables' interval map is that exponential. Measured:
    8e-14, 2.2e-10, 7.5e-9 rad at 10, 40, 100 lumps; the same reference computed with
    ten exponentials of 0.3 ms per sample differs from this one by 3e-13, 2.3e-10,
    3.0e-9 rad (rounding, grown through the rigid mode); the Taylor steps: 3.9e-11,
    1.1e-10, 3.1e-9 rad."""
    arm = _frictionless(beams[lumps])
    plant = Plant(arm)
    f, g = plant.linear_matrices()
    size = f.shape[0]
    big = np.zeros((size + 1, size + 1))
    big[:size, :size], big[:size, size] = f, g
    e = scipy.linalg.expm(big * 0.003)
    phi, gamma = e[:size, :size], e[:size, size]
    assert_allclose(plant.tables(0.003).p_slip.T, phi, atol=1e-12 * np.abs(phi).max(), rtol=0)
    rng = np.random.default_rng(4)
    currents = np.repeat(rng.uniform(-0.5, 0.5, 40), 5)   # 200 samples, 0.6 s
    result = flexarm.simulate(arm, Schedule(currents), duration=0.597, sensors=Sensors.ideal())
    assert len(result.events) > 5                          # the motor turns back and forth
    x = np.zeros(size)
    states = [x]
    for u in np.concatenate([[0.0], currents[:-1]])[:-1]:
        x = phi @ x + gamma * u
        states.append(x)
    exact = np.array(states)
    assert_allclose(result.motor_angle, exact[:, 0], atol=tolerance, rtol=0)
    assert_allclose(result.mass_angles, exact[:, 2:2 + arm.n], atol=tolerance, rtol=0)


@pytest.mark.parametrize("lumps, duration", [(10, 3.0), (40, 1.4)])
def test_exact_steps_give_the_taylor_steps_run(beams, lumps, duration, monkeypatch):
    """The nominal run (0.9 s move, then the motor sticking and slipping at rest; ideal
    sensors) with the exact step maps and with the Taylor steps bounded by 0.05/ρ: the
    same friction events to 1e-8 s and trajectory to 1e-8 rad. The comparison sees an
    interval map off by 1e-6 in its input column."""
    arm = beams[lumps]
    taylor = run_with_tables(monkeypatch, arm, duration, exact=False)
    exact = run_with_tables(monkeypatch, arm, duration, exact=True)
    assert_same_run(exact, taylor, 1e-8, 20, rtol=0)
    wrong = run_with_tables(monkeypatch, arm, duration, exact=True,
                            q_slip=Plant(arm).tables(0.003).q_slip * (1 + 1e-6))
    with pytest.raises(AssertionError):
        assert_same_run(wrong, taylor, 1e-8, 20, rtol=0)


def test_exact_steps_on_a_paper_arm_give_its_taylor_steps_run(monkeypatch):
    """``exact=True`` on the two-mass arm (12 exact steps of 0.25 ms, no halving: ρ·h ≤
    0.05 already), an adaptive run with friction events at 142 g: the Taylor run's events
    (measured: to 1.1e-8 s), trajectory (1.2e-10 rad) and estimate (3e-12 kg)."""
    simulate = importlib.import_module("flexarm.sim.simulate")  # the module
    arm = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(arm, "adaptive")
    runs = []
    for exact in (False, True):
        with monkeypatch.context() as patch:
            patch.setattr(simulate, "Plant", functools.partial(Plant, exact=exact))
            runs.append(flexarm.simulate(arm.with_tip_mass(0.142), ctrl, seed=3,
                                         sensors=Sensors.ideal()))
    taylor, exact = runs
    assert Plant(arm, exact=True).tables(0.003).steps == 12
    assert_same_run(exact, taylor, 1e-9, 50, event_tolerance=1e-7, rtol=0)
    assert abs(exact.payload_estimate - taylor.payload_estimate) < 1e-10


def _ringing_slip(arm, frequency):
    """A motor slipping forward at 0.3 mrad/s while the plant's mode nearest
    ``frequency`` [rad/s] swings its velocity by ±1 mrad/s: the velocity first reaches
    zero within a period of that mode."""
    f = Plant(arm, exact=False).linear_matrices()[0]
    lam, vectors = np.linalg.eig(f)
    j = int(np.argmin(np.abs(lam.imag - frequency)))
    x = 1e-3 * (vectors[:, j] / vectors[1, j]).real
    x[1] += 3e-4
    return x


def _events(plant, x, regime, current, **changes):
    """The friction events of one 3 ms sample from ``x`` in ``regime`` (mode, direction),
    the plant's tables changed by ``changes``."""
    tables = plant.tables(0.003)
    plant._tables[0.003] = tables._replace(**changes)
    events = []
    plant.advance(PlantState(x.copy(), *regime), current, 0.003, events=events)
    plant._tables[0.003] = tables
    return events


def test_velocity_dips_between_check_points_are_not_missed(beams, monkeypatch):
    """Check points 0.25 ms apart (one exact step per ``max_step``) and a motor velocity
    swinging at 20.8 krad/s (a period of 0.30 ms) about a slow forward slip: the velocity
    reaches zero at 90 µs and is positive again before the first check point. The
    curvature margin (:func:`flexarm.sim.plant._curvature`) finds that stop, as the
    Taylor steps do; without it (``bend_scale = 0``) it is missed and found 0.3 ms late."""
    arm = beams[40]
    monkeypatch.setattr(plant_module, "EXACT_CHECKS", 1)
    exact, taylor = Plant(arm), Plant(arm, exact=False)
    assert exact.tables(0.003).steps == 12
    x = _ringing_slip(arm, 2.08e4)
    current = exact._cf / exact._k                  # the motor torque balances friction
    reference = _events(taylor, x, (SLIP, 1), current)
    assert [kind for _, kind in reference] == ["stick", "slip+"]
    assert 8e-5 < reference[0][0] < 1e-4
    found = _events(exact, x, (SLIP, 1), current)
    assert [kind for _, kind in found] == ["stick", "slip+"]
    assert_allclose([t for t, _ in found], [t for t, _ in reference], atol=1e-10, rtol=0)
    missed = _events(exact, x, (SLIP, 1), current, bend_scale=0.0)
    assert missed[0][0] > reference[0][0] + 2e-4


def test_torque_bursts_between_check_points_are_not_missed(beams, monkeypatch):
    """The stuck motor's drive torque 0.7 mN·m below break-away, the clamped beam ringing
    at 37.7 krad/s (a period of 0.17 ms) with ±1 mN·m of torque from zero: the torque
    first exceeds break-away 104 µs in, and is back below it before the first check point
    (0.25 ms). With the curvature margin the motor breaks loose then, as with the Taylor
    steps (to 1e-10 s); without it no event is found in the whole 3 ms sample."""
    arm = beams[40]
    monkeypatch.setattr(plant_module, "EXACT_CHECKS", 1)
    exact, taylor = Plant(arm), Plant(arm, exact=False)
    clamped, drive = taylor._f[STICK][2:, 2:], taylor._drive
    lam, vectors = np.linalg.eig(clamped)
    j = int(np.argmin(np.abs(lam.imag - 1.5 * np.pi / 125e-6)))
    x = np.zeros(arm.n * 2 + 2)
    x[2:] = 1e-3 * (1j * vectors[:, j] / (drive[2:] @ vectors[:, j])).real   # τ = −sin
    current = (exact._cs - 0.7e-3) / exact._k
    reference = _events(taylor, x, (STICK, 0), current)
    assert [kind for _, kind in reference[:2]] == ["slip+", "stick"]
    assert 1e-4 < reference[0][0] < 1.1e-4
    found = _events(exact, x, (STICK, 0), current)
    assert [kind for _, kind in found] == [kind for _, kind in reference]
    assert_allclose([t for t, _ in found], [t for t, _ in reference], atol=1e-10, rtol=0)
    assert _events(exact, x, (STICK, 0), current, bend_scale=0.0) == []


def _curvature(plant, x, regime, current):
    from flexarm.sim.plant_interval import _curvature, work_arrays
    return _curvature(plant.tables(0.003), x, np.array(regime, dtype=np.int64), current,
                      work_arrays(x.size))


def test_curvature_bound_holds_and_is_not_loose(beams):
    """The bound on ``|f''|`` (motor velocity while slipping, drive torque while stuck)
    from random states of the 40-lump beam: at least the largest ``|f''|`` over the
    next 3 ms (sampled every 0.1 µs, exact maps), at most 20 times it."""
    plant = Plant(beams[40])
    f_stick, f_slip = plant._f
    size = f_slip.shape[0]
    rng = np.random.default_rng(7)
    for trial in range(4):
        x = rng.normal(size=size) * np.concatenate([[1e-2, 1.0], np.full(size - 2, 1e-4)])
        slipping = trial % 2 == 0
        current = rng.uniform(-1, 1)
        if slipping:
            f, row = f_slip, np.eye(size)[1]
            z = f @ x
            z[1] += (plant._k * current - plant._cf) / plant._j
        else:
            x[1] = 0.0
            f, row = f_stick, plant._drive
            z = f @ x
        step = scipy.linalg.expm(f * 1e-7)
        second = row @ f                   # f'' = r F z(t), z' = F z
        largest = 0.0
        for _ in range(30000):
            largest = max(largest, abs(second @ z))
            z = step @ z
        bound = _curvature(plant, x, (SLIP, 1) if slipping else (STICK, 0), current)
        assert largest <= bound <= 20 * largest


def test_motor_really_sticks_on_a_100_lump_beam(beams):
    """The motor held by friction while the 100-lump beam rings (no current): stuck at
    every sample, its angle and velocity exactly unchanged (no creep), no event, and the
    beam the clamped beam's exact solution to 1e-9 rad."""
    arm = beams[100]
    n = arm.n
    plant = Plant(arm)
    deflection = 2e-4 * np.linspace(0.01, 1.0, n) ** 2
    state = plant.initial_state(0.0, mass_angles=deflection)
    assert abs(plant.drive_torque(state.x, 0.0)) < 0.5 * arm.motor.breakaway_torque
    events = []
    for _ in range(30):
        plant.advance(state, 0.0, 0.003, events=events)
        assert state.mode == STICK and state.x[0] == 0.0 and state.x[1] == 0.0
    assert events == []
    clamped = plant._f[STICK][2:, 2:]
    exact = scipy.linalg.expm(clamped * 0.09) @ np.concatenate([deflection, np.zeros(n)])
    assert_allclose(state.x[2:], exact, atol=1e-9, rtol=0)


def test_100_lump_closed_loop_run_is_reproducible_and_sticks(beams):
    """The nominal 100-lump run (default sensors, seeded): bit-identical run to run (the
    tables rebuilt), and over a sample interval the motor is stuck at both ends of, with
    no friction event, its angle does not change by a bit."""
    arm = beams[100]
    ctrl = flexarm.build_controller(arm, "nominal")
    runs = [flexarm.simulate(arm, ctrl, duration=5.9, seed=5) for _ in range(2)]
    a, b = runs
    assert_array_equal(a.mass_angles, b.mass_angles)
    assert_array_equal(a.motor_angle, b.motor_angle)
    assert a.events == b.events and len(a.events) > 20
    times = np.array([t for t, _ in a.events])
    eventful = np.zeros(a.t.size - 1, dtype=bool)
    eventful[np.searchsorted(a.t, times, side="right") - 1] = True
    stuck = a.stuck[1:] & a.stuck[:-1] & ~eventful
    assert stuck.sum() > 20                    # 46 such intervals in this run
    assert_array_equal(a.motor_angle[1:][stuck], a.motor_angle[:-1][stuck])
