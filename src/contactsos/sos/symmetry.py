"""Mirror symmetry: prove each mirrored pair of conditions once, split invariant Gram blocks.

A reflection T flips the sign of some state variables (x̃, s, velocities; the ideal
s² + w² − 2w is invariant). When V∘T = V, the conditions of Theorem 4 come in orbits: T maps
the impact condition of one foot of the rimless wheel onto that of the other, and maps the
continuous condition onto itself with the two feet's φ ≥ 0 swapped.

- An image is dropped from the SDP only when it equals the T-image of a kept condition
  exactly (p, the inequalities as a multiset, the equalities as a multiset), compared as
  polynomials: a wrong symmetry declaration costs speed, never soundness.
- For a condition mapped onto itself, certificates can be averaged over {id, T} without loss
  (the conditions are convex in the multipliers), and a T-invariant SOS σ has a block-diagonal
  Gram matrix in the basis split by parity — monomials with T m = m and T m = −m
  (Gatermann & Parrilo, "Symmetry groups, semidefinite programs, and sums of squares",
  J. Pure Appl. Algebra 192, 2004). The σ₀ block and the multiplier blocks of inequalities
  that T fixes are so split; free multipliers of fixed equalities keep even monomials, of
  equalities T maps to their negatives (h∘T = −h, the same set) odd ones."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.symbolic import Monomial, Polynomial

from ..poly import as_expression, is_constant

__all__ = ["Mirror", "Orbit", "orbits"]


@dataclass(frozen=True)
class Mirror:
    """T: x_j → −x_j for the variable ids in `flip`."""
    flip: frozenset

    @classmethod
    def from_signs(cls, signs: dict) -> "Mirror | None":
        flip = frozenset(vid for vid, s in signs.items() if s < 0)
        return cls(flip) if flip else None

    def sign(self, mono: Monomial) -> int:
        odd = sum(k for v, k in mono.get_powers().items() if v.get_id() in self.flip)
        return -1 if odd % 2 else 1

    def apply(self, p: Polynomial) -> Polynomial:
        """p∘T."""
        return Polynomial({m: (c if self.sign(m) > 0 else -c)
                           for m, c in p.monomial_to_coefficient_map().items()})

    def invariant(self, p: Polynomial) -> bool:
        return equal(self.apply(p), p)

    def split(self, basis) -> list[tuple]:
        """The basis split by parity (even block first); empty blocks left out."""
        even = tuple(m for m in basis if self.sign(m) > 0)
        odd = tuple(m for m in basis if self.sign(m) < 0)
        return [b for b in (even, odd) if b]


def equal(a: Polynomial, b: Polynomial) -> bool:
    """a ≡ b, coefficients compared after expansion (they may hold decision variables)."""
    for c in (a - b).monomial_to_coefficient_map().values():
        e = as_expression(c).Expand()
        if not (is_constant(e) and e.Evaluate() == 0.0):
            return False
    return True


def _match(images, targets, signed=False) -> tuple | None:
    """(π, signs) with targets[π[k]] ≡ signs[k]·images[k], or None; signs are all +1 unless
    `signed` (equalities, where h = 0 and −h = 0 are one set)."""
    used, perm, signs = set(), [], []
    for img in images:
        for sign in ((1, -1) if signed else (1,)):
            hit = next((j for j, t in enumerate(targets)
                        if j not in used and equal(sign * img, t)), None)
            if hit is not None:
                break
        if hit is None:
            return None
        used.add(hit)
        perm.append(hit)
        signs.append(sign)
    return tuple(perm), tuple(signs)


@dataclass(frozen=True)
class Orbit:
    """The role of one condition under T.

    image_of:  index of the kept condition it is the T-image of (it is then not compiled);
    ineq_perm: for a self-mapped condition, g_k∘T ≡ g_{perm[k]} (None otherwise);
    eq_perm, eq_signs: the same for the equalities, h_l∘T ≡ eq_signs[l]·h_{eq_perm[l]}."""
    image_of: int | None = None
    ineq_perm: tuple | None = None
    eq_perm: tuple | None = None
    eq_signs: tuple | None = None

    @property
    def invariant(self) -> bool:
        return self.ineq_perm is not None

    def fixes_inequality(self, k: int) -> bool:
        return self.invariant and self.ineq_perm[k] == k

    def equality_parity(self, l: int) -> int:
        """+1 when T fixes h_l (its multiplier is even: τ∘T = τ), −1 when T maps it to −h_l
        (odd τ, so that τh stays even), 0 when T moves it."""
        if self.eq_perm is None or self.eq_perm[l] != l:
            return 0
        return self.eq_signs[l]


def _same_shape(a, b) -> bool:
    return (len(a.inequalities) == len(b.inequalities)
            and len(a.equalities) == len(b.equalities)
            and {v.get_id() for v in a.indeterminates} == {v.get_id() for v in b.indeterminates})


def orbits(conditions, mirror: Mirror) -> list[Orbit]:
    """Each condition's role: self-mapped (with the permutations), image of an earlier one,
    or neither. Conditions with indeterminates that T does not act on (λ_T) only match
    when T leaves those indeterminates alone, which it does: they are not in `flip`."""
    out = []
    for i, cond in enumerate(conditions):
        if cond is None:
            out.append(Orbit())
            continue
        p = mirror.apply(cond.p)
        gs = [mirror.apply(g) for g in cond.inequalities]
        hs = [mirror.apply(h) for h in cond.equalities]
        role = Orbit()
        if equal(p, cond.p):
            ip, ep = _match(gs, cond.inequalities), _match(hs, cond.equalities, signed=True)
            if ip is not None and ep is not None:
                role = Orbit(ineq_perm=ip[0], eq_perm=ep[0], eq_signs=ep[1])
        if not role.invariant:
            for j in range(i):
                other = conditions[j]
                if (other is None or out[j].image_of is not None
                        or not _same_shape(cond, other) or not equal(p, other.p)):
                    continue
                if _match(gs, other.inequalities) is not None and \
                        _match(hs, other.equalities, signed=True) is not None:
                    role = Orbit(image_of=j)
                    break
        out.append(role)
    return out
