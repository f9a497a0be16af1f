"""Section 6.2 reproduced: the experiment's claims table, asserted row by row."""

import pytest

from flexarm.experiments.paper import run_two_mass


@pytest.fixture(scope="module")
def output():
    return run_two_mass(seed=0, include_range=False)


def _claim(output, start):
    matches = [c for c in output.claims if c.section.startswith(start)]
    assert matches, start
    return matches


@pytest.mark.parametrize("section", ["6.2 (31)", "6.2.2 (32)-(33)", "6.2.2 (32)", "6.2.2 (33)",
                                     "6.2.2 (34)", "6.2.3 Fig. 17", "6.2.3 Fig. 19",
                                     "6.2.3 Figs. 19-20", "6.2.3 Fig. 18"])
def test_claims_hold(output, section):
    for claim in _claim(output, section):
        assert claim.holds, claim


def test_retuning_claim_reports_the_law_failure(output):
    (claim,) = [c for c in output.claims if c.claim.startswith("retuned feedback")]
    assert claim.holds  # pole placement keeps the poles
    assert "unstable at 30 g" in claim.ours  # and (35)-(36) does not at 30 g


def test_records_of_the_two_mass_runs(output):
    by = {(r["figure"], r["controller"]): r for r in output.records}
    assert by[(17, "adaptive")]["stable"] and by[(19, "adaptive")]["stable"]
    assert by[(None, "nominal")]["stable"]
    # nominal gains and feedforward at 133 g: much worse tracking over the evaluation window
    assert by[(20, "nominal")]["rms_tip_error_rad"] > 5 * by[(19, "adaptive")]["rms_tip_error_rad"]
    # all runs last as long, so their stability verdicts compare like with like
    assert len({r["duration_s"] for r in output.records}) == 1
