"""Issue 25: identification — the excitation, the model on a logged current, the
parametrisation, the starting estimate, the bad-log checks, the arm-file writer and the
validation's figures (fast); the targets of the issue are in tests/test_identify_targets.py
(slow).

Independent references: the simulator's own record of a run (the replay must give it back
bit for bit), the arm's own natural frequencies and matrices (the parametrisation and the
modal scan), numpy's FFT of the designed reference (the band and the crest factor), the
textbook formulas of the fit and the Ljung–Box statistic written out here.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.run_log import read_run_log, write_run_log
from flexarm.cli import main
from flexarm.errors import DesignError
from flexarm.control.excitation import (ExcitationController, build_excitation,
                                         design_excitation)
from flexarm.identify.logs import experiment_from_log, octaves
from flexarm.identify.parameters import Parameters
from flexarm.identify.replay import Replay, applied_current
from flexarm.identify.start import beam_from_modes, modal_scan
from flexarm.identify.validation import validate
from flexarm.model.arm_file import format_arm_file, read_arm_file
from flexarm.model.geometry import radius_from_identified
from flexarm.sim import Sensors

BAND = (2.0, 100.0)


@pytest.fixture(scope="module")
def two_mass_run():
    """An excitation run of the two-mass arm with 1 mrad of mass-angle noise and 2 mrad
    sensor offsets (seed 0)."""
    arm = flexarm.load_arm("two-mass")
    controller = flexarm.build_controller(arm, "excite")
    return arm, flexarm.simulate(arm, controller, seed=0,
                                 sensors=Sensors(mass_noise=1e-3, mass_offset=0.002))


@pytest.fixture(scope="module")
def two_mass_log(two_mass_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("identify") / "id.csv"
    write_run_log(two_mass_run[1], path)
    return path


# -- the excitation ---------------------------------------------------------------------
def _spectrum(signal):
    """One-sided amplitude spectrum of the excitation (its 20 s, ramps included), numpy
    FFT."""
    period = signal.period
    t = np.arange(signal.reference.size) * period - signal.start
    core = (t >= 0) & (t < signal.duration)
    x = signal.reference[core]
    amplitude = 2 * np.abs(np.fft.rfft(x)) / x.size
    omega = 2 * np.pi * np.fft.rfftfreq(x.size, period)
    return omega, amplitude


def test_the_multisine_is_band_limited_and_its_lines_fall_as_one_over_omega(single_mass):
    signal = design_excitation(single_mass.motor)
    assert signal.frequencies.min() >= BAND[0] and signal.frequencies.max() <= BAND[1]
    assert_allclose(signal.amplitudes * signal.frequencies,
                    signal.amplitudes[0] * signal.frequencies[0], rtol=1e-12)
    omega, amplitude = _spectrum(signal)
    power = amplitude**2
    # outside the band only the ramps' leakage: above it nothing, below it little (the
    # ramps spread the largest, lowest lines by about 2π/ramp)
    assert power[omega > 1.2 * BAND[1]].sum() < 1e-8 * power.sum()
    assert power[omega < 0.5 * BAND[0]].sum() < 0.005 * power.sum()
    assert power[(omega >= BAND[0]) & (omega <= BAND[1])].sum() > 0.98 * power.sum()
    # at rest before the start and after the end (the ramps bring it to 0)
    t = np.arange(signal.reference.size) * signal.period - signal.start
    assert np.all(signal.reference[t < 0] == 0.0)
    assert np.all(signal.reference[t > signal.duration] == 0.0)
    assert signal.horizon == pytest.approx(0.5 + 20.0 + 1.0)


def test_the_crest_factor_is_limited_and_a_random_phase_multisine_would_not_be(single_mass):
    signal = design_excitation(single_mass.motor)
    assert signal.crest_factor < 2.0
    # the same lines with random phases: the check can fail
    rng = np.random.default_rng(0)
    t = np.arange(int(20.0 / signal.period)) * signal.period
    gain = single_mass.motor.inertia * signal.frequencies**2
    current = np.sin(np.outer(t, signal.frequencies) + rng.uniform(0, 2 * np.pi,
                                                                      signal.frequencies.size)) @ (gain / signal.frequencies)
    assert np.max(np.abs(current)) / np.sqrt(np.mean(current**2)) > 2.5


def test_the_amplitude_meets_the_angle_and_the_current_budgets(single_mass):
    motor = single_mass.motor
    signal = design_excitation(motor, max_angle=0.1, current_fraction=0.5)
    assert signal.peak_angle == pytest.approx(0.1, rel=1e-12)
    assert signal.peak_current <= 0.5 * motor.current_limit + 1e-12
    # a large travel allowed: then the current budget binds
    wide = design_excitation(motor, max_angle=10.0, current_fraction=0.2)
    assert wide.peak_current == pytest.approx(0.2 * motor.current_limit, rel=1e-6)
    with pytest.raises(DesignError, match="amplitude: expected at most"):
        design_excitation(motor, max_angle=0.1, amplitude=0.2)
    chirp = design_excitation(motor, kind="chirp")
    assert chirp.peak_angle == pytest.approx(0.1, rel=1e-12)
    assert chirp.peak_current <= 0.5 * motor.current_limit + 1e-12
    # a sweep of flat velocity: its current grows with the frequency (crest factor 3.7)
    assert chirp.crest_factor > signal.crest_factor


@pytest.mark.parametrize("options, message", [
    ({"band": (2.0, 600.0)}, "band: expected 0 < low < high <= 523.6 rad/s"),
    ({"band": (5.0, 5.1)}, "holds 1 line"),
    ({"duration": 1.5}, "duration: expected more than the two ramps"),
    ({"kind": "sweep"}, "kind: expected one of multisine, chirp"),
    ({"current_fraction": 1.2}, "current_fraction: expected a share of the current limit"),
])
def test_bad_excitation_options(single_mass, options, message):
    with pytest.raises(DesignError, match=message):
        build_excitation(single_mass, **options)


def test_the_excitation_keeps_the_current_under_the_limit_and_tracks(two_mass_run):
    arm, result = two_mass_run
    margin = 0.9 * arm.motor.current_limit
    assert np.max(np.abs(result.current_command)) < margin
    assert np.max(np.abs(result.current)) < margin   # never the amplifier's limit
    error = result.motor_angle - result.signals["motor_reference"]
    assert np.sqrt(np.mean(error**2)) < 0.02    # rad: the motor follows the reference
    assert np.std(result.signals["motor_reference"]) > 0.01


def test_build_controller_excite_takes_an_arm_or_a_motor(single_mass):
    controller = flexarm.build_controller(single_mass, "excite")
    assert isinstance(controller, ExcitationController) and controller.period == 0.003
    alone = flexarm.build_controller(single_mass.motor, "excite")
    alone.reset()
    for k in range(5):     # any number of mass angles, motor only
        current = alone.step(k * 0.003, 0.0, [0.0, 0.0, 0.0])
        assert math.isfinite(current)
    assert alone.signals() == {"motor_reference": 0.0}
    with pytest.raises(DesignError, match="expected 1 angles"):
        controller.step(0.0, 0.0, [0.0, 0.0])


def test_the_excitation_stops_on_a_bad_reading(single_mass):
    controller = flexarm.build_controller(single_mass, "excite")
    controller.reset()
    controller.step(0.0, 0.0, [0.0])
    assert controller.step(0.003, math.nan, [0.0]) == 0.0
    assert controller.events[0][1] == "excitation-stopped"
    assert controller.step(0.006, 0.0, [0.0]) == 0.0   # and stays stopped
    controller.reset()
    controller.step(0.0, 0.0, [0.0])
    assert controller.step(0.003, 0.5, [0.0]) == 0.0   # 0.5 rad from the reference
    assert "from its reference" in controller.events[0][2]


def test_a_distributed_beam_is_excited_and_logged_at_its_sensors(tmp_path):
    arm = flexarm.load_arm("examples/distributed-beam.toml")
    controller = flexarm.build_controller(arm, "excite")
    result = flexarm.simulate(arm, controller, duration=1.0)
    assert result.measured_mass_angles.shape[1] == 2 and result.mass_angles.shape[1] == arm.n
    write_run_log(result, tmp_path / "beam.csv")
    assert read_run_log(tmp_path / "beam.csv", 2).n == 2


# -- the model on the logged current ----------------------------------------------------------
def test_the_replay_is_the_simulated_run_bit_for_bit(two_mass_run):
    arm, result = two_mass_run
    replay = Replay(arm, applied_current(result.current_command), result.period)
    assert np.array_equal(replay.angles[:, 0], result.motor_angle)
    assert np.array_equal(replay.angles[:, 1:], result.mass_angles)
    # the one-sample delay matters: without it the replay is another run
    late = Replay(arm, result.current_command, result.period)
    assert np.max(np.abs(late.angles[:, 0] - result.motor_angle)) > 1e-3


# -- the parametrisation -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["single-mass", "two-mass", "examples/three-mass.toml"])
def test_the_parameters_give_back_the_arm(name):
    arm = flexarm.load_arm(name)
    radii = radius_from_identified(arm.beam)
    parameters = Parameters.from_arm(arm, radii)
    again = Parameters.from_vector(parameters.vector(), arm.n)
    rebuilt = again.arm(radii=radii, torque_constant=arm.motor.torque_constant,
                        current_limit=arm.motor.current_limit)
    assert_allclose(rebuilt.beam.masses, arm.beam.masses, rtol=1e-12)
    assert_allclose(rebuilt.beam.stiffness, arm.beam.stiffness, rtol=1e-9, atol=1e-12)
    assert_allclose(rebuilt.beam.coupling, arm.beam.coupling, rtol=1e-9)
    assert_allclose(again.natural_frequencies(), arm.natural_frequencies(), rtol=1e-12)
    assert rebuilt.motor.inertia == pytest.approx(arm.motor.inertia, rel=1e-12)
    # the data give m x²: masses at other radii are other masses, the same dynamics
    moved = again.arm(radii=2 * radii, torque_constant=arm.motor.torque_constant,
                      current_limit=3.0)
    assert_allclose(moved.beam.masses, arm.beam.masses / 4, rtol=1e-12)
    assert_allclose(moved.natural_frequencies(), arm.natural_frequencies(), rtol=1e-12)


# -- the starting estimate ---------------------------------------------------------------
def test_the_modal_scan_finds_the_modes(two_mass_run, two_mass_log):
    arm, _ = two_mass_run
    experiment = experiment_from_log(read_run_log(two_mass_log, 2), current_limit=3.0, band=BAND)
    modal = modal_scan([experiment], 2, BAND)
    assert_allclose(modal.omega, arm.natural_frequencies(), rtol=1e-3)
    assert_allclose(modal.noise, 1e-3, rtol=0.1)          # what is left is the sensors' noise
    a, _ = arm.beam_matrices()
    assert_allclose(beam_from_modes(modal), a, rtol=0.05, atol=0.05 * np.abs(a).max())


# -- bad logs ------------------------------------------------------------------------------
IDENTIFY = ["--torque-constant", "0.2468 N*m/A", "--radii", "0.1537 m,0.3073 m"]


def _identify_error(capsys, log, *extra):
    capsys.readouterr()
    assert main(["identify", str(log), *IDENTIFY, "--out", str(log.parent / "arm.toml"),
                 *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexarm: error: ")
    assert not (log.parent / "arm.toml").exists()
    return err


def _edited(two_mass_log, tmp_path, name, change):
    frame = pd.read_csv(two_mass_log)
    frame = change(frame)
    path = tmp_path / name
    frame.to_csv(path, index=False, float_format="%.17g")
    return path


def test_a_log_too_short(capsys, tmp_path, two_mass_log):
    log = _edited(two_mass_log, tmp_path, "short.csv", lambda f: f.iloc[:1000])
    err = _identify_error(capsys, log)
    assert "short.csv: column 't_s', row 1000: the log ends 2.997 s after its first sample; " \
           "expected at least 5 s" in err


def test_a_saturated_current(capsys, tmp_path, two_mass_log):
    def saturate(frame):
        frame.loc[3000:3004, "current_command_A"] = 3.0
        return frame
    log = _edited(two_mass_log, tmp_path, "saturated.csv", saturate)
    err = _identify_error(capsys, log)
    assert ("saturated.csv: column 'current_command_A', row 3001: found 3 A, at the current "
            "limit 3 A (--current-limit)") in err
    # the applied current of the log says so too, wherever the command is below the limit
    log = _edited(two_mass_log, tmp_path, "applied.csv",
                  lambda f: f.assign(applied_current_A=f["applied_current_A"].clip(-0.3, 0.3)))
    err = _identify_error(capsys, log)
    assert "applied.csv: column 'applied_current_A', row" in err and "saturated" in err
    # a lower --current-limit is refused where the command reaches it
    err = _identify_error(capsys, two_mass_log, "--current-limit", "0.4A")
    assert "column 'current_command_A', row" in err and "at the current limit 0.4 A" in err


def test_no_motion_in_a_band(capsys, tmp_path, two_mass_log):
    import scipy.signal

    def slow(frame):    # the motor angle low-passed at 20 rad/s: nothing above 32 rad/s
        b, a = scipy.signal.butter(8, 20.0 * 0.003 / np.pi)
        frame["motor_angle_rad"] = scipy.signal.filtfilt(b, a, frame["motor_angle_rad"])
        frame["motor_angle_rad"] = np.round(frame["motor_angle_rad"] / (2 * np.pi / 1e4)) \
            * (2 * np.pi / 1e4)
        return frame
    log = _edited(two_mass_log, tmp_path, "slow.csv", slow)
    err = _identify_error(capsys, log)
    assert "slow.csv: column 'motor_angle_rad', rows 1-7168: no motion between 32 and 64 " \
           "rad/s" in err
    assert octaves((2.0, 100.0))[-2:] == [(32.0, 64.0), (64.0, 100.0)]


def test_a_log_of_another_arm(capsys, tmp_path, two_mass_log):
    err = _identify_error(capsys, two_mass_log, "--radii", "0.1 m,0.2 m,0.3 m")
    assert ("id.csv: found 2 mass-angle columns (mass1_angle_rad, mass2_angle_rad); expected 3 "
            "for an arm of 3 masses") in err
    err = _identify_error(capsys, two_mass_log, "--masses", "3")
    assert "--masses: 3, but --radii gives 2 radii; expected one radius per mass" in err


def test_non_uniform_sampling(capsys, tmp_path, two_mass_log):
    def jitter(frame):
        frame.loc[500, "t_s"] += 0.0005
        return frame
    log = _edited(two_mass_log, tmp_path, "jitter.csv", jitter)
    err = _identify_error(capsys, log)
    assert "jitter.csv: column 't_s', row 501: found a step of 0.0035 s" in err


def test_a_log_that_does_not_start_at_rest(capsys, tmp_path, two_mass_log):
    log = _edited(two_mass_log, tmp_path, "moving.csv", lambda f: f.iloc[800:])
    err = _identify_error(capsys, log)
    assert "moving.csv: column 'motor_angle_rad', row" in err and "start at rest" in err


@pytest.mark.parametrize("options, message", [
    (["--torque-constant", "0.2468"], "--torque-constant: '0.2468' has no unit"),
    (["--radii", "0.1 m,"], "--radii: expected radii separated by commas"),
    (["--radii", "0.3 m,0.1 m"], "--radii: expected increasing radii > 0 m"),
    (["--band", "2 rad/s"], "--band: expected two frequencies"),
    (["--band", "2 rad/s,900 rad/s"], "--band: expected a top at most 523.6 rad/s"),
    (["--duration", "-1 s"], "--duration: expected a value > 0"),
])
def test_bad_identify_options(capsys, two_mass_log, options, message):
    err = _identify_error(capsys, two_mass_log, *options)
    assert message in err


def test_bad_output_paths(capsys, two_mass_log):
    capsys.readouterr()
    assert main(["identify", str(two_mass_log), *IDENTIFY, "--out", "arm.txt"]) == 2
    assert "--out: expected an arm file path ending in .toml" in capsys.readouterr().err
    assert main(["identify", str(two_mass_log), *IDENTIFY, "--out", "a.toml",
                 "--plot", "a.toml"]) == 2
    assert "--plot: 'a.toml' has no supported image suffix" in capsys.readouterr().err


# -- the arm file writer -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["single-mass", "two-mass", "examples/three-mass.toml"])
def test_the_written_arm_file_reads_back_to_the_same_arm(tmp_path, name):
    arm = flexarm.load_arm(name)
    path = tmp_path / "arm.toml"
    path.write_text(format_arm_file(arm, header="a header\nof two lines",
                                    comments={"motor.inertia": "± 1e-6", "beam.stiffness": "±"}))
    back = read_arm_file(path)
    assert back.motor == arm.motor and back.maneuver == arm.maneuver
    for field in ("masses", "stiffness", "input", "coupling"):
        assert np.array_equal(getattr(back.beam, field), getattr(arm.beam, field))
    assert back.beam.coupling_motor == arm.beam.coupling_motor
    assert dict(back.controller_options) == dict(arm.controller_options)
    text = path.read_text()
    assert text.startswith("# a header\n# of two lines\n") and "# ± 1e-6" in text


# -- the validation's figures ------------------------------------------------------------
def test_the_validation_of_the_true_arm_on_its_own_log(two_mass_run, two_mass_log):
    arm, result = two_mass_run
    validation = validate(arm, str(two_mass_log))
    measured = np.column_stack([result.measured_motor_angle, result.measured_mass_angles])
    # written out: fit = 100 (1 − ‖y − ŷ‖/‖y − ȳ‖) with ŷ the true angles plus the offsets
    for index, channel in enumerate(validation.channels):
        y = measured[:, index]
        truth = np.column_stack([result.motor_angle, result.mass_angles])[:, index]
        y_hat = truth + np.mean(y - truth)
        expected = 100 * (1 - np.linalg.norm(y - y_hat) / np.linalg.norm(y - y.mean()))
        assert channel.fit_percent == pytest.approx(expected, rel=1e-9)
    assert_allclose(validation.offsets[1:], 0.002, atol=1e-4)   # the sensors' offsets
    masses = validation.channels[1:]
    assert all(c.white for c in masses)                      # what is left is white noise
    assert all(abs(c.rms_error - 1e-3) < 5e-5 for c in masses)


def test_the_validation_sees_a_wrong_model(two_mass_run, two_mass_log):
    arm, _ = two_mass_run
    stiff = arm.with_tip_mass(arm.tip_mass * 0.8)   # the tip 20 % light: its modes move
    validation = validate(stiff, str(two_mass_log))
    tip = validation.channels[-1]
    assert tip.fit_percent < 50 and not tip.white
    # the worst band holds the first mode (6 rad/s), whose frequency moved most
    assert tip.worst_band[0] <= arm.natural_frequencies()[0] < tip.worst_band[1]


def test_the_ljung_box_statistic(two_mass_run):
    from flexarm.identify.validation import _ljung_box

    rng = np.random.default_rng(1)
    e = rng.standard_normal(5000)
    rho, p = _ljung_box(e, 25)
    n = e.size
    c = np.array([np.sum((e[:-k] - e.mean()) * (e[k:] - e.mean())) for k in range(1, 26)])
    q = n * (n + 2) * np.sum((c / np.sum((e - e.mean()) ** 2)) ** 2 / (n - np.arange(1, 26)))
    import scipy.stats
    assert p == pytest.approx(scipy.stats.chi2.sf(q, 25), rel=1e-12) and p > 0.01
    assert _ljung_box(np.sin(np.arange(5000) * 0.1) + 0.1 * e, 25)[1] < 1e-6


def test_validate_command(capsys, tmp_path, two_mass_log):
    path = tmp_path / "arm.toml"
    path.write_text(format_arm_file(flexarm.load_arm("two-mass")))
    capsys.readouterr()
    assert main(["validate", str(path), str(two_mass_log), "--json", str(tmp_path / "v.json"),
                 "--plot", str(tmp_path / "v.png")]) == 0
    out = capsys.readouterr().out
    assert "mass2 (tip)" in out and "fit [%]" in out
    report = json.loads((tmp_path / "v.json").read_text())
    assert list(report["fit_percent"]) == ["motor", "mass1", "mass2"]
    assert report["tip_fit_percent"] == report["fit_percent"]["mass2"] > 95
    assert (tmp_path / "v.png").stat().st_size > 10_000
    # a log of another arm: one line, exit 2
    assert main(["validate", "single-mass", str(two_mass_log)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expected 1 for an arm of 1 mass" in err


# -- the excitation's band on the command line -------------------------------------------
def test_band_option_reads_hertz_as_cycles():
    from flexarm.cli.common import band_option

    # pint takes the radian as dimensionless: 1 Hz would become 1 rad/s without the 2π
    assert band_option("0.5Hz,10 Hz") == pytest.approx((np.pi, 20 * np.pi), rel=1e-12)
    assert band_option("2 rad/s,100 rad/s") == (2.0, 100.0)
    assert band_option(None) == BAND


def _shares(motor):
    """Shares of the motor angle's power in 5-30 rad/s and above 45 rad/s (numpy FFT)."""
    omega = 2 * np.pi * np.fft.rfftfreq(motor.size, 0.003)
    power = np.abs(np.fft.rfft(motor - motor.mean())) ** 2
    return (power[(omega >= 5.0) & (omega <= 30.0)].sum() / power.sum(),
            power[omega > 45.0].sum() / power.sum())


def test_simulate_excites_the_band_asked(capsys, tmp_path, two_mass_run):
    log = tmp_path / "band.csv"
    assert main(["simulate", "two-mass", "--controller", "excite", "--band", "5 rad/s,30 rad/s",
                 "--log", str(log)]) == 0
    inside, above = _shares(read_run_log(log, 2).motor_angle)
    # measured: 0.85 and 0.0034 (the hub's sticks and the ramps spread some power)
    assert inside > 0.8 and above < 0.01
    # the default band's run: 0.33 and 0.023 (the check can fail)
    default_inside, default_above = _shares(two_mass_run[1].measured_motor_angle)
    assert default_inside < 0.5 and default_above > 0.015


@pytest.mark.parametrize("options, message", [
    (["--band", "1 rad/s,10 rad/s"], "--band: the band of the excitation; expected it with "
                                     "--controller excite, got --controller adaptive"),
    (["--controller", "excite", "--band", "1Hz,100Hz"], "--band: '1Hz,100Hz': expected 0 < low "
                                                        "< high <= 523.6 rad/s"),
])
def test_bad_band_options(capsys, tmp_path, options, message):
    capsys.readouterr()
    assert main(["simulate", "two-mass", *options, "--log", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "x.csv").exists()
