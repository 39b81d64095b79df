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


@pytest.fixture(scope="session")
def bean_bag_wrong_V(bean_bag_system):
    """The bean bag's result for ½ m‖v‖² + 2 m g z, which is not a Lyapunov function: it
    grows while the bag rises."""
    (yd, zd), z = bean_bag_system.v, bean_bag_system.q[1]
    result = cs.verify_global(bean_bag_system, 0.5 * (yd**2 + zd**2) + 2 * 9.81 * z)
    assert not result.verified and result.V is not None
    return result


@pytest.fixture(scope="session")
def dask_client():
    """A 2-worker Dask LocalCluster (single-threaded, non-daemonic workers, as
    `engine.engine` starts them), shared by the tests of sweeps, simulations and the
    parallel bisection."""
    from contactsos.engine import engine

    with engine(workers=2) as client:
        yield client
