"""Without the analysis extra (pandas, pyarrow, Dask: ``flexarm[analysis]``) the arm-side
code and the simulator work, and the commands that need the extra say in one line what to
install (exit 2).

Each check runs in a fresh interpreter in which those modules cannot be imported, as on a
computer where they are not installed (the tests' own interpreter has them, and may have
imported them already): ``sys.modules[name] = None`` makes ``import name`` raise
``ModuleNotFoundError`` and ``importlib.util.find_spec(name)`` return ``None``, as for a
module that is not there (a ``sys.meta_path`` finder that raises would break libraries
that probe for dask with ``find_spec``).
"""

import json
import subprocess
import sys

import pytest

from flexarm.extras import ANALYSIS_INSTALL, ANALYSIS_MODULES

#: Prepended to every probe: the analysis extra cannot be imported.
BLOCKER = f"""
import sys
for _name in {ANALYSIS_MODULES!r}:
    sys.modules[_name] = None
"""


def _run(code: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER + code, *args], capture_output=True,
                          text=True, timeout=600, check=False, cwd=cwd)


def test_the_blocker_blocks():
    # the checks below can fail: in the probe's interpreter the extra is not importable
    done = _run("import pandas")
    assert done.returncode != 0 and "ModuleNotFoundError: import of pandas halted" in done.stderr
    done = _run("from flexarm.extras import missing_analysis_modules\n"
                "print(missing_analysis_modules())")
    assert done.stdout.strip() == str(list(ANALYSIS_MODULES))


ARM_SIDE = r"""
import json
import numpy as np
import flexarm
from flexarm.extras import missing_analysis_modules

out = {}
for preset in ("single-mass", "two-mass"):
    arm = flexarm.load_arm(preset)
    ctrl = flexarm.build_controller(arm, "adaptive")
    ctrl.reset()
    currents = [ctrl.step(k * ctrl.period, 0.0, np.zeros(arm.n)) for k in range(50)]
    result = flexarm.simulate(arm.with_tip_mass(1.5 * arm.tip_mass), ctrl, seed=0)
    out[preset] = {"steps": len(currents), "finite": bool(np.all(np.isfinite(currents))),
                   "samples": int(result.t.size),
                   "estimate": result.payload_estimate}
loaded = sorted(m for m, module in sys.modules.items() if module is not None
                and m.split(".")[0] in ("pandas", "pyarrow", "dask", "distributed"))
print(json.dumps({"runs": out, "loaded": loaded, "missing": missing_analysis_modules()}))
"""


def test_design_step_and_simulate_work_without_the_analysis_extra():
    done = _run(ARM_SIDE)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["missing"] == list(ANALYSIS_MODULES) and out["loaded"] == []
    for preset, run in out["runs"].items():
        assert run["steps"] == 50 and run["finite"], preset
        assert run["samples"] > 100, preset
        assert run["estimate"] is not None and run["estimate"] > 0, preset


