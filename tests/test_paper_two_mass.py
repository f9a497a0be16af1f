"""Section 6.2 reproduced in simulation: every row of the claims table (claims.toml)
judged on our runs against the paper, each shown able to fail."""

import dataclasses

import pytest

from _claims_tests import table_tests
from flexarm.adapt.supervisor import SupervisorSettings
from flexarm.control.design import build_controller
from flexarm.experiments.claims import judge, load_claims
from flexarm.experiments.paper import (FIXED, LAW, phases, run_claims, run_two_mass, supervisor_switches,
                                       two_mass_estimates)
from flexarm.model.presets import load_arm
from flexarm.sim.sensors import Sensors
from flexarm.sim.simulate import simulate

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


def _replaced(output, figure, label, payload_kg, controller, *, sensors=None):
    """``output`` with its run ``(figure, label, payload_kg)`` simulated again with
    ``controller`` (and ``sensors``) on the same arm, its supervisor's switches with it."""
    old = output.result(figure, label, payload_kg)
    result = simulate(old.arm, controller, seed=output.seed, sensors=sensors)
    swap = [i for i, (_, r) in enumerate(output.results) if r is old]
    results, transitions = list(output.results), list(output.transitions)
    results[swap[0]] = (results[swap[0]][0], result)
    transitions[swap[0]] = supervisor_switches(controller)
    return dataclasses.replace(output, results=results, transitions=transitions)


@pytest.mark.parametrize("change, options, sensors", [
    # the system: sensors 100x noisier, the fitted rest test never finds the arm at rest
    ("10 mrad sensors", {}, Sensors(mass_noise=0.01)),
    # the run: a return timeout shorter than the return (phase 2 then lasts 0.8 s)
    ("0.4 s timeout", {"supervisor": SupervisorSettings(return_timeout=0.4)}, None),
])
def test_a_phase2_that_times_out_does_not_pass_phase2_longest(output, change, options, sensors):
    """Issue 23 item 6: phase 2 of flexarm's four phases at 54 g made to end on the return
    timeout — a longer phase 2 by the old criterion (phase 2 / phases 1 and 3 >= 1 holds
    on it), but not the paper's phase 2: the row fails, and says so."""
    spec = SPEC["phase2-longest-fixed"]
    assert judge(spec, phases(output))                       # as run: at rest, longest
    controller = build_controller(load_arm("two-mass"), "adaptive", **options)
    values = phases(_replaced(output, None, f"adaptive, {FIXED}", 0.054, controller, sensors=sensors))
    assert values["fixed_54_end"] == "timed out: not measurable", change
    assert values["fixed_ratio"] >= 1.0                      # the old check would pass
    assert not values["fixed_at_rest"] and not judge(spec, values)


def test_the_papers_phase2_at_133g_times_out_and_its_swings_are_not_from_saturation(output):
    """Issue 28: phase 2 of the paper's scheme at 133 g ends on the 3 s timeout; with a
    100 A amplifier nothing saturates and it still swings and times out; without Coulomb
    friction it comes to rest. Both phase-2 rows say NOT reproduced for these reasons."""
    values = phases(output)
    assert values["phase2_133_end"] == "timed out: not measurable"
    assert values["phase2_133_s"] == pytest.approx(3.0, abs=0.01)
    assert values["amp100_saturated_ms"] == 0.0 and values["amp100_peak_A"] > 3.0
    assert values["amp100_swings"] >= 10 and values["amp100_end"] == "timed out: not measurable"
    assert values["nofriction_at_rest"]
    assert values["fixed_saturated_ms"] == 0.0
    assert not judge(SPEC["phase2-longest"], values) and not judge(SPEC["phase2-oscillates"], values)
    # what the rows failed on before: the old checks, without the timeout and the
    # mechanism, still pass on these runs
    assert values["phase2_ratio"] >= 1.0 and values["phase2_saturated_ms"] >= 3.0
