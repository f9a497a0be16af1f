"""The arm seen from above (flexarm.report.animate, ``flexarm animate``; issue 29): the
beam's shape against the cantilever's compliance, the drawn tip against the logged
angles, the frame count, and what bad input gets."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flexarm
from flexarm.analysis.run_log import read_run_log
from flexarm.cli import main
from flexarm.errors import FlexarmValueError, ModelError
from flexarm.model.geometry import massless_beam_shape, radius_from_identified
from flexarm.report.animate import (ArmMotion, animation_figure, beam_points, frame_times,
                                    write_animation)

PERIOD = 0.003


def _compliance(a, b, ei):
    """Cantilever compliance c(a, b) = min²(3 max − min)/(6EI) (independent formula)."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return lo**2 * (3 * hi - lo) / (6 * ei)


def test_beam_shape_is_the_cantilever_under_the_masses_loads():
    """Any loads F at the masses deflect them by w = c F; between the masses the drawn
    shape is c(r, x) F, the massless beam's exact deflection (its own cubic)."""
    x = np.array([0.08, 0.2, 0.31, 0.45])
    loads = np.array([[1.0, -2.0, 0.5, 0.3], [0.0, 0.0, 0.0, 1.0]])
    w = loads @ _compliance(x[:, None], x[None, :], 2.0).T
    r = np.linspace(0.0, 0.45, 91)
    expected = loads @ _compliance(x[None, :], r[:, None], 2.0).T
    assert_allclose(massless_beam_shape(x, w, r), expected, rtol=0, atol=1e-13 * np.abs(w).max())
    # one mass: the tip-loaded cantilever's x²(3L − x)/(2L³)
    assert_allclose(massless_beam_shape([0.3], [0.01], r[r <= 0.3]),
                    0.01 * r[r <= 0.3] ** 2 * (0.9 - r[r <= 0.3]) / (2 * 0.3**3), atol=1e-15)
    # a straight line through the masses is not the beam's shape (the check can fail)
    assert np.abs(massless_beam_shape(x, w[1], r) - np.interp(r, np.r_[0, x], np.r_[0, w[1]])).max() > 1e-3 * np.abs(w).max()
    with pytest.raises(ModelError, match=r"deflections: expected 4 per frame"):
        massless_beam_shape(x, [1.0, 2.0], r)


def _synthetic_log(path, arm, seconds=1.2, phases=True):
    """A run log of ``arm`` (2 masses) with made-up angles that bend the beam."""
    t = np.arange(int(round(seconds / PERIOD)) + 1) * PERIOD
    motor = 0.3 * np.sin(2 * np.pi * 0.7 * t)
    mass1 = motor + 0.02 * np.sin(2 * np.pi * 3.0 * t)
    mass2 = motor - 0.05 * np.sin(2 * np.pi * 2.0 * t + 0.4)
    current = 2.5 * np.sin(2 * np.pi * 1.3 * t)
    reference = 0.3 * np.sin(2 * np.pi * 0.7 * (t - 0.05))
    phase = np.minimum(4, np.floor(t / 0.3))
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        names = ["t_s", "motor_angle_rad", "mass1_angle_rad", "mass2_angle_rad",
                 "current_command_A", "tip_reference_rad"] + (["phase"] if phases else [])
        writer.writerow(names)
        for row in zip(t, motor, mass1, mass2, current, reference, phase):
            writer.writerow([repr(float(v)) for v in row[:len(names)]])
    return read_run_log(path, arm.n)


@pytest.fixture(scope="module")
def two_mass():
    return flexarm.load_arm("two-mass")


@pytest.fixture(scope="module")
def motion(two_mass, tmp_path_factory):
    log = _synthetic_log(tmp_path_factory.mktemp("log") / "run.csv", two_mass)
    return ArmMotion.from_log(two_mass, log)


def test_drawn_tip_and_masses_are_the_logged_angles(motion, two_mass):
    figure, times, draw = animation_figure(motion, fps=20, speed=1.0)
    artists = figure.animation_artists
    radii = radius_from_identified(two_mass.beam)
    assert_allclose(radii, [0.153671, 0.307341], rtol=2e-6)   # docs/distributed-beams.md
    rows = np.searchsorted(motion.t, times + 1e-9, side="right") - 1
    tips, masses, beam_ends, ghosts = [], [], [], []
    for k in range(times.size):
        draw(k)
        x, y = artists["tip"].get_data()
        tips.append([x[0], y[0]])
        masses.append([d.center for d in artists["masses"]])
        bx, by = artists["beam"].get_data()
        beam_ends.append([bx[0], by[0], bx[-1], by[-1]])
        gx, gy = artists["ghost"].get_data()
        ghosts.append([gx[-1], gy[-1]])
    logged = motion.mass_angles[rows]
    expected_tip = radii[-1] * np.column_stack([np.cos(logged[:, 1]), np.sin(logged[:, 1])])
    assert_allclose(tips, expected_tip, rtol=0, atol=1e-12)
    assert_allclose(np.array(masses)[:, 0], radii[0] * np.column_stack(
        [np.cos(logged[:, 0]), np.sin(logged[:, 0])]), rtol=0, atol=1e-12)
    assert_allclose(np.array(beam_ends)[:, :2], 0.0, atol=1e-15)       # clamped at the hub
    assert_allclose(np.array(beam_ends)[:, 2:], expected_tip, atol=1e-12)  # through the tip
    ref = motion.tip_reference[rows]
    assert_allclose(ghosts, radii[-1] * np.column_stack([np.cos(ref), np.sin(ref)]), atol=1e-12)
    # the counterpart: the motor angle is not what is drawn at the tip (it bends)
    assert np.abs(np.array(tips)[:, 1] - radii[-1] * np.sin(motion.motor_angle[rows])).max() > 1e-3
    # text and current bar of the last frame drawn
    assert f"t = {motion.t[rows[-1]]:6.3f} s" in artists["text"].get_text()
    assert "phase 4 hold" in artists["text"].get_text()   # t = 1.2 s: floor(1.2 / 0.3) = 4
    draw(int(0.95 * 20))
    assert "phase 3 move" in artists["text"].get_text()
    assert_allclose(artists["current"].get_width(), motion.current[rows[int(0.95 * 20)]])


