"""Issue 11, part 4: run logs (``flexarm simulate --log``) and offline estimation from them
(``flexarm estimate ARM LOG``).

- round trip: the estimate from the log equals the run's ``payload_estimate`` to 1e-9
  relative (observed: bit for bit), CSV and Parquet, single-mass (19) with the time
  release, two-mass with the consistency release (its default estimator, and (18));
- the log holds exactly what the controller read (``measured_*``) and commanded;
- a perturbed log changes the estimate (the round trip can fail);
- every malformed log gives one line naming the file, the column (and row), what was
  found and what was expected — asserted exactly.
"""

import errno
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import flexarm
from flexarm.analysis.run_log import (PARQUET_METADATA_KEY, RunLogError, estimate_from_log,
                                      offline_estimator, read_run_log, run_log_columns,
                                      write_run_log)
from flexarm.cli import main

SINGLE = ["simulate", "single-mass", "--payload", "142g", "--controller", "adaptive", "--seed", "1"]
TWO = ["simulate", "two-mass", "--payload", "133g", "--controller", "adaptive", "--seed", "1"]

SINGLE_COLUMNS = ["t_s", "motor_angle_rad", "mass1_angle_rad", "current_command_A",
                  "true_t_s", "true_motor_angle_rad", "true_mass1_angle_rad",
                  "true_motor_velocity_rad_per_s", "applied_current_A", "tip_reference_rad",
                  "running_estimate_kg"]
TWO_COLUMNS = ["t_s", "motor_angle_rad", "mass1_angle_rad", "mass2_angle_rad", "current_command_A",
               "true_t_s", "true_motor_angle_rad", "true_mass1_angle_rad", "true_mass2_angle_rad",
               "true_motor_velocity_rad_per_s", "applied_current_A", "tip_reference_rad",
               "running_estimate_kg", "phase"]   # the general scheme's phase of 6.2.3


def _simulate(folder: Path, args: list[str], name: str) -> dict:
    """Run ``flexarm simulate ... --log name.csv`` and ``... --log name.parquet``; the run
    record of the first (both runs are the same seeded run)."""
    record = folder / f"{name}.json"
    assert main([*args, "--log", str(folder / f"{name}.csv"), "--json", str(record)]) == 0
    assert main([*args, "--log", str(folder / f"{name}.parquet")]) == 0
    return json.loads(record.read_text())


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """The two runs' logs (CSV and Parquet) and run records, in one folder."""
    folder = tmp_path_factory.mktemp("logs")
    records = {"single": _simulate(folder, SINGLE, "single"), "two": _simulate(folder, TWO, "two")}
    return folder, records


def _estimate(capsys, arm: str, log: Path, out: Path, *extra: str) -> dict:
    capsys.readouterr()
    assert main(["estimate", arm, str(log), "--json", str(out), *extra]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(out.read_text())


# -- round trip ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("name, arm, release, released_at, refined_at, traced", [
    # single-mass: released once within 5 % (0.098 s after the start), refined within 2 %
    ("single", "single-mass", "time", 0.198, 0.231, 44),
    # two-mass: the first sample 0.15 s after the start at 0.1 s
    ("two", "two-mass", "consistent", 0.252, None, 51)])
