"""Arm files: TOML with units, the presets shipped as files, clear errors."""

import textwrap

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.errors import ModelError, ModelTypeError, UnitError
from flexarm.model.arm_file import MAX_FILE_BYTES, read_arm_file

from arm_texts import MOTOR, SINGLE_MASS_BEAM


IDENTIFIED = MOTOR + SINGLE_MASS_BEAM + """
[maneuver]
distance = "0.3 rad"
duration = "1000 ms"
"""


def _write(tmp_path, text, name="arm.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_identified_file_equals_the_single_mass_preset(tmp_path):
    arm = flexarm.load_arm(_write(tmp_path, 'name = "copy"\n' + IDENTIFIED))
    preset = flexarm.load_arm("single-mass")
    assert arm.name == "copy"
    assert_allclose(arm.beam.stiffness, preset.beam.stiffness, rtol=1e-12)
    assert_allclose(arm.beam.coupling, preset.beam.coupling, rtol=1e-12)
    assert_allclose(arm.motor.inertia, preset.motor.inertia, rtol=1e-5)
    assert arm.maneuver == flexarm.Maneuver(distance=0.3, duration=1.0)
    assert_allclose(arm.tip_transfer_function().den[0][0], [1, 0, 43.75], rtol=1e-12)


def test_presets_are_shipped_as_arm_files():
    from importlib import resources
    names = sorted(p.name for p in resources.files("flexarm.model.presets").iterdir()
                   if p.name.endswith(".toml"))
    assert names == ["single-mass.toml", "two-mass.toml"]
    two = flexarm.load_arm("two-mass")
    a, _ = two.beam_matrices()
    # M^-1 EI A exactly as printed in (29) (paper units: lb)
    assert_allclose(a, np.array([[-176.6032, 110.377], [27.59425, -22.0754]]) / 0.12136, rtol=1e-12)


@pytest.mark.parametrize("edit, error, message", [
    (lambda t: t.replace('masses = ["54 g"]', 'masses = ["20 m"]'), UnitError,
     r"\[beam\] masses\[0\]: '20 m' has units of \[length\]"),
    (lambda t: t.replace('masses = ["54 g"]', 'masses = ["-54 g"]'), ModelError, "beam.masses\\[0\\]"),
    (lambda t: t.replace('inertia = "6.24693e-4 kg*m^2"', 'inertai = "6.24693e-4 kg*m^2"'), ModelError,
     r"\[motor\] inertai: unknown key"),
    (lambda t: t.replace('inertia = "6.24693e-4 kg*m^2"\n', ''), ModelError, r"\[motor\] inertia: missing"),
    (lambda t: t.replace('[maneuver]', '[maneuvre]'), ModelError, "top level\\] maneuvre: unknown key"),
    (lambda t: t.replace('masses = ["54 g"]', 'masses = ["54 g"]\ndampin = 0.01'), ModelError,
     r"\[beam\] dampin: unknown key for the identified form; expected one of coupling, "
     r"coupling_motor, damping, input, masses, stiffness"),
    (lambda t: t.replace('stiffness = [["-2362.5 g/s^2"]]', 'stiffness = ["-2362.5 g/s^2"]'), ModelError,
     r"\[beam\] stiffness: expected a list of rows"),
    (lambda t: t.replace('input = ["2362.5 g/s^2"]', 'input = ["2362.5 g/s^2", "1 N/m"]'), ModelError,
     r"beam.input: expected shape \(1,\)"),
    (lambda t: t.replace('duration = "1000 ms"', 'duration = "-1 s"'), ModelError, "maneuver.duration"),
    (lambda t: t.replace('coupling_motor = "0.674 lbf*in/rad"', 'coupling_motor = ["0.674 lbf*in/rad"]'),
     ModelTypeError, r"\[beam\] coupling_motor: expected one quantity"),
    (lambda t: "name = 3\n" + t, ModelTypeError, "name: expected a non-empty string"),
])
def test_bad_files_name_the_field(tmp_path, edit, error, message):
    with pytest.raises(error, match=message):
        read_arm_file(_write(tmp_path, edit(IDENTIFIED)))


def test_unreadable_files(tmp_path):
    with pytest.raises(ModelError, match="not valid TOML"):
        read_arm_file(_write(tmp_path, "[motor\n"))
    with pytest.raises(ModelError, match="cannot read it"):
        read_arm_file(tmp_path / "missing.toml")
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (MAX_FILE_BYTES + 10))
    with pytest.raises(ModelError, match="at most"):
        read_arm_file(big)
    with pytest.raises(ModelError, match="missing section \\[beam\\]"):
        read_arm_file(_write(tmp_path, MOTOR))
    with pytest.raises(ModelError, match="cannot tell the form"):
        read_arm_file(_write(tmp_path, MOTOR + '[beam]\nmasses = ["1 g"]\n'))


