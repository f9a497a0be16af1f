"""Section 6.2 reproduced in simulation: every row of the claims table (claims.toml)
judged on our runs against the paper, each shown able to fail."""

import dataclasses

import pytest

from _claims_tests import table_tests
from flexarm.experiments.claims import judge, load_claims
from flexarm.experiments.paper import LAW, run_claims, run_two_mass, two_mass_estimates

SPEC = {s.id: s for s in load_claims()}


@pytest.fixture(scope="module")
def output():
    return run_two_mass(seed=0)


test_the_tables_finding, test_the_rows_perturbation_flips_its_verdict = table_tests("two-mass")


def test_the_law_row_is_not_reproduced_for_the_reasons_it_gives(output):
    (claim,) = [c for c in output.claims if c.id == "retune-law"]
    assert not claim.holds and claim.verdict == "NOT reproduced"
    law = [r for r in output.records if r["controller"] == f"adaptive, {LAW}"]
    assert {round(r["payload_kg"] * 1e3) for r in law if not r["stable"]} == {30, 90, 133, 162}
    assert "unstable (linear) at 30 g" in claim.ours


@pytest.mark.parametrize("estimate54, estimate133, holds", [
    (0.058, 0.120, (True, True)),           # the paper's own estimates pass its rows
    (0.0551, 0.126, (True, True)),          # 5 % off the paper's: the tolerance's edge
    (0.0545, 0.1275, (False, False)),       # beyond it
])
def test_estimate_rows_are_judged_against_the_papers_58_and_120_g(output, estimate54, estimate133, holds):
    wrong = dataclasses.replace(output, records=[dict(r) for r in output.records])
    for rec in wrong.records:
        if rec["figure"] == 17:
            rec["payload_estimate_kg"] = estimate54
        if rec["figure"] == 19:
            rec["payload_estimate_kg"] = estimate133
    values = two_mass_estimates(wrong)
    assert (judge(SPEC["estimate-58g"], values), judge(SPEC["estimate-120g"], values)) == holds


def test_records_of_the_two_mass_runs(output):
    by = {(r["figure"], r["controller"]): r for r in output.records}
    assert by[(17, "adaptive")]["stable"] and by[(19, "adaptive")]["stable"]
    assert by[(None, "nominal")]["stable"]
    # all runs last as long, so their stability verdicts compare like with like
    assert len({r["duration_s"] for r in output.records}) == 1


def test_seeds_0_to_2_keep_every_finding():
    """Seed robustness: the verdicts, judged over seeds 0, 1 and 2 together, are the table's."""
    _, claims = run_claims(["two-mass"], [0, 1, 2])
    assert {c.id: c.holds for c in claims} == {s.id: s.finding for s in load_claims()
                                               if s.experiment == "two-mass"}


def test_without_the_range_runs_only_the_rows_needing_them_are_left_out():
    small = run_two_mass(seed=0, include_range=False)
    left = {s.id for s in load_claims() if s.experiment == "two-mass"} - {c.id for c in small.claims}
    assert left == {"retune-law", "fig18-literal", "fig18-preview", "range-adaptive-two-mass",
                    "range-nominal-two-mass", "estimate-error-tracks-two-mass"}
