"""Readable reprs, SimulationResult.to_dataframe, controller Event tuples, and the
paper figures' titles (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

import flexarm
from flexarm.control.controller import Event
from flexarm.sim.faults import SensorDropout
from flexarm.sim.sensors import Sensors


@pytest.fixture(scope="module")
def single_run(single_mass):
    controller = flexarm.build_controller(single_mass, "adaptive")
    result = flexarm.simulate(single_mass.with_tip_mass(0.142), controller, seed=0)
    return controller, result


@pytest.fixture(scope="module")
def two_run(two_mass):
    controller = flexarm.build_controller(two_mass, "nominal")
    result = flexarm.simulate(two_mass.with_tip_mass(0.09), controller, seed=1)
    return controller, result


# --------------------------------------------------------------------------- reprs

def test_arm_repr(single_mass, two_mass):
    assert repr(single_mass) == ("<Arm 'single-mass': 1 mass, tip mass 54 g (payload included), "
                                 "minimum phase>")
    assert repr(two_mass) == ("<Arm 'two-mass': 2 masses, tip mass 54 g (payload included), "
                              "non-minimum phase>")
    assert "142 g" in repr(single_mass.with_tip_mass(0.142))


def test_controller_repr(single_mass, two_mass, single_run):
    controller, _ = single_run
    assert repr(controller) == "<MinimumPhaseController 'single-mass', adaptive, period 3 ms>"
    nominal = flexarm.build_controller(two_mass, "nominal")
    assert repr(nominal) == "<GeneralController 'two-mass', nominal, period 3 ms, outer loop 6 ms>"


def test_simulation_result_repr(single_run, two_run):
    _, result = single_run
    text = repr(result)
    assert len(text) < 300 and "\n" not in text
    assert text.startswith("<SimulationResult 'single-mass': tip mass 142 g (payload included), ")
    assert f"{result.t.size} samples at 3 ms" in text
    assert "seed 0" in text
    assert f"estimate {result.payload_estimate * 1e3:.4g} g" in text
    assert f"{len(result.events)} friction events" in text
    assert f"{len(result.controller_events)} controller event" in text
    _, nominal = two_run
    assert "no estimate" in repr(nominal) and "seed 1" in repr(nominal)


# --------------------------------------------------------------------------- to_dataframe

def test_to_dataframe_single_mass(single_run):
    _, result = single_run
    frame = result.to_dataframe()
    assert list(frame.columns) == [
        "t_s", "motor_angle_rad", "motor_velocity_rad_per_s", "mass1_angle_rad",
        "measured_motor_angle_rad", "measured_mass1_angle_rad", "current_A",
        "current_command_A", "stuck", "tip_reference_rad", "motor_reference_rad",
        "eta_kg_rad_per_s2", "gain_kg", "payload_estimate_kg"]
    assert len(frame) == result.t.size
    np.testing.assert_array_equal(frame["t_s"], result.t)
    np.testing.assert_array_equal(frame["mass1_angle_rad"], result.tip_angle)
    np.testing.assert_array_equal(frame["measured_mass1_angle_rad"], result.measured_mass_angles[:, 0])
    np.testing.assert_array_equal(frame["current_command_A"], result.current_command)
    np.testing.assert_array_equal(frame["tip_reference_rad"], result.tip_reference)
    assert frame["stuck"].dtype == bool
    assert frame.attrs["arm"] == "single-mass" and frame.attrs["seed"] == 0
    assert frame.attrs["payload_estimate_kg"] == result.payload_estimate


def test_to_dataframe_two_mass(two_run):
    _, result = two_run
    frame = result.to_dataframe()
    for name in ("mass1_angle_rad", "mass2_angle_rad", "measured_mass2_angle_rad",
                 "motor_feedforward_rad", "phase", "tip_mass_model_kg", "payload_estimate_kg"):
        assert name in frame.columns
    np.testing.assert_array_equal(frame["mass2_angle_rad"], result.mass_angles[:, 1])
    assert frame.attrs["payload_estimate_kg"] is None


# --------------------------------------------------------------------------- events

def test_controller_events_are_named_tuples(single_mass):
    controller = flexarm.build_controller(single_mass, "adaptive")
    result = flexarm.simulate(single_mass.with_tip_mass(0.054), controller, seed=0,
                              sensors=Sensors(mass_noise=1e-4),
                              faults=[SensorDropout("tip", 0.5, 0.05)])
    events = controller.events
    assert events and all(isinstance(event, Event) for event in events)
    first = events[0]
    time, kind, detail = first                      # unpacking still works
    assert (first.time, first.kind, first.detail) == (time, kind, detail)
    assert first == (time, kind, detail)             # equal to a plain tuple
    assert [tuple(e) for e in events] == list(result.controller_events)
    assert isinstance(first.time, float) and isinstance(first.kind, str)


# --------------------------------------------------------------------------- paper figures

def test_long_titles_are_two_deliberate_lines(single_run):
    import matplotlib.pyplot as plt
    from flexarm.report.figures import (SINGLE_MASS_CAPTIONS, TWO_MASS_CAPTIONS,
                                        tip_response_figure)

    _, result = single_run
    for caption in (f"Fig. 14: {SINGLE_MASS_CAPTIONS[14]}", f"Fig. 17: {TWO_MASS_CAPTIONS[17]}"):
        fig = tip_response_figure([("adaptive", result)], title=caption)
        top = fig.axes[0]
        lines = top.get_title().split("\n")
        assert len(lines) == 2 and " ".join(lines) == caption
        assert lines[1].startswith("with a payload of")  # broken between phrases
        renderer = fig.canvas.get_renderer()
        assert top.title.get_window_extent(renderer).width <= top.get_window_extent(renderer).width
        plt.close(fig)
    fig = tip_response_figure([("adaptive", result)], title="Fig. 11: short")
    assert fig.axes[0].get_title() == "Fig. 11: short"
    plt.close(fig)


def test_run_title_says_tip_mass(single_run):
    import matplotlib.pyplot as plt
    from flexarm.report.figures import run_title, tip_response_figure

    _, result = single_run
    assert run_title(result, "adaptive") == ("single-mass arm, tip mass 142 g (payload included), "
                                             "adaptive controller")
    fig = tip_response_figure([("adaptive", result)])
    assert fig.axes[0].get_title() == run_title(result, "adaptive")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(label.startswith("adaptive controller (tip-mass estimate ") for label in labels)
    plt.close(fig)
