"""Section 6.1 reproduced in simulation: every row of the claims table (claims.toml)
judged on our runs against the paper, each shown able to fail."""

import dataclasses

import control
import numpy as np
import pytest

import flexarm
from _claims_tests import table_tests
from flexarm.analysis.metrics import run_record
from flexarm.experiments.claims import judge, load_claims
from flexarm.experiments.paper import fig11, run_claims, run_single_mass, tip_pd

SPEC = {s.id: s for s in load_claims()}


@pytest.fixture(scope="module")
def output():
    return run_single_mass(seed=0)


test_the_tables_finding, test_the_rows_perturbation_flips_its_verdict = table_tests("single-mass")


def test_the_experiments_claims_are_the_tables_rows(output):
    assert [c.id for c in output.claims] == [s.id for s in load_claims() if s.experiment == "single-mass"]
    assert all(c.holds is SPEC[c.id].finding for c in output.claims)


# -- perturbations of the measured quantity itself -------------------------------------------
@pytest.mark.parametrize("gc, why", [
    (control.tf([3281.25 * 10, -3281.25 * 10 * 0.987], [1, -0.74], 0.003), "gain x10: sampled loop unstable"),
    (control.tf([3281.25, -3281.25 * 0.74], [1, -0.987], 0.003), "zero and pole swapped: a lag"),
])
def test_a_wrong_gc_fails_the_27_row(gc, why):
    assert judge(SPEC["gc-27"], tip_pd(None))
    assert not judge(SPEC["gc-27"], tip_pd(None, gc=gc)), why


def test_a_sustained_oscillation_fails_fig11(output):
    """The Fig. 11 run with a 10 mrad (3 % of the move), 5 Hz oscillation added to the tip:
    no longer stable, nor 'very good'. (3 mrad would pass: within the 2 % settle tolerance.)"""
    (run, result), = [(r, res) for r, res in output.results if r.figure == 11]
    wobble = 10e-3 * np.sin(2 * np.pi * 5 * result.t)
    shaken = dataclasses.replace(result, mass_angles=result.mass_angles + wobble[:, None])
    values = fig11(_with_record(output, 11, "nominal", shaken))
    assert judge(SPEC["fig11-very-good"], fig11(output))
    assert not values["stable"] and not judge(SPEC["fig11-very-good"], values)


def test_an_estimate_20_percent_off_fails_the_10_percent_row(output):
    wrong = dataclasses.replace(output, records=[dict(r) for r in output.records])
    rec = next(r for r in wrong.records if r["figure"] == 12)
    rec["payload_estimate_kg"] = 1.2 * rec["payload_kg"]
    from flexarm.experiments.paper import estimates
    assert not judge(SPEC["estimates-10pct-single-mass"], estimates(wrong))


def _with_record(output, figure, controller, result):
    out = dataclasses.replace(output, results=list(output.results), records=list(output.records))
    for i, (run, _) in enumerate(out.results):
        if run.figure == figure and run.label == controller:
            out.results[i] = (run, result)
            out.records[i] = run_record(result, experiment="single-mass", figure=figure, controller=controller)
    return out


@pytest.mark.slow
def test_seeds_0_to_2_keep_every_finding():
    """Seed robustness: the verdicts, judged over seeds 0, 1 and 2 together, are the table's."""
    _, claims = run_claims(["single-mass"], [0, 1, 2])
    assert {c.id: c.holds for c in claims} == {s.id: s.finding for s in load_claims()
                                               if s.experiment == "single-mass"}
    assert all(c.seeds == (0, 1, 2) for c in claims)


@pytest.mark.slow
@pytest.mark.parametrize("payload", [0.018, 0.025, 0.040, 0.080, 0.120, 0.162])
@pytest.mark.parametrize("seed", [0, 1])
def test_adaptive_across_the_papers_range(payload, seed):
    """1/3 to 3 times nominal: adaptive stable, estimate within the conclusions' 10 %,
    tracking at least as well as nominal."""
    arm = flexarm.load_arm("single-mass")

    def record(controller):
        ctrl = flexarm.build_controller(arm, controller)
        result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=seed)
        return run_record(result, experiment="test", figure=None, controller=controller)

    adaptive, nominal = record("adaptive"), record("nominal")
    assert adaptive["stable"]
    assert abs(adaptive["payload_estimate_kg"] / payload - 1) < 0.10
    assert adaptive["rms_tip_error_rad"] <= 1.1 * nominal["rms_tip_error_rad"] or not nominal["stable"]
