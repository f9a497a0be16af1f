"""Retuning the feedback to the estimated tip mass: (35)–(36) and pole placement (5.2.2)."""

import numpy as np
import pytest

from flexarm.adapt.retune import (
    adaptive_law,
    place_gains,
    pole_deviation,
    retune,
    retuned_poles,
)
from flexarm.control.feedback import closed_loop_poles, lqr_design
from flexarm.errors import DesignError


@pytest.fixture(scope="module")
def nominal(two_mass):
    return lqr_design(two_mass, [1.0, 2.0, 0.0, 0.0], 1.0)


@pytest.mark.parametrize("method", ["law", "poles"])
def test_rho_one_returns_nominal_gains(two_mass, nominal, method):
    gains = retune(two_mass, nominal.gains, two_mass.tip_mass, method)
    assert gains == pytest.approx(nominal.gains, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("mass", [0.030, 0.080, 0.120, 0.133, 0.160])
def test_pole_placement_keeps_nominal_poles(two_mass, nominal, mass):
    gains = retune(two_mass, nominal.gains, mass, "poles")
    poles = closed_loop_poles(two_mass.with_tip_mass(mass), gains)
    assert np.max(pole_deviation(poles, nominal.poles)) < 1e-6


def test_pole_placement_gains_at_133g(two_mass, nominal):
    gains = retune(two_mass, nominal.gains, 0.133, "poles")
    assert gains == pytest.approx([0.7034, 3.2225, 0.0559, 0.5258], abs=1e-4)


@pytest.mark.parametrize("arm_name, masses", [
    ("two-mass", [0.018, 0.054, 0.133, 0.162, 0.5]),
    ("examples/three-mass.toml", [0.02, 0.06, 0.2]),
])
def test_placed_gains_agree_with_python_control(arm_name, masses):
    """Ackermann's closed form (the fast path of ``place_gains``) against
    ``control.place`` (Tits–Yang), an independent implementation."""
    import control

    import flexarm

    arm = flexarm.load_arm(arm_name)
    design = closed_loop_poles(arm, flexarm.build_controller(arm, "nominal").feedback.gains)
    for mass in masses:
        heavy = arm.with_tip_mass(mass)
        a, b = heavy.state_matrices()
        expected = np.ravel(control.place(a, b[:, None], design))
        np.testing.assert_allclose(place_gains(heavy, design), expected, rtol=1e-7, atol=1e-10)


def test_ill_conditioned_placement_still_places_the_poles():
    """A 12-lump beam: Ackermann's controllability matrix is beyond double precision;
    ``place_gains`` must still return gains that place the poles."""
    import dataclasses

    import flexarm
    from flexarm.model.geometry import lumped_distributed_beam

    beam, _ = lumped_distributed_beam(0.5, 0.1, 0.12, 0.054, 12)
    arm = dataclasses.replace(flexarm.load_arm("single-mass"), beam=beam)
    a, b = arm.state_matrices()
    target = np.sort_complex(np.linalg.eigvals(a)) * 1.0 - 1.0  # shifted left by 1 s⁻¹
    gains = place_gains(arm, target)
    placed = np.linalg.eigvals(a - b[:, None] * gains[None, :])
    assert np.max(pole_deviation(placed, target)) < 1e-5


def test_law_formula_general_n():
    gains = np.array([0.1, 0.2, 0.3, 1.0, 2.0, 3.0])   # n = 3
    out = adaptive_law(gains, 2.0)
    assert out == pytest.approx([2 * 1.1 - 1, 2 * 1.2 - 1, 2 * 1.3 - 1, 2.0, 4.0, 6.0])
    assert adaptive_law(gains, 1.0) == pytest.approx(gains, abs=1e-15)


def test_law_is_exact_for_one_mass(single_mass):
    """n = 1: m θ'' = −k(1 + λ1)θ − kλ2θ', so (35)–(36) keep the poles exactly."""
    design = lqr_design(single_mass, [1.0, 0.0], 1.0)
    for mass in (0.01573, 0.142):
        gains = retune(single_mass, design.gains, mass, "law")
        poles = closed_loop_poles(single_mass.with_tip_mass(mass), gains)
        assert np.max(pole_deviation(poles, design.poles)) < 1e-12


def test_law_at_133g_measured(two_mass, nominal):
    """Measured (not the paper's claim): (35)–(36) at 133 g move the dominant pair from
    −3.790 ± 7.375j to −1.982 ± 7.374j (21.8 % of |p|; imaginary part kept, real part
    halved) and the secondary pair from −6.610 ± 40.506j to −29.71 ± 41.15j (56 %).
    Keeping the nominal gains moves the dominant pair by 39 %."""
    poles = retuned_poles(two_mass, nominal.gains, 0.133)
    design = poles["design"]
    dominant = np.abs(design) < 20
    law = pole_deviation(poles["law"], design)
    unadapted = pole_deviation(poles["unadapted"], design)
    assert np.all((0.20 < law[dominant]) & (law[dominant] < 0.24))
    assert np.all((0.50 < law[~dominant]) & (law[~dominant] < 0.62))
    assert np.all((0.37 < unadapted[dominant]) & (unadapted[dominant] < 0.41))
    assert np.all(law[dominant] < unadapted[dominant])
    law_dominant = poles["law"][np.abs(poles["law"]) < 20]
    assert np.abs(law_dominant.imag) == pytest.approx([7.375, 7.375], rel=2e-3)
    assert law_dominant.real / -3.78957 == pytest.approx([0.523, 0.523], abs=0.01)
    assert np.max(pole_deviation(poles["poles"], design)) < 1e-6


def test_law_destabilises_secondary_poles_at_30g(two_mass, nominal):
    """Measured: at 30 g (ρ = 0.556) the law puts the secondary pair at +0.228 ± 40.58j
    (unstable) while the unadapted nominal gains stay stable (−0.463 ± 43.06j)."""
    poles = retuned_poles(two_mass, nominal.gains, 0.030)
    assert 0.2 < np.max(poles["law"].real) < 0.26
    assert np.max(poles["unadapted"].real) < -0.4
    assert np.max(poles["poles"].real) < 0


def test_validation(two_mass, nominal):
    with pytest.raises(DesignError, match="retune method"):
        retune(two_mass, nominal.gains, 0.1, "magic")
    with pytest.raises(DesignError, match="estimated_tip_mass"):
        retune(two_mass, nominal.gains, -0.1)
    with pytest.raises(DesignError, match="gains"):
        retune(two_mass, nominal.gains[:3], 0.1)
    with pytest.raises(DesignError, match="rho"):
        adaptive_law(nominal.gains, 0.0)
    with pytest.raises(DesignError, match="poles"):
        place_gains(two_mass, [-1.0, -2.0])
