"""The README's commands run as written (issue 16, item 7: docs that cannot drift).

Every ``.venv/bin/flexarm …`` line of the README's shell blocks runs through
``flexarm.cli.main`` in a temporary folder and must exit 0 (the one that needs a running
Dask scheduler is skipped, and the 2000-sample Monte Carlo is cut to 20 samples); the
Python blocks that are complete programs run too, and their commented values are
checked where the README states one.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from flexarm.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def _commands() -> list[str]:
    commands = []
    for block in _blocks("sh"):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith(".venv/bin/flexarm "):
                commands.append(line[len(".venv/bin/flexarm "):])
    return commands


COMMANDS = _commands()


def test_the_readme_has_the_commands_it_documents():
    verbs = {shlex.split(c)[0] for c in COMMANDS}
    assert {"reproduce", "simulate", "faults", "design", "sweep", "compare"} <= verbs
    assert len(COMMANDS) >= 10


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS, ids=[c[:60] for c in COMMANDS])
def test_every_readme_command_runs(command, tmp_path, monkeypatch, capsys):
    if "--scheduler" in command:
        pytest.skip("needs a running Dask scheduler")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    argv = shlex.split(command.replace("--samples 2000", "--samples 20"))
    if argv[0] in ("sweep", "compare"):
        argv += ["--no-progress", "--workers", "1"]
    assert main(argv) == 0, capsys.readouterr().err


@pytest.mark.slow
def test_the_readme_python_blocks_run_and_say_what_they_get(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first, model = _blocks("python")[:2]
    namespace: dict = {}
    exec(compile(first, "README.md (Python)", "exec"), namespace)
    estimate, std = namespace["result"].payload_estimate, namespace["result"].payload_estimate_std
    assert estimate == pytest.approx(0.141, abs=0.0015)     # "≈ 0.141 kg ± 0.003 kg"
    assert std == pytest.approx(0.003, abs=0.0015)
    exec(compile("import flexarm\n" + model, "README.md (model)", "exec"), namespace)
    arm = namespace["arm"]
    np.testing.assert_allclose(arm.natural_frequencies(), [6.014, 40.012], atol=6e-4)
    np.testing.assert_allclose(arm.tip_zeros(), [-35.683, 35.683], atol=6e-4)


def test_the_repository_cites_only_its_own_files():
    """The reading of the paper lives in docs/paper-notes.md; nothing cites notes
    kept outside the repository."""
    outside = re.compile(r"PAPER-NOTES|\.\./shared")
    files = [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("src/**/*.py"),
             *ROOT.glob("tests/*.py"), *ROOT.glob("benchmarks/*.py"), *ROOT.glob("examples/*")]
    cited = [str(p.relative_to(ROOT)) for p in files
             if p.is_file() and p.name != "test_readme.py" and outside.search(p.read_text())]
    assert cited == []
    assert (ROOT / "docs" / "paper-notes.md").is_file()


@pytest.mark.slow
def test_the_readme_results_tables_are_the_claims_judged_now():
    """The README's results tables are generated from claims.toml judged on seeds 0-2;
    regenerate with ``python -m flexarm.report.claims_table README.md``."""
    from flexarm.report.claims_table import readme_claims, render_readme

    assert README.count("<!-- claims: ") == 2
    assert render_readme(README, readme_claims()) == README, \
        "README results tables drifted: run python -m flexarm.report.claims_table README.md"


@pytest.mark.slow
def test_the_fig13_caption_states_what_the_runs_give():
    """The README's Fig. 13 caption: the nominal run lags by up to 13 mrad and overshoots
    the target by 10 mrad; the adaptive one estimates 141 g and tracks within 2 mrad RMS."""
    from flexarm.experiments.paper import run_single_mass

    caption = re.search(r"\*Fig\. 13 reproduced:(.*?)\*", README, flags=re.S).group(1)
    numbers = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?) (?:mrad|g)", caption)]
    output = run_single_mass(seed=0, include_range=False)
    nominal, adaptive = output.result(13, "nominal"), output.result(13, "adaptive")
    lag = nominal.tip_error.max() * 1e3
    overshoot = (nominal.tip_angle.max() - nominal.tip_reference[-1]) * 1e3
    estimate = adaptive.payload_estimate * 1e3
    rms = np.sqrt(np.mean(adaptive.tip_error**2)) * 1e3
    # 142 g, 54 g (the payloads), then lag, overshoot, the estimate, the RMS bound
    assert numbers[2:] == [round(lag), round(overshoot), round(estimate), 2.0]
    assert rms < 2.0