def test_geometry_form_builds_the_beam_from_radii(tmp_path):
    from flexarm.model.geometry import beam_from_geometry
    text = MOTOR + """
[beam]
flexural_rigidity = "0.05 N*m^2"
positions = ["10 cm", "0.25 m", "400 mm"]
masses = ["20 g", "15 g", "60 g"]
"""
    arm = read_arm_file(_write(tmp_path, text))
    expected = beam_from_geometry(0.05, [0.10, 0.25, 0.40], [0.020, 0.015, 0.060])
    assert_allclose(arm.beam.stiffness, expected.stiffness, rtol=1e-12)
    assert arm.n == 3 and arm.tip_mass == pytest.approx(0.060)
    with pytest.raises(ModelError, match="positions: 2 entries but masses has 3"):
        read_arm_file(_write(tmp_path, text.replace('"0.25 m", ', "")))


def test_distributed_form_lumps_the_beam(tmp_path):
    from flexarm.model.geometry import euler_bernoulli_frequencies
    text = MOTOR + """
[beam]
length = "0.5 m"
flexural_rigidity = "2 N*m^2"
linear_density = "0.12 kg/m"
tip_mass = "54 g"
lumps = 40
"""
    arm = read_arm_file(_write(tmp_path, text))
    assert arm.n == 40
    exact = euler_bernoulli_frequencies(0.5, 2.0, 0.12, 0.054, count=3)
    assert_allclose(arm.natural_frequencies()[:3], exact, rtol=5e-3)
    with pytest.raises(ModelTypeError, match="lumps: expected an integer"):
        read_arm_file(_write(tmp_path, text.replace("lumps = 40", 'lumps = "40"')))
    with pytest.raises(ModelError, match="unknown key"):
        read_arm_file(_write(tmp_path, text.replace("lumps = 40", "lumps = 40\npositions = []")))


#: The distributed beam of examples/distributed-beam.toml, without its lumps.
EXAMPLE_BEAM = """
[beam]
length = "0.5 m"
flexural_rigidity = "0.1 N*m^2"
linear_density = "0.12 kg/m"
tip_mass = "54 g"
"""


def test_sensors_anywhere_on_a_distributed_beam(tmp_path):
    """`[sensors] positions` off the lumps' grid (issue 12): a node is added there, the
    controller measures it and the simulator reads the plant's angle of that node."""
    from flexarm.sim.sensors import Sensors
    text = MOTOR + EXAMPLE_BEAM + """lumps = 10
damping = 0.005

[maneuver]
distance = "200 mrad"
duration = "0.8 s"

[sensors]
positions = ["0.33 m", "0.5 m"]
"""
    arm = read_arm_file(_write(tmp_path, text))
    x = flexarm.model.geometry.radius_from_identified(arm.beam)
    assert arm.n == 11
    node = int(np.argmin(np.abs(x - 0.33)))
    assert x[node] == pytest.approx(0.33, rel=1e-9)
    ctrl = flexarm.build_controller(arm, "nominal")
    assert_allclose(ctrl.reduction.positions, [0.33, 0.5], rtol=1e-9)
    result = flexarm.simulate(arm, ctrl, duration=0.5, sensors=Sensors.ideal())
    assert_allclose(result.measured_mass_angles, result.mass_angles[:, [node, arm.n - 1]],
                    rtol=0, atol=0)
    assert np.ptp(result.mass_angles[:, node]) > 0.05        # it moved: the check can fail
    with pytest.raises(ModelError, match=r"\[sensors\] positions: \[0.6\] m is not on the beam"):
        read_arm_file(_write(tmp_path, text.replace('"0.33 m", "0.5 m"', '"0.6 m", "0.5 m"')))


