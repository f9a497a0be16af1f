"""Issue 16 at the command line: what a user trips on.

Units required (bare numbers and ambiguous symbols refused), plausibility warnings,
why an adaptive run declined to adapt, Ctrl-C (one line, status 130), output files
checked before the work and created with the user's umask, ``reproduce`` removing its
own stale outputs, ``--version``, ``presets``, defaults in the help, rounded output and
the HTML report's provenance.
"""

import datetime
import importlib
import json
import os
import re
import types
from pathlib import Path

import pytest

import flexarm
from flexarm.cli import REPRODUCE_OUTPUTS, main
from flexarm.units import parse_quantity


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("not a folder\n")
    return tmp_path


def _error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("flexarm: error: ") and "Traceback" not in captured.err
    return lines[0]


# -- 1. plausibility at the edges -------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["simulate", "single-mass", "--payload", "133"],
     "--payload: '133' has no unit; expected a mass such as '133 g' or '0.133 kg'"),
    (["simulate", "single-mass", "--noise", "5"],
     "--noise: '5' has no unit; expected an angle such as '5 mrad' or '0.005 rad'"),
    (["simulate", "single-mass", "--duration", "2"],
     "--duration: '2' has no unit; expected a time such as '2 s' or '2000 ms'"),
    (["estimate", "single-mass", "missing.csv", "--start", "0.1"],
     "--start: '0.1' has no unit; expected a time such as '0.1 s' or '100 ms'"),
    (["estimate", "single-mass", "missing.csv", "--release-after", "0.15"],
     "--release-after: '0.15' has no unit"),
    (["simulate", "single-mass", "--payload", "133gr"],
     "--payload: '133gr': the unit 'gr' is ambiguous (read as grain: a grain is 64.8 mg; "
     "write 'g' for grams, 'grain' for grains)"),
    (["simulate", "single-mass", "--payload", "30 dr"],
     "--payload: '30 dr': the unit 'dr' is ambiguous (read as dram: a dram is 1.77 g"),
    (["simulate", "single-mass", "--noise", "2 rad"],
     "--noise: expected a sensor noise of at most 1 rad (e.g. '0.1 mrad'), got '2 rad'"),
])
def test_bare_numbers_ambiguous_units_and_absurd_noise_are_refused(workdir, capsys, args, message):
    assert main(args) == 2
    line = _error_line(capsys)
    assert line.startswith(f"flexarm: error: {message}"), line
    assert sorted(p.name for p in workdir.iterdir()) == ["a_file"]


