"""Phase 2's rest test (:mod:`flexarm.adapt.rest_test`) on measured angles made without it.

The beam's motion is integrated from its continuous equations (the beam's rows of
``Arm.plant_matrices``: ``x' = F[2:, 2:] x + F[2:, 0] θm(t) + F[2:, 1] θm'(t)``,
``x = (Θ, Θ')``) by ``scipy.integrate.solve_ivp`` at rtol 1e-10 for a motor angle ``θm(t)``
chosen here (held, swinging), never through ``Arm.beam_transition`` (the code's own
discretisation). The mass angles measured are that motion plus calibration offsets of
±2 mrad and seeded Gaussian noise. The test is fed one sample at a time through its
kernels, with a verdict at every sample, as the controller does (control/general.py).

Arms: the two-mass arm carrying 54, 133 and 162 g at the tip (first clamped mode 6.0,
3.9, 3.6 rad/s; second 40, 39, 39 rad/s; undamped), sampled every 3 ms. Tolerances: the
controller's for the paper's 200 mrad move, position 2 % (4 mrad), ring 0.75 %
(1.5 mrad), confidence 2.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexarm
from flexarm.adapt import rest_test
from flexarm.adapt.rest_test import (AT_REST, MIN_SAMPLES, MOVING, NOT_YET, PERSISTENCE, RestTest,
                                     rest_check, rest_record, rest_restart)
from flexarm.errors import DesignError

PERIOD = 0.003                  # sample period [s]
MOVE = 0.2                      # the paper's move [rad]
POSITION = 0.02 * MOVE          # position tolerance, 4 mrad
RING = 0.0075 * MOVE            # ring tolerance, 1.5 mrad
CONFIDENCE = 2.0
REST = 0.1                      # the rest position [rad]
OFFSETS = np.array([2e-3, -2e-3])   # the mass sensors' calibration offsets [rad]
MASSES = (0.054, 0.133, 0.162)  # tip masses [kg]
PHASES = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)

#: Bound [s] on the first AT_REST of an arm at rest, by sensor noise [rad]. Measured
#: (3 masses × 8 seeds, 2026-12-22): 0.19–0.34 s at 0.1 mrad, 0.39–0.75 s at 1 mrad,
#: 0.65–1.05 s at 3 mrad (the slower the heavier the payload); margin ≥ 1.3×.
RECOGNISED = {1e-4: 0.5, 1e-3: 1.0, 3e-3: 1.5}


@functools.lru_cache(maxsize=None)
def _arm(tip_mass):
    return flexarm.load_arm("two-mass").with_tip_mass(tip_mass)


def _modes(arm):
    """Clamped frequencies [rad/s] and mode shapes (columns, 1 at the tip), ascending."""
    a, _ = arm.beam_matrices()
    values, vectors = np.linalg.eig(-a)
    order = np.argsort(values.real)
    shapes = vectors[:, order].real
    return np.sqrt(values.real[order]), shapes / shapes[-1]


def _times(duration):
    return np.arange(int(round(duration / PERIOD)) + 1) * PERIOD


def _integrate(arm, x0, duration, motor=lambda t: REST, rate=lambda t: 0.0):
    """Sample times and mass angles ``Θ(t_k)`` (rows) of the beam driven by ``motor(t)``
    (rate ``rate(t)``) from ``x0 = (Θ, Θ')``."""
    f, _ = arm.plant_matrices()
    beam, angle, speed = f[2:, 2:], f[2:, 0], f[2:, 1]
    times = _times(duration)
    solution = solve_ivp(lambda t, x: beam @ x + angle * motor(t) + speed * rate(t),
                         (0.0, times[-1]), np.asarray(x0, dtype=float), t_eval=times,
                         method="DOP853", rtol=1e-10, atol=1e-13)
    assert solution.success, solution.message
    return times, solution.y[:arm.n].T


def _held(arm, angle, duration):
    """The motor held at ``angle``, the beam at rest on it."""
    n = arm.n
    times, theta = _integrate(arm, np.r_[np.full(n, angle), np.zeros(n)], duration,
                              motor=lambda t: angle)
    return times, np.full(times.size, angle), theta


def _ringing(arm, mode, amplitude, phase, duration):
    """The motor held at ``REST``, clamped ``mode`` ringing with ``amplitude`` at the tip:
    ``Θ = REST + amplitude·v cos(ωt + phase)`` initially."""
    omega, shapes = _modes(arm)
    v, w = shapes[:, mode], omega[mode]
    x0 = np.r_[REST + amplitude * v * math.cos(phase), -amplitude * w * v * math.sin(phase)]
    times, theta = _integrate(arm, x0, duration)
    return times, np.full(times.size, REST), theta


def _swing_shape(arm, amplitude, frequency):
    """``X`` of the beam's steady swing ``Θ = REST + X sin(2πft + φ)`` under the motor's
    ``θm = REST + amplitude·sin(2πft + φ)``: ``(−w² I − A) X = B·amplitude``."""
    a, b = arm.beam_matrices()
    w = 2.0 * math.pi * frequency
    return np.linalg.solve(-w * w * np.eye(arm.n) - a, b * amplitude)


def _swinging(arm, amplitude, frequency, phase, duration):
    """The motor swinging about ``REST``, the beam in its steady forced swing (no free
    vibration)."""
    w = 2.0 * math.pi * frequency
    shape = _swing_shape(arm, amplitude, frequency)
    x0 = np.r_[REST + shape * math.sin(phase), shape * w * math.cos(phase)]
    times, theta = _integrate(arm, x0, duration,
                              motor=lambda t: REST + amplitude * math.sin(w * t + phase),
                              rate=lambda t: amplitude * w * math.cos(w * t + phase))
    return times, REST + amplitude * np.sin(w * times + phase), theta


def _measured(theta, noise, seed):
    rng = np.random.default_rng(seed)
    return theta + OFFSETS + noise * rng.standard_normal(theta.shape)


def _test(arm, noise):
    test = RestTest(n=arm.n, period=PERIOD, position_tolerance=POSITION, ring_tolerance=RING,
                    confidence=CONFIDENCE)
    test.configure(arm, noise=noise)
    return test


def _verdicts(arm, motor, masses, *, noise):
    """The verdict at every sample (the fit restarted at the first), and the test."""
    test = _test(arm, noise)
    d, s = test.parameters, test.state
    rest_restart(d, s)
    out = np.empty(motor.size, dtype=int)
    for k in range(motor.size):
        rest_record(d, s, float(motor[k]), np.ascontiguousarray(masses[k]))
        out[k] = rest_check(d, s, REST)
    return out, test


def _first(verdicts, verdict=AT_REST):
    hits = np.flatnonzero(verdicts == verdict)
    return int(hits[0]) if hits.size else None


def _assert_moving_throughout(verdicts, times, what):
    """NOT_YET for the first MIN_SAMPLES − 1 samples, MOVING at every one after."""
    np.testing.assert_array_equal(verdicts[:MIN_SAMPLES - 1], NOT_YET)
    wrong = np.flatnonzero(verdicts[MIN_SAMPLES - 1:] != MOVING)
    assert wrong.size == 0, (f"{what}: verdict {verdicts[MIN_SAMPLES - 1 + wrong[0]]} at "
                             f"t = {times[MIN_SAMPLES - 1 + wrong[0]]:.3f} s")


# -- the generator ----------------------------------------------------------------------


@pytest.mark.parametrize("mass", MASSES)
def test_integrated_beam_matches_analytic_motion(mass):
    """The integration against closed forms: a clamped mode rings as
    ``A·v cos(ωt + φ)``; under a swinging motor the beam swings as ``X sin(wt + φ)``; the
    beam rests on a held motor (``A·1 = −B``)."""
    arm = _arm(mass)
    omega, shapes = _modes(arm)
    for mode in (0, 1):
        times, _, theta = _ringing(arm, mode, 3e-3, 0.7, 1.5)
        exact = REST + 3e-3 * np.outer(np.cos(omega[mode] * times + 0.7), shapes[:, mode])
        np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-10)
    times, motor, theta = _swinging(arm, 5e-3, 1.5, 0.3, 2.0)
    exact = REST + np.outer(np.sin(2 * math.pi * 1.5 * times + 0.3), _swing_shape(arm, 5e-3, 1.5))
    np.testing.assert_allclose(theta, exact, rtol=0, atol=1e-10)
    _, _, theta = _held(arm, REST + 6e-3, 1.0)
    np.testing.assert_allclose(theta, REST + 6e-3, rtol=0, atol=1e-12)


