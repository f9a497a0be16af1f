"""The arm model against the paper's printed numbers (6.1, 6.2) and python-control."""

import dataclasses

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.errors import ModelError
from flexarm.model.presets import LBF_IN


def _coefficients(tf):
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


def test_single_mass_tip_transfer_function_is_25(single_mass):
    num, den = _coefficients(single_mass.tip_transfer_function())
    # (25): g1(s) = 43.75 / (s^2 + 43.75), exact from (24)
    assert_allclose(num, [43.75], rtol=1e-12)
    assert_allclose(den, [1.0, 0.0, 43.75], rtol=1e-12, atol=1e-12)
    assert single_mass.is_minimum_phase()
    assert single_mass.tip_zeros().size == 0


def test_two_mass_transfer_functions_are_30_and_31(two_mass):
    # (30), (31) printed to 4-6 significant digits: compare at that precision.
    num1, den = _coefficients(two_mass.mass_transfer_function(0))
    num2, den2 = _coefficients(two_mass.tip_transfer_function())
    assert_allclose(den, [1, 0, 1637.1, 0, 57903.3175], rtol=2e-5)
    assert_allclose(den2, den, rtol=1e-12)
    assert_allclose(num1, [545.7, 0, 545.7 * 106.10833], rtol=2e-5)
    # (31) prints the gain as 45.465; (29) gives 45.475 (a 0.02 % rounding in the paper)
    assert_allclose(num2[0], -45.465, rtol=3e-4)
    assert_allclose(-num2[2] / num2[0], 1273.3, rtol=2e-5)
    # a rigid rotation is transmitted exactly: unit static gain from motor to every mass
    assert_allclose([num1[-1] / den[-1], num2[-1] / den[-1]], [1.0, 1.0], rtol=1e-12)


def test_two_mass_frequencies_and_zero(two_mass):
    assert_allclose(two_mass.natural_frequencies(), [6.014, 40.0116], rtol=1e-4)
    zeros = two_mass.tip_zeros()
    assert_allclose(np.sort(np.real(zeros)), [-35.683, 35.683], rtol=1e-4)
    assert_allclose(two_mass.non_minimum_phase_zeros(), [35.683], rtol=1e-4)
    assert not two_mass.is_minimum_phase()


def test_tip_zeros_agree_with_python_control(two_mass):
    ours = np.sort(np.real(two_mass.tip_zeros()))
    theirs = np.sort(np.real(control.zeros(two_mass.tip_transfer_function())))
    assert_allclose(ours, theirs, rtol=1e-9)


@pytest.mark.parametrize("name", ["single-mass", "two-mass"])
def test_rigid_rotation_stresses_nothing(name):
    arm = flexarm.load_arm(name)
    beam = arm.beam
    # B = -A·1 (docs/paper-notes.md §1) and H·1 + h_{n+1} = 0, to the paper's printed digits
    assert_allclose(beam.input, -beam.stiffness.sum(axis=1), rtol=1e-6)
    assert abs(beam.coupling.sum() + beam.coupling_motor) < 1e-6


def test_presets_in_si():
    arm = flexarm.load_arm("single-mass")
    motor = arm.motor
    assert_allclose(motor.inertia, 6.24693e-4, rtol=1e-5)
    assert_allclose(motor.viscous_friction, 1.37390e-3, rtol=1e-5)
    assert_allclose(motor.torque_constant, 0.246759, rtol=1e-5)
    assert_allclose(motor.coulomb_friction, 0.0325735, rtol=1e-5)
    # Coulomb friction is 0.132 A of current, as the paper says
    assert_allclose(motor.coulomb_friction / motor.torque_constant, 0.132, rtol=1e-3)
    assert_allclose(arm.beam.coupling_motor, 0.674 * LBF_IN, rtol=1e-12)
    two = flexarm.load_arm("two-mass")
    assert_allclose(two.beam.coupling, [-0.695874, 0.231958], rtol=1e-5)


def test_state_space_14_matches_transfer_functions(two_mass):
    sys = two_mass.state_space()
    for omega in (0.5, 3.0, 20.0, 100.0):
        s = 1j * omega
        response = sys(s)  # (2, 1)
        for i in range(2):
            assert_allclose(response[i, 0], two_mass.mass_transfer_function(i)(s), rtol=1e-9)


def test_lqr_on_state_space_reproduces_34(two_mass):
    gains, _, poles = control.lqr(two_mass.state_space(), np.diag([1.0, 2.0, 0.0, 0.0]), 1.0)
    assert_allclose(gains.ravel(), [0.4428, 0.5572, 0.0534, 0.1828], atol=6e-5)
    assert_allclose(np.sort_complex(poles),
                    np.sort_complex([-3.79 + 7.375j, -3.79 - 7.375j, -6.61 + 40.506j, -6.61 - 40.506j]),
                    rtol=2e-3)


def test_with_tip_mass_is_a_new_arm(single_mass):
    heavy = single_mass.with_tip_mass(0.142)
    assert single_mass.tip_mass == 0.054
    assert heavy.tip_mass == 0.142
    # only M changes: ω² = EI·A / m
    assert_allclose(heavy.natural_frequencies(), [np.sqrt(2.3625 / 0.142)], rtol=1e-12)
    assert_allclose(heavy.beam.stiffness, single_mass.beam.stiffness)
    with pytest.raises(dataclasses.FrozenInstanceError):
        heavy.name = "x"
    with pytest.raises(ValueError):
        heavy.beam.masses[0] = 1.0  # arrays are read-only