def test_a_bare_zero_noise_is_accepted(workdir, capsys):
    assert main(["simulate", "single-mass", "--noise", "0", "--controller", "nominal"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_a_payload_far_from_nominal_runs_with_a_warning_and_says_why_it_did_not_adapt(workdir, capsys):
    assert main(["simulate", "single-mass", "--payload", "3 kg"]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if line.startswith("flexarm: warning: ")]
    assert len(warnings) == 1, captured.err
    assert "--payload: 3000 g is 55.6 times the single-mass arm's nominal tip mass (54 g)" in warnings[0]
    assert "2.7 g to 1080 g" in warnings[0] and "adaptive estimator" in warnings[0]
    declined = [line for line in captured.out.splitlines() if line.startswith("adaptation")]
    assert len(declined) == 1 and "declined at" in declined[0] and "nominal tuning kept" in declined[0]


def test_simulate_says_how_it_adapted(workdir, capsys):
    """At 3 mrad and 142 g the run is released, refined and gain-limited; each is a line."""
    assert main(["simulate", "single-mass", "--payload", "142g", "--noise", "3mrad"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("adaptation")]
    kinds = [line.split()[1] for line in lines]
    assert kinds[0] == "released" and "refined" in kinds and "gain" in kinds, lines
    limited = next(line for line in lines if line.split()[1] == "gain")
    assert "m̂_n retuned to" in limited and "more than the 2.4 A allowed" in limited


def test_a_light_payload_warns_too(workdir, capsys):
    assert main(["simulate", "single-mass", "--payload", "2 g", "--controller", "nominal"]) == 0
    err = capsys.readouterr().err
    assert "flexarm: warning: --payload: 2 g is 1/27 of the single-mass arm's nominal tip mass" in err


def test_a_plausible_run_has_no_warning_and_adapts_without_declining(workdir, capsys):
    assert main(["simulate", "single-mass", "--payload", "142g"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    lines = [line for line in captured.out.splitlines() if line.startswith("adaptation")]
    assert [line.split()[1] for line in lines] == ["released", "refined"]


def test_a_large_noise_runs_with_a_warning(workdir, capsys):
    assert main(["simulate", "single-mass", "--noise", "80 mrad", "--controller", "nominal"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["flexarm: warning: --noise: 80 mrad is a very noisy sensor (the default is "
                   "0.1 mrad; above 50 mrad the tip loop mostly feeds back noise); check the unit"]


def test_a_failed_run_still_gives_one_line(workdir, capsys):
    """The plausibility warnings are printed once the run succeeded: an error stays one line."""
    assert main(["simulate", "single-mass", "--payload", "1e-9g"]) == 2
    assert "fastest mode" in _error_line(capsys)


# -- 2. Ctrl-C ------------------------------------------------------------------------------------
def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


def test_ctrl_c_in_simulate_writes_nothing_and_says_so(workdir, capsys, monkeypatch):
    simulate = importlib.import_module("flexarm.sim.simulate")  # the module, not the function

    monkeypatch.setattr(simulate, "simulate", _interrupt)
    assert main(["simulate", "single-mass", "--json", "run.json"]) == 130
    captured = capsys.readouterr()
    assert captured.err == "flexarm: interrupted; nothing written\n"
    assert not (workdir / "run.json").exists()


def test_ctrl_c_in_faults(workdir, capsys, monkeypatch):
    import flexarm.analysis.faults as faults

    monkeypatch.setattr(faults, "run_fault_set", _interrupt)
    assert main(["faults", "single-mass", "--out", "f.csv"]) == 130
    assert capsys.readouterr().err == "flexarm: interrupted; nothing written\n"


def test_ctrl_c_in_sweep_names_the_partial_table(workdir, capsys, monkeypatch):
    import flexarm.analysis.sweep.command as sweep

    def partial(scenarios, *, out=None, **kwargs):
        Path(out).write_text("partial\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "run_sweep", partial)
    assert main(["sweep", "single-mass", "--payload", "54g", "--no-progress", "--out", "t.parquet"]) == 130
    assert capsys.readouterr().err == "flexarm: interrupted; wrote only t.parquet\n"


def test_ctrl_c_before_a_sweep_wrote_anything(workdir, capsys, monkeypatch):
    import flexarm.analysis.sweep.command as sweep

    monkeypatch.setattr(sweep, "run_sweep", _interrupt)
    (workdir / "t.parquet").write_text("an older table\n")
    assert main(["sweep", "single-mass", "--payload", "54g", "--out", "t.parquet"]) == 130
    assert capsys.readouterr().err == "flexarm: interrupted; nothing written\n"


@pytest.fixture()
def fake_paper(monkeypatch):
    """``reproduce`` without the simulations: each experiment yields no runs and every
    figure is a few bytes; ``fake_paper.interrupt`` names an experiment that raises
    ``KeyboardInterrupt``."""
    import flexarm.experiments.paper as paper
    import flexarm.report.figures as figures

    state = types.SimpleNamespace(interrupt=None)

    def experiment(name):
        def run(seed, progress):
            if state.interrupt == name:
                raise KeyboardInterrupt
            return types.SimpleNamespace(records=[{"figure": None, "arm": name, "payload_kg": 0.142}],
                                         claims=[], results=[], result=lambda *a: None)
        return run

    for name in list(paper.EXPERIMENTS):
        monkeypatch.setitem(paper.EXPERIMENTS, name, experiment(name))
    for name in ("tip_response_figure", "reference_figure", "feedforward_figure",
                 "motor_tracking_figure"):
        monkeypatch.setattr(figures, name, lambda *a, **k: None)
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: Path(path).write_bytes(b"png"))
    return state


def test_ctrl_c_in_reproduce_names_the_figures_written(workdir, capsys, fake_paper):
    fake_paper.interrupt = "two-mass"
    assert main(["reproduce", "all", "--out", "out"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexarm: interrupted; wrote only out/fig11.png, ")
    assert "out/fig14.png" in err and "summary.json" not in err


# -- 3. output files ------------------------------------------------------------------------------
def test_faults_checks_its_output_before_any_run(workdir, capsys, monkeypatch):
    import flexarm.analysis.faults as faults

    def refuse(*args, **kwargs):
        raise AssertionError("the fault set ran before --out was checked")

    monkeypatch.setattr(faults, "run_fault_set", refuse)
    assert main(["faults", "single-mass", "--out", "a_file/f.csv"]) == 2
    assert _error_line(capsys) == ("flexarm: error: --out: cannot write 'a_file/f.csv': 'a_file' is "
                                   "not a folder; expected a file path in a writable folder")


def test_design_checks_its_json_before_the_design(workdir, capsys, monkeypatch):
    import flexarm.analysis.design_report as design_report

    monkeypatch.setattr(design_report, "design_report", _interrupt)  # must not be reached
    assert main(["design", "single-mass", "--json", "a_file/d.json"]) == 2
    assert "--json: cannot write 'a_file/d.json'" in _error_line(capsys)


def test_reproduce_checks_its_folder_before_any_run(workdir, capsys, fake_paper):
    fake_paper.interrupt = "single-mass"  # would give status 130 if reached
    assert main(["reproduce", "single-mass", "--out", "a_file/deeper"]) == 2
    assert "--out: cannot write 'a_file/deeper/summary.json': 'a_file' is not a folder" in _error_line(capsys)


@pytest.fixture()
def umask_027():
    old = os.umask(0o027)
    try:
        yield 0o640
    finally:
        os.umask(old)


def test_outputs_are_created_with_the_users_umask(workdir, capsys, umask_027, fake_paper):
    assert main(["simulate", "single-mass", "--json", "run.json", "--log", "run.parquet",
                 "--plot", "run.png"]) == 0
    assert main(["design", "single-mass", "--json", "design.json"]) == 0
    assert main(["reproduce", "single-mass", "--out", "out"]) == 0
    for name in ("run.json", "run.parquet", "run.png", "design.json", "out/summary.json",
                 "out/index.html"):
        assert (workdir / name).stat().st_mode & 0o777 == umask_027, name


def test_write_atomic_replaces_a_file_with_a_new_files_mode(workdir, umask_027):
    from flexarm.outputs import write_atomic

    target = workdir / "x.json"
    target.write_text("{}")
    target.chmod(0o600)
    write_atomic(target, "[]\n")
    assert target.read_text() == "[]\n" and target.stat().st_mode & 0o777 == umask_027


def test_reproduce_removes_its_own_stale_outputs_and_nothing_else(workdir, capsys, fake_paper):
    out = workdir / "out"
    out.mkdir()
    for name in REPRODUCE_OUTPUTS + ("fig21.png", "notes.txt", "fig15.png.bak"):
        (out / name).write_text("old\n")
    (out / "fig16.png").unlink()
    (out / "fig16.png").symlink_to("notes.txt")  # not a regular file: left alone
    assert main(["reproduce", "single-mass", "--out", "out"]) == 0
    left = sorted(p.name for p in out.iterdir())
    assert left == sorted(["fig11.png", "fig12.png", "fig13.png", "fig14.png", "fig16.png",
                           "fig21.png", "notes.txt", "fig15.png.bak", "summary.json", "index.html"])
    assert (out / "fig11.png").read_bytes() == b"png"
    assert (out / "notes.txt").read_text() == "old\n"
    stdout = capsys.readouterr().out
    assert "removed fig15.png, fig17.png, fig18.png, fig19.png, fig20.png from out" in stdout


# -- 4. everyday ----------------------------------------------------------------------------------
def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"flexarm {flexarm.__version__}\n" == "flexarm 0.1.0\n"


def test_python_m_flexarm_is_the_command():
    """``python -m flexarm`` runs the same command line (its exit code too)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "flexarm", "--version"], capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0 and done.stdout == f"flexarm {flexarm.__version__}\n"
    refused = subprocess.run([sys.executable, "-m", "flexarm", "simulate", "no-such-arm"],
                             capture_output=True, text=True, check=False)
    assert refused.returncode != 0 and "Traceback" not in refused.stderr


def test_presets(capsys):
    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert re.match(r"single-mass +1 mass, nominal tip mass 54 g, minimum phase \(scheme 4\.1\): "
                    r"the single-mass arm of section 6\.1$", lines[0]), lines[0]
    assert re.match(r"two-mass +2 masses, nominal tip mass 54 g, non-minimum phase \(scheme 4\.2\)",
                    lines[1]), lines[1]


@pytest.mark.parametrize("command, needles", [
    (["simulate"], ["default: adaptive", "default 0", "a bare number is refused",
                    "default: the arm's nominal tip mass"]),
    (["faults"], ["default: adaptive"]),
    (["reproduce"], ["Figs. 11-14", "Figs. 15-20", "default: results"]),
])
def test_help_states_the_defaults(capsys, command, needles):
    assert main([*command, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for needle in needles:
        assert needle in text, needle


def test_human_output_is_rounded_and_json_is_not(workdir, capsys):
    assert main(["simulate", "single-mass", "--payload", "142g", "--json", "run.json"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^payload_kg +0\.142$", out, re.MULTILINE), out
    for line in out.splitlines():
        for number in re.findall(r"\d+\.\d+(?:e[+-]\d+)?", line):
            assert len(number.split("e")[0].replace(".", "").lstrip("0")) <= 6, line
    record = json.loads((workdir / "run.json").read_text())
    assert record["payload_kg"] == parse_quantity("142g", "kg", field="x")  # in full


def test_the_report_says_what_made_it(workdir, capsys, fake_paper):
    assert main(["reproduce", "single-mass", "--out", "out", "--seed", "3"]) == 0
    page = (workdir / "out" / "index.html").read_text()
    assert f"flexarm {flexarm.__version__}" in page
    assert datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d") in page
    assert "<code>flexarm reproduce single-mass --out out --seed 3</code>" in page
    assert "href='summary.json'" in page and "href='fig11.png'" in page


def test_write_index_escapes_and_dates(tmp_path):
    from flexarm.report.html import write_index

    path = write_index(tmp_path / "index.html", title="t", figures=[("a<b>.png", "cap")], claims=[],
                       records=[], command="flexarm reproduce all --out '<x>'",
                       data_files=[("summary.json", "run records")],
                       date=datetime.datetime(2024, 5, 1, 12, 0, tzinfo=datetime.timezone.utc))
    page = path.read_text()
    assert "2024-05-01 12:00 UTC" in page and "&lt;x&gt;" in page and "<x>" not in page
    assert "href='a&lt;b&gt;.png'" in page and "run records" in page


def test_top_level_help_states_the_unit_rule(capsys):
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "a bare number is refused (except 0)" in text and "gr (the grain, not the gram)" in text