# -- 1. an arm at rest ------------------------------------------------------------------


@pytest.mark.parametrize("noise", sorted(RECOGNISED))
def test_resting_arm_is_recognised_within_bound(noise):
    """The beam at rest on the held motor, offset sensors: AT_REST within
    :data:`RECOGNISED`, never before the persistence allows, and (mostly) kept after."""
    bound = RECOGNISED[noise]
    for mass in MASSES:
        arm = _arm(mass)
        slowest = 2.0 * math.pi / _modes(arm)[0][0]
        times, motor, theta = _held(arm, REST, bound + 1.0)
        for seed in range(4):
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, seed), noise=noise)
            np.testing.assert_array_equal(verdicts[:MIN_SAMPLES - 1], NOT_YET)
            first = _first(verdicts)
            assert first is not None and times[first] <= bound, \
                (mass, seed, None if first is None else times[first])
            assert times[first] >= PERSISTENCE * slowest
            # after it, a resting arm stays at rest (measured: ≥ 97 % of the samples)
            assert np.mean(verdicts[first:] == AT_REST) >= 0.9, (mass, seed)


def test_judge_gives_the_verdict_of_the_kernels():
    """``judge`` (restart, feed, verdict at the last sample) agrees with the kernels fed
    and checked at every sample: AT_REST for an arm at rest, MOVING for a ringing one."""
    arm = _arm(0.054)
    _, motor, theta = _held(arm, REST, 1.0)
    masses = _measured(theta, 1e-4, 0)
    verdicts, test = _verdicts(arm, motor, masses, noise=1e-4)
    assert verdicts[-1] == AT_REST
    assert test.judge(motor, masses, REST) == AT_REST
    _, motor, theta = _ringing(arm, 0, 2 * RING, 0.0, 1.0)
    assert test.judge(motor, _measured(theta, 1e-4, 0), REST) == MOVING


