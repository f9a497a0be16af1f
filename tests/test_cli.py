"""The ``flexarm`` command line: outputs, run records, one-line errors with status 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexarm.analysis.metrics import RUN_RECORD_FIELDS
from flexarm.cli import main


def _run(args, tmp_path):
    return subprocess.run([sys.executable, "-m", "flexarm.cli", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)


def test_simulate_writes_a_run_record(tmp_path, capsys):
    out = tmp_path / "run.json"
    plot = tmp_path / "run.png"
    assert main(["simulate", "single-mass", "--payload", "142g", "--controller", "adaptive",
                 "--seed", "1", "--json", str(out), "--plot", str(plot)]) == 0
    record = json.loads(out.read_text())
    assert tuple(record) == RUN_RECORD_FIELDS
    assert record["payload_kg"] == pytest.approx(0.142)
    assert record["controller"] == "adaptive" and record["seed"] == 1
    assert record["stable"] is True
    assert abs(record["payload_estimate_kg"] / 0.142 - 1) < 0.1
    assert plot.stat().st_size > 10_000
    assert "rms_tip_error_rad" in capsys.readouterr().out


def test_simulate_two_mass_adaptive(tmp_path):
    out = tmp_path / "run.json"
    assert main(["simulate", "two-mass", "--payload", "90g", "--controller", "adaptive",
                 "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["arm"] == "two-mass" and record["stable"] is True
    assert abs(record["payload_estimate_kg"] / 0.090 - 1) < 0.15


def test_simulate_nominal_has_no_estimate_and_takes_units(tmp_path):
    out = tmp_path / "run.json"
    assert main(["simulate", "single-mass", "--payload", "0.2 lb", "--controller", "nominal",
                 "--noise", "0.05mrad", "--duration", "1500 ms", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["payload_estimate_kg"] is None
    assert record["payload_kg"] == pytest.approx(0.0907185, rel=1e-5)
    assert record["duration_s"] == pytest.approx(1.5)


@pytest.mark.parametrize("args, needle", [
    (["simulate", "single-mass", "--payload", "20 m"], "--payload"),
    (["simulate", "single-mass", "--payload", "-5g"], "--payload"),
    (["simulate", "nine-mass"], "unknown preset 'nine-mass'"),
    (["simulate", "single-mass", "--seed", "-1"], "--seed"),
    (["simulate", "single-mass", "--controller", "clever"], "--controller"),
    (["simulate", "single-mass", "--noise", "3 kg"], "--noise"),
    (["simulate", "single-mass", "--duration", "0.1s"], "--duration: expected at least 1.40 s"),
    (["reproduce", "sideways"], "invalid choice"),
    (["simulate", "two-mass", "--controller", "adaptive", "--duration", "0.5s"], "--duration"),
    ([], "required"),
])
def test_bad_arguments_give_one_line_and_status_2(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert needle in lines[0] and lines[0].startswith("flexarm: error:")
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_installed_command_exits_2_without_traceback(tmp_path):
    script = Path(sys.executable).parent / "flexarm"
    proc = subprocess.run([str(script), "simulate", "single-mass", "--payload", "20 m"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "flexarm: error: --payload: '20 m' has units of [length], expected a quantity convertible to kg"]


def _claim_rows(html_text: str) -> list[list[str]]:
    """The cells of the claims table of index.html (the first table), unescaped."""
    import html as html_module
    import re

    table = html_text.split("<h2>The paper's claims beside ours</h2>")[1].split("</table>")[0]
    rows = re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)[1:]
    return [[html_module.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", row, flags=re.S)]
            for row in rows]


@pytest.mark.slow
def test_reproduce_all(tmp_path):
    from flexarm.experiments.claims import load_claims

    proc = _run(["reproduce", "all", "--out", "out", "--seed", "0"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    for n in range(11, 21):
        assert (out / f"fig{n}.png").stat().st_size > 20_000
    records = json.loads((out / "summary.json").read_text())
    assert {r["figure"] for r in records} >= {11, 12, 13, 14, 17, 19, 20}
    assert all(tuple(r) == RUN_RECORD_FIELDS for r in records)
    assert {r["arm"] for r in records} == {"single-mass", "two-mass"}
    # the paper: Fig. 14, "the system without the adaptive controller becomes unstable"
    by = {(r["figure"], r["controller"]): r for r in records if r["figure"]}
    assert not by[(14, "nominal")]["stable"] and by[(14, "adaptive")]["stable"]
    # the report's claims table is the claims data, row by row, with the table's findings
    html = (out / "index.html").read_text()
    for n in range(11, 21):
        assert f"fig{n}.png" in html
    rows = _claim_rows(html)
    specs = load_claims()
    assert len(rows) == len(specs)
    for row, spec in zip(rows, specs):
        section, claim, paper, _ours, verdict, how, tolerance, departure = row
        assert (section, claim, paper, how, tolerance) == (
            spec.section, spec.claim, spec.paper, spec.how, spec.tolerance)
        assert departure == (spec.departure or "—")
        expected = {("paper", True): "reproduced", ("paper", False): "NOT reproduced",
                    ("ours", True): "ours: holds", ("ours", False): "ours: fails"}
        assert verdict == expected[(spec.kind, spec.finding)], spec.id
    # stdout: one line per claim, "ok" or "NO" as the table's findings
    marks = [line[:3] for line in proc.stdout.splitlines() if line[:3] in ("ok ", "NO ")]
    assert marks == ["ok " if s.finding else "NO " for s in specs]
    assert "[1/" in proc.stderr  # progress is shown


@pytest.mark.slow
def test_reproduce_seeds_judges_every_seed(tmp_path):
    proc = _run(["reproduce", "two-mass", "--out", "out", "--seed", "3", "--seeds", "2"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    records = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert {r["seed"] for r in records} == {3, 4}
    assert "Seeds 3-4" in (tmp_path / "out" / "index.html").read_text()
    assert "seed 4" in proc.stderr


@pytest.mark.parametrize("value", ["0", "21", "two"])
def test_reproduce_seeds_refuses_bad_counts(value, capsys):
    assert main(["reproduce", "two-mass", "--seeds", value]) == 2
    assert "--seeds" in capsys.readouterr().err


@pytest.mark.parametrize("args, needle", [
    (["simulate", "single-mass", "--payload", "1e-9g"], "fastest mode"),
    (["simulate", "single-mass", "--plot", "x.txt"], "--plot"),
    (["simulate", "single-mass", "--duration", "1e9s"], "at most 600 s"),
    (["simulate", "single-mass", "--payload", "10**10**10g"], "cannot read"),
])
def test_hostile_arguments_fail_fast_with_one_line(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
