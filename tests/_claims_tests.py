"""Tests generated from the claims table (claims.toml), shared by the two experiments'
test modules: every row's verdict on seed 0 is the finding the table records, and the
row's perturbation flips it (so every check can fail)."""

from __future__ import annotations

import pytest

from flexarm.experiments.claims import judge, load_claims, perturbed
from flexarm.experiments.paper import measure


def specs(experiment: str):
    return [s for s in load_claims() if s.experiment == experiment]


def ids(experiment: str):
    return [s.id for s in specs(experiment)]


def check_finding(output, spec) -> None:
    values = measure(output)[spec.id]
    assert judge(spec, values) is spec.finding, (spec.id, spec.checks, values)


def check_perturbation(output, spec) -> None:
    values = measure(output)[spec.id]
    assert judge(spec, values) is spec.finding
    assert judge(spec, perturbed(spec, values)) is (not spec.finding), (spec.id, spec.perturb)


def parametrize(experiment: str):
    return pytest.mark.parametrize("spec", specs(experiment), ids=ids(experiment))


def table_tests(experiment: str):
    """The two generated tests of ``experiment``'s rows (they use the module's ``output``
    fixture): the table's finding, and the row's perturbation flipping it."""

    @parametrize(experiment)
    def test_the_tables_finding(output, spec):
        check_finding(output, spec)

    @parametrize(experiment)
    def test_the_rows_perturbation_flips_its_verdict(output, spec):
        check_perturbation(output, spec)

    return test_the_tables_finding, test_the_rows_perturbation_flips_its_verdict
