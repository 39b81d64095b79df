"""validate(result): margins, Löfberg's test, exact fallback, ≥ 10⁵ samples, negatives."""

import dataclasses

import numpy as np
import pytest

import contactsos as cs
from contactsos.defaults import N_SAMPLES
from contactsos.sos.check import check_identity, identities
from contactsos.trust import validate


def test_bean_bag_validates_condition_by_condition(bean_bag_energy):
    v = validate(bean_bag_energy)
    assert v.verified and v.proved, v.reason
    rows = {r["name"]: r for r in v.report()}
    assert set(rows) == {r["condition"] for r in bean_bag_energy.report()}
    for c in v.conditions:
        assert c.passed and c.proved
        assert c.samples >= N_SAMPLES and c.worst_sample >= -1e-9
    # the impact certificates sit on a face (σ₀ ≡ 0): Löfberg's test cannot pass there, the
    # exact certificate does
    impact = next(c for c in v.conditions if c.name.startswith("impact"))
    assert not impact.lofberg and impact.exact is True
    assert v.exact is not None and v.exact.passed
    assert "impact" in v.summary() and "VERIFIED" in v.summary()


def test_lofberg_criterion_accepts_a_margin_and_rejects_a_residual():
    """p = x² + 1 with σ₀ = [[1, 0], [0, 1]] over (1, x): margin 1 ≥ N₀ε for a small
    residual, not for a residual of 1."""
    from pydrake.symbolic import Monomial, Polynomial, Variable

    from contactsos.conditions import Condition
    from contactsos.sos.check import Block, Identity

    x = Variable("x")
    basis = (Monomial(), Monomial(x))
    for shift, strict in ((1e-9, True), (1.0, False)):
        cond = Condition("toy", "test", Polynomial(x * x + 1 + shift * x), (), (), (x,))
        ident = Identity("toy", cond, (Block("σ₀", Polynomial(1.0), "sos", basis, np.eye(2)),))
        c = check_identity(ident)
        assert c.strict is strict and c.bound == pytest.approx(2 * shift, rel=1e-6)


def test_solver_success_with_a_non_psd_gram_is_not_verified(bean_bag_energy):
    """Perturb the solution values: the solver still says SOLVED, validation says no."""
    sol = bean_bag_energy.solution
    rec = next(r for r in sol.program.records if r.name == "V positive")
    x = sol.x.copy()
    for k in range(rec.sigma0.gram.shape[0]):
        x[sol.program.prog.FindDecisionVariableIndex(rec.sigma0.gram[k, k])] -= 2.0
    bad = dataclasses.replace(bean_bag_energy, solution=dataclasses.replace(sol, x=x))
    assert bad.solution.status is cs.Status.SOLVED
    v = validate(bad, n_samples=2000, exact=False)
    assert not v.verified
    row = next(c for c in v.conditions if c.name == "V positive")
    assert not row.passed and "λ_min" in row.note
    assert "V positive" in v.reason


def test_perturbed_certificate_coefficient_fails(bean_bag_energy):
    """One coefficient of a certified polynomial changed: the recomputed identity no longer
    closes, at the tolerance and at Löfberg's test."""
    idents, env = identities(bean_bag_energy.solution)
    ident = next(i for i in idents if i.name == "V positive")
    term = next(iter(ident.condition.p.monomial_to_coefficient_map()))
    from pydrake.symbolic import Polynomial

    wrong = dataclasses.replace(
        ident,
        condition=dataclasses.replace(
            ident.condition, p=ident.condition.p + Polynomial({term: 1e-3})
        ),
    )
    c = check_identity(wrong, env)
    assert not c.passed and not c.strict and "residual" in c.note


def test_unsolved_result_is_not_verified(bean_bag_system):
    (y, z), (yd, zd) = bean_bag_system.q, bean_bag_system.v
    r = cs.verify_global(bean_bag_system, 0.5 * (yd**2 + zd**2) + 2 * 9.81 * z)
    v = validate(r, n_samples=1000, exact=False)
    assert not v.verified and v.reason.startswith("not verified")
