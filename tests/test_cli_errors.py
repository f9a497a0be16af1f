"""Issue 6 (parts 1 and 5) at the command line: bad input gives exit status 2, exactly one
line on stderr (``flexarm: error: …`` naming the argument, the value and what was
expected), no traceback, and no output file left behind as if complete.

Every command is covered: ``simulate``, ``design``, ``sweep``, ``reproduce``. The
library side is in ``test_validation.py``.
"""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flexarm.cli import main
from flexarm.model.arm_file import MAX_DEPTH, MAX_FILE_BYTES

MOTOR = """
[motor]
inertia = "6.24693e-4 kg*m^2"
viscous_friction = "1.3739e-3 N*m*s/rad"
torque_constant = "0.246759 N*m/A"
coulomb_friction = "0.0325735 N*m"
current_limit = "3 A"
"""
ARM = 'name = "one"\n' + MOTOR + """
[beam]
masses = ["54 g"]
stiffness = [["-2362.5 g/s^2"]]
input = ["2362.5 g/s^2"]
coupling = ["-0.674 lbf*in/rad"]
coupling_motor = "0.674 lbf*in/rad"

[maneuver]
distance = "300 mrad"
duration = "1 s"
"""

#: name → arm file text; each is refused with the needle of BAD_FILE_NEEDLES
BAD_FILES = {
    "wrong_dimension.toml": ARM.replace('masses = ["54 g"]', 'masses = ["20 m"]'),
    "unknown_key.toml": ARM.replace("[motor]", "[motor]\ninertai = 1"),
    "sign_error.toml": ARM.replace('input = ["2362.5 g/s^2"]', 'input = ["-2362.5 g/s^2"]'),
    "not_increasing.toml": MOTOR + '[beam]\nflexural_rigidity = "0.1 N*m^2"\n'
                                   'positions = ["0.5 m", "0.25 m"]\nmasses = ["60 g", "60 g"]\n',
    "bool.toml": ARM.replace('current_limit = "3 A"', "current_limit = true"),
    "deep.toml": ARM + "x = " + "[" * 50_000 + "]" * 50_000 + "\n",
    "dotted.toml": ARM + "a" + ".a" * 50_000 + " = 1\n",
    "huge.toml": ARM + "#" * (MAX_FILE_BYTES + 1) + "\n",
    "not_toml.toml": "[motor\n",
}
BAD_FILE_NEEDLES = {
    "wrong_dimension.toml": "[beam] masses[0]: '20 m' has units of [length], expected a quantity convertible to kg",
    "unknown_key.toml": "[motor] inertai: unknown key; expected one of coulomb_friction, current_limit, inertia",
    "sign_error.toml": "beam.input[0]: expected EI*B = -EI*A*1 (a rigid rotation stresses nothing)",
    "not_increasing.toml": "positions: expected strictly increasing radii, got positions[0] = 0.5 m "
                           "followed by positions[1] = 0.25 m",
    "bool.toml": "[motor] current_limit: expected a quantity in A, got True",
    "deep.toml": f"line {ARM.count(chr(10)) + 1}: arrays or tables nested deeper than {MAX_DEPTH} levels",
    "dotted.toml": f"line {ARM.count(chr(10)) + 1}: a dotted key of more than {MAX_DEPTH} parts",
    "huge.toml": f"bytes; at most {MAX_FILE_BYTES} are accepted",
    "not_toml.toml": "not valid TOML",
}


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    """An empty working directory holding the bad arm files (and nothing else)."""
    monkeypatch.chdir(tmp_path)
    for name, text in BAD_FILES.items():
        (tmp_path / name).write_text(textwrap.dedent(text))
    (tmp_path / "good.toml").write_text(ARM)
    (tmp_path / "a_file").write_text("not a folder\n")
    return tmp_path


def _listing(folder: Path) -> set:
    return {p.relative_to(folder) for p in folder.rglob("*")}


def _fails_with_one_line(folder, capsys, args, needle, *, stdout_empty=True):
    """Run ``main(args)`` in-process; assert status 2, one line naming ``needle``,
    no traceback and no file created."""
    before = _listing(folder)
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("flexarm: error: "), lines[0]
    assert needle in lines[0], lines[0]
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    if stdout_empty:
        assert captured.out == ""
    assert _listing(folder) == before  # nothing written, no temporary file left
    return lines[0]


