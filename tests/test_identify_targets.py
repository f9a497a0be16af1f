"""Issue 25's targets (slow): identification of flexarm's own plant and of a 40-lump
distributed beam the model does not contain, and the commands end to end.

Every log is flexarm's own excitation run (``build_controller(arm, "excite")``, 20 s of
excitation) with 1 mrad of mass-angle noise, 2 mrad sensor offsets and the motor starting
at a random fraction of an encoder count; every check is against the simulated arm
itself (its matrices, frequencies and motor), never against what the fit computed.
"""

import dataclasses
import json

import numpy as np
import pytest

import flexarm
from flexarm.analysis.metrics import run_record
from flexarm.analysis.run_log import read_run_log, write_run_log
from flexarm.cli import main
from flexarm.identify import identify, measured_on, validate
from flexarm.identify.logs import experiment_from_log
from flexarm.model.geometry import radius_from_identified

pytestmark = pytest.mark.slow

BAND = (2.0, 100.0)
COUNT = 2 * np.pi / 10000
#: The paper's arms and the three-mass example are undamped (their ζ ends at or near its
#: bound 0); "two-mass@0.005" is the two-mass arm with 0.5 % modal damping.
ARMS = ("single-mass", "two-mass", "examples/three-mass.toml", "two-mass@0.005")
SEEDS = (0, 1, 2)


def _arm(name):
    name, _, zeta = name.partition("@")
    arm = flexarm.load_arm(name)
    if zeta:
        arm = dataclasses.replace(arm, beam=dataclasses.replace(arm.beam, damping=float(zeta)))
    return arm


def _log(arm, seed, path):
    controller = flexarm.build_controller(arm, "excite")
    start = float(np.random.default_rng(1000 + seed).uniform(0.0, COUNT))
    result = flexarm.simulate(arm, controller, seed=seed, initial_motor_angle=start,
                              sensors=flexarm.Sensors(mass_noise=1e-3, mass_offset=0.002))
    write_run_log(result, path)
    return experiment_from_log(read_run_log(path, result.measured_mass_angles.shape[1]),
                               current_limit=3.0, band=BAND)


@pytest.fixture(scope="module")
def own_plant(tmp_path_factory):
    """``{(name, seed): (arm, experiment, identification)}`` for the arms of :data:`ARMS`."""
    folder = tmp_path_factory.mktemp("own")
    out = {}
    for name in ARMS:
        arm = _arm(name)
        radii = radius_from_identified(arm.beam)
        for seed in SEEDS:
            stem = name.replace("/", "_").replace("@", "-")
            experiment = _log(arm, seed, folder / f"{seed}-{stem}.csv")
            out[name, seed] = (arm, experiment, identify(
                [experiment], radii=radii, torque_constant=arm.motor.torque_constant,
                current_limit=3.0, band=BAND))
    return out


@pytest.mark.parametrize("name", ARMS)
def test_the_targets_on_flexarms_own_plant(own_plant, name):
    for seed in SEEDS:
        arm, _, result = own_plant[name, seed]
        derived = result.derived()
        omega = derived["natural_frequencies"][0]
        assert np.all(np.abs(omega / arm.natural_frequencies() - 1) < 0.01)
        assert abs(derived["damping"][0][0] - arm.beam.damping) < 0.001     # 0.1 pp
        if arm.beam.damping > 0:       # estimated, not held at its bound
            assert derived["damping"][1][0] > 0
        for key in ("inertia", "viscous_friction", "coulomb_friction"):
            assert abs(derived[key][0][0] / getattr(arm.motor, key) - 1) < 0.05, key
        assert abs(derived["tip_mass"][0][0] / arm.tip_mass - 1) < 0.03
        # and the residuals are the sensors' noise: the model explains the rest
        np.testing.assert_allclose(result.noise[1:], 1e-3, rtol=0.1)