def test_round_trip_gives_the_runs_estimate(logs, tmp_path, capsys, suffix, name, arm, release,
                                            released_at, refined_at, traced):
    folder, records = logs
    expected = records[name]["payload_estimate_kg"]
    assert expected is not None
    report = _estimate(capsys, arm, folder / f"{name}{suffix}", tmp_path / "estimate.json")
    assert report["status"] == "released"
    assert report["estimator"]["release"] == release
    assert report["estimate_kg"] == pytest.approx(expected, rel=1e-9, abs=0)
    assert report["estimate_g"] == pytest.approx(expected * 1e3, rel=1e-9, abs=0)
    assert report["released_at_s"] == pytest.approx(released_at)
    assert report["refined_at_s"] == (None if refined_at is None else pytest.approx(refined_at))
    assert report["rejected"] is None and report["rejected_at_s"] is None
    trace = report["trace"]
    assert len(trace["t_s"]) == len(trace["running_estimate_kg"]) == traced  # 0.102 s on
    assert trace["running_estimate_kg"][-1] == report["estimate_kg"]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_with_the_acceleration_estimator(tmp_path, capsys, two_mass, suffix):
    """Two-mass with (18) and the consistency release (the paper's choice for 6.2)."""
    controller = flexarm.build_controller(two_mass, "adaptive", estimator="acceleration")
    assert controller.estimator.release == "consistent"
    result = flexarm.simulate(two_mass.with_tip_mass(0.133), controller, seed=1)
    assert result.payload_estimate is not None
    log = write_run_log(result, tmp_path / f"run{suffix}")
    report = _estimate(capsys, "two-mass", log, tmp_path / "estimate.json",
                       "--estimator", "acceleration")
    assert report["estimator"]["method"] == "acceleration"
    assert report["estimate_kg"] == pytest.approx(result.payload_estimate, rel=1e-9, abs=0)
    assert report["released_at_s"] == pytest.approx(controller.estimator.released_at)


def test_the_offline_trace_is_the_controllers(logs, two_mass):
    """Sample by sample, the offline running estimate is the one the controller computed
    (its ``running_estimate_kg`` column)."""
    folder, _ = logs
    estimator, period = offline_estimator(two_mass)
    log = read_run_log(folder / "two.parquet", two_mass.n, period=period)
    outcome = estimate_from_log(estimator, log)
    rows = np.searchsorted(log.t, outcome.t)
    online = log.extra["running_estimate_kg"][rows]
    assert np.array_equal(np.isnan(online), np.isnan(outcome.running))
    np.testing.assert_allclose(outcome.running[~np.isnan(online)], online[~np.isnan(online)],
                               rtol=1e-12, atol=0)


# -- the format ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_the_log_is_what_the_controller_read(tmp_path, single_mass, two_mass, suffix):
    for arm, columns in ((single_mass, SINGLE_COLUMNS), (two_mass, TWO_COLUMNS)):
        controller = flexarm.build_controller(arm, "adaptive")
        result = flexarm.simulate(arm.with_tip_mass(0.1), controller, seed=3)
        path = write_run_log(result, tmp_path / f"{arm.name}{suffix}")
        frame = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
        assert list(frame.columns) == columns
        assert list(frame.columns[:arm.n + 3]) == list(run_log_columns(arm.n))
        log = read_run_log(path, arm.n, period=controller.period)
        assert len(log) == result.t.size and log.period == controller.period
        assert np.array_equal(log.t, np.arange(result.t.size) * result.period)
        assert np.array_equal(log.motor_angle, result.measured_motor_angle)   # bit for bit
        assert np.array_equal(log.mass_angles, result.measured_mass_angles)
        assert np.array_equal(log.current_command, result.current_command)
        assert np.array_equal(log.extra[f"true_mass{arm.n}_angle_rad"], result.tip_angle)
        assert np.array_equal(log.extra["applied_current_A"], result.current)
        assert not log.t.flags.writeable and not log.mass_angles.flags.writeable
        if suffix == ".parquet":
            metadata = json.loads(pq.read_schema(path).metadata[PARQUET_METADATA_KEY])
            assert metadata == {"format": "flexarm run log", "version": 1, "arm": arm.name,
                                "period_s": 0.003, "masses": arm.n, "seed": 3,
                                "tip_mass_kg": 0.1, "payload_estimate_kg": result.payload_estimate}
            assert dict(log.metadata) == metadata
        else:
            assert dict(log.metadata) == {}
            assert not path.read_text().startswith("#")  # plain columns, no comment line


