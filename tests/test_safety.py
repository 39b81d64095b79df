"""Safety (34): the bean bag thrown from G_I never reaches a height of 1 m."""

import numpy as np
import pytest

import contactsos as cs
from contactsos.examples import bean_bag
from contactsos.poly import evaluate


@pytest.fixture(scope="module")
def bag():
    return bean_bag()


def _energy(bag):
    m, g = bag.parameters["m"], bag.parameters["g"]
    y, z = bag.q
    yd, zd = bag.v
    return 0.5 * m * (yd ** 2 + zd ** 2) + m * g * z, z


@pytest.fixture(scope="module")
def safe(bag):
    E, z = _energy(bag)
    return cs.verify_safety(bag, {"high": [z - 1.0]}, inner=E, degree=2, max_iters=8)


def test_energy_degree_V_recovers_the_energy_bound(bag, safe):
    """{E < ρ} reaches z = 1 first at ρ = m g · 1: the search gets within a few percent."""
    bound = bag.parameters["m"] * bag.parameters["g"]
    assert safe.verified, safe.reason
    assert safe.stats["first_contact"]["high"] == pytest.approx(bound, rel=1e-6)
    assert 0.95 * bound <= safe.rho <= bound


def test_no_state_below_level_one_is_unsafe(bag, safe):
    pm = bag.poly
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 2, 200_000), rng.uniform(-5, 5, (200_000, 2))])
    inside = evaluate(safe.V, pm.x, X) < 1
    z = X[:, 0]
    assert inside.sum() > 1000 and not np.any(inside & (z >= 1.0))


def test_unsafe_set_meeting_G_I_is_not_verified(bag):
    """Past the first-contact bound G_I(ρ) meets X_u: V ≤ 1 and V ≥ 1 there — infeasible."""
    E, z = _energy(bag)
    r = cs.verify_safety(bag, {"high": [z - 1.0]}, inner=E, degree=2, max_iters=1,
                         rho_max=1.2 * bag.parameters["m"] * bag.parameters["g"])
    assert not r.verified and r.history[0]["status"] in ("infeasible", "numerical error")


def test_rational_unsafe_set_is_cleared_exactly(bag):
    E, z = _energy(bag)
    zd = bag.v[1]
    r = cs.verify_safety(bag, {"high": [(z - 1.0) / (1 + zd ** 2)]}, inner=E, degree=2,
                         max_iters=1, rho_max=0.9 * bag.parameters["m"] * bag.parameters["g"])
    assert r.verified
    with pytest.raises(cs.ModelError, match="denominator"):
        cs.verify_safety(bag, {"high": [(z - 1.0) / zd]}, inner=E, degree=2, max_iters=1)
