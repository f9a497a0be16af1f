import pytest

import flexarm


@pytest.fixture(scope="session")
def single_mass():
    return flexarm.load_arm("single-mass")


@pytest.fixture(scope="session")
def two_mass():
    return flexarm.load_arm("two-mass")
