"""Beam matrices from geometry (flexarm.model.geometry) against the paper and physics.

Paper: (23)–(24) single mass, (28)–(29) two masses; docs/paper-notes.md §1 (geometry). The
distributed beam is checked against the exact Euler–Bernoulli clamped-free frequencies.
Tolerances are stated at each check.
"""

import math

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from flexarm.errors import ModelConsistencyWarning
from flexarm.errors import ModelError, ModelTypeError
from flexarm.model.arm import Arm, Beam
from flexarm.model.geometry import (
    beam_from_geometry,
    convergence_table,
    euler_bernoulli_frequencies,
    lumped_distributed_beam,
    radius_from_identified,
)
from flexarm.model.presets import LBF_IN, paper_motor

MOTOR = paper_motor()


# -- independent reference computations ---------------------------------------------------
def compliance(ei, x):
    """c_ij = x_i²(3x_j − x_i)/(6EI), x_i ≤ x_j (deflection at i per unit force at j)."""
    x = np.asarray(x, float)
    lo, hi = np.minimum.outer(x, x), np.maximum.outer(x, x)
    return lo**2 * (3 * hi - lo) / (6 * ei)


def compliance_frequencies(ei, x, masses):
    """ω from Kc y = ω² M y, solved as the symmetric M^½ c M^½ z = ω⁻² z (no inverse of c)."""
    root = np.sqrt(np.asarray(masses, float))
    return np.sort(1.0 / np.sqrt(np.linalg.eigvalsh(root[:, None] * compliance(ei, x) * root[None, :])))


def stiffness_from_beam(beam, x):
    """Kc = −X·EI·A·X⁻¹ (undo the change of variables y_i = x_i(θ_i − θm))."""
    x = np.asarray(x, float)
    return -(x[:, None] * beam.stiffness) / x[None, :]


def tip_zero_lambdas(beam):
    """λ = s² at the zeros of θn/θm: finite eigenvalues of the Rosenbrock pencil."""
    n = beam.n
    a = np.zeros((n + 1, n + 1))
    a[:n, :n], a[:n, n], a[n, n - 1] = beam.stiffness, beam.input, 1.0
    b = np.zeros((n + 1, n + 1))
    b[:n, :n] = np.diag(beam.masses)
    lam = scipy.linalg.eigvals(a, b)
    return np.sort_complex(lam[np.isfinite(lam)])


def eb_roots_by_determinant(mu, count, top=14.0, step=1e-3):
    """λ_k from the 4×4 boundary-condition determinant of w = a cos + b sin + c cosh + d sinh.

    w(0) = w'(0) = 0, w''(1) = 0, w'''(1)/λ³ + μλ w(1) = 0 (tip mass: EI w''' = −M ω² w).
    Rows 3–4 are divided by cosh λ; roots from a dense sign scan and plain bisection.
    """
    def det(lam):
        c, s, ch, sh = math.cos(lam), math.sin(lam), math.cosh(lam), math.sinh(lam)
        k = mu * lam
        m = np.array([[1, 0, 1, 0], [0, 1, 0, 1],
                      [-c / ch, -s / ch, 1, sh / ch],
                      [(s + k * c) / ch, (-c + k * s) / ch, (sh + k * ch) / ch, (ch + k * sh) / ch]])
        return np.linalg.det(m)

    grid = np.arange(step, top, step)
    values = np.array([det(g) for g in grid])
    roots = []
    for i in np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0][:count]:
        lo, hi = grid[i], grid[i + 1]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.sign(det(mid)) == np.sign(det(lo)):
                lo = mid
            else:
                hi = mid
        roots.append(0.5 * (lo + hi))
    return np.array(roots)