def test_a_perturbed_log_changes_the_estimate(logs, tmp_path, capsys):
    """The round trip can fail: the tip column scaled by 1.01 moves the estimate."""
    folder, records = logs
    frame = pd.read_csv(folder / "single.csv")
    frame["mass1_angle_rad"] *= 1.01
    frame.to_csv(tmp_path / "scaled.csv", index=False)
    report = _estimate(capsys, "single-mass", tmp_path / "scaled.csv", tmp_path / "estimate.json")
    expected = records["single"]["payload_estimate_kg"]
    assert report["status"] == "released"
    assert abs(report["estimate_kg"] / expected - 1) > 1e-3


def test_estimate_prints_the_estimate_and_the_trace(logs, capsys):
    folder, records = logs
    capsys.readouterr()
    assert main(["estimate", "single-mass", str(folder / "single.parquet")]) == 0
    out = capsys.readouterr().out
    expected = records["single"]["payload_estimate_kg"]
    assert f"estimate         {expected * 1e3:.4f} g ({expected!r} kg)\n" in out
    assert "released at      0.198 s\nrefined at       0.231 s (after 78 samples)\n" in out
    assert ("estimator        double-integration (19), motion starting at 0.1 s, released once "
            "its standard deviation is within 5 %, no earlier than 0.05 s after the start; then "
            "refined once within 2 % (or 0.4 s after the start)") in out
    assert "run estimate     " in out and "relative difference 0)" in out
    assert "running estimate (one sample in 2, and the last; --json has all 44):" in out


def test_estimate_plot(logs, tmp_path, capsys):
    folder, _ = logs
    plot = tmp_path / "deeper" / "estimate.png"
    assert main(["estimate", "two-mass", str(folder / "two.parquet"), "--plot", str(plot),
                 "--json", str(tmp_path / "e.json")]) == 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 20_000
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["deeper", "e.json", "estimate.png"]


def test_a_log_that_ends_before_the_release(logs, tmp_path, capsys):
    folder, _ = logs
    report = _estimate(capsys, "single-mass", folder / "single.csv", tmp_path / "e.json",
                       "--release-after", "3s")
    assert report["status"] == "incomplete" and report["estimate_kg"] is None
    assert report["samples_used"] == 701 and report["estimator"]["release_after"] == 3.0


def test_start_and_release_after_reach_the_estimator(logs, tmp_path, capsys):
    folder, records = logs
    late = _estimate(capsys, "single-mass", folder / "single.csv", tmp_path / "e.json",
                     "--start", "100ms", "--release-after", "200 ms")
    assert late["estimator"]["start"] == 0.1 and late["estimator"]["release_after"] == 0.2
    assert late["released_at_s"] == pytest.approx(0.3)
    assert late["estimate_kg"] != records["single"]["payload_estimate_kg"]


def test_a_log_starting_after_the_motion_warns(logs, tmp_path, capsys):
    folder, _ = logs
    frame = pd.read_csv(folder / "single.csv")
    frame[frame["t_s"] > 0.2].to_csv(tmp_path / "late.csv", index=False)
    capsys.readouterr()
    assert main(["estimate", "single-mass", str(tmp_path / "late.csv")]) == 0
    assert capsys.readouterr().err == (
        f"flexarm: warning: {tmp_path / 'late.csv'}: the log starts at 0.201 s, after the "
        "motion's start 0.1 s (--start): the estimator misses the start of the motion\n")


# -- malformed logs: one exact line each ----------------------------------------------------------
def _set(column, row, value):
    """An edit: the cell ``(row, column)`` (0-based row) set to the text ``value``."""
    def edit(frame):
        frame = frame.copy()
        frame.loc[row, column] = value
        return frame
    return edit


def _with_second_mass(frame):
    frame = frame.copy()
    frame.insert(3, "mass2_angle_rad", frame["mass1_angle_rad"])
    return frame


COLUMNS_1 = "t_s, motor_angle_rad, mass1_angle_rad, current_command_A"
FOUND = ("true_t_s, true_motor_angle_rad, true_mass1_angle_rad, true_motor_velocity_rad_per_s, "
         "applied_current_A, … (2 more)")