CLI = r"""
import sys
from flexarm.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("argv, what", [
    (["sweep", "single-mass", "--payload", "54g"], "flexarm sweep"),
    (["compare", "single-mass", "--payload", "54g"], "flexarm compare"),
    (["faults", "single-mass"], "this command"),
])
def test_a_command_that_needs_the_extra_says_what_to_install(tmp_path, argv, what):
    done = _run(CLI, *argv, cwd=tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"flexarm: error: {what} needs the analysis extra (")
    assert lines[0].endswith(f"not installed); install it with: {ANALYSIS_INSTALL}")
    assert list(tmp_path.iterdir()) == []


def test_the_commands_of_the_arm_side_run_without_the_extra(tmp_path):
    done = _run(CLI, "simulate", "single-mass", "--json", "run.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((tmp_path / "run.json").read_text())["stable"] is True
    done = _run(CLI, "sweep", "--help", cwd=tmp_path)
    assert done.returncode == 0 and "--payload" in done.stdout


# -- the arm side of issue 26: flexarm run and flexarm virtual-arm, their CSV logs ---------------
#: The columns of a ``flexarm run`` log of a nominal controller (docs/hardware.md).
RUN_COLUMNS = ["t_s", "motor_angle_rad", "mass1_angle_rad", "mass2_angle_rad", "current_command_A",
               "tip_reference_rad", "wall_time_s", "latency_s", "arm_time_s"]
#: ``virtual-arm --log``: what it sent, applied and the plant's true values.
ARM_COLUMNS = ["t_s", "sequence", "motor_angle_rad", "mass1_angle_rad", "mass2_angle_rad",
               "applied_current_A", "command_sequence", "true_motor_angle_rad",
               "true_mass1_angle_rad", "true_mass2_angle_rad", "true_motor_velocity_rad_per_s"]


def _pandas_csv(columns) -> str:
    """The CSV the run logs were written as before flexarm[analysis] (pandas' writer), an
    independent implementation of the format the standard-library writer must repeat."""
    import pandas as pd

    return pd.DataFrame(dict(columns)).to_csv(index=False, na_rep="nan", lineterminator="\n")


def _csv_columns(path) -> dict:
    """A CSV file's columns as floats, each cell read by Python's ``float`` (exact)."""
    import csv

    import numpy as np

    with open(path, newline="", encoding="utf-8") as handle:
        header, *rows = list(csv.reader(handle))
    return {name: np.array([float(row[i]) for row in rows]) for i, name in enumerate(header)}


@pytest.mark.xdist_group("realtime")   # real-time processes: one such test at a time
def test_run_and_virtual_arm_write_csv_logs_without_the_extra(tmp_path):
    """``flexarm virtual-arm --log arm.csv`` and ``flexarm run --log run.csv`` on loopback,
    both where pandas, pyarrow and Dask cannot be imported (any import of them would stop
    the command): both run to their end, and the logs are what the pandas writer wrote —
    every value exact: the controller replayed over the log gives its commands bit for
    bit, the sample times are k·T, and each angle the runner logged is the one the arm
    sent."""
    import numpy as np

    import flexarm
    from flexarm.analysis.run_log import read_run_log
    from flexarm.hardware.replay import replay
    from hardware_processes import runner, virtual_arm

    blocked = (sys.executable, "-c", BLOCKER + CLI)
    arm_child, url = virtual_arm("two-mass", "--payload", "133g", "--noise", "1mrad", "--log",
                                 str(tmp_path / "arm.csv"), "--sessions", "1", command=blocked)
    try:
        run = runner("two-mass", "--arm", url, "--controller", "nominal", "--duration", "1s",
                     "--log", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"),
                     command=blocked)
        status, err = run.finish()
        assert status == 0, (run.lines, err)
        assert "flexarm: error" not in err
        assert arm_child.finish(timeout=60)[0] == 0
    finally:
        arm_child.stop()
    assert f"wrote {tmp_path / 'run.csv'}, {tmp_path / 'run.json'}" in run.lines
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["status"] == "completed" and record["samples"] == 334

    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)   # the reader
    assert len(log) == 334
    np.testing.assert_array_equal(log.t, np.arange(334) * 0.003)
    controller = flexarm.build_controller(flexarm.load_arm("two-mass"), "nominal")
    np.testing.assert_array_equal(replay(controller, log), log.current_command)

    files = {}
    for name, columns in (("run.csv", RUN_COLUMNS), ("arm.csv", ARM_COLUMNS)):
        files[name] = _csv_columns(tmp_path / name)
        assert list(files[name]) == columns, name
        assert (tmp_path / name).read_text() == _pandas_csv(files[name]), name
    ran, arm = files["run.csv"], files["arm.csv"]
    np.testing.assert_array_equal(arm["sequence"][:len(log)], np.arange(len(log)))
    received = np.isfinite(ran["arm_time_s"])   # not missed
    assert received.sum() >= 330, received.sum()
    np.testing.assert_array_equal(ran["arm_time_s"][received], arm["t_s"][:len(log)][received])
    for column, values in (("motor_angle_rad", log.motor_angle),
                           ("mass1_angle_rad", log.mass_angles[:, 0]),
                           ("mass2_angle_rad", log.mass_angles[:, 1])):
        np.testing.assert_array_equal(values[received], arm[column][:len(log)][received])
        np.testing.assert_array_equal(values, ran[column])


#: Columns of every kind of float a log holds (seeded): angles, times k·T, values of
#: every magnitude, and the special ones.
COLUMNS = r"""
import math
import numpy as np
rng = np.random.default_rng(26)
special = [0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 2.2250738585072014e-308,
           1.7976931348623157e308, 1e16, 1e15, 9999999999999998.0, 1e-4, 1e-5, 0.1, 1 / 3]
size = 2000
columns = {"t_s": np.arange(size) * 0.003,
           "motor_angle_rad": rng.normal(scale=0.2, size=size),
           "mass1_angle_rad": np.concatenate([special, rng.normal(size=size - len(special))]),
           "current_command_A": rng.normal(size=size) * 10.0 ** rng.integers(-30, 30, size=size),
           "arm_time_s": np.where(rng.random(size) < 0.05, math.nan, np.arange(size) * 0.003)}
"""


def test_the_standard_library_writer_writes_what_pandas_wrote(tmp_path):
    """``write_log_table`` to ``.csv`` where pandas, pyarrow and Dask cannot be imported:
    the file is byte for byte the pandas writer's of the same columns, and the reader
    gives back every value to the bit (NaN, -0.0, subnormals, ±inf included); a value one
    ulp off would show (the comparison can fail). ``.parquet`` there: one line saying
    to install pyarrow, and no file."""
    import numpy as np

    from flexarm.analysis.run_log import read_run_log

    done = _run(COLUMNS + r"""
from flexarm.analysis.run_log import write_log_table
from flexarm.extras import MissingExtraError
write_log_table(columns, "new.csv")
try:
    write_log_table(columns, "new.parquet")
except MissingExtraError as exc:
    print(exc)
""", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.splitlines() == [
        "writing the run log new.parquet needs the analysis extra (pyarrow not installed); "
        f"install it with: {ANALYSIS_INSTALL}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.csv"]

    namespace = {}
    exec(COLUMNS, namespace)
    columns = namespace["columns"]
    text = (tmp_path / "new.csv").read_text()
    assert text == _pandas_csv(columns)
    (tmp_path / "old.csv").write_text(_pandas_csv(columns))
    new = read_run_log(tmp_path / "new.csv", 1, period=0.003, missing=True)
    old = read_run_log(tmp_path / "old.csv", 1, period=0.003, missing=True)
    for name, got, before in (("t_s", new.t, old.t), ("motor_angle_rad", new.motor_angle, old.motor_angle),
                              ("mass1_angle_rad", new.mass_angles[:, 0], old.mass_angles[:, 0]),
                              ("current_command_A", new.current_command, old.current_command)):
        assert got.tobytes() == before.tobytes() == columns[name].tobytes(), name

    nudged = dict(columns, motor_angle_rad=columns["motor_angle_rad"].copy())
    nudged["motor_angle_rad"][1000] = np.nextafter(nudged["motor_angle_rad"][1000], np.inf)
    assert _pandas_csv(nudged) != text
    assert nudged["motor_angle_rad"].tobytes() != new.motor_angle.tobytes()


def test_run_refuses_a_parquet_log_without_pyarrow_before_it_connects(tmp_path):
    """``flexarm run --log run.parquet`` (and ``virtual-arm --log``) without pyarrow: one
    line, exit 2, before any work — no arm is run for a log that cannot be written."""
    for argv in (["run", "two-mass", "--arm", "udp://127.0.0.1:9", "--log", "run.parquet"],
                 ["virtual-arm", "two-mass", "--log", "arm.parquet"]):
        done = _run(CLI, *argv, cwd=tmp_path)
        assert done.returncode == 2, done.stderr[-3000:]
        assert done.stderr.splitlines() == [
            f"flexarm: error: --log {argv[-1]} needs the analysis extra (pyarrow not installed); "
            f"install it with: {ANALYSIS_INSTALL}"]
        assert done.stdout == "" and list(tmp_path.iterdir()) == []