# -- 2. a ringing beam ------------------------------------------------------------------


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
@pytest.mark.parametrize("mode", [0, 1])
def test_ringing_beam_is_moving_at_every_sample(mode, noise):
    """A clamped mode ringing by twice the ring tolerance at the tip, whatever the phase
    the samples start at: MOVING at every sample over 1.5 s (the first mode is caught
    from a tip ring of 1.19 mrad up at 1 mrad noise, 1.15 mrad at 0.1 mrad). The second
    mode moves the first mass by 6–19× its tip amplitude."""
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES):
            times, motor, theta = _ringing(arm, mode, 2 * RING, phase, 1.5)
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, k), noise=noise)
            _assert_moving_throughout(verdicts, times, f"{mass} kg, phase {phase:.2f}")


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
def test_small_ring_is_at_rest_by_the_end(noise):
    """The first mode ringing by a fifth of the ring tolerance at the tip: AT_REST at
    the end of 1.5 s, every phase."""
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES):
            _, motor, theta = _ringing(arm, 0, 0.2 * RING, phase, 1.5)
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, k), noise=noise)
            assert verdicts[-1] == AT_REST, (mass, phase)


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
@pytest.mark.parametrize("reach, moving", [(2.0, True), (0.2, False)])
def test_second_mode_judged_by_the_first_mass(reach, moving, noise):
    """The second mode ringing with the first mass's amplitude ``reach`` × the position
    tolerance — its tip (1.3, 0.5, 0.4 mrad at 2×) within the ring tolerance, so only the
    masses' criterion tells: MOVING at every sample at 2× (measured: caught from 3.6 mrad
    up), AT_REST by the end of 1.5 s at 0.2×."""
    for mass in MASSES:
        arm = _arm(mass)
        tip = reach * POSITION / abs(_modes(arm)[1][0, 1])
        assert tip < RING
        for k, phase in enumerate(PHASES):
            times, motor, theta = _ringing(arm, 1, tip, phase, 1.5)
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, k), noise=noise)
            if moving:
                _assert_moving_throughout(verdicts, times, f"{mass} kg, phase {phase:.2f}")
            else:
                assert verdicts[-1] == AT_REST, (mass, phase)


# -- 3. the position --------------------------------------------------------------------


@pytest.mark.parametrize("noise", sorted(RECOGNISED))
@pytest.mark.parametrize("offset", [6e-3, -6e-3])
def test_arm_resting_away_from_rest_is_moving(offset, noise):
    """Motor and beam at rest 6 mrad (1.5× the position tolerance) from ``rest``: MOVING
    at every sample over 2 s (measured: MOVING throughout from 4 mrad at 0.1 mrad noise,
    3.5 at 1 mrad, 3 at 3 mrad)."""
    for mass in MASSES:
        arm = _arm(mass)
        times, motor, theta = _held(arm, REST + offset, 2.0)
        verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, 1), noise=noise)
        _assert_moving_throughout(verdicts, times, f"{mass} kg")


