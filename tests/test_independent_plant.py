"""``flexarm.simulate`` checked against an independent plant written here.

What is independent
-------------------
The plant below is built from the paper's equations and the public fields of
:class:`~flexarm.Arm` only (``beam.masses``, ``beam.stiffness`` = EI·A, ``beam.input``
= EI·B, ``beam.coupling`` = H, ``beam.coupling_motor`` = h, and the motor's ``J``,
``V``, ``K``, ``CF``, break-away torque and current limit):

    M Θ'' = EI·A Θ + EI·B θm                        (1)
    K i   = J θm'' + V θm' + Ct + CF·sign(θm')       (2)
    Ct    = H Θ + h θm                              (3)

with stick–slip friction: a stuck motor (``θm' = 0``) stays stuck while the drive torque
``|K i − Ct|`` is at most the break-away torque, and slips in the direction of the drive
torque when it exceeds it; a slipping motor stops when ``θm'`` reaches zero, and then
sticks or reverses by the same rule. The amplifier saturates the current at
``±current_limit``. Nothing is taken from ``flexarm.sim.plant`` or
``flexarm.sim.compiled``: the simulator (``docs/simulator.md``) integrates a 4th-order
Taylor polynomial in fixed steps and finds friction events as polynomial roots, while
this plant uses
:func:`scipy.integrate.solve_ivp` (DOP853, ``rtol=1e-11``, ``atol=1e-13``) with
terminal event functions (``θm' = 0`` while slipping, ``K i − Ct = ±break-away`` while
stuck). The sampled-data loop is written here too: at ``t_k = k·T`` the exact angles go
to ``controller.step``, whose current is applied, saturated, from ``t_{k+1}`` to
``t_{k+2}`` (one-sample delay, zero-order hold, 0 A before the first computation).

Tolerances
----------
Motor, mass and tip angles must agree with ``flexarm.simulate`` (ideal sensors) to
1e-6 rad at every sample of the whole run, and the final payload estimate to 1e-6
relative. Observed: at most 4e-12 rad (single-mass runs, 54 g and 142 g), 9e-11 rad
(single-mass adaptive at 15.73 g), 7e-11 rad (two-mass nominal) and 2.3e-8 rad
(two-mass adaptive at 133 g, 4.9 s and 122 friction events); estimates within 7e-11
relative. The 2.3e-8 rad is the simulator's own step error: halving its ``max_step``
brings it to 1.4e-9 rad, while tightening this plant's tolerances by 100× moves it by
1e-14 rad. The negative tests show what the margin is worth: a 1 % heavier tip moves the
run by 5e-3 rad, a 1.5× Coulomb friction by 2e-2 rad (a tip mass changed by 1e-6
relative already moves it by 5e-7 rad).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import solve_ivp

import flexarm
from flexarm.sim.sensors import Sensors

#: Integrator tolerances of the independent plant.
RTOL = 1e-11
ATOL = 1e-13
#: Agreement required with ``flexarm.simulate`` [rad] and for the payload estimate
#: (relative).
ANGLE_TOL = 1e-6
ESTIMATE_RTOL = 1e-6


class IndependentPlant:
    """The nonlinear arm of equations (1)–(3) with stick–slip friction.

    Parameters
    ----------
    arm
        The actual arm; only its public model fields are read.
    max_step
        Largest step of :func:`scipy.integrate.solve_ivp` [s]; it bounds how long a
        grazing friction event could hide between two steps.

    Attributes
    ----------
    x
        State ``(θm, θm', Θ, Θ')``.
    stuck
        True while the motor is held by static friction.
    direction
        Slip direction ``±1`` (meaningful only while not stuck).
    events
        Friction transitions ``(time, "stick" | "slip+" | "slip-")``.
    """

    def __init__(self, arm: flexarm.Arm, *, max_step: float = 5e-4) -> None:
        beam, motor = arm.beam, arm.motor
        n = beam.n
        masses = np.asarray(beam.masses, dtype=float)
        self.n = n
        self.inertia = float(motor.inertia)
        self.torque_constant = float(motor.torque_constant)
        self.coulomb = float(motor.coulomb_friction)
        self.breakaway = float(motor.coulomb_friction if motor.static_friction is None
                               else motor.static_friction)
        self.current_limit = float(motor.current_limit)
        self.coupling = np.asarray(beam.coupling, dtype=float)
        self.coupling_motor = float(beam.coupling_motor)
        self.max_step = max_step
        # x' = F x + g, one F per mode; (1) solved for Θ'' row by row (M is diagonal)
        size = 2 * n + 2
        slip = np.zeros((size, size))
        slip[0, 1] = 1.0
        slip[1, 0] = -self.coupling_motor / self.inertia
        slip[1, 1] = -float(motor.viscous_friction) / self.inertia
        slip[1, 2:2 + n] = -self.coupling / self.inertia
        slip[2:2 + n, 2 + n:] = np.eye(n)
        slip[2 + n:, 2:2 + n] = np.asarray(beam.stiffness, dtype=float) / masses[:, None]
        slip[2 + n:, 0] = np.asarray(beam.input, dtype=float) / masses
        stick = slip.copy()
        stick[0:2, :] = 0.0  # θm' = θm'' = 0; the beam vibrates about the fixed motor
        self._flow = {False: slip, True: stick}
        self.x = np.zeros(size)
        self.stuck = True
        self.direction = 0
        self.time = 0.0
        self.events: list[tuple[float, str]] = []

    def saturate(self, current: float) -> float:
        """The amplifier's output for a commanded ``current`` [A]."""
        return float(np.clip(current, -self.current_limit, self.current_limit))

    def coupling_torque(self, x: np.ndarray) -> float:
        """``Ct = H Θ + h θm`` (3) [N·m]."""
        return float(self.coupling @ x[2:2 + self.n] + self.coupling_motor * x[0])

    def drive_torque(self, x: np.ndarray, current: float) -> float:
        """``K i − Ct``: the torque friction has to hold [N·m]."""
        return self.torque_constant * current - self.coupling_torque(x)

    def _slip(self, direction: int) -> None:
        self.stuck, self.direction = False, direction
        self.events.append((self.time, "slip+" if direction > 0 else "slip-"))

    def _decide(self, current: float) -> None:
        """At rest (``θm' = 0``): stick, or slip in the direction of the drive torque."""
        drive = self.drive_torque(self.x, current)
        if abs(drive) > self.breakaway:
            self._slip(1 if drive > 0 else -1)
        elif not self.stuck:
            self.stuck = True
            self.events.append((self.time, "stick"))

    def advance(self, current: float, duration: float) -> None:
        """Hold ``current`` (saturated) for ``duration`` seconds."""
        current = self.saturate(current)
        end = self.time + duration
        if self.stuck:
            self._decide(current)
        for _ in range(1000):
            flow = self._flow[self.stuck]
            forcing = np.zeros_like(self.x)
            if not self.stuck:
                forcing[1] = (self.torque_constant * current
                              - self.direction * self.coulomb) / self.inertia
            if self.stuck:
                def over(t, x):
                    return self.drive_torque(x, current) - self.breakaway

                def under(t, x):
                    return self.drive_torque(x, current) + self.breakaway

                over.terminal, over.direction = True, 1.0
                under.terminal, under.direction = True, -1.0
                events = [over, under]
            else:
                def stops(t, x):
                    return x[1]

                stops.terminal, stops.direction = True, -float(self.direction)
                events = [stops]
            start = self.time
            solution = solve_ivp(lambda t, x: flow @ x + forcing, (start, end), self.x,
                                 method="DOP853", rtol=RTOL, atol=ATOL, events=events,
                                 max_step=self.max_step)
            if not solution.success:
                raise RuntimeError(f"independent plant: {solution.message}")
            self.x = solution.y[:, -1].copy()
            if solution.status != 1:  # reached the end of the interval
                self.time = end
                return
            self.time = float(solution.t[-1])
            if self.time <= start:
                raise RuntimeError(f"independent plant: friction event without progress at "
                                   f"t={self.time!r}")
            if self.stuck:  # the drive torque reached the break-away torque
                self.x[1] = 0.0
                self._slip(1 if self.drive_torque(self.x, current) > 0 else -1)
            else:  # the motor came to rest
                self.x[1] = 0.0
                self._decide(current)
            if self.time >= end:  # the event fell on the end of the interval
                self.time = end
                return
        raise RuntimeError("independent plant: more than 1000 friction events in one interval")


