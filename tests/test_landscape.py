"""The energy landscape and the shapes derived from it (issue 20): E* is the pass a body
must climb to leave its rest, found on models built here, with and without a declared
energy; a model without a pass or a potential falls back to the unit ball with a warning."""

import math

import numpy as np
import pytest
from own_robots import planar_box, swirled_mass

import contactsos as cs
from contactsos.analysis.shapes import default_shapes
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.poly import evaluate
from contactsos.landscape import axis_reach, critical_level, derive

OWN_WHEEL = dict(m=1.3, l=0.8, I=0.5, alpha=math.pi / 6, mu=0.6)


def test_critical_level_of_a_wheel_with_other_parameters_is_its_single_support():
    w = rimless_wheel(**OWN_WHEEL)
    p = w.parameters
    crit = critical_level(w)
    assert crit.E_star == pytest.approx(
        p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"])), rel=1e-9
    )
    assert crit.kind == "equilibrium" and len(crit.contacts) == 1
    reach = axis_reach(w, crit.E_star, 2.0)
    assert reach[1] == pytest.approx(p["l"] * (1 - math.cos(p["alpha"])), rel=1e-6)
    assert reach[2] == pytest.approx(p["alpha"], rel=1e-5)


@pytest.mark.parametrize("energy", [True, False])
def test_box_tips_over_a_corner_with_or_without_a_declared_energy(energy):
    m, w, h, g = 1.0, 0.4, 0.6, 9.81
    crit = critical_level(planar_box(m, w, h, g, energy=energy))
    assert crit.E_star == pytest.approx(m * g * (math.hypot(w, h) - h) / 2, rel=1e-8)
    assert crit.q[2] == pytest.approx(-math.atan2(w, h), abs=1e-6) or crit.q[2] == pytest.approx(
        math.atan2(w, h), abs=1e-6
    )


def test_derived_outer_shape_passes_through_the_pass_and_stays_at_E_star():
    recipe = derive(planar_box())
    assert recipe.k == pytest.approx(math.sqrt(3), rel=1e-3)
    assert recipe.level >= 1 - 2e-3
    for name, a in recipe.inner.items():
        assert recipe.outer[name] >= a


def test_shapes_are_declared_derived_or_the_unit_ball_with_a_warning():
    assert default_shapes(rimless_wheel()).source == "declared"
    assert default_shapes(planar_box()).source == "derived"
    with pytest.warns(UserWarning, match="no critical level"):
        assert default_shapes(bean_bag()).source == "unit ball"
    with pytest.warns(UserWarning, match="not a gradient"):
        assert default_shapes(swirled_mass()).source == "unit ball"
    assert critical_level(swirled_mass(curl=0.0)) is None  # a gradient, but no pass


@pytest.fixture(scope="module")
def box_region():
    """The box's regional certificate with no shapes given (derived ones), quadratic V."""
    return cs.verify_region(planar_box(), 2, max_iters=6, n_samples=5000)  # 1.12 ✗ … 0.737 ✓


def test_a_box_with_no_shapes_verifies_within_5_percent_of_hand_tuned_shapes(box_region):
    """The hand-tuned ρ of this box (energy-matched shapes written as the rimless wheel's
    are) is 0.747 (issue 20); the derived shapes must reach 95 % of it by default."""
    r = box_region
    assert r.verified and r.rho >= 0.95 * 0.747
    assert r.stats["shapes"].startswith("shapes derived from the energy: E* = 0.594")


def _on_a_corner(theta, w=0.4, h=0.6):
    """The box's configuration tilted by θ onto its lower corner (touching, not sunk)."""
    r, beta = math.hypot(w, h) / 2, math.atan2(w, h)
    return np.array([0.0, r * math.cos(beta - abs(theta)), theta])


def test_certified_is_the_component_at_the_rest_and_inner_contains_its_ellipsoid(box_region):
    r = box_region
    tilted, past = _on_a_corner(0.3), _on_a_corner(0.8)  # tipping angle 0.588 rad
    assert r.value(tilted) < 1 and r.value(past) < 1  # both in Ω₁ ...
    assert r.certified(tilted) is True  # ... only one in C
    assert r.certified(past) is False
    assert r.inner_contains(tilted) is False  # G_I is smaller than C
    assert r.inner_contains(box_region.system.q0) is True
    Q = np.array([_on_a_corner(t) for t in (0.0, 0.1, 0.3, 0.8, -0.8)])
    assert r.certified(Q).tolist() == [True, True, True, False, False]
    fast = r.certified(_on_a_corner(0.0), [0.0, 0.0, 20.0])  # far above E*
    assert fast is False


def test_a_result_that_is_not_verified_certifies_nothing(box_region):
    import dataclasses

    unverified = dataclasses.replace(box_region, verified=False)
    assert unverified.certified(box_region.system.q0) is False


@pytest.mark.slow
def test_a_wheel_of_ones_own_with_no_shapes_verifies_within_5_percent():
    w = rimless_wheel(**OWN_WHEEL)
    w.shapes = {}
    r = cs.verify_region(w, 2)
    assert r.verified and r.rho >= 0.95 * 0.738


def test_the_box_s_sublevel_set_at_the_derived_level_stays_below_E_star():
    """Negative control: the inner shape is energy-matched, so a state on an axis end of
    G_I has energy E* and one beyond it more."""
    box = planar_box()
    recipe = derive(box)
    E_star, vz = recipe.critical.E_star, recipe.inner["zd"]
    pm = box.poly
    at = lambda v: float(
        evaluate(pm.energy, pm.x, pm.states(box.q0[None], np.array([[0, v, 0]])))[0]
    )
    assert at(vz) == pytest.approx(E_star, rel=1e-9)
    assert at(1.01 * vz) > E_star
