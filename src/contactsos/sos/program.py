"""How conditions are proved: the S-procedure, monomial bases, compilation to an SDP.

| certificate | identity proved (modulo the circle ideal I)                    | paper      |
|-------------|-----------------------------------------------------------------|------------|
| `Putinar`   | p = σ₀ + Σ_k σ_k g_k + Σ_l τ_l h_l,  σ SOS, τ free               | App. C     |

Structure exploited (each can be switched off for benchmarks, see `CompileOptions`):
- exact reduction modulo s² + w² − 2w: quotient-ring bases, no equality multipliers;
- elimination of an equality that is linear in a translational variable (φ_i = 0 on a
  flat ground gives z = l cos(θ ± α)): that variable leaves the condition;
- monomials forced to vanish at the rest: when p(0) = 0 and the rest satisfies the set's
  constraints, σ₀(0) = 0 and σ_k(0) g_k(0) = 0, so constants leave those bases;
- multiplier degrees no higher than the degree balance needs;
- mirror symmetry (`symmetry.py`): a condition that is the exact mirror image of another is
  proved once; self-mirrored conditions get parity-split Gram blocks;
- term sparsity (`sparsity.py`, off by default): Gram blocks per clique of each multiplier's
  term-sparsity graph, after the reductions above — a restriction.

`compile_problem` returns a `CompiledProgram` whose `size` can be read before solving;
`CompiledProgram.solve` returns an immutable `Solution`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from pydrake.solvers import MathematicalProgram
from pydrake.symbolic import Monomial, MonomialBasis, Polynomial, Variables

from ..conditions import Condition
from ..errors import ModelError
from ..poly import as_expression, is_constant, substitute
from .check import decision_values
from .solvers import Status, run_solver
from .sparsity import MODES, term_cliques
from .symmetry import Mirror, Orbit, orbits
from .trivial import Case, Trivial

__all__ = ["Putinar", "CompileOptions", "SOSProblem", "CompiledProgram", "ProgramSize",
           "Solution", "compile_problem", "face_of"]


@dataclass(frozen=True)
class Putinar:
    """p = σ₀ + Σ σ_k g_k + Σ τ_l h_l (mod I) with σ SOS and τ free polynomials.

    degree:  even total degree of the identity (None: the smallest that covers p, g, h).
    fixed:   ((label, polynomial), ...) — multipliers held fixed (bilinear alternation),
             keyed by the inequality's or equality's label (e.g. "g_O ≤ 1", "g_O = 1");
             that constraint may then hold decision variables (e.g. a searched G_O). A fixed
             inequality multiplier must be SOS: pass one taken from a checked certificate."""
    degree: int | None = None
    fixed: tuple = ()

    def fixed_multiplier(self, label: str):
        for lab, poly in self.fixed:
            if lab == label:
                return poly
        return None


@dataclass(frozen=True)
class CompileOptions:
    eliminate: bool = True        # substitute equalities linear in a translational variable
    quotient: bool = True         # reduce modulo the circle ideal (else free multipliers)
    drop_forced: bool = True      # drop monomials forced to vanish at the rest
    degree_bump: int = 0          # raise every certificate degree by this (even) amount
    kind_bump: tuple = ()         # ((condition kind, even bump), ...): raise only those
                                  # (e.g. the impacts' identity 4 → 6, docs/benchmarks.md)
    scale: tuple = ()             # ((variable id, d), ...): prove in x̂ with x = d·x̂, so
                                  # G_O is about the unit ball (translations, velocities)
    regularize: float = 0.0       # add regularize·Σ trace(Gram) to the cost (App. C): picks
                                  # a small, well-centred certificate on degenerate faces
    min_degree: int = 4           # a quadratic identity has only constant multipliers for
                                  # linear φ_i, too weak near the rest's corner of A
    symmetry: bool = True         # use the problem's mirror (when it has one)
    newton: bool = True           # prune bases along gradings (`_prune_by_gradings`)
    graded: tuple = ()            # groups of variable ids (e.g. the velocities): along each
                                  # group's degree no term exceeds the condition's own
                                  # (`_cap_by_gradings`), a restriction
    face: frozenset = frozenset() # (condition, multiplier label, str(monomial)) left out of
                                  # the Gram bases: a restriction (see `face_of`)
    center: float = 0.0           # feasibility programs: maximise a common margin
                                  # t ∈ [0, center], every Gram Q − tI ⪰ 0 (a centred point)
    max_block: int = 150          # refuse, before building, a V whose predicted largest
                                  # Gram block is wider (`analysis.common.guard_size`)
    sparsity: str = ""            # term sparsity (`sparsity.py`): "" dense, "block" (the
                                  # graphs' components) or "chordal" (their cliques)
    sparsity_steps: int = 1       # term-sparsity steps (0: to the fixed point)
    sparsity_from: float = 0.5    # applied to multipliers whose Gram block is at least this
                                  # share of the widest planned one (0: to every multiplier)


@dataclass
class SOSProblem:
    """Conditions plus the decision variables they share (V's coefficients, G_I, ...).

    psd:        symmetric matrices of decision variables that must be PSD (G_I, G_O).
    equalities: affine Expressions that must vanish.
    cost:       affine Expression to minimise (None: feasibility).
    bounds:     ((Variable, lo, hi), ...).
    mirror:     a `Mirror` under which the decision polynomials are invariant (V∘T = V), or
                None; conditions are then matched into mirror orbits (exactly).
    V:          the Lyapunov function the conditions are built from (symbolic while searched):
                its size at the solution is each identity's scale floor (`sos.check`).
    claim:      the `conditions.Claim` whose complete conditions these are, when they are
                (a certificate's program; None for an alternation's intermediate step),
                and `system`, the ContactSystem they are built for."""
    conditions: list
    decision_variables: list = field(default_factory=list)
    certificates: dict = field(default_factory=dict)
    psd: list = field(default_factory=list)
    equalities: list = field(default_factory=list)
    cost: object = None
    bounds: list = field(default_factory=list)
    mirror: Mirror | None = None
    V: Polynomial | None = None
    claim: object = None
    system: object = None


@dataclass(frozen=True)
class ProgramSize:
    psd_blocks: tuple          # sizes of every PSD (Gram) block, largest first
    decision_variables: int
    equality_rows: int

    @property
    def largest_block(self) -> int:
        return self.psd_blocks[0] if self.psd_blocks else 0

    def __str__(self):
        return (f"{len(self.psd_blocks)} PSD blocks (largest {self.largest_block}), "
                f"{self.decision_variables} variables, {self.equality_rows} equality rows")

    def as_dict(self) -> dict:
        return {"psd_blocks": list(self.psd_blocks), "largest_block": self.largest_block,
                "decision_variables": self.decision_variables,
                "equality_rows": self.equality_rows}


@dataclass
class Multiplier:
    label: str
    g: Polynomial                 # the constraint it multiplies (after presolve)
    basis: tuple = ()             # Gram basis (SOS) or coefficient basis (free)
    gram: object = None           # matrix of Variables (SOS) / vector of Variables (free)
    fixed: Polynomial = None      # a fixed multiplier (alternation)
    free: bool = False
    part: str = ""                # "even"/"odd": one parity block of a split multiplier


@dataclass
class CertificateRecord:
    """Every piece of one condition's certificate, kept by name for diagnostics."""
    condition: Condition          # after presolve
    original: Condition
    sigma0: Multiplier = None
    multipliers: list = field(default_factory=list)
    eliminated: tuple = ()        # ((Variable, Polynomial), ...)
    trivial: Trivial | None = None  # why no certificate is needed

    @property
    def name(self) -> str:
        return self.original.name

    def multiplier(self, label: str) -> Multiplier:
        for m in self.multipliers:
            if m.label == label:
                return m
        raise KeyError(f"condition {self.name!r} has no multiplier {label!r}; "
                       f"it has {[m.label for m in self.multipliers]}")


def _is_zero(e) -> bool:
    e = as_expression(e)
    return is_constant(e) and e.Evaluate() == 0.0


def _constant_term(p: Polynomial):
    return p.monomial_to_coefficient_map().get(Monomial(), as_expression(0.0))


def _numeric_constant(p: Polynomial):
    """p's value if p is a numeric constant, else None."""
    if p.TotalDegree() > 0:
        return None
    c = _constant_term(p)
    return c.Evaluate() if is_constant(c) else None


def _variable_ids(p: Polynomial) -> set:
    """Ids of the indeterminates that occur in p's monomials with a nonzero coefficient."""
    return {v.get_id() for m, c in p.monomial_to_coefficient_map().items() if not _is_zero(c)
            for v in m.GetVariables()}


def _linear_elimination(h: Polynomial, candidates: dict):
    """If h = a·y + r with a a nonzero constant and y ∉ r, return (y, −r/a)."""
    for mono, coeff in h.monomial_to_coefficient_map().items():
        powers = mono.get_powers()
        if mono.total_degree() != 1 or not is_constant(coeff):
            continue
        (y, _), = powers.items()
        if y.get_id() not in candidates:
            continue
        a = coeff.Evaluate()
        rest = h - Polynomial({mono: coeff})
        if a != 0 and y.get_id() not in _variable_ids(rest):
            return y, (-1.0 / a) * rest
    return None


def _drop_constants(polys, labels, holds, failure):
    """Split off numeric-constant constraints: those that hold are dropped; the first that
    fails makes the set empty (returned as its description)."""
    kept, kept_labels = [], []
    for poly, lab in zip(polys, labels):
        c = _numeric_constant(poly)
        if c is None:
            kept.append(poly)
            kept_labels.append(lab)
        elif not holds(c):
            return kept, kept_labels, f"{lab} is {c} {failure}"
    return kept, kept_labels, ""


def presolve(cond: Condition, options: CompileOptions):
    """Eliminate linear equalities — y = r where h = a·y − a·r — unless substituting r raises
    the degree of p or of a constraint (a cubic r from a Taylor-expanded φ_i = 0 would turn
    a degree-5 impact condition into degree 9); drop constant inequalities. Returns
    (condition, eliminated pairs, `Trivial` case or None)."""
    ideal = cond.ideal if options.quotient else None
    reduce = ideal.reduce if ideal else (lambda p: p)
    p, gs, hs = cond.p, list(cond.inequalities), list(cond.equalities)
    labels, eq_labels = list(cond.labels), list(cond.eq_labels)
    angle_ids = {v.get_id() for pair in cond.ideal.pairs for v in pair}
    candidates = {v.get_id(): v for v in cond.indeterminates if v.get_id() not in angle_ids}
    eliminated = []
    if options.eliminate:
        changed = True
        while changed:
            changed = False
            for l, h in enumerate(hs):
                hit = _linear_elimination(h, candidates)
                if hit is None:
                    continue
                y, val = hit
                sub = [(y, val)]
                new_p = reduce(substitute(p, sub))
                new_gs = [reduce(substitute(g, sub)) for g in gs]
                if new_p.TotalDegree() > p.TotalDegree() or any(
                        a.TotalDegree() > b.TotalDegree() for a, b in zip(new_gs, gs)):
                    continue
                p, gs = new_p, new_gs
                hs = [reduce(substitute(h2, sub)) for j, h2 in enumerate(hs) if j != l]
                eq_labels = [e for j, e in enumerate(eq_labels) if j != l]
                eliminated.append((y, val))
                del candidates[y.get_id()]
                changed = True
                break
    scale = [(v, Polynomial(d * v)) for vid, d in options.scale
             for v in [candidates.get(vid)] if v is not None]
    if scale:
        p = substitute(p, scale)
        gs = [substitute(g, scale) for g in gs]
        hs = [substitute(h, scale) for h in hs]
    keep_g, keep_l, empty_g = _drop_constants(gs, labels, lambda c: c >= 0, "< 0")
    keep_h, keep_hl, empty_h = _drop_constants(hs, eq_labels, lambda c: c == 0, "≠ 0")
    if empty_g or empty_h:
        return None, tuple(eliminated), Trivial(Case.EMPTY, empty_g or empty_h)
    if not ideal and cond.ideal:
        for gen in cond.ideal.generators():
            keep_h.append(gen)
            keep_hl.append("s² + c² = 1")
    reason = None
    if all(_is_zero(c) for c in p.monomial_to_coefficient_map().values()):
        reason = Trivial(Case.ZERO)
    elif _numeric_constant(p) is not None and _numeric_constant(p) >= 0:
        reason = Trivial(Case.NONNEGATIVE)
    out = Condition(cond.name, cond.kind, p, tuple(keep_g), tuple(keep_h),
                    cond.indeterminates, cond.ideal if ideal else type(cond.ideal)(),
                    tuple(keep_l), tuple(keep_hl), cond.equation, cond.auxiliary)
    return out, tuple(eliminated), reason


def _indeterminates_in(cond: Condition, polys) -> list:
    present = set().union(*(_variable_ids(p) for p in polys))
    return [x for x in cond.indeterminates if x.get_id() in present]


def _basis(variables, degree, ideal, drop_constant):
    if degree < 0 or not variables:
        return (Monomial(),) if degree >= 0 and not drop_constant else ()
    mons = [m for m in MonomialBasis(Variables(variables), degree)
            if (not ideal or ideal.is_standard(m))]
    if drop_constant:
        mons = [m for m in mons if m.total_degree() > 0]
    return tuple(sorted(mons, key=lambda m: (m.total_degree(), str(m))))


def _value_at_rest(p: Polynomial) -> float | None:
    """p at x = 0 (any λ_T = 0) if numeric there."""
    c = _constant_term(p)
    return c.Evaluate() if is_constant(c) else None


def _identity_degree(pre: Condition, cert: Putinar, opts: CompileOptions) -> int:
    """The identity's even total degree: the smallest that covers p, g and h (or the
    certificate's, when larger), raised by the options' bumps; with inequalities at least
    `min_degree`."""
    deg = max([pre.p.TotalDegree()] + [g.TotalDegree() for g in pre.inequalities]
              + [h.TotalDegree() for h in pre.equalities] + [0])
    if cert.degree is not None:
        deg = max(deg, cert.degree)
    deg = deg + (deg % 2) + opts.degree_bump + dict(opts.kind_bump).get(pre.kind, 0)
    if pre.inequalities and deg < opts.min_degree:
        deg = opts.min_degree
    return deg


def _forced_at_rest(pre: Condition, opts: CompileOptions) -> tuple[bool, list]:
    """(whether constants leave the bases, each g_k(0)). The rest argument: p(0) = 0,
    g_k(0) ≥ 0 and h_l(0) = 0 give σ₀(0) = 0 and σ_k(0) g_k(0) = 0, so σ₀ has no constant
    and neither has σ_k where g_k(0) > 0."""
    g0 = [_value_at_rest(g) for g in pre.inequalities]
    h0 = [_value_at_rest(h) for h in pre.equalities]
    at_rest = opts.drop_forced and _value_at_rest(pre.p) == 0.0
    at_rest = at_rest and all(v is not None and v >= 0 for v in g0) and all(
        v is not None and v == 0 for v in h0)
    return at_rest, g0


@dataclass
class _Term:
    """One planned term of a certificate identity: an SOS multiplier ("sos"), a free one
    ("free"), a fixed one ("fixed") or the mirror image of the SOS term `partner` ("tied")."""
    kind: str
    label: str
    g: Polynomial
    basis: tuple = ()
    split: bool = False
    fixed: Polynomial = None
    partner: int = -1
    cliques: tuple = ()           # term sparsity: the basis's cliques (empty: one block)


def _mono_grade(m: Monomial, weights: dict) -> float:
    return sum(weights.get(v.get_id(), 0) * k for v, k in m.get_powers().items())


def _grade(p: Polynomial, weights: dict) -> float:
    """Largest weighted degree of p's monomials with a nonzero coefficient."""
    return max((_mono_grade(m, weights)
                for m, c in p.monomial_to_coefficient_map().items() if not _is_zero(c)),
               default=-np.inf)


def _prune_by_gradings(p: Polynomial, plan: list, graded_vars) -> None:
    """Drop basis monomials that cannot occur (a Newton-polytope argument along gradings).

    For a grading ω (a weight per variable; angle variables get none, so the reduction
    modulo s² + w² − 2w preserves it), every term of p = Σ σ·g + Σ τ·h reaches some top
    ω-degree. If one SOS term σ·g alone exceeds p and every other term, its top part
    (b_topᵀ Q_top b_top)·g_top must vanish, so Q_top = 0 (Q ⪰ 0): the top monomials leave
    the basis. The same holds for a free τ·h (τ_top·h_top = 0 in an integral domain), and
    when the terms at the top are all SOS terms whose g has a positive constant top part
    (they cannot cancel). Repeated until nothing changes, for each variable and for all of
    them together."""
    ids = [v.get_id() for v in graded_vars]
    gradings = [{i: 1} for i in ids] + ([{i: 1 for i in ids}] if len(ids) > 1 else [])
    for weights in gradings:
        changed = True
        while changed:
            changed = False
            reach = []
            for t in plan:
                if t.kind == "fixed":
                    reach.append(_grade(t.fixed * t.g, weights))
                    continue
                basis = plan[t.partner].basis if t.kind == "tied" else t.basis
                if not basis:
                    reach.append(-np.inf)
                    continue
                top_b = max(_mono_grade(m, weights) for m in basis)
                factor = 1 if t.kind == "free" else 2
                reach.append(factor * top_b + _grade(t.g, weights))
            top = max(reach + [_grade(p, weights)])
            at_top = [i for i, r in enumerate(reach) if r == top]
            if not at_top or _grade(p, weights) >= top:
                continue
            positive = all(plan[i].kind == "sos" and _top_is_positive_constant(plan[i].g,
                                                                                weights)
                           for i in at_top)
            if len(at_top) == 1 or positive:
                for i in at_top:
                    t = plan[i]
                    if t.kind not in ("sos", "free"):
                        continue
                    half = (top - _grade(t.g, weights)) / (1 if t.kind == "free" else 2)
                    keep = tuple(m for m in t.basis
                                 if _mono_grade(m, weights) < half)
                    if len(keep) < len(t.basis):
                        t.basis, changed = keep, True


def _cap_by_gradings(p: Polynomial, plan: list, groups) -> None:
    """Multiplier degrees no higher than needed, along each group's degree ω: with D the
    ω-degree of p (and of the fixed terms) rounded up to even, keep the basis monomials b
    with 2ω(b) + ω(g) ≤ D (SOS terms, σ₀ with g = 1) or ω(b) + ω(h) ≤ D (free terms). A
    restriction: it rules out certificates whose terms cancel above p's degree. With the
    velocities as the group and a V whose V̇ has velocity degree 2, σ₀ needs velocity
    degree ≤ 1."""
    for ids in groups:
        weights = {i: 1 for i in ids}
        # a product's degree is the sum of its factors' (no expansion needed)
        d = int(max([_grade(p, weights), 0] + [_grade(t.fixed, weights) + _grade(t.g, weights)
                                                 for t in plan if t.kind == "fixed"]))
        top = d + d % 2
        for t in plan:
            if t.kind not in ("sos", "free") or not t.basis:
                continue
            factor = 2 if t.kind == "sos" else 1
            room = top - max(_grade(t.g, weights), 0)
            t.basis = tuple(m for m in t.basis if factor * _mono_grade(m, weights) <= room)


def _top_is_positive_constant(g: Polynomial, weights: dict) -> bool:
    """g's top ω-part is a positive number (g = 1 for σ₀): such terms cannot cancel."""
    top = [(m, c) for m, c in g.monomial_to_coefficient_map().items() if not _is_zero(c)
           and _mono_grade(m, weights) == _grade(g, weights)]
    return (len(top) == 1 and top[0][0].total_degree() == 0 and is_constant(top[0][1])
            and top[0][1].Evaluate() > 0)


def _term_blocks(term: _Term, mirror) -> list[int]:
    """The Gram block widths a planned SOS term will create."""
    if term.kind != "sos" or not term.basis:
        return []
    return [len(b) for c in (term.cliques or [term.basis])
            for b in (mirror.split(c) if term.split else [c])]


def _planned_size(plans, psd, mirror) -> ProgramSize:
    """The Gram blocks of every planned condition and the problem's own PSD matrices."""
    blocks = [n for _, plan, _, _ in plans if plan is not None for t in plan
              for n in _term_blocks(t, mirror)]
    blocks += [np.asarray(M, dtype=object).shape[0] for M in psd]
    return ProgramSize(tuple(sorted(blocks, reverse=True)), 0, 0)


def _guard(planned: ProgramSize, options: CompileOptions) -> None:
    """Refuse, before any Gram matrix is created, a plan wider than options.max_block."""
    if planned.largest_block <= options.max_block:
        return
    how = f"reductions and {options.sparsity} term sparsity" if options.sparsity else (
        "reductions")
    raise ModelError(
        f"the planned program has Gram blocks {planned.largest_block} wide (every "
        f"condition's bases after the {how}), past the limit {options.max_block}: a solve "
        "would take hours to days. Lower the degree, try term sparsity "
        "(CompileOptions(sparsity='chordal'), CLI --sparsity chordal), or raise max_block "
        "(CLI --max-block) to try anyway.")


class CompiledProgram:
    """A MathematicalProgram with every certificate recorded; inspect `size` first."""

    def __init__(self, problem: SOSProblem, options: CompileOptions):
        t0 = time.perf_counter()
        self.problem = problem
        self.options = options
        prog = MathematicalProgram()
        self.prog = prog
        if problem.decision_variables:
            prog.AddDecisionVariables(np.array(problem.decision_variables, dtype=object))
        self.records: list[CertificateRecord] = []
        self._blocks: list[int] = []
        self._grams: list = []
        self._eq_rows = 0
        indets = {}
        for cond in problem.conditions:
            for x in cond.indeterminates:
                indets[x.get_id()] = x
        prog.AddIndeterminates(np.array(list(indets.values()), dtype=object))
        self._margin = None
        if options.center and problem.cost is None:
            self._margin = prog.NewContinuousVariables(1, "margin")[0]
            prog.AddBoundingBoxConstraint(0.0, options.center, self._margin)
        pres = [presolve(cond, options) for cond in problem.conditions]
        mirror = problem.mirror if options.symmetry else None
        roles = (orbits([pre if pre is not None and not trivial else None
                         for pre, _, trivial in pres], mirror) if mirror
                 else [Orbit()] * len(pres))
        self.mirror = mirror
        plans = [self._planned(cond, pre, problem, role)
                 for cond, pre, role in zip(problem.conditions, pres, roles)]
        if options.sparsity:
            if options.sparsity not in MODES:
                raise ModelError(f"CompileOptions(sparsity={options.sparsity!r}): use one "
                                 f"of {MODES}, or '' for the dense program")
            floor = options.sparsity_from * _planned_size(plans, (), mirror).largest_block
            for rec, plan, _, variables in plans:
                if plan is not None:
                    self._sparsify(rec.condition, plan, variables, floor)
        self.planned = _planned_size(plans, problem.psd, mirror)
        _guard(self.planned, options)
        for rec, plan, reduce, _ in plans:
            self.records.append(self._emitted(rec, plan, reduce))
        for M in problem.psd:
            M = np.asarray(M, dtype=object)
            prog.AddPositiveSemidefiniteConstraint(M)
            self._blocks.append(M.shape[0])
        self._add_equalities(list(problem.equalities))
        for var, lo, hi in problem.bounds:
            prog.AddBoundingBoxConstraint(lo, hi, var)
        cost = as_expression(problem.cost) if problem.cost is not None else None
        if options.regularize:
            trace = sum(Q[i, i] for Q in self._grams for i in range(Q.shape[0]))
            weighted = options.regularize * trace
            cost = weighted if cost is None else cost + weighted
        if self._margin is not None:
            cost = -1.0 * self._margin if cost is None else cost - self._margin
        if cost is not None:
            prog.AddLinearCost(cost)
        self.build_seconds = time.perf_counter() - t0

    @property
    def size(self) -> ProgramSize:
        return ProgramSize(tuple(sorted(self._blocks, reverse=True)), self.prog.num_vars(),
                           self._eq_rows)

    def _new_sos_blocks(self, label, g, basis, split: bool,
                        cliques=()) -> tuple[Polynomial, list]:
        """An SOS multiplier of g over `basis`: one Gram block per clique (the whole basis
        without term sparsity), each split by parity when `split`."""
        blocks = [b for c in (cliques or [basis])
                  for b in (self.mirror.split(c) if split else [c])]
        total, mults = Polynomial(), []
        for b in blocks:
            sigma, Q = self._new_sos(b)
            total += sigma
            part = ("even" if self.mirror.sign(b[0]) > 0 else "odd") if split else ""
            mults.append(Multiplier(label, g, b, Q, part=part))
        return total, mults

    def _new_sos(self, basis):
        prog = self.prog
        N = len(basis)
        t = self._margin
        if N == 1:
            q = prog.NewContinuousVariables(1, "q")[0]
            if t is None:
                prog.AddBoundingBoxConstraint(0, np.inf, q)
            else:
                prog.AddLinearConstraint(q - t >= 0)
            Q = np.array([[q]], dtype=object)
        else:
            Q = prog.NewSymmetricContinuousVariables(N, "Q")
            M = np.array(Q, dtype=object)
            if t is not None:
                for i in range(N):
                    M[i, i] = Q[i, i] - t
            prog.AddPositiveSemidefiniteConstraint(M)
        self._blocks.append(N)
        self._grams.append(Q)
        poly = Polynomial()
        for a in range(N):
            poly += Polynomial({basis[a] * basis[a]: as_expression(Q[a, a])})
            for b in range(a + 1, N):
                poly += Polynomial({basis[a] * basis[b]: 2 * Q[a, b]})
        return poly, Q

    def _planned(self, cond: Condition, presolved, problem: SOSProblem, role: Orbit):
        """One condition's record, its plan — every multiplier's basis, pruned — its
        reduction and variables, before any decision variable exists; (record, None, None,
        ()) for a trivial condition or a mirror image."""
        pre, eliminated, trivial = presolved
        if role.image_of is not None:
            trivial = Trivial(Case.MIRROR, problem.conditions[role.image_of].name)
        rec = CertificateRecord(pre if pre is not None else cond, cond, eliminated=eliminated,
                                trivial=trivial)
        if pre is None or trivial:
            return rec, None, None, ()
        ideal = pre.ideal if (self.options.quotient and pre.ideal) else None
        variables = _indeterminates_in(pre, [pre.p, *pre.inequalities, *pre.equalities])
        cert = problem.certificates.get(cond.name, Putinar())
        plan = self._plan(pre, cert, role, variables, ideal)
        self._prune(cond.name, pre, plan, variables)
        return rec, plan, (ideal.reduce if ideal else (lambda p: p)), variables

    def _emitted(self, rec: CertificateRecord, plan, reduce) -> CertificateRecord:
        """The planned multipliers created into `rec`, p's coefficients matched."""
        if plan is not None:
            identity = self._emit_terms(rec, plan, rec.condition.p, reduce)
            self._add_equalities([c for c in reduce(identity).monomial_to_coefficient_map()
                                  .values() if not _is_zero(c)])
        return rec

    def _plan(self, pre: Condition, cert: Putinar, role: Orbit, variables, ideal) -> list:
        """The terms of the identity in the order they are created: σ₀, then one per
        inequality (SOS, fixed, or the mirror image of an earlier one), then one per equality
        (free or fixed), each over the bases the identity's degree allows."""
        deg = _identity_degree(pre, cert, self.options)
        at_rest, g0 = _forced_at_rest(pre, self.options)
        basis = partial(_basis, variables, ideal=ideal)
        plan = [_Term("sos", "σ₀", Polynomial(1.0), basis(deg // 2, drop_constant=at_rest),
                      split=role.invariant)]
        for k, (g, lab) in enumerate(zip(pre.inequalities, pre.labels)):
            fixed = cert.fixed_multiplier(lab)
            partner = role.ineq_perm[k] if role.invariant else k
            if fixed is None and partner < k and plan[partner + 1].kind == "sos":
                plan.append(_Term("tied", lab, g, partner=partner + 1))
            elif fixed is not None:
                plan.append(_Term("fixed", lab, g, fixed=fixed))
            else:
                half = (deg - g.TotalDegree()) // 2
                plan.append(_Term("sos", lab, g,
                                  basis(half, drop_constant=at_rest and g0[k] > 0),
                                  split=role.fixes_inequality(k)))
        for l, (h, lab) in enumerate(zip(pre.equalities, pre.eq_labels)):
            plan.append(self._equality_term(l, h, lab, cert, role, basis, deg))
        return plan

    def _equality_term(self, l: int, h: Polynomial, lab: str, cert: Putinar, role: Orbit,
                       basis_of, deg: int) -> _Term:
        """h's multiplier: fixed by the certificate, else free over the monomials of degree
        ≤ deg − deg h (`basis_of`), keeping only those of the parity the mirror requires
        (h∘T = ±h)."""
        fixed = cert.fixed_multiplier(lab)
        if fixed is not None:
            return _Term("fixed", lab, h, fixed=fixed)
        basis = basis_of(deg - h.TotalDegree(), drop_constant=False)
        parity = role.equality_parity(l)
        if parity:
            basis = tuple(m for m in basis if self.mirror.sign(m) == parity)
        return _Term("free", lab, h, basis)

    def _prune(self, name: str, pre: Condition, plan: list, variables) -> None:
        """Shrink the planned bases: the caps of `CompileOptions.graded`, Newton pruning along
        the gradings of the non-angle variables, then the monomials a face leaves out."""
        opts = self.options
        _cap_by_gradings(pre.p, plan, opts.graded)
        if opts.newton:
            angle_ids = {v.get_id() for pair in pre.ideal.pairs for v in pair}
            _prune_by_gradings(pre.p, plan, [v for v in variables
                                             if v.get_id() not in angle_ids])
        if opts.face:
            for t in plan:
                if t.kind == "sos":
                    t.basis = tuple(m for m in t.basis
                                    if (name, t.label, str(m)) not in opts.face)

    def _sparsify(self, pre: Condition, plan: list, variables, floor: float) -> None:
        """The cliques of each SOS term's term-sparsity graph (`sparsity.term_cliques`), for
        the terms with a Gram block at least `floor` wide: the blocks that decide the solve
        time (cost ≈ Σn⁶), while restricting a narrow one saves little and may cost
        feasibility (docs/benchmarks.md: the stool's positivity condition)."""
        sos = [t for t in plan if t.kind == "sos" and t.basis]
        if not any(max(_term_blocks(t, self.mirror)) >= floor for t in sos):
            return
        given = [pre.p, *pre.inequalities, *pre.equalities] + [
            t.fixed * t.g for t in plan if t.kind == "fixed"]
        free = [(t.basis, t.g) for t in plan if t.kind == "free" and t.basis]
        pairs = pre.ideal.pairs if self.options.quotient else ()
        cliques = term_cliques(variables, pairs, given, [(t.basis, t.g) for t in sos], free,
                               self.options.sparsity, self.options.sparsity_steps)
        for t, c in zip(sos, cliques):
            if max(_term_blocks(t, self.mirror)) >= floor:
                t.cliques = tuple(c)

    def _emit_terms(self, rec: CertificateRecord, plan: list, p: Polynomial,
                    reduce) -> Polynomial:
        """Create the multipliers of `plan` into `rec` (σ₀'s Gram blocks last); returns
        p − Σ multiplier·constraint, each product reduced modulo the ideal as it is taken."""
        identity = p
        sigmas = {}                   # plan index → (σ, label) of the SOS terms created
        for t_index, term in enumerate(plan[1:], start=1):
            product = self._emit_term(rec, term, t_index, sigmas, reduce)
            if product is not None:
                identity = identity - product
        if plan[0].basis:
            sigma0, mults = self._new_sos_blocks("σ₀", Polynomial(1.0), plan[0].basis,
                                                 plan[0].split, plan[0].cliques)
            rec.sigma0 = mults[0]        # further parity blocks of σ₀ join the multipliers
            rec.multipliers += mults[1:]
            identity = identity - reduce(sigma0)
        return identity

    def _emit_term(self, rec: CertificateRecord, term: _Term, t_index: int, sigmas: dict,
                   reduce) -> Polynomial | None:
        """One planned term's multiplier, recorded in `rec`: returns its product with its
        constraint, or None when the term is empty (no basis left, or its partner's)."""
        if term.kind == "tied" and term.partner in sigmas:
            # g_k = g_j∘T: σ_k = σ_j∘T is SOS whenever σ_j is (no new Gram block)
            sigma_j, lab_j = sigmas[term.partner]
            fixed = self.mirror.apply(sigma_j)
            rec.multipliers.append(Multiplier(
                term.label, term.g, fixed=fixed,
                part=f"mirror image of the {lab_j} multiplier"))
            return reduce(fixed * term.g)
        if term.kind == "fixed":
            rec.multipliers.append(Multiplier(term.label, term.g, fixed=term.fixed))
            return term.fixed * term.g
        if term.kind == "free" and term.basis:
            coeffs = self.prog.NewContinuousVariables(len(term.basis), "tau")
            tau = Polynomial({m: as_expression(c) for m, c in zip(term.basis, coeffs)})
            rec.multipliers.append(Multiplier(term.label, term.g, term.basis, coeffs,
                                              free=True))
            return reduce(tau * term.g)
        if term.kind == "sos" and term.basis:
            sigma, mults = self._new_sos_blocks(term.label, term.g, term.basis, term.split,
                                                term.cliques)
            sigmas[t_index] = (sigma, term.label)
            rec.multipliers += mults
            return reduce(sigma * term.g)
        return None

    def _add_equalities(self, rows: list) -> None:
        """rows = 0 (affine Expressions in the decision variables), when there are any."""
        if rows:
            self.prog.AddLinearEqualityConstraint(np.array(rows, dtype=object),
                                                  np.zeros(len(rows)))
            self._eq_rows += len(rows)

    def solve(self, solver: str = "clarabel", options: dict | None = None,
              isolate: bool | None = None) -> "Solution":
        status, raw, x, cost, seconds = run_solver(self.prog, solver, options, isolate)
        return Solution(self, status, raw, solver.lower(), self.build_seconds, seconds, x, cost)


@dataclass(frozen=True, eq=False)
class Solution:
    """A solver's answer to a CompiledProgram: status, timings and values. Immutable;
    nothing is written back into the program or the model."""
    program: CompiledProgram
    status: Status
    raw_status: str
    solver: str
    build_seconds: float
    solve_seconds: float
    x: np.ndarray | None
    cost: float

    @property
    def has_values(self) -> bool:
        return self.x is not None and np.all(np.isfinite(self.x))

    def env(self) -> dict:
        if not self.has_values:
            raise ValueError(f"no solution values (status {self.status.value}: "
                             f"{self.raw_status})")
        cache = self.__dict__.get("_env")
        if cache is None:
            cache = dict(zip(self.program.prog.decision_variables(), self.x))
            object.__setattr__(self, "_env", cache)
        return cache

    def value(self, e) -> float:
        return as_expression(e).Evaluate(self.env())

    def values(self, arr) -> np.ndarray:
        env = self.env()
        arr = np.asarray(arr, dtype=object)
        return np.vectorize(lambda e: as_expression(e).Evaluate(env), otypes=[float])(arr)

    def polynomial(self, p: Polynomial) -> Polynomial:
        """p with every decision variable replaced by its value (numeric coefficients)."""
        env = self.env()
        return Polynomial({m: as_expression(c.Evaluate(env))
                           for m, c in p.monomial_to_coefficient_map().items()})

    def projected(self) -> np.ndarray:
        """The solution moved onto the coefficient-matching equalities (computed once)."""
        cache = self.__dict__.get("_projected")
        if cache is None:
            from .check import project
            cache = project(self.program.prog, self.x)
            object.__setattr__(self, "_projected", cache)
        return cache

    @property
    def stats(self) -> dict:
        return {"solver": self.solver, "status": self.status.value, "raw": self.raw_status,
                "build_seconds": self.build_seconds, "solve_seconds": self.solve_seconds,
                "sparsity": self.program.options.sparsity or "dense",
                **self.program.size.as_dict()}


FACE_TOL = 1e-7     # a Gram diagonal ≤ FACE_TOL·max(1, max diagonal) lies on the face's kernel


def face_of(solution) -> frozenset:
    """The coordinate face a solution sits on (Permenter & Parrilo, "Partial facial
    reduction", Math. Program. 171, 2018, a posteriori): every Gram basis monomial whose
    diagonal entry is ≈ 0. A PSD matrix with a zero diagonal entry has that row and column
    zero, so at this solution those monomials contribute nothing; leaving them out
    (`CompileOptions.face`) restricts the program, and a certificate of the restricted
    program is one of the original. Used when a degenerate program (no strictly feasible
    point) ends "almost solved": on the face it may have an interior."""
    env = decision_values(solution, do_project=False)
    diagonal = {}                 # in several cliques: on the face if ≈ 0 in each
    for rec in solution.program.records:
        mults = rec.multipliers + ([rec.sigma0] if rec.sigma0 is not None else [])
        for m in mults:
            if m.fixed is not None or m.free or m.gram is None:
                continue
            Q = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(m.gram)
            d = np.diag(np.atleast_2d(Q))
            floor = FACE_TOL * max(1.0, float(np.max(d)))
            for b, q in zip(m.basis, d):
                key = (rec.name, m.label, str(b))
                diagonal[key] = diagonal.get(key, True) and q <= floor
    return frozenset(key for key, zero in diagonal.items() if zero)


def compile_problem(problem: SOSProblem, options: CompileOptions | None = None
                    ) -> CompiledProgram:
    return CompiledProgram(problem, options or CompileOptions())
