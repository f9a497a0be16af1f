"""Issue 6 (parts 1 and 5) at the command line: bad input gives exit status 2, exactly one
line on stderr (``flexarm: error: …`` naming the argument, the value and what was
expected), no traceback, and no output file left behind as if complete.

Every command is covered: ``simulate``, ``design``, ``sweep``, ``reproduce``. The
library side is in ``test_validation.py``.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flexarm.cli import main
from flexarm.model.arm_file import MAX_DEPTH, MAX_FILE_BYTES

from arm_texts import MOTOR, SINGLE_MASS_BEAM

ARM = 'name = "one"\n' + MOTOR + SINGLE_MASS_BEAM + """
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
    "unknown_key.toml": "[motor] inertai: unknown key; expected one of coulomb_friction, current_limit, gear_efficiency",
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
    (["--payload", "54g", "--out", "table.txt"], "--out: expected a .parquet or .csv path, got 'table.txt'"),
    (["--payload", "54g", "--plot", "map.txt"], "--plot: expected a .png, .pdf, .svg path, got 'map.txt'"),
    ([], "the following arguments are required: --payload"),
])
def test_sweep_options(workdir, capsys, args, needle):
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", *args], needle)


@pytest.mark.parametrize("args, needle", [
    (["reproduce", "sideways"], "argument experiment: invalid choice: 'sideways'"),
    (["reproduce", "single-mass", "--seed", "x"], "--seed"),
    (["reproduce", "single-mass", "--out", "a_file"], "--out: cannot write into 'a_file': it is not a folder"),
    (["design", "good.toml", "--jsn", "x.json"], "unrecognized arguments: --jsn x.json"),
    (["simulate"], "the following arguments are required: arm"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    ([], "the following arguments are required: command"),
])
def test_reproduce_and_usage_errors(workdir, capsys, args, needle):
    _fails_with_one_line(workdir, capsys, args, needle)


def test_unwritable_json_is_refused_before_the_design(workdir, capsys):
    _fails_with_one_line(workdir, capsys, ["design", "good.toml", "--json", "a_file/design.json"],
                         "--json: cannot write 'a_file/design.json': 'a_file' is not a folder")


# -- the installed command: a real process, no traceback ----------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["simulate", "wrong_dimension.toml"], BAD_FILE_NEEDLES["wrong_dimension.toml"]),
    (["design", "deep.toml"], BAD_FILE_NEEDLES["deep.toml"]),
    (["sweep", "dotted.toml", "--payload", "54g"], BAD_FILE_NEEDLES["dotted.toml"]),
    (["reproduce", "all", "--out", "a_file"], "--out: cannot write into 'a_file': it is not a folder"),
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


# -- outputs are not left behind by a failed command; limits; warnings ---------------------------
def test_simulate_leaves_no_json_when_the_plot_fails(workdir, capsys):
    _fails_with_one_line(workdir, capsys, ["simulate", "good.toml", "--json", "run.json",
                                           "--plot", "a_file/run.png"],
                         "a_file", stdout_empty=False)


@pytest.mark.parametrize("args, needle", [
    (["--json", "a_file/run.json"], "--json: cannot write 'a_file/run.json': 'a_file' is not a folder"),
    (["--plot", "a_file/deeper/run.png"], "--plot: cannot write 'a_file/deeper/run.png': 'a_file' is not a folder"),
    (["--plot", "."], "--plot: '.' has no supported image suffix"),
    (["--json", "x.json", "--plot", "folder.png"], "--plot: cannot write 'folder.png': it is a folder"),
    (["--json", "same.png", "--plot", "same.png"], "--plot: 'same.png' is also the --json file"),
])
def test_simulate_checks_its_destinations_before_simulating(workdir, capsys, args, needle):
    (workdir / "folder.png").mkdir()
    _fails_with_one_line(workdir, capsys, ["simulate", "good.toml", *args], needle)


def test_simulate_writes_into_a_new_folder(workdir, capsys):
    assert main(["simulate", "good.toml", "--json", "new/run.json", "--plot", "new/deeper/run.png"]) == 0
    assert (workdir / "new" / "run.json").stat().st_size > 100
    assert (workdir / "new" / "deeper" / "run.png").stat().st_size > 1000
    assert {p.name for p in (workdir / "new").rglob("*")} == {"run.json", "deeper", "run.png"}
    umask = os.umask(0o022)
    os.umask(umask)
    mode = (workdir / "new" / "deeper" / "run.png").stat().st_mode & 0o777
    assert mode == 0o666 & ~umask  # as a newly created file, not the temporary file's 0600


def test_simulate_leaves_nothing_when_writing_the_figure_fails(workdir, capsys, monkeypatch):
    import errno

    import flexarm.report.figures as figures

    def full_disk(fig, path):
        Path(path).write_bytes(b"half a png")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(figures, "save_figure", full_disk)
    line = _fails_with_one_line(workdir, capsys, ["simulate", "good.toml", "--json", "run.json",
                                                  "--plot", "run.png"],
                                "--plot: run.png: cannot write it (No space left on device)",
                                stdout_empty=False)
    assert ".tmp" not in line


@pytest.mark.slow
def test_sweep_leaves_no_table_when_the_plot_fails(workdir, capsys):
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--payload", "54g", "--controller",
                                           "nominal", "--no-progress", "--out", "table.parquet",
                                           "--plot", "a_file/map.png"],
                         "a_file", stdout_empty=False)


