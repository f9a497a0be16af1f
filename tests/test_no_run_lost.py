"""No run is ever lost (issue 23): a run that did not finish its maneuver still has its
result and run record, which say so (``completed = false``, the phase it reached, why;
``stable = false``), and the CLI writes every requested output and says in one line on
stderr what did not finish."""

import json

import numpy as np
import pytest

import flexarm
from flexarm.analysis.metrics import RUN_RECORD_FIELDS, completion, run_record
from flexarm.cli import main

ARM = flexarm.load_arm("two-mass")


def _record(duration):
    ctrl = flexarm.build_controller(ARM, "adaptive")
    result = flexarm.simulate(ARM.with_tip_mass(0.133), ctrl, seed=1, duration=duration,
                              sensors=flexarm.Sensors(mass_noise=1e-3))
    return result, run_record(result, experiment="test", figure=None, controller="adaptive")


def test_a_run_cut_short_in_phase_2_is_recorded_as_not_completed():
    """Cut at the shortest duration the CLI accepts (1.0 s), the four-phase run ends in
    phase 2 (the return; measured to 1.27 s at 1 mrad): its record says so, it is not
    stable, and its metrics cover the whole run. The same run to its horizon reaches the
    hold and is completed."""
    ctrl = flexarm.build_controller(ARM, "adaptive")
    result, record = _record(ctrl.minimum_duration)
    assert tuple(record) == RUN_RECORD_FIELDS
    assert record["completed"] is False and record["stable"] is False
    assert record["phase_reached"] == "RETURN"
    assert "phase 2 (RETURN), before the motion (phase 3, MOVE) started" in record["incomplete_reason"]
    assert record["max_tip_error_rad"] == pytest.approx(np.abs(result.tip_error).max())
    result, record = _record(None)
    assert record["completed"] is True and record["stable"] is True
    assert record["phase_reached"] == "HOLD" and record["incomplete_reason"] is None
    assert completion(result).reason == ""


def test_a_controller_without_phases_always_completes():
    ctrl = flexarm.build_controller(ARM, "nominal")
    result = flexarm.simulate(ARM, ctrl, seed=0)
    done = completion(result)
    assert done.completed and done.reason == ""


def test_the_cli_writes_every_output_of_a_run_cut_short(tmp_path, capsys):
    """``flexarm simulate`` of a run cut short exits 0, writes the record, the log and the
    figure, and says on stderr, in one line, that the maneuver did not finish."""
    ctrl = flexarm.build_controller(ARM, "adaptive")
    paths = {name: tmp_path / name for name in ("r.json", "run.csv", "run.png")}
    status = main(["simulate", "two-mass", "--payload", "133g", "--noise", "1mrad", "--seed", "1",
                   "--controller", "adaptive", "--duration", f"{ctrl.minimum_duration:.3f}s",
                   "--json", str(paths["r.json"]), "--log", str(paths["run.csv"]),
                   "--plot", str(paths["run.png"])])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 0
    assert all(path.stat().st_size > 0 for path in paths.values())
    record = json.loads(paths["r.json"].read_text())
    assert record["completed"] is False and record["stable"] is False
    assert len(err) == 1 and err[0].startswith("flexarm: warning: the maneuver did not finish")
    assert "phase 2 (RETURN)" in err[0]