def test_one_lump_of_a_distributed_beam_warns_of_the_hidden_zero(tmp_path):
    """One lump has a minimum-phase tip; the beam (any finer lumping) has not (issue 12):
    the file loads, with a warning that names the zero."""
    from flexarm.errors import ModelConsistencyWarning
    text = MOTOR + EXAMPLE_BEAM + "lumps = 1\n"
    with pytest.warns(ModelConsistencyWarning, match=r"lumps = 1: .* tip zero is at 41.17 rad/s"):
        arm = read_arm_file(_write(tmp_path, text))
    assert arm.n == 1 and arm.is_minimum_phase()
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        two = read_arm_file(_write(tmp_path, text.replace("lumps = 1", "lumps = 2")))
    assert not two.is_minimum_phase()


def test_example_arm_file_loads():
    from pathlib import Path
    arm = flexarm.load_arm(Path(__file__).parents[1] / "examples" / "three-mass.toml")
    assert arm.n == 3 and arm.non_minimum_phase_zeros().size == 2


def test_controller_section_sets_build_controller_defaults(tmp_path):
    text = IDENTIFIED + """
[controller]
estimator = "intermediate"
"""
    arm = read_arm_file(_write(tmp_path, text))
    assert arm.controller_options == {"estimator": "intermediate"}
    assert flexarm.build_controller(arm, "adaptive").estimator.method == "intermediate"
    # an explicit argument wins
    ctrl = flexarm.build_controller(arm, "adaptive", estimator="acceleration")
    assert ctrl.estimator.method == "acceleration"
    # and the options survive with_tip_mass
    assert arm.with_tip_mass(0.1).controller_options == {"estimator": "intermediate"}
    with pytest.raises(ModelError, match=r"\[controller\] feedback: expected one of auto, lqr, sampled"):
        read_arm_file(_write(tmp_path, text.replace('estimator = "intermediate"', 'feedback = "magic"')))
    with pytest.raises(ModelError, match=r"\[controller\] state_weight: expected 2 numbers"):
        read_arm_file(_write(tmp_path, text.replace('estimator = "intermediate"', "state_weight = [1]")))


@pytest.mark.parametrize("method", ["double-integration", "acceleration", "intermediate",
                                    "output-error"])
def test_controller_section_takes_every_estimator_the_design_takes(tmp_path, method):
    # the arm file's list is the design's (flexarm.names): it once refused output-error,
    # which build_controller and `flexarm estimate --estimator` accept
    text = MOTOR + """
[beam]
flexural_rigidity = "0.05 N*m^2"
positions = ["0.25 m", "0.5 m"]
masses = ["20 g", "40 g"]

[maneuver]
distance = "0.2 rad"
duration = "0.4 s"

[controller]
estimator = "%s"
""" % method
    arm = read_arm_file(_write(tmp_path, text))
    assert arm.controller_options == {"estimator": method}
    assert not arm.is_minimum_phase()
    assert flexarm.build_controller(arm, "adaptive").estimator.method == method


def test_controller_section_choices_are_the_registry_s():
    from flexarm import names
    from flexarm.model import arm_file

    assert arm_file._CONTROLLER_CHOICES == {"feedback": names.FEEDBACK_KINDS,
                                            "retune": names.RETUNE_METHODS,
                                            "estimator": names.ESTIMATOR_METHODS}
    assert "output-error" in names.ESTIMATOR_METHODS
