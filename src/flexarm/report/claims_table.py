"""The claims table (``flexarm/experiments/claims.toml``) rendered for the README and
checked there: the README's results tables are generated from the claims judged on our
runs, between markers ``<!-- claims: EXPERIMENT -->`` … ``<!-- /claims -->``, so they
cannot drift from what the code computes (``tests/test_readme.py`` regenerates them and
compares).

Regenerate the README's tables (seeds 0–2) with::

    python -m flexarm.report.claims_table README.md
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Iterable

__all__ = ["markdown_table", "update_readme", "README_SEEDS", "verdict_text"]

#: The seeds the README's tables are judged on.
README_SEEDS = (0, 1, 2)

_MARKER = re.compile(r"(<!-- claims: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /claims -->)", re.S)


def verdict_text(claim: dict) -> str:
    """``reproduced``, ``**NOT reproduced**``, or for one of our departures ``ours: holds``
    / ``**ours: fails**``."""
    if claim["kind"] == "ours":
        return "ours: holds" if claim["holds"] else "**ours: fails**"
    return "reproduced" if claim["holds"] else "**NOT reproduced**"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_table(claims: Iterable[dict]) -> str:
    """A Markdown table of ``claims`` (``Claim.as_dict()``): section, claim, the paper,
    ours, the verdict, the tolerance and the departure it depends on."""
    lines = ["| section | claim | paper | flexarm | verdict | tolerance | depends on |",
             "|---|---|---|---|---|---|---|"]
    for c in claims:
        lines.append("| " + " | ".join(_cell(x) for x in (
            c["section"], c["claim"], c["paper"], c["ours"], verdict_text(c), c["tolerance"],
            c["departure"] or "—")) + " |")
    return "\n".join(lines) + "\n"


def render_readme(text: str, claims: list[dict]) -> str:
    """``text`` with each marked table replaced by the table of its experiment's claims."""
    by_experiment: dict[str, list[dict]] = {}
    for c in claims:
        by_experiment.setdefault(c["experiment"], []).append(c)

    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in by_experiment:
            raise KeyError(f"README: no claims for the marked experiment {name!r}")
        return match.group(1) + markdown_table(by_experiment[name]) + match.group(4)

    return _MARKER.sub(replace, text)


def readme_claims(seeds=README_SEEDS) -> list[dict]:
    """Every claim judged over ``seeds``, as dicts with their experiment."""
    from ..experiments.paper import EXPERIMENTS, run_claims

    _, claims = run_claims(list(EXPERIMENTS), seeds)
    return [c.as_dict() for c in claims]


def update_readme(path: Path, claims: list[dict] | None = None) -> bool:
    """Rewrite the marked tables of the README at ``path``; ``True`` if it changed."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    new = render_readme(text, readme_claims() if claims is None else claims)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


if __name__ == "__main__":  # pragma: no cover - a maintainer's tool
    changed = update_readme(Path(sys.argv[1] if len(sys.argv) > 1 else "README.md"))
    sys.stdout.write("updated\n" if changed else "up to date\n")