# -- every command refuses every bad arm file ------------------------------------------------
@pytest.mark.parametrize("command", [["simulate"], ["design"], ["sweep", "--payload", "54g"]])
@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_arm_files(workdir, capsys, command, name):
    args = [command[0], name, *command[1:]]
    _fails_with_one_line(workdir, capsys, args, BAD_FILE_NEEDLES[name])


@pytest.mark.parametrize("command", ["simulate", "design", "sweep"])
@pytest.mark.parametrize("arm, needle", [
    ("missing.toml", "arm file 'missing.toml': cannot read it (No such file or directory)"),
    (".", "arm file '.': not a regular file; expected an arm file (TOML)"),
    ("/dev/zero", "arm file '/dev/zero': not a regular file"),
    ("three-mass", "arm: unknown preset 'three-mass'; expected one of single-mass, two-mass"),
])
def test_arms_that_are_not_arm_files(workdir, capsys, command, arm, needle):
    if arm == "/dev/zero" and not Path(arm).exists():
        pytest.skip("no /dev/zero")
    extra = ["--payload", "54g"] if command == "sweep" else []
    _fails_with_one_line(workdir, capsys, [command, arm, *extra], needle)


# -- options ------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["--payload", "20 m"], "--payload: '20 m' has units of [length], expected a quantity convertible to kg"),
    (["--payload", "true"], "--payload: cannot read 'true' as a quantity"),
    (["--payload", "0 g"], "--payload: expected a mass > 0, got '0 g'"),
    (["--payload", "nan g"], "--payload: expected a finite quantity, got 'nan g'"),
    (["--payload", "1" * 200 + " g"], "--payload: 202 characters; a quantity has at most 100"),
    (["--payload", "10**10**10g"], "--payload: cannot read"),
    (["--noise", "-1 mrad"], "--noise: expected an angle >= 0, got '-1 mrad'"),
    (["--noise", "1 kg"], "--noise: '1 kg' has units of [mass], expected a quantity convertible to rad"),
    (["--duration", "2 kg"], "--duration: '2 kg' has units of [mass], expected a quantity convertible to s"),
    (["--duration", "1e9 s"], "--duration: expected at most 600 s"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "1.5"], "--seed"),
    (["--controller", "clever"], "--controller"),
    (["--plot", "run.txt"], "--plot: 'run.txt' has no supported image suffix"),
])
def test_simulate_options(workdir, capsys, args, needle):
    _fails_with_one_line(workdir, capsys, ["simulate", "good.toml", *args], needle)


@pytest.mark.parametrize("args, needle", [
    (["--payload", "20 m"], "--payload: '20 m' has units of [length], expected a quantity convertible to kg"),
    (["--payload=-5g"], "--payload: expected values > 0 kg"),
    (["--payload", "20g:200g:1"], "--payload: the count of '20g:200g:1' must be an integer >= 2"),
    (["--payload", "20g:200:3"], "--payload: '20g:200:3' gives units on one endpoint only"),
    (["--payload", "54g", "--friction", "-1"], "--friction: expected values >= 0"),
    (["--payload", "54g", "--noise", "1 kg"], "--noise: '1 kg' has units of [mass]"),
    (["--payload", "54g", "--controller", "nominal,clever"], "--controller: expected a comma list of nominal, adaptive"),
    (["--payload", "54g", "--seeds", "0"], "--seeds: expected an integer >= 1, got '0'"),
    (["--payload", "54g", "--workers", "two"], "--workers: expected an integer >= 1, got 'two'"),
    (["--payload", "54g", "--chunk-size", "0"], "--chunk-size: expected an integer >= 1, got '0'"),
    (["--payload", "54g", "--out", "table.csv"], "--out: expected a .parquet path, got 'table.csv'"),
    (["--payload", "54g", "--plot", "map.txt"], "--plot: expected a .png, .pdf, .svg path, got 'map.txt'"),
    ([], "the following arguments are required: --payload"),
])
def test_sweep_options(workdir, capsys, args, needle):
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", *args], needle)