def test_coupling_torque_is_3(two_mass):
    theta = np.array([0.1, 0.3])
    expected = -6.159 * LBF_IN * 0.1 + 2.053 * LBF_IN * 0.3 + 4.106 * LBF_IN * 0.2
    assert_allclose(two_mass.coupling_torque(theta, 0.2), expected, rtol=1e-12)


def test_plant_matrices_of_the_single_mass_arm_by_hand(single_mass):
    # By hand, from the printed data of section 6.1 (the preset file), x = (θm, ωm, θ1, θ1'):
    #   θm'  = ωm
    #   J ωm' = K i − V ωm − c (θm − θ1)      (2), (3): H = −c, h2 = c, c = 0.674 lbf·in/rad
    #   m θ1'' = k (θm − θ1)                  (1): EI·A = −k, EI·B = k, k = 2.3625 kg/s², m = 54 g
    # J = 0.005529 lbf·in·s², V = 0.01216 lbf·in·s/rad, K = 2.184 lbf·in/A: the lbf·in
    # cancels in c/J, V/J and K/J, so no unit conversion enters.
    J, V, K, c = 0.005529, 0.01216, 2.184, 0.674
    w2 = 2.3625 / 0.054  # 43.75 s⁻², (25)
    expected_f = np.array([[0.0, 1.0, 0.0, 0.0],
                           [-c / J, -V / J, c / J, 0.0],
                           [0.0, 0.0, 0.0, 1.0],
                           [w2, 0.0, -w2, 0.0]])
    expected_g = np.array([0.0, K / J, 0.0, 0.0])
    f, g = single_mass.plant_matrices()
    assert f.shape == (4, 4) and g.shape == (4,)
    assert_allclose(f, expected_f, rtol=1e-12, atol=1e-12)
    assert_allclose(g, expected_g, rtol=1e-12)
    # the payload enters only through M: the beam row scales with 1/m
    heavy_f, heavy_g = single_mass.with_tip_mass(0.142).plant_matrices()
    assert_allclose(heavy_f[3], [2.3625 / 0.142, 0.0, -2.3625 / 0.142, 0.0], rtol=1e-12)
    assert_allclose(heavy_f[:3], expected_f[:3], rtol=1e-12, atol=1e-12)
    assert_allclose(heavy_g, expected_g, rtol=1e-12)
    # fresh arrays: changing one does not change the arm
    f[:] = 0.0
    g[:] = 0.0
    assert_allclose(single_mass.plant_matrices()[0], expected_f, rtol=1e-12, atol=1e-12)


def test_plant_matrices_leave_a_rigid_rotation_at_rest(two_mass):
    # x = (θm, 0, θm·1, 0): no stress (B = −A·1), no coupling torque (H·1 + h = 0)
    f, g = two_mass.plant_matrices()
    rigid = np.array([1.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    assert_allclose(f @ rigid, np.zeros(6), atol=1e-9 * np.abs(f).max())
    # a constant motor velocity with the beam following rigidly moves everything alike
    spinning = np.array([0.0, 1.0, 0.0, 0.0, 1.0, 1.0])
    v_over_j = two_mass.motor.viscous_friction / two_mass.motor.inertia
    assert_allclose(f @ spinning, [1.0, -v_over_j, 1.0, 1.0, 0.0, 0.0], atol=1e-9 * np.abs(f).max())
    assert_allclose(g, [0.0, two_mass.motor.torque_constant / two_mass.motor.inertia, 0, 0, 0, 0])


@pytest.mark.parametrize("mass, message", [(-0.01, "tip mass"), (float("nan"), "tip mass"),
                                           (0.0, "tip mass")])
def test_bad_tip_mass_is_a_model_error(single_mass, mass, message):
    with pytest.raises(ModelError, match=message):
        single_mass.with_tip_mass(mass)


def test_bad_beam_shapes_are_named():
    with pytest.raises(ModelError, match=r"beam.stiffness: expected shape \(2, 2\)"):
        flexarm.Beam(masses=[0.05, 0.05], stiffness=[[1.0]], input=[1, 1], coupling=[0, 0],
                     coupling_motor=0)
    with pytest.raises(ModelError, match="positive real eigenvalues"):
        flexarm.Beam(masses=[0.05], stiffness=[[2.0]], input=[-2.0], coupling=[0], coupling_motor=0)
    with pytest.raises(ModelError, match="motor.inertia"):
        flexarm.Motor(inertia=-1, viscous_friction=0, torque_constant=1, coulomb_friction=0)


def test_unknown_preset():
    with pytest.raises(ModelError, match="unknown preset 'three-mass'"):
        flexarm.load_arm("three-mass")


def test_tip_zeros_of_a_long_chain_match_python_control():
    """Numerator coefficients of a lumped chain span > 10 decades; the zeros must not
    depend on them (regression: trimming small coefficients dropped zeros for n ≥ 3)."""
    from flexarm.model.geometry import lumped_distributed_beam
    from flexarm.model.presets import paper_motor

    beam, _ = lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, 4)
    arm = flexarm.Arm("chain", beam, paper_motor())
    sys = arm.state_space()
    tip = control.ss(sys.A, sys.B, sys.C[-1:, :], 0)
    theirs = np.sort(np.real(control.zeros(tip)))
    ours = np.sort(np.real(arm.tip_zeros()))
    assert ours.size == 6
    assert_allclose(ours, theirs, rtol=1e-7)
    assert_allclose(ours[3:], [192.126, 1103.18, 2473.64], rtol=1e-5)
    # and the transfer function (6) agrees with the state space at any frequency
    for omega in (1.0, 50.0, 500.0):
        assert_allclose(arm.tip_transfer_function()(1j * omega), np.squeeze(tip(1j * omega)), rtol=1e-8)