# -- the paper's arms ---------------------------------------------------------------------
def test_two_masses_at_l_and_2l_reproduce_29_and_28():
    ei, l = 1.7, 0.23  # arbitrary: the structure does not depend on them
    beam = beam_from_geometry(ei, [l, 2 * l], [0.3, 0.1])
    # (29): EI·A ∝ [[−96, 60], [15, −12]]; docs/paper-notes.md §1. Exact: EI·A = EI/(7l³)·that.
    assert_allclose(beam.stiffness / beam.stiffness[0, 0],
                    np.array([[-96, 60], [15, -12]]) / -96, rtol=1e-6)
    assert_allclose(beam.stiffness, ei / (7 * l**3) * np.array([[-96, 60], [15, -12]]), rtol=1e-9)
    # (28): H1/H2 = −6.159/2.053 = −3
    assert beam.coupling[0] / beam.coupling[1] == pytest.approx(-3.0, rel=1e-6)


def test_two_mass_preset_is_geometric_with_l_about_6_inches(two_mass):
    preset = two_mass.beam
    a = preset.stiffness
    # H = (x²)ᵀ EI·A with x = (l, 2l): H1 = l²(A11 + 4 A21) fixes l; (29) fixes EI.
    l = math.sqrt(preset.coupling[0] / (a[0, 0] + 4 * a[1, 0]))
    ei = -7 * l**3 * a[0, 0] / 96
    assert l / 0.0254 == pytest.approx(6.05, abs=0.01)  # docs/paper-notes.md §1: l ≈ 6 in
    beam = beam_from_geometry(ei, [l, 2 * l], preset.masses)
    # The printed (28)–(29) are exactly proportional to the geometric ones (1e-9).
    assert_allclose(beam.stiffness, a, rtol=1e-9)
    assert_allclose(beam.input, preset.input, rtol=1e-9)
    assert_allclose(beam.coupling, [-6.159 * LBF_IN, 2.053 * LBF_IN], rtol=1e-9)
    assert beam.coupling_motor == pytest.approx(4.106 * LBF_IN, rel=1e-9)
    arm = Arm("geometric two-mass", beam, MOTOR)
    assert_allclose(arm.natural_frequencies(), [6.014, 40.0116], rtol=1e-4)  # section 6.2
    assert_allclose(arm.non_minimum_phase_zeros(), [35.683], rtol=1e-4)
    assert_allclose(radius_from_identified(preset), [l, 2 * l], rtol=1e-9)


def test_single_mass_reproduces_23_and_24(single_mass):
    c = 0.674 * LBF_IN           # (23): Ct = C(θm − θ1)
    k = 2.3625                   # (24): EI·A = −2.3625 kg/s² with m = 0.054 kg
    x = math.sqrt(c / k)         # H = x²·EI·A = −C
    ei = k * x**3 / 3            # cantilever tip stiffness 3EI/x³
    beam = beam_from_geometry(ei, [x], [0.054])
    assert_allclose(beam.stiffness, [[-k]], rtol=1e-12)
    assert_allclose(beam.input, [k], rtol=1e-12)
    assert_allclose(beam.coupling, [-c], rtol=1e-12)
    assert beam.coupling_motor == pytest.approx(c, rel=1e-12)
    assert_allclose(radius_from_identified(single_mass.beam), [x], rtol=1e-12)
    assert x == pytest.approx(0.1795, abs=1e-4)
    # In general C = x²·3EI/x³ = 3EI/x for one mass.
    other = beam_from_geometry(2.0, [0.4], [1.0])
    assert other.coupling_motor == pytest.approx(3 * 2.0 / 0.4, rel=1e-12)


def test_radius_from_identified_rejects_inconsistent_beams(two_mass):
    b = two_mass.beam
    with pytest.warns(ModelConsistencyWarning, match=r"beam.coupling_motor: expected H\*1 \+ h_\(n\+1\) = 0"):
        skewed = Beam(masses=b.masses, stiffness=b.stiffness, input=b.input,
                      coupling=b.coupling * np.array([1.0, 1.1]), coupling_motor=b.coupling_motor)
    assert radius_from_identified(skewed) is None       # H·1 + h ≠ 0
    flipped = Beam(masses=b.masses, stiffness=b.stiffness, input=b.input,
                   coupling=-b.coupling, coupling_motor=-b.coupling_motor)
    assert radius_from_identified(flipped) is None      # x² < 0
    with pytest.raises(ModelTypeError, match="beam"):
        radius_from_identified("two-mass")