@pytest.mark.parametrize("args, needle", [
    (["reproduce", "sideways"], "argument experiment: invalid choice: 'sideways'"),
    (["reproduce", "single-mass", "--seed", "x"], "--seed"),
    (["reproduce", "single-mass", "--out", "a_file"], "a_file: File exists"),
    (["design", "good.toml", "--jsn", "x.json"], "unrecognized arguments: --jsn x.json"),
    (["simulate"], "the following arguments are required: arm"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    ([], "the following arguments are required: command"),
])
def test_reproduce_and_usage_errors(workdir, capsys, args, needle):
    _fails_with_one_line(workdir, capsys, args, needle)


def test_unwritable_json_leaves_nothing_behind(workdir, capsys):
    line = _fails_with_one_line(workdir, capsys, ["design", "good.toml", "--json", "a_file/design.json"],
                                "a_file/design.json: cannot write it", stdout_empty=False)
    assert line.endswith("(File exists)") or "Not a directory" in line


# -- the installed command: a real process, no traceback ----------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["simulate", "wrong_dimension.toml"], BAD_FILE_NEEDLES["wrong_dimension.toml"]),
    (["design", "deep.toml"], BAD_FILE_NEEDLES["deep.toml"]),
    (["sweep", "dotted.toml", "--payload", "54g"], BAD_FILE_NEEDLES["dotted.toml"]),
    (["reproduce", "all", "--out", "a_file"], "a_file: File exists"),
])
def test_installed_command(workdir, args, needle):
    script = Path(sys.executable).parent / "flexarm"
    before = _listing(workdir)
    proc = subprocess.run([str(script), *args], cwd=workdir, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("flexarm: error: ") and needle in lines[0], proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    assert _listing(workdir) == before


# -- known gaps in cli.py / analysis/sweep.py (see the report of issue 6) -----------------------
@pytest.mark.xfail(strict=True, reason="cli._cmd_simulate writes --json before --plot fails: the run "
                   "record is left behind as if the command had succeeded (fix: check/prepare the "
                   "--plot destination before simulating, or write both outputs only once both "
                   "succeeded)")
def test_simulate_leaves_no_json_when_the_plot_fails(workdir, capsys):
    _fails_with_one_line(workdir, capsys, ["simulate", "good.toml", "--json", "run.json",
                                           "--plot", "a_file/run.png"],
                         "a_file", stdout_empty=False)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="analysis.sweep.cmd_sweep writes --out (marked complete) "
                   "before --plot fails (fix: check/prepare the --plot destination before running "
                   "the sweep)")
def test_sweep_leaves_no_table_when_the_plot_fails(workdir, capsys):
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--payload", "54g", "--controller",
                                           "nominal", "--no-progress", "--out", "table.parquet",
                                           "--plot", "a_file/map.png"],
                         "a_file", stdout_empty=False)


@pytest.mark.xfail(strict=True, reason="analysis.sweep.cmd_sweep has no upper bound on --workers "
                   "(an embedded LocalCluster of 100000 processes is started; likewise --seeds and "
                   "the count of --payload start:stop:count are unbounded). Fix: refuse values above "
                   "a documented limit (e.g. --workers <= available cores x 4, total runs <= 1e5) "
                   "with one line naming the option")
def test_sweep_refuses_too_many_workers(workdir, capsys, monkeypatch):
    import distributed

    def no_cluster(*args, **kwargs):
        raise RuntimeError("LocalCluster started: --workers 100000 was not refused")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--payload", "54g", "--workers",
                                           "100000", "--no-progress"], "--workers")


@pytest.mark.xfail(strict=True, reason="cli.main lets Python print a ModelConsistencyWarning in its "
                   "default format (file:line, then the source line): the error is no longer the "
                   "one line on stderr. Fix: in main(), show warnings as one line each, e.g. "
                   "warnings.showwarning = lambda message, category, *rest, **kw: "
                   "print(f'flexarm: warning: {message}', file=sys.stderr)")
def test_warnings_do_not_break_the_one_line_error(workdir):
    text = ARM.replace('input = ["2362.5 g/s^2"]', 'input = ["2370 g/s^2"]')  # 0.16 % off: a warning
    (workdir / "rounded.toml").write_text(text)
    script = Path(sys.executable).parent / "flexarm"  # a real process: pytest captures warnings
    proc = subprocess.run([str(script), "simulate", "rounded.toml", "--payload", "20 m"], cwd=workdir,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert all(line.startswith("flexarm: ") for line in lines), lines
    assert [line for line in lines if line.startswith("flexarm: error: ")] == [
        "flexarm: error: --payload: '20 m' has units of [length], expected a quantity convertible to kg"]