@pytest.mark.slow
def test_sweep_removes_the_table_when_writing_the_figure_fails(workdir, capsys, monkeypatch):
    import errno

    import flexarm.analysis.sweep.command as sweep

    class FullDisk:
        def savefig(self, path, **kwargs):
            Path(path).write_bytes(b"half a png")
            raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(sweep, "sweep_map_figure", lambda table: FullDisk())
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--payload", "54g", "--controller",
                                           "nominal", "--no-progress", "--workers", "1",
                                           "--out", "table.parquet", "--plot", "map.png"],
                         "--plot: map.png: cannot write it (No space left on device); removed "
                         "table.parquet too", stdout_empty=False)


@pytest.fixture()
def no_cluster(monkeypatch):
    """Make any attempt to start a Dask cluster fail loudly."""
    import distributed

    def refuse(*args, **kwargs):
        raise RuntimeError("LocalCluster started: the arguments were not refused")

    monkeypatch.setattr(distributed, "LocalCluster", refuse)


def test_sweep_refuses_too_many_workers(workdir, capsys, no_cluster):
    from flexarm.analysis.batch import available_cores

    limit = 4 * available_cores()
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--payload", "54g", "--workers",
                                           "100000", "--no-progress"],
                         f"--workers: expected an integer <= {limit} (4 × the {available_cores()} "
                         "usable cores), got '100000'")


@pytest.mark.parametrize("args, needle", [
    (["--payload", "54g", "--seeds", "100001"],
     "--seeds: expected an integer <= 100000 (the most runs in one sweep), got '100001'"),
    (["--payload", "54g", "--samples", "100001"],
     "--samples: expected an integer <= 100000 (the most runs in one sweep), got '100001'"),
    (["--payload", "54g", "--samples", "60000"],
     "--samples × --controller: 60000 × 2 = 120000 runs; expected at most 100000 runs in one sweep"),
    (["--payload", "54g", "--seeds", "50001"],
     "--payload × --friction × --noise × --controller × --seeds: 1 × 1 × 1 × 2 × 50001 = 100002 "
     "runs; expected at most 100000"),
    (["--payload", "20g:200g:100", "--friction", "1:2:100", "--noise", "0:1mrad:11",
      "--controller", "nominal"],
     "--payload × --friction × --noise × --controller × --seeds: 100 × 100 × 11 × 1 × 1 = 110000 runs"),
    # a count this large must be refused before any list is built (it would hang or exhaust memory)
    (["--payload", "20g:200g:10000000000000"],
     "--payload: the count of '20g:200g:10000000000000' must be at most 100000 (the most runs in "
     "one sweep), got 10000000000000"),
    (["--payload", "54g", "--friction", "0:2:100001"], "--friction: the count of '0:2:100001' must be at most"),
    (["--payload", "54g", "--noise", "0:1mrad:1_000_000_000"], "--noise: the count of"),
    (["--payload", ",".join(["54g"] * 100_001)], "--payload: the number of values in '54g,54g,"),
    (["--payload", "54g", "--out", "a_file/t.parquet"], "--out: cannot write 'a_file/t.parquet': 'a_file' is not a folder"),
    (["--payload", "54g", "--plot", "a_file"], "--plot: expected a .png, .pdf, .svg path, got 'a_file'"),
])
def test_sweep_limits(workdir, capsys, no_cluster, args, needle):
    _fails_with_one_line(workdir, capsys, ["sweep", "good.toml", "--no-progress", *args], needle)


def test_sweep_at_the_run_limit_is_accepted(workdir, capsys, monkeypatch):
    """Exactly MAX_SWEEP_RUNS runs pass the checks (the sweep itself is not run here)."""
    import flexarm.analysis.sweep.command as sweep

    seen = {}

    def fake_run_sweep(scenarios, **kwargs):
        seen["n"] = len(scenarios)
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "run_sweep", fake_run_sweep)
    assert main(["sweep", "good.toml", "--payload", "20g:200g:100", "--friction", "1:2:10",
                 "--noise", "0:1mrad:10", "--controller", "nominal,adaptive", "--seeds", "5",
                 "--no-progress"]) == 130
    assert seen["n"] == sweep.MAX_SWEEP_RUNS == 100_000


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
    assert any(line.startswith("flexarm: warning: ") for line in lines), lines


def test_main_restores_the_warning_machinery(workdir, capsys):
    import warnings

    before_show, before_filters = warnings.showwarning, list(warnings.filters)
    text = ARM.replace('input = ["2362.5 g/s^2"]', 'input = ["2370 g/s^2"]')
    (workdir / "rounded.toml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert main(["simulate", "rounded.toml", "--payload", "20 m"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("flexarm: error: --payload: '20 m'")
    assert all(line.startswith("flexarm: ") for line in err) and len(err) >= 2, err
    assert warnings.showwarning is before_show and warnings.filters == before_filters
