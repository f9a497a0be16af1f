"""The names registry (flexarm.names) is the one list of every choice, and the design reads
an estimator method's properties, not its name; the estimator settings group the
estimator options of build_controller."""

import dataclasses

import numpy as np
import pytest

import flexarm
from flexarm import names
from flexarm.adapt import payload_estimator
from flexarm.adapt.supervisor import (SINGLE_MOVE_MAX_UNCERTAINTY,
                                      SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION, adaptation_options)
from flexarm.errors import DesignError


def _choices(parser, command: str, option: str):
    sub = parser._subparsers._group_actions[0].choices[command]
    return next(a.choices for a in sub._actions if option in a.option_strings)


def test_the_command_line_offers_the_registry_s_choices():
    from flexarm.cli import _parser

    parser = _parser(None)
    assert tuple(_choices(parser, "simulate", "--controller")) == (*names.PAPER_CONTROLLER_KINDS,
                                                                   names.EXCITATION_KIND)
    assert tuple(_choices(parser, "faults", "--controller")) == names.PAPER_CONTROLLER_KINDS
    assert tuple(_choices(parser, "simulate", "--adaptation")) == names.ADAPTATIONS
    assert tuple(_choices(parser, "estimate", "--estimator")) == names.ESTIMATOR_METHODS


def test_every_list_of_names_is_the_registry_s():
    from flexarm.adapt import supervisor
    from flexarm.analysis import batch
    from flexarm.control import design, input_shaping

    assert batch.CONTROLLERS == names.SCENARIO_CONTROLLERS == (*names.CONTROLLER_KINDS, "oracle")
    assert design.CONTROLLER_KINDS is names.CONTROLLER_KINDS
    assert design.FEEDBACK_KINDS is names.FEEDBACK_KINDS
    assert input_shaping.SHAPER_KINDS is names.SHAPER_KINDS
    assert supervisor.ADAPTATIONS is names.ADAPTATIONS
    assert payload_estimator.REGRESSIONS is names.REGRESSIONS
    assert flexarm.adapt.ESTIMATOR_METHODS == ("double-integration", "acceleration",
                                               "intermediate", "output-error")


def test_the_estimator_kernel_codes_are_the_registry_s_and_distinct():
    codes = {name: method.code for name, method in names.ESTIMATORS.items()}
    assert len(set(codes.values())) == len(codes)
    assert (payload_estimator.DOUBLE_INTEGRATION, payload_estimator.INTERMEDIATE,
            payload_estimator.ACCELERATION, payload_estimator.OUTPUT_ERROR) == (
        codes["double-integration"], codes["intermediate"], codes["acceleration"],
        codes["output-error"])
    assert names.ESTIMATORS["double-integration"].label == "double-integration (19)"
    assert names.estimator_label("output-error") == "output-error"
    assert names.estimator_label("?") == "?"
    with pytest.raises(DesignError, match=r"^estimator: expected one of double-integration, "
                                          r"acceleration, intermediate, output-error, got 'x'$"):
        names.estimator_method("x")


def _honest(method: str, monkeypatch, **properties):
    """Monkeypatch ``method``'s properties; the minimum-phase design's release of it."""
    monkeypatch.setitem(names.ESTIMATORS, method,
                        dataclasses.replace(names.ESTIMATORS[method], **properties))
    estimator = flexarm.build_controller(flexarm.load_arm("single-mass"), "adaptive",
                                         estimator=method).estimator
    return estimator.release_after, estimator.refine_to


def test_the_early_release_follows_the_white_residuals_property_not_the_name(monkeypatch):
    # the minimum-phase scheme releases early (0.05 s) and refines (2 %) only an estimator
    # whose residuals are the tip sensor's white noise: (19), not the filtered (18)...
    assert _honest("double-integration", monkeypatch) == (0.05, 0.02)
    assert _honest("acceleration", monkeypatch) == (0.15, 0.0)
    # ...which the design reads from the registry: declared white, (18) is released early
    assert _honest("acceleration", monkeypatch, white_residuals=True) == (0.05, 0.02)
    assert _honest("double-integration", monkeypatch, tip_relation=False) == (0.15, 0.0)


def test_the_single_move_s_rough_release_follows_the_tip_relation_property(monkeypatch):
    assert adaptation_options("single-move", estimator="output-error")["max_uncertainty"] \
        == SINGLE_MOVE_MAX_UNCERTAINTY
    assert adaptation_options("single-move", estimator="double-integration")["max_uncertainty"] \
        == SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION
    monkeypatch.setitem(names.ESTIMATORS, "output-error",
                        dataclasses.replace(names.ESTIMATORS["output-error"], tip_relation=True))
    assert adaptation_options("single-move", estimator="output-error")["max_uncertainty"] \
        == SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION
    with pytest.raises(DesignError, match="^estimator: expected one of"):
        adaptation_options("single-move", estimator="kalman")


def test_estimator_settings_are_the_keywords_grouped():
    arm = flexarm.load_arm("single-mass")
    keywords = flexarm.build_controller(arm, "adaptive", estimator="acceleration",
                                        regression="mass", max_uncertainty=0.1, release_after=0.2)
    grouped = flexarm.build_controller(arm, "adaptive", estimation=flexarm.EstimatorSettings(
        method="acceleration", regression="mass", max_uncertainty=0.1, release_after=0.2))
    np.testing.assert_array_equal(keywords.design_array, grouped.design_array)
    # a keyword replaces its field of the settings
    mixed = flexarm.build_controller(arm, "adaptive", release_after=0.2,
                                     estimation=flexarm.EstimatorSettings(
                                         method="acceleration", regression="mass",
                                         max_uncertainty=0.1, release_after=0.3))
    np.testing.assert_array_equal(keywords.design_array, mixed.design_array)
    default = flexarm.build_controller(arm, "adaptive")
    assert not np.array_equal(default.design_array, grouped.design_array)
    with pytest.raises(DesignError, match=r"^estimation: expected an EstimatorSettings or None, "
                                          r"got 'acceleration'$"):
        flexarm.build_controller(arm, "adaptive", estimation="acceleration")
    with pytest.raises(DesignError, match="^estimator: expected one of"):
        flexarm.EstimatorSettings(method="kalman")
    with pytest.raises(dataclasses.FrozenInstanceError):
        flexarm.EstimatorSettings().method = "acceleration"