# -- structure of the geometric model -----------------------------------------------------
X5 = np.array([0.07, 0.2, 0.26, 0.5, 0.61])
M5 = np.array([0.03, 0.2, 0.01, 0.1, 0.054])


def test_rigid_rotation_and_coupling_identities():
    beam = beam_from_geometry(1.3, X5, M5)
    scale = np.abs(beam.stiffness).max()
    assert_allclose(beam.input, -beam.stiffness @ np.ones(5), rtol=0, atol=1e-12 * scale)  # B = −A·1
    assert beam.coupling.sum() + beam.coupling_motor == pytest.approx(0.0, abs=1e-12 * scale)
    assert_allclose(beam.coupling, X5**2 @ beam.stiffness, rtol=1e-12)  # H = (x²)ᵀ EI·A
    # masses do not enter A, B, H, h_{n+1} (section 2)
    other = beam_from_geometry(1.3, X5, M5[::-1])
    for name in ("stiffness", "input", "coupling", "coupling_motor"):
        assert_allclose(getattr(other, name), getattr(beam, name), rtol=0, atol=0)


def test_transverse_stiffness_is_the_inverse_compliance_and_spd():
    ei = 1.3
    kc = stiffness_from_beam(beam_from_geometry(ei, X5, M5), X5)
    assert_allclose(kc, kc.T, rtol=1e-10, atol=1e-10 * np.abs(kc).max())
    assert np.all(np.linalg.eigvalsh(kc) > 0)
    assert_allclose(kc @ compliance(ei, X5), np.eye(5), atol=1e-8)
    # EI scales the stiffness linearly
    assert_allclose(stiffness_from_beam(beam_from_geometry(2 * ei, X5, M5), X5), 2 * kc, rtol=1e-12)


def test_clamped_frequencies_match_generalized_eigenproblem():
    ei = 1.3
    arm = Arm("five", beam_from_geometry(ei, X5, M5), MOTOR)
    # Kc y = ω² M y with Kc = inv(compliance), by scipy's generalized symmetric solver
    omega2 = scipy.linalg.eigh(np.linalg.inv(compliance(ei, X5)), np.diag(M5), eigvals_only=True)
    assert_allclose(arm.natural_frequencies(), np.sqrt(omega2), rtol=1e-8)
    assert_allclose(arm.natural_frequencies(), compliance_frequencies(ei, X5, M5), rtol=1e-10)


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_tip_zeros_are_n_minus_1_real_symmetric_pairs(n):
    beam, _ = lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, n)
    lam = tip_zero_lambdas(beam)
    assert lam.size == n - 1
    assert np.all(np.abs(lam.imag) <= 1e-9 * np.abs(lam)) and np.all(lam.real > 0)
    b = np.sqrt(lam.real)
    # cross-check with python-control's invariant zeros of the tip output (rtol 1e-7)
    ss = Arm("lumped", beam, MOTOR).state_space()
    theirs = np.sort(np.real(control.zeros(control.ss(ss.A, ss.B, ss.C[-1:], ss.D[-1:]))))
    assert_allclose(theirs, np.concatenate([-b[::-1], b]), rtol=1e-7)