def test_the_stated_uncertainty_covers_the_error(own_plant):
    """Over 4 arms × 3 seeds, the errors of J, V, CF, the tip mass, the natural
    frequencies and the damping (where estimated) against their stated standard
    deviations: as many within 2 s.d. as a Gaussian puts there (95 %; at least 90 % asked)
    and none beyond 4 (measured: 99 % of 83, the largest 2.3; over 8 seeds 89-97 % per
    arm, the largest 2.9: docs/identification.md). Half the stated deviations fail it (the
    check can fail).
    """
    z = []
    for (name, seed), (arm, _, result) in own_plant.items():
        derived = result.derived()
        truth = {"inertia": arm.motor.inertia, "viscous_friction": arm.motor.viscous_friction,
                 "coulomb_friction": arm.motor.coulomb_friction, "tip_mass": arm.tip_mass,
                 "natural_frequencies": arm.natural_frequencies(), "damping": arm.beam.damping}
        for key, value in truth.items():
            estimate, std = (np.ravel(a) for a in derived[key])
            estimated = std > 0
            z.extend((estimate[estimated] - np.ravel(value)[estimated]) / std[estimated])
    z = np.abs(np.array(z))
    assert np.mean(z <= 2.0) >= 0.90 and z.max() < 4.0, np.round(z, 2)
    assert not (np.mean(2 * z <= 2.0) >= 0.90 and 2 * z.max() < 4.0)


def test_a_wrong_torque_constant_is_a_wrong_mass(own_plant):
    """K is not identifiable: 10 % too large a K makes every mass 10 % too large, which
    the tip-mass target catches and the stated deviation does not cover (the check can
    fail)."""
    arm, experiment, _ = own_plant["two-mass", 0]
    result = identify([experiment], radii=radius_from_identified(arm.beam),
                      torque_constant=1.1 * arm.motor.torque_constant, current_limit=3.0,
                      band=BAND)
    tip, std = (a[0] for a in result.derived()["tip_mass"])
    assert tip / arm.tip_mass == pytest.approx(1.1, rel=2e-3)
    assert abs(tip - arm.tip_mass) > 10 * std
    # the dynamics are the same: the frequencies do not care
    np.testing.assert_allclose(result.arm.natural_frequencies(), arm.natural_frequencies(),
                               rtol=1e-3)


def test_the_commands_end_to_end(tmp_path, capsys):
    """simulate --controller excite --log (twice), identify both logs (--json, --plot),
    load_arm, design, validate (--json) on the log of an adaptive run."""
    log, again = tmp_path / "id.csv", tmp_path / "id2.csv"
    assert main(["simulate", "two-mass", "--controller", "excite", "--noise", "1mrad",
                 "--log", str(log), "--plot", str(tmp_path / "excite.png")]) == 0
    assert main(["simulate", "two-mass", "--controller", "excite", "--noise", "1mrad",
                 "--seed", "1", "--log", str(again)]) == 0
    out = tmp_path / "arm.toml"
    assert main(["identify", str(log), str(again), "--torque-constant", "2.184 lbf*in/A", "--radii",
                 "0.153671 m,0.307341 m", "--distance", "200mrad", "--duration", "0.4s",
                 "--out", str(out), "--json", str(tmp_path / "id.json"),
                 "--plot", str(tmp_path / "id.png")]) == 0
    printed = capsys.readouterr().out
    assert "clamped natural frequencies" in printed and "±" in printed
    text = out.read_text()
    assert "# ±" in text and "(1 s.d.)" in text and "given (--torque-constant)" in text
    arm, true = flexarm.load_arm(out), flexarm.load_arm("two-mass")
    np.testing.assert_allclose(arm.natural_frequencies(), true.natural_frequencies(), rtol=1e-3)
    report = json.loads((tmp_path / "id.json").read_text())
    assert [entry["samples"] for entry in report["logs"]] == [7168, 7168]
    tip = report["parameters"]["tip_mass"]
    assert tip["unit"] == "kg" and 0 < tip["std"] < 1e-3 and abs(tip["value"] - 0.054) < 1e-3
    assert main(["design", str(out), "--json", str(tmp_path / "design.json")]) == 0
    second = tmp_path / "second.csv"
    assert main(["simulate", "two-mass", "--controller", "adaptive", "--noise", "1mrad",
                 "--seed", "3", "--log", str(second)]) == 0
    assert main(["validate", str(out), str(second), "--json", str(tmp_path / "v.json")]) == 0
    fits = json.loads((tmp_path / "v.json").read_text())["fit_percent"]
    assert list(fits) == ["motor", "mass1", "mass2"] and min(fits.values()) > 95


