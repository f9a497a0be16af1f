"""Every documented command runs (issue 29, item 4): each ``flexarm …`` command of the
code blocks of docs/*.md and examples/README.md, and each Python block, in the
document's order, in a temporary folder (``examples/`` linked in), through
``flexarm.cli.main`` — exit status 0 — and ``exec``. tests/test_readme.py does the same
for the README.

What is not run is named, with the reason: synopses (``ARM``, ``[--fps N]``,
``nominal|adaptive``: placeholders, not commands), the blocks of :data:`SKIPPED`, and
the commands :data:`SHORTENED` cuts (a benchmark's 1000-run grid). A document whose
commands read a file the reader brings (their own arm file, a real arm's log) gets it
from :data:`SETUP`. One test per document: pytest-xdist runs them in parallel.
"""

from __future__ import annotations

import re
import shlex
import textwrap
from pathlib import Path

import pytest

from flexarm.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "examples" / "README.md"]

#: Blocks not run: (document, start of the command or of the Python block) → reason.
SKIPPED = {
    ("hardware.md", "virtual-arm "): "a real-time session of two processes (terminal 1 and "
                                     "terminal 2); tests/test_hardware_docs.py and "
                                     "test_hardware_loopback.py run it",
    ("hardware.md", "run "): "the other half of that session (a live virtual arm's port)",
    ("hardware.md", "import socket, struct, sys, zlib"): "a client of a live virtual arm (its "
                                                         "port in argv); "
                                                         "tests/test_hardware_docs.py runs it",
    ("hardware.md", "import math, time\nimport nidaqmx"): "needs a National Instruments DAQ "
                                                          "board and its nidaqmx driver",
    ("sweeps.md", "from flexarm.analysis.batch import Scenario"): "the API's signatures, not a "
                                                                   "program",
}
#: Commands run shortened: (document, text) → replacement (the run's grid, not its kind).
SHORTENED = {
    ("performance.md", "--payload 20g:200g:500 "): "--payload 20g:200g:3 ",
    ("performance.md", "--payload 20g:200g:1000 "): "--payload 20g:200g:3 ",
    ("performance.md", "--out /tmp/"): "--out ",
}
#: Commands run first in a document's folder: the files its commands read that the
#: reader brings. hardware.md: the log its real-time session wrote (a simulation of the
#: same arm, payload and noise stands in); identification.md: "my-arm.toml" (the example
#: beam, measured at 0.25 m and the tip as its --radii say) and a second log to validate on;
#: examples/README.md: "my-arm.toml" (the heavy-hub example) for --write-loop.
SETUP = {
    "README.md": ["@copy examples/heavy-hub.toml my-arm.toml"],
    "hardware.md": ["simulate two-mass --payload 133g --noise 1mrad --duration 2s --log run.csv"],
    "identification.md": ["@copy examples/distributed-beam.toml my-arm.toml",
                          "simulate my-arm.toml --controller excite --seed 1 --log another.csv"],
}

_FENCE = re.compile(r"^( *)```(\w*)[^\n]*\n(.*?)^\1```", flags=re.M | re.S)
_PLACEHOLDER = re.compile(r"(?<![A-Za-z])[A-Z]{2,}(?![a-z])")


def _indented_blocks(text: str) -> list[tuple[int, str]]:
    """The 4-space indented code blocks outside fences: (offset, text)."""
    blocks, current, start = [], [], 0
    lines = text.splitlines(keepends=True)
    offset, previous_blank = 0, True
    for line in lines:
        if line.startswith("    ") and (current or previous_blank) and line.strip():
            if not current:
                start = offset
            current.append(line[4:])
        elif current and not line.strip():
            current.append("\n")
        elif current:
            blocks.append((start, "".join(current)))
            current = []
        previous_blank = not line.strip()
        offset += len(line)
    if current:
        blocks.append((start, "".join(current)))
    return blocks


def _synopsis(command: str) -> bool:
    """A usage line (placeholders, optional parts, alternatives), not a command."""
    try:
        tokens = shlex.split(command)
    except ValueError:
        return True
    return any("[" in t or "|" in t or "..." in t or "…" in t or _PLACEHOLDER.search(t)
               for t in tokens)