def test_arm_tip_zeros_for_two_masses():
    # Arm.tip_zeros() (polynomial route) for n = 2: one pair ±b, b from the pencil (1e-8).
    beam = beam_from_geometry(0.8, [0.2, 0.45], [0.07, 0.03])
    zeros = Arm("two", beam, MOTOR).tip_zeros()
    b = math.sqrt(tip_zero_lambdas(beam)[0].real)
    assert zeros.size == 2 and np.all(np.isreal(zeros))
    assert_allclose(np.real(zeros), [-b, b], rtol=1e-8)


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_geometric_beams_property(data):
    n = data.draw(st.integers(1, 6), label="n")
    gaps = data.draw(st.lists(st.floats(0.02, 1.0), min_size=n, max_size=n), label="gaps")
    masses = np.array(data.draw(st.lists(st.floats(0.005, 2.0), min_size=n, max_size=n),
                                label="masses"))
    ei = data.draw(st.floats(0.05, 20.0), label="EI")
    x = np.cumsum(gaps)
    beam = beam_from_geometry(ei, x, masses)
    scale = np.abs(beam.stiffness).max()
    assert_allclose(beam.input, -beam.stiffness.sum(axis=1), rtol=0, atol=1e-11 * scale)
    assert abs(beam.coupling.sum() + beam.coupling_motor) <= 1e-11 * scale * x[-1] ** 2 * n
    arm = Arm("random", beam, MOTOR)
    omega = arm.natural_frequencies()
    assert omega.size == n and np.all(omega > 0)
    # frequencies against the independent compliance route (rtol 1e-7; inverting c instead
    # loses ~eps·cond(c) ≈ 1e-6 on the first mode for clustered radii)
    assert_allclose(omega, compliance_frequencies(ei, x, masses), rtol=1e-7)
    lam = tip_zero_lambdas(beam)
    assert lam.size == n - 1
    assert np.all(np.abs(lam.imag) <= 1e-8 * np.abs(lam)) and np.all(lam.real > 0)  # ±b real
    if n == 2:
        zeros = np.real(arm.tip_zeros())
        assert_allclose(zeros, [-math.sqrt(lam[0].real), math.sqrt(lam[0].real)], rtol=1e-6)


# -- validation ---------------------------------------------------------------------------
@pytest.mark.parametrize("ei, positions, masses, field, error", [
    (0.0, [0.1], [0.1], "flexural_rigidity", ModelError),
    (-1.0, [0.1], [0.1], "flexural_rigidity", ModelError),
    (float("nan"), [0.1], [0.1], "flexural_rigidity", ModelError),
    ("stiff", [0.1], [0.1], "flexural_rigidity", ModelTypeError),
    (True, [0.1], [0.1], "flexural_rigidity", ModelTypeError),
    (1.0, [], [], "positions", ModelError),
    (1.0, [[0.1, 0.2]], [0.1, 0.1], "positions", ModelError),
    (1.0, [0.0, 0.2], [0.1, 0.1], r"positions\[0\]", ModelError),
    (1.0, [-0.1, 0.2], [0.1, 0.1], r"positions\[0\]", ModelError),
    (1.0, [0.2, 0.2], [0.1, 0.1], "strictly increasing", ModelError),
    (1.0, [0.3, 0.2], [0.1, 0.1], "strictly increasing", ModelError),
    (1.0, [0.1, float("inf")], [0.1, 0.1], "positions", ModelError),
    (1.0, "0.1", [0.1], "positions", ModelTypeError),
    (1.0, [0.1, 0.2], [0.1], "masses", ModelError),
    (1.0, [0.1, 0.2], [0.1, 0.0], r"masses\[1\]", ModelError),
    (1.0, [0.1, 0.2], [0.1, -2.0], r"masses\[1\]", ModelError),
    (1.0, [0.1], [float("nan")], "masses", ModelError),
    (1.0, [0.1], ["a"], "masses", ModelTypeError),
])
def test_beam_from_geometry_validation(ei, positions, masses, field, error):
    with pytest.raises(error, match=field):
        beam_from_geometry(ei, positions, masses)


@pytest.mark.parametrize("args, field, error", [
    ((0.0, 2.0, 0.12, 0.0, 4), "length", ModelError),
    ((0.5, -2.0, 0.12, 0.0, 4), "flexural_rigidity", ModelError),
    ((0.5, 2.0, 0.0, 0.0, 4), "linear_density", ModelError),
    ((0.5, 2.0, 0.12, -0.01, 4), "tip_mass", ModelError),
    ((0.5, 2.0, 0.12, 0.0, 0), "lumps", ModelError),
    ((0.5, 2.0, 0.12, 0.0, 2.5), "lumps", ModelTypeError),
    ((0.5, 2.0, 0.12, 0.0, True), "lumps", ModelTypeError),
])
def test_lumped_distributed_beam_validation(args, field, error):
    with pytest.raises(error, match=field):
        lumped_distributed_beam(*args)


