"""LQR feedback (13)–(14): the paper's gains (34) and poles."""

import numpy as np
import pytest

from flexarm.control.feedback import closed_loop_matrix, closed_loop_poles, lqr_design
from flexarm.errors import DesignError, DesignTypeError

PAPER_GAINS = [0.4428, 0.5572, 0.0534, 0.1828]                     # (34)
PAPER_POLES = [-3.79 - 7.375j, -3.79 + 7.375j, -6.61 - 40.506j, -6.61 + 40.506j]


@pytest.fixture(scope="module")
def design(two_mass):
    return lqr_design(two_mass, np.diag([1.0, 2.0, 0.0, 0.0]), 1.0)


def test_gains_of_34(design):
    assert design.gains == pytest.approx(PAPER_GAINS, abs=5e-5)
    assert design.position_gains == pytest.approx(PAPER_GAINS[:2], abs=5e-5)
    assert design.velocity_gains == pytest.approx(PAPER_GAINS[2:], abs=5e-5)
    assert design.tip_mass == 0.054


def test_poles_of_34(design):
    assert design.poles == pytest.approx(PAPER_POLES, rel=1e-3)
    assert np.all(design.poles.real < 0)


def test_closed_loop_poles_for_any_gains(two_mass, design):
    assert closed_loop_poles(two_mass, design.gains) == pytest.approx(design.poles, rel=1e-12)
    assert closed_loop_poles(two_mass, PAPER_GAINS) == pytest.approx(PAPER_POLES, rel=1e-3)
    # zero gains: the undamped clamped-free beam, ±j·natural frequencies
    open_loop = closed_loop_poles(two_mass, np.zeros(4))
    assert np.abs(open_loop.real).max() < 1e-9
    assert sorted(np.abs(open_loop.imag))[::2] == pytest.approx([6.014, 40.0116], rel=1e-4)
    a = closed_loop_matrix(two_mass.with_tip_mass(0.133), design.gains)
    assert a.shape == (4, 4)


def test_diagonal_weight_shortcut(two_mass, design):
    again = lqr_design(two_mass, [1.0, 2.0, 0.0, 0.0], 1.0)
    assert again.gains == pytest.approx(design.gains, rel=1e-12)


def test_single_mass(single_mass):
    d = lqr_design(single_mass, [1.0, 0.0], 1.0)
    assert d.gains.shape == (2,) and np.all(d.poles.real < 0)


@pytest.mark.parametrize("r1, r2, field, error", [
    (np.eye(3), 1.0, "R1", DesignError),
    (np.diag([1.0, -1.0, 0.0, 0.0]), 1.0, "R1", DesignError),
    (np.triu(np.ones((4, 4))), 1.0, "R1", DesignError),
    (np.eye(4), 0.0, "R2", DesignError),
    (np.eye(4), "x", "R2", DesignTypeError),
])
def test_validation(two_mass, r1, r2, field, error):
    with pytest.raises(error, match=field):
        lqr_design(two_mass, r1, r2)


def test_gain_validation(two_mass):
    with pytest.raises(DesignError, match="gains"):
        closed_loop_poles(two_mass, [1.0, 2.0, 3.0])