# -- a distributed beam the model does not contain -----------------------------------------
@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    folder = tmp_path_factory.mktemp("beam")
    text = open("examples/distributed-beam.toml", encoding="utf-8").read()
    path = folder / "beam40.toml"
    path.write_text(text.replace("lumps = 10", "lumps = 40"))
    arm = flexarm.load_arm(path)
    experiment = _log(arm, 0, folder / "id.csv")
    _log(arm, 1, folder / "validation.csv")
    result = identify([experiment], radii=[0.25, 0.5], torque_constant=arm.motor.torque_constant,
                      current_limit=3.0, band=BAND, maneuver=arm.maneuver)
    return arm, result, folder / "validation.csv", experiment


def test_the_beams_first_two_frequencies(beam):
    arm, result, _, _ = beam
    np.testing.assert_allclose(result.arm.natural_frequencies(), arm.natural_frequencies()[:2],
                               rtol=0.02)


def test_the_identified_beam_model_validates_on_another_log(beam):
    arm, result, other, _ = beam
    assert validate(result.arm, str(other)).channels[-1].fit_percent >= 80.0
    # a model 30 % light at the tip does not (the check can fail)
    light = result.arm.with_tip_mass(0.7 * result.arm.tip_mass)
    assert validate(light, str(other)).channels[-1].fit_percent < 80.0


@pytest.mark.parametrize("payload", [0.018, 0.054, 0.162])
def test_the_adaptive_controller_from_the_identified_file(beam, tmp_path, payload):
    """Designed from the written file, run on the 40-lump plant measured at the sensors
    (default sensors, 0.1 mrad): stable, and the estimate of the model's tip mass within
    10 % of the identified one plus the payload's change."""
    arm, result, _, experiment = beam
    from flexarm.identify.report import arm_file_text

    path = tmp_path / "identified.toml"
    path.write_text(arm_file_text(result, [experiment]))
    model = flexarm.load_arm(path)
    controller = measured_on(flexarm.build_controller(model, "adaptive"), arm, [0.25, 0.5])
    share = arm.tip_mass - 0.054
    run = flexarm.simulate(arm.with_tip_mass(share + payload), controller, seed=0,
                           duration=controller.horizon + 4.0)
    assert run_record(run, experiment="x", figure=None, controller="adaptive")["stable"]
    estimate = run.payload_estimate - controller.reduction.tip_offset
    assert estimate == pytest.approx(model.tip_mass + payload - 0.054, rel=0.10)


@pytest.mark.parametrize("payload", [0.018, 0.054, 0.162])
def test_the_adaptive_controller_from_the_identified_file_with_1_mrad_sensors(beam, tmp_path,
                                                                              payload):
    """With 1 mrad of mass-sensor noise the adaptive design from the identified two-mass
    model is stable on the 40-lump plant at 1/3, 1 and 3 times the tip mass, the estimate
    within 10 % (docs/identification.md, section 5: it was not, at 54 and 162 g, before
    the four phases' observer and rest test of issue 23)."""
    arm, result, _, experiment = beam
    from flexarm.identify.report import arm_file_text

    path = tmp_path / "identified.toml"
    path.write_text(arm_file_text(result, [experiment]))
    model = flexarm.load_arm(path)
    share = arm.tip_mass - 0.054
    controller = measured_on(flexarm.build_controller(model, "adaptive"), arm, [0.25, 0.5])
    run = flexarm.simulate(arm.with_tip_mass(share + payload), controller, seed=0,
                           sensors=flexarm.Sensors(mass_noise=1e-3),
                           duration=controller.horizon + 4.0)
    record = run_record(run, experiment="x", figure=None, controller="adaptive")
    assert record["stable"] and record["completed"]
    estimate = run.payload_estimate - controller.reduction.tip_offset
    assert estimate == pytest.approx(model.tip_mass + payload - 0.054, rel=0.10)