def test_frequency_and_table_validation():
    with pytest.raises(ModelError, match="count"):
        euler_bernoulli_frequencies(0.5, 2.0, 0.12, 0.0, count=0)
    with pytest.raises(ModelError, match="tip_mass"):
        euler_bernoulli_frequencies(0.5, 2.0, 0.12, tip_mass=float("inf"))
    with pytest.raises(ModelError, match="lumps"):
        convergence_table(0.5, 2.0, 0.12, 0.0, lumps=())
    with pytest.raises(ModelError, match=r"lumps\[1\]"):
        convergence_table(0.5, 2.0, 0.12, 0.0, lumps=(2, 0))
    with pytest.raises(ModelError, match="modes"):
        convergence_table(0.5, 2.0, 0.12, 0.0, modes=0)


# -- distributed beam ---------------------------------------------------------------------
def test_euler_bernoulli_roots_without_tip_mass():
    lam = np.sqrt(euler_bernoulli_frequencies(1.0, 1.0, 1.0, count=3))
    assert_allclose(lam, [1.8751, 4.6941, 7.8548], atol=5e-5)        # 4 digits
    assert_allclose(lam, [1.875104069, 4.694091133, 7.854757438], rtol=1e-9)
    # ω = λ² sqrt(EI/(ρL⁴)): scaling in L, EI, ρ
    omega = euler_bernoulli_frequencies(0.5, 2.0, 0.12, count=3)
    assert_allclose(omega, lam**2 * math.sqrt(2.0 / (0.12 * 0.5**4)), rtol=1e-12)
    # higher roots approach (k − 1/2)π
    high = np.sqrt(euler_bernoulli_frequencies(1.0, 1.0, 1.0, count=12))
    assert high[-1] == pytest.approx(11.5 * math.pi, rel=1e-9)


@pytest.mark.parametrize("mu", [0.9, 10.0])
def test_euler_bernoulli_roots_with_tip_mass_against_determinant(mu):
    # μ = 0.9 is the docs example (54 g on 0.5 m of 0.12 kg/m); rtol 1e-9
    lam = np.sqrt(euler_bernoulli_frequencies(1.0, 1.0, 1.0, tip_mass=mu, count=3))
    assert_allclose(lam, eb_roots_by_determinant(mu, 3), rtol=1e-9)


def test_heavy_tip_mass_tends_to_rayleigh():
    # heavy tip: ω² → 3EI/(L³(M + 33ρL/140)) (Rayleigh with the static shape), rtol 1e-6
    for mu in (100.0, 1e6):
        lam = math.sqrt(euler_bernoulli_frequencies(1.0, 1.0, 1.0, tip_mass=mu, count=1)[0])
        assert lam == pytest.approx((3 / (mu + 33 / 140)) ** 0.25, rel=1e-6)


def test_lumping_rule():
    beam, x = lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, 5)
    assert_allclose(x, [0.1, 0.2, 0.3, 0.4, 0.5], rtol=1e-12)
    assert_allclose(beam.masses, [0.012] * 4 + [0.006 + 0.054], rtol=1e-12)
    bare, _ = lumped_distributed_beam(0.5, 2.0, 0.12, 0.0, 5)
    assert bare.masses[-1] == pytest.approx(0.006, rel=1e-12)
    # the hub half segment is dropped: total = ρL(1 − 1/(2n)) + tip
    assert beam.masses.sum() == pytest.approx(0.06 * (1 - 0.1) + 0.054, rel=1e-12)
    one, x1 = lumped_distributed_beam(0.5, 2.0, 0.12, 0.0, 1)
    assert one.n == 1 and x1[0] == 0.5


