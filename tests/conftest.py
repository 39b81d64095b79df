"""Shared fixtures. Systems and results are not changed by the analyses that read them
(results are frozen dataclasses), so one of each serves every test that only reads it; a
test that needs a fresh object (two instances, a mutation, a monkeypatched solve) builds
its own."""

import pytest

import contactsos as cs
from contactsos.examples import bean_bag


@pytest.fixture(scope="session")
def bean_bag_system():
    """The planar bean bag with its default parameters (a ContactSystem)."""
    return bean_bag()


@pytest.fixture(scope="session")
def bean_bag_energy(bean_bag_system):
    """The bean bag's global certificate for V = its energy (a GlobalResult over
    `bean_bag_system`'s variables)."""
    return cs.verify_global(bean_bag_system, "energy")