def run_loop(arm: flexarm.Arm, controller, plant: IndependentPlant | None = None) -> dict:
    """The sampled-data loop with ideal sensors, on the independent plant.

    Parameters
    ----------
    arm
        The actual arm.
    controller
        A flexarm controller (``period``, ``horizon``, ``reset()``, ``step()``).
    plant
        Plant to drive; a fresh :class:`IndependentPlant` of ``arm`` if omitted.

    Returns
    -------
    dict
        ``t``, ``motor_angle`` (N,), ``mass_angles`` (N, n), ``payload_estimate`` (the
        controller's, at the end of the run, or ``None``) and the plant's ``events``.
    """
    plant = IndependentPlant(arm) if plant is None else plant
    period = float(controller.period)
    steps = int(round(controller.horizon / period))
    t = np.arange(steps + 1) * period
    motor = np.empty(steps + 1)
    masses = np.empty((steps + 1, arm.n))
    controller.reset()
    held = 0.0  # the amplifier outputs 0 A before the first computation
    for k in range(steps + 1):
        motor[k] = plant.x[0]
        masses[k] = plant.x[2:2 + arm.n]
        current = float(controller.step(float(t[k]), float(plant.x[0]),
                                        plant.x[2:2 + arm.n].copy()))
        if k < steps:
            plant.advance(held, period)
        held = current
    return {"t": t, "motor_angle": motor, "mass_angles": masses,
            "payload_estimate": getattr(controller, "payload_estimate", None),
            "events": plant.events}