#: file name -> (arm, edit making it from the good single-mass log (text cells), message)
MALFORMED = {
    "missing.csv": ("single-mass", lambda f: f.drop(columns=["motor_angle_rad"]),
                    "missing.csv: column 'motor_angle_rad' missing; expected the columns "
                    f"{COLUMNS_1} (found: t_s, mass1_angle_rad, current_command_A, {FOUND})"),
    "no_time.csv": ("single-mass", lambda f: f.rename(columns={"t_s": "time"}),
                    "no_time.csv: column 't_s' missing; expected the columns "
                    f"{COLUMNS_1} (found: time, motor_angle_rad, mass1_angle_rad, current_command_A, "
                    "true_t_s, true_motor_angle_rad, true_mass1_angle_rad, "
                    "true_motor_velocity_rad_per_s, … (3 more))"),
    "no_current.csv": ("single-mass", lambda f: f.drop(columns=["current_command_A"]),
                       "no_current.csv: column 'current_command_A' missing; expected the columns "
                       f"{COLUMNS_1} (found: t_s, motor_angle_rad, mass1_angle_rad, {FOUND})"),
    "nan.csv": ("single-mass", _set("mass1_angle_rad", 16, "nan"),
                "nan.csv: column 'mass1_angle_rad', row 17: found nan; expected a finite number"),
    "inf.csv": ("single-mass", _set("t_s", 0, "-inf"),
                "inf.csv: column 't_s', row 1: found -inf; expected a finite number"),
    "text.csv": ("single-mass", _set("motor_angle_rad", 2, "abc"),
                 "text.csv: column 'motor_angle_rad', row 3: found 'abc'; expected a number"),
    "empty_cell.csv": ("single-mass", _set("current_command_A", 699, ""),
                       "empty_cell.csv: column 'current_command_A', row 700: found an empty cell; "
                       "expected a number"),
    "two_masses.csv": ("single-mass", _with_second_mass,
                       "two_masses.csv: found 2 mass-angle columns (mass1_angle_rad, "
                       "mass2_angle_rad); expected 1 for an arm of 1 mass (mass1_angle_rad)"),
    "one_mass.csv": ("two-mass", lambda f: f,
                     "one_mass.csv: found 1 mass-angle column (mass1_angle_rad); expected 2 for an "
                     "arm of 2 masses (mass1_angle_rad, mass2_angle_rad)"),
    "wrong_mass.csv": ("single-mass", lambda f: f.rename(columns={"mass1_angle_rad": "mass2_angle_rad"}),
                       "wrong_mass.csv: column 'mass1_angle_rad' missing; expected the columns "
                       f"{COLUMNS_1} (found: t_s, motor_angle_rad, mass2_angle_rad, "
                       "current_command_A, true_t_s, true_motor_angle_rad, true_mass1_angle_rad, "
                       "true_motor_velocity_rad_per_s, … (3 more))"),
    "irregular.csv": ("single-mass", _set("t_s", 10, "0.0305"),
                      "irregular.csv: column 't_s', row 11: found a step of 0.0035 s (from 0.027 s "
                      "to 0.0305 s); expected the controller period 0.003 s (within 1e-06 relative)"),
    "slightly_off.csv": ("single-mass", _set("t_s", 10, repr(0.030 + 0.003 * 2e-6)),
                         "slightly_off.csv: column 't_s', row 11: found a step of 0.003000006 s "
                         "(from 0.027 s to 0.030000006 s); expected the controller period 0.003 s "
                         "(within 1e-06 relative)"),
    "backwards.csv": ("single-mass", _set("t_s", 10, "0.024"),
                      "backwards.csv: column 't_s', row 11: found 0.024 s after 0.027 s in row 10; "
                      "expected increasing times"),
    "repeated.csv": ("single-mass", _set("t_s", 10, "0.027"),
                     "repeated.csv: column 't_s', row 11: found 0.027 s after 0.027 s in row 10; "
                     "expected increasing times"),
    "other_period.csv": ("single-mass", lambda f: f.assign(t_s=(f["t_s"].astype(float) * 2).map(repr)),
                         "other_period.csv: column 't_s', row 2: found a step of 0.006 s (from 0 s "
                         "to 0.006 s); expected the controller period 0.003 s (within 1e-06 relative)"),
    "twice.csv": ("single-mass", lambda f: f.rename(columns={"true_t_s": "t_s"}),
                  "twice.csv: column 't_s' appears more than once; expected each column once"),
    "header_only.csv": ("single-mass", lambda f: f.iloc[:0],
                        "header_only.csv: no rows after the header; expected one row per "
                        "controller sample"),
}