def test_beam_between_the_masses_follows_the_hub_rotation_plus_deflection(motion):
    rows = np.array([0, 100, 250])
    x, y = beam_points(motion, rows)
    r = np.hypot(x, y)
    angle = np.arctan2(y, x)
    radii = motion.positions()
    deflection = radii * (motion.mass_angles[rows] - motion.motor_angle[rows][:, None])
    w = massless_beam_shape(radii, deflection, r[0])
    inner = r[0] > 0
    assert_allclose(angle[:, inner], motion.motor_angle[rows][:, None] + w[:, inner] / r[0][inner],
                    atol=1e-12)


@pytest.mark.parametrize("fps, speed", [(25, 1.0), (10, 2.0), (30, 0.5), (7, 3.0)])
def test_frame_count_is_duration_times_fps_over_speed(motion, fps, speed):
    times, rows = frame_times(motion.t, fps=fps, speed=speed)
    duration = motion.t[-1] - motion.t[0]
    assert times.size == math.floor(duration * fps / speed + 1e-9) + 1
    assert_allclose(np.diff(times), speed / fps, rtol=1e-12)
    assert np.all(motion.t[rows] <= times + 1e-9) and np.all(times - motion.t[rows] < PERIOD)


def test_gif_has_every_frame(motion, tmp_path):
    from PIL import Image

    out = write_animation(motion, tmp_path / "arm.gif", fps=10, speed=2.0)
    expected = frame_times(motion.t, fps=10, speed=2.0)[0].size
    with Image.open(out) as gif:
        assert gif.n_frames == expected == 7
        assert gif.size == (512, 512)   # 6.4 in at 80 dpi


@pytest.mark.parametrize("options, match", [
    ({"fps": 0}, r"--fps: expected a frame rate > 0"),
    ({"fps": math.nan}, r"--fps: expected a frame rate > 0"),
    ({"speed": -1}, r"--speed: expected a playback speed > 0"),
    ({"speed": "fast"}, r"--speed: expected a playback speed > 0 .*got 'fast'"),
    ({"fps": 1e6}, r"frames for 1\.2 s .*expected at most 20000"),
])
def test_bad_frame_options(motion, options, match):
    with pytest.raises(FlexarmValueError, match=match):
        frame_times(motion.t, **options)


def test_cli_animate_and_its_errors(two_mass, tmp_path, capsys, monkeypatch):
    log = tmp_path / "run.csv"
    _synthetic_log(log, two_mass, seconds=0.5, phases=False)
    out = tmp_path / "arm.gif"
    assert main(["animate", "two-mass", str(log), "--out", str(out), "--fps", "8"]) == 0
    assert out.exists() and capsys.readouterr().out == f"wrote {out}\n"
    for args, line in [
        (["--out", str(tmp_path / "arm.png")], "--out: '{}' has no animation suffix; expected a "
                                               ".gif or .mp4 path".format(tmp_path / "arm.png")),
        (["--out", str(out), "--fps", "0"], "--fps: expected a frame rate > 0 (frames per second), got '0'"),
        (["--out", str(out), "--speed", "x"], "--speed: expected a playback speed > 0 (1: real time, 2: twice as fast), got 'x'"),
    ]:
        assert main(["animate", "two-mass", str(log), *args]) == 2
        assert capsys.readouterr().err == f"flexarm: error: {line}\n"
    assert main(["animate", "single-mass", str(log), "--out", str(out)]) == 2
    assert "found 2 mass-angle columns" in capsys.readouterr().err
    from matplotlib import animation
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    mp4 = tmp_path / "arm.mp4"
    assert main(["animate", "two-mass", str(log), "--out", str(mp4)]) == 2
    assert "an MP4 needs ffmpeg, which is not installed" in capsys.readouterr().err
    assert not mp4.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.gif", "run.csv"]  # no temporary


def test_payload_is_drawn_to_the_scale_of_its_mass(two_mass, tmp_path):
    """The tip disc is a steel sphere's radius, (3m / 4πρ)^(1/3): 133 g → 1.59 cm; the
    payload from --payload, else a Parquet log's metadata, else the arm's 54 g."""
    log = _synthetic_log(tmp_path / "run.csv", two_mass, seconds=0.1)
    for tip_mass, expected in ((None, 0.054), (0.133, 0.133)):
        figure, _, _ = animation_figure(ArmMotion.from_log(two_mass, log, tip_mass=tip_mass))
        radius = figure.animation_artists["masses"][-1].get_radius()
        assert_allclose(radius, (3 * expected / (4 * math.pi * 7850.0)) ** (1 / 3), rtol=1e-12)
    assert_allclose((3 * 0.133 / (4 * math.pi * 7850.0)) ** (1 / 3), 0.01593, rtol=1e-3)