def _commands_of(block: str) -> list[str]:
    commands = []
    for line in block.replace("\\\n", " ").splitlines():
        line = line.strip()
        line = line[2:] if line.startswith("$ ") else line
        line = line[len(".venv/bin/"):] if line.startswith(".venv/bin/") else line
        if line.startswith("flexarm "):
            commands.append(line[len("flexarm "):].split("  #")[0].split(" # ")[0].strip())
    return commands


def steps(path: Path) -> list[tuple[str, str]]:
    """The document's ``("command", argv text)`` and ``("python", code)`` steps in order
    (synopses left out)."""
    text = path.read_text()
    found = []
    fenced_spans = []
    for match in _FENCE.finditer(text):
        indent, language, body = match.group(1), match.group(2), match.group(3)
        fenced_spans.append(match.span())
        body = textwrap.dedent("".join(line[len(indent):] if line.startswith(indent) else line
                                       for line in body.splitlines(keepends=True)))
        if language == "python":
            found.append((match.start(), "python", body))
        else:
            found += [(match.start(), "command", c) for c in _commands_of(body)]
    outside = text
    for start, end in fenced_spans:   # blank out the fences, keep the offsets
        outside = outside[:start] + re.sub(r"[^\n]", " ", outside[start:end]) + outside[end:]
    for start, block in _indented_blocks(outside):
        found += [(start, "command", c) for c in _commands_of(block)]
    return [(kind, body) for _, kind, body in sorted(found, key=lambda item: item[0])
            if not (kind == "command" and _synopsis(body))]


def _skip_reason(name: str, kind: str, body: str) -> str | None:
    for (document, start), reason in SKIPPED.items():
        if document == name and body.startswith(start):
            return reason
    return None


def _run_command(name: str, command: str, folder: Path, capsys) -> None:
    if command.startswith("@copy "):
        source, target = command.split()[1:]
        (folder / target).write_text((folder / source).read_text())
        return
    for (document, text), replacement in SHORTENED.items():
        if document == name:
            command = command.replace(text, replacement)
    argv = shlex.split(command)
    if argv[0] in ("sweep", "compare"):
        argv += ["--no-progress", "--workers", "1"]
    status = main(argv)
    output = capsys.readouterr()
    assert status == 0, f"{name}: flexarm {command}\n{output.err}"


def test_the_documents_have_commands_and_programs():
    counted = {path.name: steps(path) for path in DOCUMENTS}
    commands = sum(kind == "command" for found in counted.values() for kind, _ in found)
    programs = sum(kind == "python" for found in counted.values() for kind, _ in found)
    assert commands >= 20 and programs >= 8
    # every skip and setup names a block or document that exists (no stale entries)
    for (document, start) in SKIPPED:
        assert any(body.startswith(start) for _, body in counted[document]), (document, start)
    assert set(SETUP) <= set(counted)
    # a synopsis is not taken for a command, a command is not taken for a synopsis
    assert _synopsis("animate ARM LOG --out arm.gif|arm.mp4 [--fps N]")
    assert not _synopsis('identify id.csv --torque-constant "0.2468 N*m/A" --radii "0.25 m,0.5 m"')


@pytest.mark.slow
@pytest.mark.parametrize("path", DOCUMENTS, ids=[p.name for p in DOCUMENTS])
def test_every_documented_command_runs(path, tmp_path, monkeypatch, capsys):
    found = steps(path)
    if not found:
        pytest.skip(f"{path.name}: no commands or Python blocks")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    for command in SETUP.get(path.name, []):
        _run_command(path.name, command, tmp_path, capsys)
    ran = 0
    for kind, body in found:
        if _skip_reason(path.name, kind, body) is not None:
            continue
        if kind == "command":
            _run_command(path.name, body, tmp_path, capsys)
        else:
            namespace: dict = {"__name__": "__doc_block__"}
            exec(compile(body, f"{path.name} (Python)", "exec"), namespace)
        ran += 1
    assert ran > 0 or all(_skip_reason(path.name, k, b) for k, b in found)