@pytest.fixture()
def logdir(logs, tmp_path, monkeypatch):
    """A working folder with the malformed logs (relative names, as a user types them)."""
    folder, _ = logs
    good = pd.read_csv(folder / "single.csv", dtype=str, keep_default_na=False)
    for name, (_, edit, _) in MALFORMED.items():
        edit(good).to_csv(tmp_path / name, index=False)
    (tmp_path / "empty.csv").write_bytes(b"")
    (tmp_path / "empty.parquet").write_bytes(b"")
    (tmp_path / "blank.csv").write_text("\n\n  \n")
    (tmp_path / "folder.csv").mkdir()
    (tmp_path / "latin1.csv").write_bytes("t_s,motor\xe9\n".encode("latin-1"))
    (tmp_path / "ragged.csv").write_text(f"{COLUMNS_1.replace(', ', ',')}\n0,0,0,0\n0.003,0,0,0,7\n")
    (tmp_path / "broken.parquet").write_bytes(b"PAR1 not really")
    table = pd.read_parquet(folder / "two.parquet")
    table["motor_angle_rad"] = table["motor_angle_rad"].map(repr)
    table.to_parquet(tmp_path / "text.parquet")
    table = pd.read_parquet(folder / "two.parquet")
    table.loc[5, "mass2_angle_rad"] = np.nan  # pandas writes it as a null
    table.to_parquet(tmp_path / "null.parquet")
    table = pd.read_parquet(folder / "two.parquet")
    table.loc[7, "t_s"] = np.inf
    table.to_parquet(tmp_path / "inf.parquet")
    (tmp_path / "run.txt").write_text("t_s\n0\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _refused(folder: Path, capsys, arm: str, log: str, message: str) -> None:
    before = sorted(p.name for p in folder.iterdir())
    capsys.readouterr()
    assert main(["estimate", arm, log, "--json", "estimate.json", "--plot", "estimate.png"]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"flexarm: error: {message}\n"
    assert captured.out == ""
    assert sorted(p.name for p in folder.iterdir()) == before  # no output, no temporary file


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_csv_logs(logdir, capsys, name):
    arm, _, message = MALFORMED[name]
    _refused(logdir, capsys, arm, name, message)


@pytest.mark.parametrize("arm, log, message", [
    ("single-mass", "empty.csv", f"empty.csv: the file is empty; expected a header row ({COLUMNS_1}) "
                                 "and one row per controller sample"),
    ("two-mass", "empty.parquet", "empty.parquet: the file is empty; expected a header row (t_s, "
                                  "motor_angle_rad, mass1_angle_rad, mass2_angle_rad, "
                                  "current_command_A) and one row per controller sample"),
    ("single-mass", "blank.csv", f"blank.csv: the file is empty; expected a header row ({COLUMNS_1}) "
                                 "and one row per controller sample"),
    ("single-mass", "missing.parquet", "missing.parquet: cannot read it (No such file or directory)"),
    ("single-mass", "nowhere/run.csv", "nowhere/run.csv: cannot read it (No such file or directory)"),
    ("single-mass", "folder.csv", "folder.csv: cannot read it (Is a directory)"),
    ("single-mass", "run.txt", "run.txt: expected a .csv or .parquet file, got '.txt'"),
    ("single-mass", "latin1.csv", "latin1.csv: cannot read it as CSV (not UTF-8 text: byte 9 is b'\\xe9')"),
    ("single-mass", "ragged.csv", "ragged.csv: cannot read it as CSV (Error tokenizing data. C error: "
                                  "Expected 4 fields in line 3, saw 5)"),
    ("two-mass", "text.parquet", "text.parquet: column 'motor_angle_rad', row 1: found '0.0' (a column "
                                 "of type large_string); expected a number"),
    ("two-mass", "null.parquet", "null.parquet: column 'mass2_angle_rad', row 6: found a missing "
                                 "value (null); expected a number"),
    ("two-mass", "inf.parquet", "inf.parquet: column 't_s', row 8: found inf; expected a finite number"),
])
def test_unreadable_and_empty_logs(logdir, capsys, arm, log, message):
    _refused(logdir, capsys, arm, log, message)


def test_a_broken_parquet_file(logdir, capsys):
    capsys.readouterr()
    assert main(["estimate", "two-mass", "broken.parquet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexarm: error: broken.parquet: cannot read it as Parquet (")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_an_unreadable_file(logdir, capsys):
    if os.geteuid() == 0:
        pytest.skip("root reads any file")
    path = logdir / "locked.csv"
    path.write_text("t_s\n")
    path.chmod(0)
    _refused(logdir, capsys, "single-mass", "locked.csv", "locked.csv: cannot read it (Permission denied)")


@pytest.mark.parametrize("args, message", [
    (["--estimator", "guess"], "argument --estimator: invalid choice: 'guess' (choose from "),
    (["--release-after", "0 s"], "--release-after: expected a time > 0, got '0 s'"),
    (["--start", "3 kg"], "--start: '3 kg' has units of [mass], expected a quantity convertible to s"),
    (["--plot", "estimate.txt"], "--plot: 'estimate.txt' has no supported image suffix; expected one "
                                 "of .png, .pdf, .svg"),
])
def test_estimate_options(logdir, capsys, args, message):
    before = sorted(p.name for p in logdir.iterdir())
    capsys.readouterr()
    assert main(["estimate", "single-mass", "nan.csv", *args]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"flexarm: error: {message}")
    if not message.endswith("from "):  # argparse's quoting of the choices varies
        assert lines[0] == f"flexarm: error: {message}"
    assert sorted(p.name for p in logdir.iterdir()) == before


def test_read_run_log_raises_run_log_errors(logdir):
    with pytest.raises(RunLogError, match=r"^nan\.csv: column 'mass1_angle_rad', row 17: found nan"):
        read_run_log("nan.csv", 1, period=0.003)
    assert issubclass(RunLogError, flexarm.errors.FlexarmValueError)
    with pytest.raises(RunLogError, match=r"expected the period of the first two rows, 0\.003 s "
                                          r"\(within 1e-06 relative\)$"):
        read_run_log("irregular.csv", 1)  # no period given: the first step is the reference
    assert read_run_log("other_period.csv", 1).period == pytest.approx(0.006)


# -- simulate --log -------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--log", "run.txt"], "--log: 'run.txt' has no supported suffix; expected one of .csv, .parquet"),
    (["--log", "run.csv", "--json", "run.csv"], "--log: 'run.csv' is also the --json file; expected "
                                                "different paths"),
    (["--log", "a_file/run.csv"], "--log: cannot write 'a_file/run.csv': 'a_file' is not a folder; "
                                  "expected a file path in a writable folder"),
])
def test_simulate_log_destinations_are_checked_first(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("x")
    capsys.readouterr()
    assert main(["simulate", "single-mass", *args]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"flexarm: error: {message}\n" and captured.out == ""
    assert [p.name for p in tmp_path.iterdir()] == ["a_file"]


def test_simulate_leaves_nothing_when_writing_the_log_fails(tmp_path, monkeypatch, capsys):
    import flexarm.analysis.run_log as run_log

    def full_disk(result, path):
        Path(path).write_bytes(b"half a log")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(run_log, "write_run_log", full_disk)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["simulate", "single-mass", "--json", "run.json", "--plot", "run.png",
                 "--log", "run.parquet"]) == 2
    assert capsys.readouterr().err == ("flexarm: error: --log: run.parquet: cannot write it "
                                       "(No space left on device)\n")
    assert list(tmp_path.iterdir()) == []


# -- flexarm plot ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_plot_draws_a_saved_run(logs, tmp_path, capsys, suffix):
    """``flexarm plot ARM LOG --out FIG``: tip angle and reference, tip error, current."""
    from flexarm.analysis.run_log import read_run_log, run_log_figure

    folder, _ = logs
    figure = tmp_path / "run.png"
    assert main(["plot", "two-mass", str(folder / f"two{suffix}"), "--out", str(figure)]) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and capsys.readouterr().out.startswith("wrote")
    fig = run_log_figure(read_run_log(folder / f"two{suffix}", 2), title="t")
    angle, error, current = fig.axes
    assert [t.get_text() for t in angle.get_legend().get_texts()] == [
        "tip angle θn, measured", "tip angle θn, true", "tip reference θnr"]
    assert angle.get_ylabel() == "tip angle [mrad]" and current.get_xlabel() == "time [s]"
    assert error.get_legend().get_texts()[0].get_text() == "θnr − θn (true)"


def test_plot_checks_its_output_first(logs, tmp_path):
    folder, _ = logs
    assert main(["plot", "two-mass", str(folder / "two.csv"), "--out", str(tmp_path / "r.gif")]) == 2
    assert not list(tmp_path.iterdir())


def test_a_closed_pipe_ends_the_output_quietly(logs, tmp_path):
    """``flexarm estimate … | true``: the reader is gone before the first line (the
    command takes a second to start): no 'Broken pipe' error, the SIGPIPE status."""
    import shlex
    import subprocess
    import sys

    folder, _ = logs
    flexarm_cli = shlex.quote(str(Path(sys.executable).with_name("flexarm")))
    done = subprocess.run(["bash", "-c", f"set -o pipefail; {flexarm_cli} estimate two-mass "
                           f"{shlex.quote(str(folder / 'two.csv'))} | true"],
                          capture_output=True, text=True, timeout=300)
    assert done.stderr == "" and done.returncode == 141


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_simulate_timeseries_writes_every_signal(tmp_path, suffix):
    """``--timeseries``: ``SimulationResult.to_dataframe()``, units in the column names."""
    series = tmp_path / f"run{suffix}"
    assert main([*SINGLE, "--timeseries", str(series)]) == 0
    frame = pd.read_csv(series) if suffix == ".csv" else pd.read_parquet(series)
    for column in ("t_s", "motor_angle_rad", "mass1_angle_rad", "measured_mass1_angle_rad",
                   "current_A", "current_command_A", "tip_reference_rad", "payload_estimate_kg"):
        assert column in frame.columns, column
    from flexarm.units import parse_quantity

    arm = flexarm.load_arm("single-mass")
    payload = parse_quantity("142g", "kg", field="--payload")   # as the CLI reads it
    result = flexarm.simulate(arm.with_tip_mass(payload), flexarm.build_controller(arm, "adaptive"),
                              seed=1)
    np.testing.assert_array_equal(frame["mass1_angle_rad"], result.mass_angles[:, 0])
    assert main([*SINGLE, "--timeseries", str(tmp_path / "r.txt")]) == 2


def test_the_estimate_figure_marks_the_release_and_the_refinement(logs):
    """Single-mass: released at 0.198 s, refined at 0.231 s; the figure draws both
    instants, labels the final value as the refined one and shows the trace to the end."""
    from flexarm.analysis.run_log import estimate_figure

    folder, records = logs
    arm = flexarm.load_arm("single-mass")
    estimator, _ = offline_estimator(arm)
    outcome = estimate_from_log(estimator, read_run_log(folder / "single.csv", arm.n))
    fig = estimate_figure(outcome, title="t", start=0.1)
    top, zoom = fig.axes[:2]
    labels = top.get_legend_handles_labels()[1]
    assert "released at t = 0.198 s" in labels and "refined at t = 0.231 s" in labels
    assert f"refined estimate {outcome.estimate * 1e3:.4g} g" in labels
    assert zoom.get_xlim()[1] > 0.231
