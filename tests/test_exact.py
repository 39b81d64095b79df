"""Exact rational certificates (Peyrl & Parrilo): LDLᵀ, the bean bag, false certificates."""

import dataclasses
from fractions import Fraction

import numpy as np
import pytest
from pydrake.symbolic import Polynomial

from contactsos.sos.check import Block, check_identity, identities, untie
from contactsos.sos.exact import exact_certificate, exact_identities, ldl_pivots
from contactsos.sos.symmetry import Mirror


@pytest.fixture(scope="module")
def verified_energy(bean_bag_energy):
    """The shared bean-bag energy certificate, which these tests need verified."""
    assert bean_bag_energy.verified
    return bean_bag_energy


def test_ldl_decides_psd_exactly():
    F = Fraction
    assert ldl_pivots([[2, 1], [1, 2]]) == [2, F(3, 2)]
    assert ldl_pivots([[1, 0], [0, 0]]) == [1, 0]  # PSD, singular
    assert ldl_pivots([[1, 1], [1, 1]]) == [1, 0]
    assert ldl_pivots([[1, 2], [2, 1]]) is None  # indefinite
    assert ldl_pivots([[0, 1], [1, 5]]) is None  # zero pivot, nonzero column
    eps = F(1, 10**30)  # below any float resolution
    assert ldl_pivots([[1, 1], [1, 1 - eps]]) is None


def _expand(block):
    """Σ over the block of value·monomials as {frozenset of (name, power): Fraction}."""
    out = {}

    def add(mono, c):
        key = frozenset((v.get_name(), k) for v, k in mono.get_powers().items())
        out[key] = out.get(key, 0) + c

    if block.kind == "free":
        for m, c in zip(block.basis, block.value):
            add(m, c)
    else:
        for i, a in enumerate(block.basis):
            for j, b in enumerate(block.basis):
                add(a * b, block.value[i][j])
    return out


def _times(a: dict, p: Polynomial) -> dict:
    out = {}
    for ka, ca in a.items():
        for m, c in p.monomial_to_coefficient_map().items():
            powers = dict(ka)
            for v, k in m.get_powers().items():
                powers[v.get_name()] = powers.get(v.get_name(), 0) + k
            key = frozenset(powers.items())
            out[key] = out.get(key, 0) + ca * Fraction(c.Evaluate())
    return out


def test_bean_bag_energy_is_proved_in_exact_arithmetic(verified_energy):
    rep = exact_certificate(verified_energy)
    assert rep.passed and not rep.failed()
    idents, _ = identities(verified_energy.solution)
    for ident in idents:
        rec = rep.record(ident.name)
        if ident.trivial:
            continue
        assert rec.passed and rec.min_pivot > 0 and rec.denominator_bits < 200
        # independent re-expansion: p − Σ σ·g ≡ 0 with exact coefficients (no angles here)
        labels = dict(zip(ident.condition.labels, ident.condition.inequalities))
        total = _times({frozenset(): Fraction(1)}, ident.condition.p)
        for blk in rec.blocks:
            assert ldl_pivots(blk.value) is not None
            g = Polynomial(1.0) if blk.label == "σ₀" else labels[blk.label]
            for key, c in _times(_expand(blk), g).items():
                total[key] = total.get(key, 0) - c
        assert all(c == 0 for c in total.values()), ident.name


def test_false_condition_has_no_exact_certificate(verified_energy):
    """p − 1/20 at the impact is negative at the rest: rounding must fail, and say where."""
    idents, env = identities(verified_energy.solution)
    k = next(i for i, ident in enumerate(idents) if ident.name.startswith("impact"))
    bad = dataclasses.replace(
        idents[k],
        condition=dataclasses.replace(
            idents[k].condition, p=idents[k].condition.p - Polynomial(0.05)
        ),
    )
    rep = exact_identities(idents[:k] + (bad,) + idents[k + 1 :], env)
    assert not rep.passed
    assert [r.name for r in rep.failed()] and rep.note
    assert not rep.record(bad.name).passed and rep.record(bad.name).note


def test_exact_needs_values(verified_energy):
    empty = dataclasses.replace(verified_energy.solution, x=None)
    with pytest.raises(ValueError, match="needs a solved program"):
        exact_certificate(empty)


def test_a_fixed_multiplier_is_proved_only_through_its_own_gram_matrix(verified_energy):
    """Half of an impact multiplier held as a fixed polynomial (as `sos.program` holds a
    multiplier tied to a mirror image): not proved while fixed, proved once `untie` gives it
    a Gram matrix (here under the reflection that flips nothing)."""
    idents, _ = identities(verified_energy.solution)
    ident = next(i for i in idents if i.name.startswith("impact") and not i.trivial)
    b = ident.blocks[0]
    half = dataclasses.replace(b, value=np.round(b.value / 2, 12))  # no 1e-31 dust
    tied = Block(b.label, b.g, "fixed", (), half.polynomial())
    split = dataclasses.replace(ident, blocks=(half, tied) + ident.blocks[1:])
    rep = exact_identities((split,), {})
    assert not rep.passed and "not proved SOS" in rep.record(split.name).note
    assert not check_identity(split).passed  # nor by the numeric check
    assert exact_identities((untie(split, Mirror(frozenset())),), {}).passed