def _reference(arm: flexarm.Arm, nominal: flexarm.Arm, controller: str):
    ctrl = flexarm.build_controller(nominal, controller=controller)
    return flexarm.simulate(arm, ctrl, seed=0, sensors=Sensors.ideal())


def _independent(arm: flexarm.Arm, nominal: flexarm.Arm, controller: str, **plant) -> dict:
    ctrl = flexarm.build_controller(nominal, controller=controller)
    return run_loop(arm, ctrl, IndependentPlant(arm, **plant))


def _max_difference(mine: dict, result) -> float:
    return float(max(np.max(np.abs(mine["motor_angle"] - result.motor_angle)),
                     np.max(np.abs(mine["mass_angles"] - result.mass_angles))))


#: ``(arm, controller, actual tip mass [kg] or None for the nominal one)``. The nominal
#: controller at 15.73 g is left out: it is unstable there (Fig. 14) and the tip runs
#: away (27 rad at the end of the run), so an absolute tolerance means little.
CASES = [
    pytest.param("single-mass", "nominal", None, id="single-nominal-54g"),
    pytest.param("single-mass", "nominal", 0.142, id="single-nominal-142g"),
    pytest.param("single-mass", "adaptive", 0.142, id="single-adaptive-142g"),
    pytest.param("single-mass", "adaptive", 0.01573, id="single-adaptive-15.73g"),
    pytest.param("two-mass", "nominal", None, id="two-nominal-54g"),
    pytest.param("two-mass", "adaptive", 0.133, id="two-adaptive-133g"),
]


@pytest.mark.parametrize("name", ["single-mass", "two-mass"])
def test_the_plant_matrices_agree_with_the_model(name):
    """Sanity check of how (1) and (3) were read: ``M⁻¹·EI·A`` and ``M⁻¹·EI·B`` are
    ``arm.beam_matrices()``, and a rigid rotation produces no coupling torque."""
    arm = flexarm.load_arm(name).with_tip_mass(0.1)
    plant = IndependentPlant(arm)
    n = arm.n
    slip = plant._flow[False]
    a, b = arm.beam_matrices()
    assert_allclose(slip[2 + n:, 2:2 + n], a, rtol=1e-15)
    assert_allclose(slip[2 + n:, 0], b, rtol=1e-15)
    rigid = np.concatenate([[0.3, 0.0], np.full(n, 0.3), np.zeros(n)])
    assert abs(plant.coupling_torque(rigid)) < 1e-15
    assert_allclose(slip @ rigid, 0.0, atol=1e-12)  # entries up to ~1e3 s⁻²
    deflected = np.concatenate([[0.0, 0.0], np.linspace(0.01, 0.02, n), np.zeros(n)])
    assert plant.coupling_torque(deflected) == pytest.approx(
        arm.coupling_torque(deflected[2:2 + n], 0.0), rel=1e-15)