@pytest.mark.parametrize("noise", sorted(RECOGNISED))
@pytest.mark.parametrize("offset", [2e-3, -2e-3])
def test_arm_resting_near_rest_is_at_rest(offset, noise):
    """Motor and beam at rest 2 mrad from ``rest``: AT_REST within :data:`RECOGNISED`
    (measured 0.21–0.32 s at 0.1 mrad, 0.39–0.62 at 1 mrad, 0.80–0.99 at 3 mrad)."""
    for mass in MASSES:
        arm = _arm(mass)
        times, motor, theta = _held(arm, REST + offset, RECOGNISED[noise])
        verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, 1), noise=noise)
        assert _first(verdicts) is not None, mass


# -- 4. the motor swinging --------------------------------------------------------------


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
def test_swinging_motor_is_moving(noise):
    """The motor swinging by 5 mrad at 1.5 Hz (the beam in its forced swing, above the
    first clamped mode: the tip 6–9 mrad against the motor): MOVING at every sample over 2 s,
    whatever the phase."""
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES[::2]):
            times, motor, theta = _swinging(arm, 5e-3, 1.5, phase, 2.0)
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, k), noise=noise)
            _assert_moving_throughout(verdicts, times, f"{mass} kg, phase {phase:.2f}")


@pytest.mark.parametrize("noise", [1e-4, 1e-3])
def test_settled_motor_is_at_rest(noise):
    """The motor settled to a 0.5 mrad hunt at 1.5 Hz: AT_REST within 1 s (measured
    0.27–0.69 s; a 2 mrad swing is recognised too at 133 and 162 g, within the position
    tolerance, but not at 54 g where the tip swings by 3.6 mrad against the motor)."""
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES[::2]):
            _, motor, theta = _swinging(arm, 5e-4, 1.5, phase, 1.0)
            verdicts, _ = _verdicts(arm, motor, _measured(theta, noise, k), noise=noise)
            assert _first(verdicts) is not None, (mass, phase)


# -- 5. sensors noisier than configured -------------------------------------------------


def test_noisier_sensors_give_no_false_rest():
    """Configured for 0.1 mrad, measured with 1 mrad, the first mode ringing by 3 mrad:
    never AT_REST over 2 s; the mean normalised innovation shows the 100× variance. (The
    fit resolves a 3 mrad ring under 1 mrad noise without the widening too: the next
    test is the one the widening decides.)"""
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES):
            times, motor, theta = _ringing(arm, 0, 2 * RING, phase, 2.0)
            verdicts, test = _verdicts(arm, motor, _measured(theta, 1e-3, 10 + k), noise=1e-4)
            _assert_moving_throughout(verdicts, times, f"{mass} kg, phase {phase:.2f}")
            assert 50.0 < test.state[rest_test.INNOVATION] < 200.0


def test_widening_keeps_a_ring_past_tolerance_moving():
    """Configured for 0.1 mrad, measured with 3 mrad, the first mode ringing by 1.1× the
    ring tolerance: never AT_REST over 2 s. The widening by the mean normalised
    innovation is what does it: checked with that mean held at 1 (``z`` = 2, the fit's
    too-small errors taken at their word), 4 of the 24 runs give a false AT_REST
    (measured). The 3 mrad ring of the test above is MOVING either way."""
    def verdicts(arm, motor, masses, *, widen):
        test = _test(arm, 1e-4)
        d, s = test.parameters, test.state
        rest_restart(d, s)
        out = np.empty(motor.size, dtype=int)
        for k in range(motor.size):
            rest_record(d, s, float(motor[k]), np.ascontiguousarray(masses[k]))
            kept = s[rest_test.INNOVATION]
            if not widen:
                s[rest_test.INNOVATION] = 1.0
            out[k] = rest_check(d, s, REST)
            s[rest_test.INNOVATION] = kept
        return out

    false_rests = 0
    for mass in MASSES:
        arm = _arm(mass)
        for k, phase in enumerate(PHASES):
            times, motor, theta = _ringing(arm, 0, 1.1 * RING, phase, 2.0)
            masses = _measured(theta, 3e-3, 10 + k)
            _assert_moving_throughout(verdicts(arm, motor, masses, widen=True), times,
                                      f"{mass} kg, phase {phase:.2f}")
            false_rests += np.any(verdicts(arm, motor, masses, widen=False) == AT_REST)
    assert false_rests >= 2


