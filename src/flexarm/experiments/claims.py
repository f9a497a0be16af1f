"""The paper's claims as data (``claims.toml``) and their verdicts.

Each row of ``claims.toml`` says where a claim is in the paper, what the paper says, how
flexarm measures it (a function of :data:`flexarm.experiments.paper.MEASUREMENTS`
returning named values), the checks judging those values against the paper, the
tolerances and why, and which of our departures the row depends on. This module loads
the table, judges measured values (:func:`judge`) and combines several seeds into one
verdict and one text per row (:func:`evaluate`): a number that differs between seeds is
shown as its range, and a verdict holds only if it holds for every seed.
"""

from __future__ import annotations

import math
import string
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Mapping

from ..errors import FlexarmValueError

__all__ = ["ClaimSpec", "Claim", "load_claims", "judge", "evaluate", "perturbed"]

_OPS = ("close", "at_most", "at_least", "true", "false")
_KINDS = ("paper", "ours")
_FIELDS = ("id", "experiment", "section", "claim", "paper", "measure", "how", "ours", "checks",
           "tolerance", "departure", "kind", "finding", "perturb")


@dataclass(frozen=True)
class ClaimSpec:
    """One row of ``claims.toml`` (see the file's header for the fields)."""

    id: str
    experiment: str
    section: str
    claim: str
    paper: str
    measure: str
    how: str
    ours: str
    checks: tuple[Mapping, ...]
    tolerance: str
    departure: str
    kind: str
    finding: bool
    perturb: Mapping

    @property
    def values(self) -> tuple[str, ...]:
        """Names of the measured values the row uses (template and checks)."""
        names = [f for _, f, _, _ in string.Formatter().parse(self.ours) if f]
        for check in self.checks:
            names += [check["value"]] + ([check["target_value"]] if "target_value" in check else [])
        return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class Claim:
    """A claim of the paper beside our result, over one or more seeds."""

    id: str
    experiment: str
    section: str
    claim: str
    paper: str
    ours: str
    holds: bool
    kind: str
    how: str
    tolerance: str
    departure: str
    seeds: tuple[int, ...]

    @property
    def verdict(self) -> str:
        return "reproduced" if self.holds else "NOT reproduced"

    def as_dict(self) -> dict:
        return {"id": self.id, "experiment": self.experiment, "section": self.section, "claim": self.claim, "paper": self.paper,
                "ours": self.ours, "holds": self.holds, "verdict": self.verdict, "kind": self.kind,
                "how": self.how, "tolerance": self.tolerance, "departure": self.departure,
                "seeds": list(self.seeds)}


def _spec(row: dict, index: int) -> ClaimSpec:
    where = f"claims.toml, claim {index + 1} ({row.get('id', '?')})"
    missing = [f for f in _FIELDS if f not in row]
    unknown = sorted(set(row) - set(_FIELDS))
    if missing or unknown:
        raise FlexarmValueError(f"{where}: missing fields {missing}, unknown fields {unknown}")
    if row["kind"] not in _KINDS:
        raise FlexarmValueError(f"{where}: kind: expected one of {_KINDS}, got {row['kind']!r}")
    for check in row["checks"]:
        if check.get("op") not in _OPS or "value" not in check:
            raise FlexarmValueError(f"{where}: check {check}: expected a value and an op of {_OPS}")
        if check["op"] in ("close", "at_most", "at_least") and not (
                "target" in check or "target_value" in check):
            raise FlexarmValueError(f"{where}: check {check}: expected a target")
        if check["op"] == "close" and "tol" not in check:
            raise FlexarmValueError(f"{where}: check {check}: 'close' needs a tol")
    return ClaimSpec(**{**row, "checks": tuple(row["checks"])})


@lru_cache(maxsize=None)
def load_claims() -> tuple[ClaimSpec, ...]:
    """The rows of ``claims.toml``, in the file's order."""
    text = resources.files(__package__).joinpath("claims.toml").read_text(encoding="utf-8")
    rows = tomllib.loads(text)["claim"]
    specs = tuple(_spec(row, i) for i, row in enumerate(rows))
    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        raise FlexarmValueError(f"claims.toml: duplicate ids {sorted({i for i in ids if ids.count(i) > 1})}")
    return specs


def _check(check: Mapping, values: Mapping) -> bool:
    value = values[check["value"]]
    op = check["op"]
    if op == "true":
        return value is True
    if op == "false":
        return value is False
    target = (values[check["target_value"]] * check.get("scale", 1.0) if "target_value" in check
              else check["target"])
    value = float(value)
    if not math.isfinite(value):
        return False
    if op == "close":
        return abs(value - target) <= check["tol"]
    if op == "at_most":
        return value <= target
    return value >= target


def judge(spec: ClaimSpec, values: Mapping) -> bool:
    """Does the claim hold on ``values`` (one seed's measurements)?"""
    missing = [name for name in spec.values if name not in values]
    if missing:
        raise FlexarmValueError(f"claim {spec.id}: the measurement {spec.measure!r} gave no {missing}")
    return all(_check(check, values) for check in spec.checks)


def perturbed(spec: ClaimSpec, values: Mapping) -> dict:
    """``values`` with the row's ``perturb`` applied (a change that must flip the verdict)."""
    out = dict(values)
    change = spec.perturb
    if "set" in change:
        out[change["value"]] = change["set"]
    else:
        out[change["value"]] = out[change["value"]] * change["scale"]
    out.update(change.get("also", {}))
    return out


def _text(template: str, runs: list[Mapping]) -> str:
    """``template`` filled from every seed's values; a field whose text differs between
    seeds is shown as ``low–high`` (numbers) or its distinct texts joined by " / "."""
    parts = []
    for literal, name, spec, _ in string.Formatter().parse(template):
        parts.append(literal)
        if name is None:
            continue
        values = [run[name] for run in runs]
        texts = [format(v, spec) for v in values]
        if len(set(texts)) == 1:
            parts.append(texts[0])
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            low, high = min(values), max(values)
            parts.append(f"{format(low, spec)}–{format(high, spec)}")
        else:
            parts.append(" / ".join(dict.fromkeys(texts)))
    return "".join(parts)


def evaluate(spec: ClaimSpec, runs: Mapping[int, Mapping]) -> Claim:
    """The row ``spec`` judged on the measurements of every seed of ``runs``
    (``{seed: values}``): it holds only if it holds for all."""
    seeds = tuple(sorted(runs))
    ordered = [runs[s] for s in seeds]
    holds = all(judge(spec, values) for values in ordered)
    return Claim(id=spec.id, experiment=spec.experiment, section=spec.section, claim=spec.claim, paper=spec.paper,
                 ours=_text(spec.ours, ordered), holds=holds, kind=spec.kind, how=spec.how,
                 tolerance=spec.tolerance, departure=spec.departure, seeds=seeds)