@pytest.mark.parametrize(("name", "controller", "tip_mass"), CASES)
def test_simulate_matches_the_independent_plant(name, controller, tip_mass):
    nominal = flexarm.load_arm(name)
    arm = nominal.with_tip_mass(nominal.tip_mass if tip_mass is None else tip_mass)
    result = _reference(arm, nominal, controller)
    mine = _independent(arm, nominal, controller)

    assert_array_equal(mine["t"], result.t)
    assert_allclose(mine["motor_angle"], result.motor_angle, rtol=0, atol=ANGLE_TOL)
    assert_allclose(mine["mass_angles"], result.mass_angles, rtol=0, atol=ANGLE_TOL)
    assert_allclose(mine["mass_angles"][:, -1], result.tip_angle, rtol=0, atol=ANGLE_TOL)
    if controller == "adaptive":
        assert result.payload_estimate is not None
        assert_allclose(mine["payload_estimate"], result.payload_estimate,
                        rtol=ESTIMATE_RTOL, atol=0)
    else:
        assert mine["payload_estimate"] == result.payload_estimate
    # the run exercises the friction model: the motor slips, stops and sticks
    kinds = {kind for _, kind in mine["events"]}
    assert {"slip+", "stick"} <= kinds


@pytest.mark.parametrize("change", ["coulomb x1.5", "tip mass +1%"])
def test_the_comparison_detects_a_wrong_plant(change):
    """A slightly wrong independent plant misses ``flexarm.simulate`` by far more than
    the tolerance: the check has teeth."""
    nominal = flexarm.load_arm("single-mass")
    arm = nominal.with_tip_mass(0.142)
    result = _reference(arm, nominal, "adaptive")
    if change == "coulomb x1.5":
        wrong = arm.with_motor(arm.motor.with_friction_scale(1.5))
    else:
        wrong = arm.with_tip_mass(0.142 * 1.01)
    mine = _independent(wrong, nominal, "adaptive")
    assert _max_difference(mine, result) > 1e-4


def test_a_motor_held_below_breakaway_stays_exactly_still():
    """Stick: a constant current below break-away, the beam vibrating about the stuck
    motor; ``θm`` and ``θm'`` stay exactly 0 and the beam follows ``δ cos(ω t)``."""
    arm = flexarm.load_arm("single-mass")
    plant = IndependentPlant(arm)
    delta, current = 0.1, 0.05
    plant.x[2] = delta
    swing = abs(arm.beam.coupling[0]) * delta
    assert arm.motor.torque_constant * current + swing < arm.motor.breakaway_torque
    period, steps = 0.003, 400
    angles = np.empty(steps)
    for k in range(steps):
        plant.advance(current, period)
        assert plant.x[0] == 0.0 and plant.x[1] == 0.0 and plant.stuck
        angles[k] = plant.x[2]
    assert plant.events == []
    omega = arm.natural_frequencies()[0]
    t = period * np.arange(1, steps + 1)
    assert_allclose(angles, delta * np.cos(omega * t), rtol=0, atol=1e-9)


def test_a_motor_driven_past_breakaway_slips_then_sticks_again():
    """Slip in the drive's direction above break-away; with the current removed the
    motor coasts to rest and sticks (``θm'`` exactly 0 afterwards)."""
    arm = flexarm.load_arm("single-mass")
    plant = IndependentPlant(arm)
    above = -1.5 * arm.motor.breakaway_torque / arm.motor.torque_constant
    for _ in range(20):
        plant.advance(above, 0.003)
    assert not plant.stuck and plant.direction == -1 and plant.x[1] < 0
    assert plant.events[0] == (0.0, "slip-")
    for _ in range(200):
        plant.advance(0.0, 0.003)
    assert plant.stuck and plant.x[1] == 0.0
    assert plant.events[-1][1] == "stick"
    resting = plant.x[0]
    plant.advance(0.0, 0.003)
    assert plant.x[0] == resting