def test_somewhat_noisier_sensors_still_recognise_rest():
    """Configured for 0.1 mrad, measured with 0.3 mrad, the arm at rest: AT_REST within
    1 s (measured 0.27–0.57 s)."""
    for mass in MASSES:
        arm = _arm(mass)
        _, motor, theta = _held(arm, REST, 1.0)
        for seed in range(3):
            verdicts, _ = _verdicts(arm, motor, _measured(theta, 3e-4, seed), noise=1e-4)
            assert _first(verdicts) is not None, (mass, seed)


def test_much_noisier_sensors_still_recognise_rest():
    """Configured for 0.1 mrad, measured with 1 mrad, the arm at rest: AT_REST within
    1 s, the bound of a sensor configured for its 1 mrad (the widening by the innovation
    makes up for the noise assumed). Measured: never within 6 s from 0.5 mrad up — the
    widened ``z`` (2·√100) also multiplies the encoder's MOTOR_NOISE term (0.2 mrad ×
    1.02–1.05 on the first mode), 4 mrad against the 1.5 mrad ring tolerance; without
    that term AT_REST comes at 0.40 s."""
    for mass in MASSES:
        arm = _arm(mass)
        _, motor, theta = _held(arm, REST, RECOGNISED[1e-3])
        verdicts, _ = _verdicts(arm, motor, _measured(theta, 1e-3, 0), noise=1e-4)
        assert _first(verdicts) is not None, mass


# -- 6. bad input -----------------------------------------------------------------------


def test_configure_rejects_an_arm_of_another_mass_count():
    test = RestTest(n=2, period=PERIOD, position_tolerance=POSITION, ring_tolerance=RING)
    with pytest.raises(DesignError, match=r"rest test: arm: expected an arm of 2 masses, got 1"):
        test.configure(flexarm.load_arm("single-mass"), noise=1e-4)
    one = RestTest(n=1, period=PERIOD, position_tolerance=POSITION, ring_tolerance=RING)
    with pytest.raises(DesignError, match=r"expected an arm of 1 masses, got 2"):
        one.configure(_arm(0.054), noise=1e-4)


@pytest.mark.parametrize("field, value", [("n", 0), ("n", 1.5), ("period", -0.003),
                                          ("period", math.nan), ("position_tolerance", 0.0),
                                          ("ring_tolerance", math.inf), ("confidence", -1.0)])
def test_constructor_rejects_bad_settings(field, value):
    settings = dict(n=2, period=PERIOD, position_tolerance=POSITION, ring_tolerance=RING,
                    confidence=CONFIDENCE)
    settings[field] = value
    with pytest.raises(DesignError, match=rf"^rest test: {field}: expected"):
        RestTest(**settings)


@pytest.mark.parametrize("shape", [(50, 3), (49, 2), (50, 1), (2, 50)])
def test_judge_rejects_mass_angles_of_the_wrong_shape(shape):
    test = _test(_arm(0.054), 1e-4)
    with pytest.raises(DesignError, match=r"rest test: expected 50 rows of 2 mass angles, got shape"):
        test.judge(np.full(50, REST), np.full(shape, REST), REST)


@pytest.mark.parametrize("where", ["motor_angles", "mass_angles", "rest"])
def test_judge_rejects_non_finite_input(where):
    """A NaN poisons the fit, and every criterion compared with NaN holds: fed to the
    kernels, one NaN mass angle (or motor angle) in a beam ringing by 3 mrad gives
    AT_REST 22 samples later (measured), and a NaN ``rest`` AT_REST for any resting arm.
    ``judge`` must refuse it, naming the input."""
    arm = _arm(0.054)
    _, motor, theta = _ringing(arm, 0, 2 * RING, 0.0, 1.0)
    masses, rest = theta.copy(), REST
    if where == "motor_angles":
        motor = motor.copy()
        motor[100] = math.nan
    elif where == "mass_angles":
        masses[100, 0] = math.nan
    else:
        rest = math.nan
    with pytest.raises(DesignError, match=rf"rest test: .*{where}"):
        _test(arm, 1e-4).judge(motor, masses, rest)