@pytest.mark.parametrize("tip", [0.0, 0.054])
def test_lumped_beam_converges_to_euler_bernoulli(tip):
    rows = convergence_table(0.5, 2.0, 0.12, tip)
    assert [r["lumps"] for r in rows] == [2, 5, 10, 20, 40, 80]
    by_n = {r["lumps"]: r for r in rows}
    assert np.all(np.abs(by_n[40]["relative_errors"]) < 5e-3)          # 40 lumps: < 0.5 %
    for mode in range(3):
        errors = [abs(r["relative_errors"][mode]) for r in rows if r["relative_errors"].size > mode]
        assert all(a > b for a, b in zip(errors, errors[1:])), errors   # strictly decreasing
        # second-order convergence: halving the segment divides the error by ≈ 4
        assert 3.5 < errors[-2] / errors[-1] < 4.5
    # the table's frequencies are those of the Beam it builds (Arm.natural_frequencies)
    beam, _ = lumped_distributed_beam(0.5, 2.0, 0.12, tip, 10)
    assert_allclose(by_n[10]["frequencies"], Arm("b", beam, MOTOR).natural_frequencies()[:3],
                    rtol=1e-9)
    assert_allclose(rows[0]["exact"], euler_bernoulli_frequencies(0.5, 2.0, 0.12, tip, 2), rtol=1e-12)


def test_nodes_at_sensor_radii_are_exact_points_of_the_beam():
    """A node added at a sensor's radius (issue 12): the lumped beam keeps the continuous
    beam's statics exactly there and converges to its frequencies like the uniform one."""
    length, ei, rho, tip = 0.5, 0.1, 0.12, 0.054
    beam, x = lumped_distributed_beam(length, ei, rho, tip, 40, nodes=[0.333, 0.25, 0.5])
    assert x.size == 41 and np.count_nonzero(np.isclose(x, 0.333, rtol=0, atol=1e-15)) == 1
    assert np.all(np.diff(x) > 0) and x[-1] == length
    # the two unequal segments around 0.333 m give half their mass to each end node
    i = int(np.flatnonzero(np.isclose(x, 0.333, rtol=0, atol=1e-15))[0])
    assert_allclose(beam.masses[i], 0.5 * rho * (x[i + 1] - x[i - 1]), rtol=1e-12)
    assert_allclose(beam.masses[i - 1], 0.5 * rho * (x[i] - x[i - 2]), rtol=1e-12)
    # total: the beam less the hub half segment, plus the tip mass
    assert_allclose(beam.masses.sum(), rho * (length - 0.5 * x[0]) + tip, rtol=1e-12)
    # statics: a tip force P deflects the node by the cantilever's P r²(3L − r)/(6EI)
    kc = -(x[:, None] * beam.stiffness) / x[None, :]
    force = np.zeros(x.size)
    force[-1] = 1e-3
    w = np.linalg.solve(kc, force)
    r = 0.333
    assert_allclose(w[i], 1e-3 * r**2 * (3 * length - r) / (6 * ei), rtol=1e-9)
    # dynamics: first three clamped frequencies within 0.5 % of Euler-Bernoulli (as 40
    # uniform lumps are)
    exact = euler_bernoulli_frequencies(length, ei, rho, tip, 3)
    lumped = Arm("b", beam, MOTOR).natural_frequencies()[:3]
    assert np.all(np.abs(lumped / exact - 1) < 5e-3)
    # a node on the grid (0.25 m, the tip) is that node: no duplicate
    same, x0 = lumped_distributed_beam(length, ei, rho, tip, 40, nodes=[0.25, 0.5])
    uniform, xu = lumped_distributed_beam(length, ei, rho, tip, 40)
    assert_allclose(x0, xu, rtol=0, atol=0)
    assert_allclose(same.masses, uniform.masses, rtol=0, atol=0)


@pytest.mark.parametrize("nodes", [[0.0], [-0.1], [0.6], [float("nan")]])
def test_nodes_off_the_beam_are_refused(nodes):
    with pytest.raises(ModelError, match=r"nodes: expected radii in \(0, 0.5\] m"):
        lumped_distributed_beam(0.5, 0.1, 0.12, 0.054, 10, nodes=nodes)
