"""Independent check of a solved SOS program: do not trust the solver's word.

1. Projection (the post-processing of the paper's Appendix C): the solution is moved to the
   nearest point that satisfies every coefficient-matching equality (least-norm correction).
2. Each certificate identity p − Σ σ_k g_k − Σ τ_l h_l − σ₀ ≡ 0 (mod I) is recomputed from the
   polynomials themselves (not from the compiled constraint matrix); its largest coefficient
   is the *residual* ε.
3. Every Gram matrix's smallest eigenvalue is the *margin*.

An identity is held as an `Identity` (the presolved condition plus numeric `Block`s), built
from a compiled record (`identity`) or read back from a certificate file, so both are checked
by the same `check_identity`.

Tolerance test (`passed`), invariant to scaling the identity (p and every multiplier by the
same factor) and to scaling each constraint g_k: with s the identity's scale — the size of
what p is built from (`construction_size`: p affine in V's coefficients, so a p made small
by cancellation is judged against its ingredients, not its own rounding), or a `floor` the
caller derives from V when p is numeric —

    ε ≤ res_tol·s,   λ_min(Q₀) ≥ −psd_tol·s,   λ_min(Q_k) ≥ −psd_tol·s/‖g_k‖_max,

and every problem PSD matrix M has λ_min ≥ −psd_tol·‖M‖_max. The Gram matrices' own norms do
not enter: a forged certificate cannot loosen its tolerance by inflating them. A p that
vanishes numerically is true (0 ≥ 0) and needs no certificate.

Sufficient test (`strict`; Löfberg, "Pre- and post-processing sum-of-squares programs in
practice", IEEE TAC 54(5), 2009, §IV): with σ₀ = bᵀQ₀b over N₀ basis monomials (all Gram
blocks that multiply 1, block-diagonally), if every residual monomial is a product b_i b_j
(in normal form), then r = bᵀEb with |E_ij| ≤ ε, so ‖E‖₂ ≤ ‖E‖_F ≤ N₀ε and

    λ_min(Q_k) ≥ δ_k for every multiplier  and  λ_min(Q₀) ≥ N₀·ε + δ₀

make Q₀ + E ⪰ 0 an exact Gram matrix of p − Σσ_k g_k − Στ_l h_l: p is certified. δ = N·u·‖Q‖_F
(u the unit round-off) covers the error of the computed eigenvalue (Weyl's inequality and the
backward stability of `eigvalsh`). The test is a floating-point one: ε is computed in floats,
and residual coefficients at the rounding level of the expansion (≤ 8·u·Σ|terms|) count in ε
but not in the coverage condition (a monomial σ₀ cannot produce, e.g. a linear one when the
rest forces σ₀(0) = 0, carries only rounding noise). `sos.exact` proves the identity in
rational arithmetic instead."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import block_diag, solve_triangular
from scipy.linalg.lapack import dpstrf
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import lsqr
from pydrake.symbolic import DecomposeAffineExpression, Polynomial

from ..poly import as_expression, max_coefficient
from .trivial import Trivial
from .symmetry import equal

__all__ = ["ConditionCheck", "ProgramCheck", "Block", "Identity", "identity", "identities",
           "mirrored", "plain_fields", "check_identity", "check_record", "check_solution",
           "project", "scale_floor", "construction_size",
           "numeric_polynomial", "gram_polynomial", "decision_values", "least_norm_correction",
           "frame_ratio", "frame_factor", "reframed_polynomial", "reframed_block",
           "in_own_units",
           "problem_psd_min"]

PSD_TOL = 1e-7
RES_TOL = 1e-7
UNIT_ROUNDOFF = np.finfo(float).eps / 2
ROUNDING = 8                 # residual coefficients ≤ ROUNDING·u·Σ|terms| are rounding noise
PIVOT_TOL = 1e-12            # least_norm_correction: rows with a smaller pivot are dependent
DENSE_ROWS = 8000            # ... and a component of more rows goes to LSQR


def plain_fields(record) -> dict:
    """A dataclass record's fields for JSON, numpy floats as Python floats."""
    return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
            for k, v in record.__dict__.items()}


@dataclass(frozen=True)
class ConditionCheck:
    name: str
    margin: float               # λ_min of σ₀'s Gram matrix (inf when σ₀ is absent)
    multiplier_min_eig: float   # smallest λ_min / max(1, ‖Q‖_max) over the multipliers
    residual: float             # ε = max |coefficient| of the recomputed identity
    strict: bool                # Löfberg's sufficient test holds
    passed: bool                # the tolerance test holds
    note: str = ""
    bound: float = 0.0          # N₀·ε + δ₀: what the margin must cover for `strict`
    scale: float = 0.0          # the identity's scale s, to which the tolerances are relative

    def as_dict(self) -> dict:
        return plain_fields(self)


@dataclass(frozen=True)
class ProgramCheck:
    conditions: tuple
    psd_min_eig: float          # over the problem's own PSD matrices (G_I, G_O)
    projected: bool
    passed: bool

    def failed(self) -> list:
        return [c for c in self.conditions if not c.passed]


@dataclass(frozen=True, eq=False)
class Block:
    """One multiplier of an identity with its numeric value.

    kind "sos": value is the Gram matrix over `basis` (g ≡ 1: a block of σ₀);
    kind "free": value is the coefficient vector over `basis`;
    kind "fixed": value is the multiplier polynomial itself (alternation)."""
    label: str
    g: Polynomial
    kind: str
    basis: tuple = ()
    value: object = None

    @property
    def is_sigma0(self) -> bool:
        return self.kind == "sos" and _is_one(self.g)

    def polynomial(self) -> Polynomial:
        if self.kind == "sos":
            return gram_polynomial(self.basis, self.value)
        if self.kind == "free":
            return Polynomial({b: as_expression(c) for b, c in zip(self.basis, self.value)})
        return self.value


@dataclass(frozen=True, eq=False)
class Identity:
    """p ≡ Σ_blocks multiplier·g (mod I) for one condition; `condition` is presolved and its
    p, g may still hold the program's shared decision variables (V's coefficients)."""
    name: str
    condition: object
    blocks: tuple = ()
    trivial: Trivial | None = None   # why no certificate is needed


def _is_one(p: Polynomial) -> bool:
    items = list(p.monomial_to_coefficient_map().items())
    return (len(items) == 1 and items[0][0].total_degree() == 0
            and items[0][1].GetVariables().size() == 0 and items[0][1].Evaluate() == 1.0)


def _equality_system(prog):
    rows, cols, vals, b = [], [], [], []
    r0 = 0
    for binding in prog.linear_equality_constraints():
        ev = binding.evaluator()
        A = ev.GetDenseA()
        idx = prog.FindDecisionVariableIndices(binding.variables())
        nz_r, nz_c = np.nonzero(A)
        rows += list(nz_r + r0)
        cols += [idx[c] for c in nz_c]
        vals += list(A[nz_r, nz_c])
        b += list(ev.lower_bound())
        r0 += A.shape[0]
    A = sp.csr_matrix((vals, (rows, cols)), shape=(r0, prog.num_vars()))
    return A, np.array(b)


def least_norm_correction(A, r: np.ndarray) -> np.ndarray:
    """The least-norm d with A d ≈ r (sparse A), one connected component of AAᵀ at a time
    (the identities share only V's coefficients), with A's rows scaled to unit length (the
    same d for a consistent r; a row below PIVOT_TOL of the longest, the rounding residue
    of a cancelled product, is left out). A pivoted Cholesky factorisation of the
    component's AAᵀ (LAPACK dpstrf) picks rows B independent to PIVOT_TOL, and
    d = A_Bᵀ(A_B A_Bᵀ)⁻¹ r_B: the rows left out (coefficient matches implied by others)
    hold when r is consistent (when it is not, they keep the inconsistency: not least
    squares, which the check's recomputed residuals then report), and A's near-null
    directions are dropped rather than amplified. A component wider than DENSE_ROWS falls
    back to LSQR, whose early stop damps those directions too (docs/benchmarks.md, "The
    projection")."""
    A = sp.csr_matrix(A)
    norms = np.sqrt(np.asarray(A.multiply(A).sum(axis=1)).ravel())
    live = norms > PIVOT_TOL * (norms.max() if len(norms) else 0.0)   # else rounding residue
    scale = np.divide(1.0, norms, out=np.zeros_like(norms), where=live)
    A, r = sp.diags(scale) @ A, scale * r     # unit rows: the same least-norm d
    M = (A @ A.T).tocsr()
    count, label = connected_components(M, directed=False)
    d = np.zeros(A.shape[1])
    for c in range(count):
        rows = np.flatnonzero(label == c)
        if len(rows) > DENSE_ROWS:
            d += lsqr(A[rows], r[rows], atol=1e-15, btol=1e-15, iter_lim=20 * A.shape[1])[0]
            continue
        if not live[rows].any():
            continue
        factor, piv, rank, _ = dpstrf(M[rows][:, rows].toarray(), lower=1, tol=PIVOT_TOL)
        keep = rows[piv[:rank] - 1]
        L = np.tril(factor[:rank, :rank])
        y = solve_triangular(L.T, solve_triangular(L, r[keep], lower=True), lower=False)
        d += A[keep].T @ y
    return d


def project(prog, x: np.ndarray) -> np.ndarray:
    """Least-norm correction of x onto {A x = b} of prog's linear equalities."""
    A, b = _equality_system(prog)
    if A.shape[0] == 0:
        return x.copy()
    return x + least_norm_correction(A, b - A @ x)


def numeric_polynomial(p: Polynomial, env) -> Polynomial:
    """env: {variable id: value}."""
    return Polynomial({m: as_expression(c.Evaluate({v: env[v.get_id()] for v in c.GetVariables()}))
                       for m, c in p.monomial_to_coefficient_map().items()})


def gram_polynomial(basis, Q) -> Polynomial:
    out = Polynomial()
    N = len(basis)
    for a in range(N):
        out += Polynomial({basis[a] * basis[a]: as_expression(Q[a, a])})
        for b in range(a + 1, N):
            if Q[a, b] != 0:
                out += Polynomial({basis[a] * basis[b]: as_expression(2 * Q[a, b])})
    return out


def decision_values(solution, do_project=True) -> dict:
    """{decision-variable id: value} of a solution (projected onto the equalities)."""
    x = solution.projected() if do_project else solution.x
    return {v.get_id(): val for v, val in zip(solution.program.prog.decision_variables(), x)}


def identity(rec, env) -> Identity:
    """A compiled CertificateRecord with its multipliers evaluated at env."""
    if rec.trivial:
        return Identity(rec.name, rec.condition, (), rec.trivial)
    value = np.vectorize(lambda v: env[v.get_id()], otypes=[float])
    blocks = []
    for m in rec.multipliers + ([rec.sigma0] if rec.sigma0 is not None else []):
        if m.fixed is not None:
            blocks.append(Block(m.label, m.g, "fixed", (), numeric_polynomial(m.fixed, env)))
        else:
            blocks.append(Block(m.label, m.g, "free" if m.free else "sos", tuple(m.basis),
                                value(np.asarray(m.gram, dtype=object))))
    return Identity(rec.name, rec.condition, tuple(blocks))


def mirrored(ident: Identity, name: str, target, mirror) -> Identity | None:
    """ident's certificate carried by the reflection T to `target` (a presolved condition):
    σ∘T multiplies g∘T, with Gram matrix D Q D (D = diag of the basis monomials' signs under
    T) and τ's coefficients signed alike. None unless p∘T ≡ target.p and each g∘T is one of
    target's constraints — so the image is re-proved by `check_identity`, not assumed."""
    if ident.trivial or not equal(mirror.apply(ident.condition.p), target.p):
        return None
    blocks = []
    for b in ident.blocks:
        D = np.array([mirror.sign(m) for m in b.basis], dtype=float)
        label, g, sign = b.label, b.g, 1.0
        if not b.is_sigma0:
            label, g, sign = _image_constraint(b, target, mirror)
            if g is None:
                return None
        value = (D[:, None] * b.value * D[None, :] if b.kind == "sos" else
                 sign * D * b.value if b.kind == "free" else mirror.apply(b.value))
        blocks.append(Block(label, g, b.kind, b.basis, value))
    return Identity(name, target, tuple(blocks))


def _image_constraint(block: Block, target, mirror):
    """(label, constraint, sign) of target's constraint that block's g∘T is: an inequality
    itself, an equality h or −h (the edge-circle's u ∥ J_f v maps to its negative: then τ's
    image multiplies h with the sign flipped); (None, None, 0) when there is none."""
    image = mirror.apply(block.g)
    if block.kind == "free":
        pool = [(lab, h, sign) for lab, h in zip(target.eq_labels, target.equalities)
                for sign in (1.0, -1.0)]
    else:
        pool = [(lab, g, 1.0) for lab, g in zip(target.labels, target.inequalities)]
    return next(((lab, h, sign) for lab, h, sign in pool if equal(image, sign * h)),
                (None, None, 0.0))


def untie(ident, mirror):
    """ident with each multiplier tied to the mirror image σ_j∘T of an SOS multiplier of its
    own (a "fixed" block multiplying g with g ≡ g_j∘T, `sos.program`) replaced by SOS blocks of
    its own, started at the image's Gram matrices D Q D (D: the basis monomials' signs under
    T). The tie saves the solver a block; an exact certificate needs σ_j∘T to be SOS in exact
    arithmetic, and rounding σ_j leaves the float image behind, so the image gets its own
    exact Gram matrix. A fixed multiplier that is no such image stays fixed, and
    `check_identity` does not count it as proved unless told it was proved elsewhere."""
    if mirror is None or ident.trivial:
        return ident
    blocks = []
    for b in ident.blocks:
        images = [] if b.kind != "fixed" else [
            o for o in ident.blocks if o.kind == "sos" and not o.is_sigma0
            and equal(mirror.apply(o.g), b.g)]
        if not images:
            blocks.append(b)
            continue
        for o in images:
            D = np.array([mirror.sign(m) for m in o.basis], dtype=float)
            blocks.append(Block(b.label, b.g, "sos", o.basis, D[:, None] * o.value * D))
    return dataclasses.replace(ident, blocks=tuple(blocks))


def frame_ratio(written, frame) -> dict:
    """{variable id: d_frame / d_written}: x̂_written = ratio·x̂_frame, per scaled variable,
    for two frames x = d·x̂ ((variable id, d), ...; () the state's own units)."""
    w, f = dict(written), dict(frame)
    return {vid: f.get(vid, 1.0) / w.get(vid, 1.0) for vid in set(w) | set(f)}


def frame_factor(m, ratio) -> float:
    """m(x̂_written) = factor·m(x̂_frame) (an exact power of two when the scales are)."""
    return math.prod(ratio.get(v.get_id(), 1.0) ** k for v, k in m.get_powers().items())


def reframed_polynomial(P: Polynomial, ratio) -> Polynomial:
    """P written in x̂_written, in x̂_frame (coefficients may hold decision variables)."""
    if not ratio:
        return P
    return Polynomial({m: c * frame_factor(m, ratio)
                       for m, c in P.monomial_to_coefficient_map().items()})


def reframed_block(block: Block, ratio) -> Block:
    """A multiplier's value written in one frame, in another (its g is the caller's): a
    Gram matrix over b(x̂_written) = R·b(x̂_frame) is R Q R; τ's coefficients and a fixed
    polynomial are scaled per monomial alike."""
    if block.kind == "fixed":
        return dataclasses.replace(block, value=reframed_polynomial(block.value, ratio))
    R = np.array([frame_factor(m, ratio) for m in block.basis])
    value = (R[:, None] * block.value * R[None, :] if block.kind == "sos"
             else R * block.value)
    return dataclasses.replace(block, value=value)


def in_own_units(ident: Identity, scale) -> Identity:
    """ident, compiled in the frame x = d·x̂ of `scale`, in the state's own units: where
    the trust gate judges it, so that no frame moves a tolerance."""
    if ident.trivial or not scale:
        return ident
    ratio = frame_ratio(scale, ())
    own = lambda P: reframed_polynomial(P, ratio)
    cond = ident.condition
    cond = dataclasses.replace(cond, p=own(cond.p),
                               inequalities=tuple(own(g) for g in cond.inequalities),
                               equalities=tuple(own(h) for h in cond.equalities))
    blocks = tuple(dataclasses.replace(reframed_block(b, ratio), g=own(b.g))
                   for b in ident.blocks)
    return dataclasses.replace(ident, condition=cond, blocks=blocks)


def identities(solution, do_project=True) -> tuple:
    """Every record of a solved program as an Identity, and the decision values used. A
    record left out of the SDP as the mirror image of another gets that certificate carried
    over (`mirrored`), so it is checked like every other."""
    env = decision_values(solution, do_project)
    program = solution.program
    mirror = getattr(program, "mirror", None)
    out = [untie(identity(rec, env), mirror) for rec in program.records]
    if mirror is not None:
        for k, rec in enumerate(program.records):
            if rec.trivial:
                out[k] = next((m for m in (mirrored(i, rec.name, rec.condition, mirror)
                                           for i in out if not i.trivial) if m), out[k])
    return tuple(out), env


def _min_eig(Q) -> float:
    Q = np.asarray(Q, dtype=float)
    return float(np.linalg.eigvalsh((Q + Q.T) / 2)[0]) if Q.size else np.inf


def _eig_error(Q) -> float:
    """Bound on the error of a computed eigenvalue of Q: N·u·‖Q‖_F."""
    return len(Q) * UNIT_ROUNDOFF * float(np.linalg.norm(Q)) if len(Q) else 0.0


def _l1(p: Polynomial) -> float:
    return sum(abs(c.Evaluate()) for c in p.monomial_to_coefficient_map().values())


def _covered(mono_set, basis, ideal) -> bool:
    products = {str(a * b) for a in basis for b in basis
                if not ideal or ideal.is_standard(a * b)}
    return all(str(m) in products for m in mono_set)


def construction_size(p: Polynomial, env) -> float:
    """max over p's monomials of |c₀| + Σ_j |a_j·v_j| for a coefficient c₀ + Σ_j a_j·v_j
    affine in decision variables (their values in env): the size of what p is built from
    before it cancels. For a condition linear in V (V's coefficients the variables), a p
    that nearly vanishes (V̇ ≈ 0 in flight for an energy-like V) is judged against it; a
    term of V that leaves p unchanged (a conserved quantity) does not enlarge it."""
    top = 0.0
    for c in p.monomial_to_coefficient_map().values():
        variables = list(c.GetVariables())
        if not variables:
            top = max(top, abs(c.Evaluate()))
            continue
        coeffs, const = DecomposeAffineExpression(c, {v.get_id(): i
                                                      for i, v in enumerate(variables)})
        top = max(top, abs(float(const)) + sum(abs(a * env[v.get_id()])
                                               for a, v in zip(coeffs, variables)))
    return top


def check_identity(ident: Identity, env=None, psd_tol=PSD_TOL, res_tol=RES_TOL,
                   fixed_ok: bool = False, floor: float = 0.0) -> ConditionCheck:
    """Recompute one identity at the decision values env ({variable id: value}); tolerances
    relative to the identity's scale max(`construction_size`(p), floor) (module docstring). A fixed
    multiplier of an inequality (held by an alternation) is not proved SOS here: it fails
    the check unless `fixed_ok` (its SOS proof is the previous half-step's)."""
    if ident.trivial:
        return ConditionCheck(ident.name, np.inf, np.inf, 0.0, True, True, str(ident.trivial))
    env = env or {}
    cond = ident.condition
    ideal = cond.ideal if cond.ideal else None
    p = numeric_polynomial(cond.p, env)
    scale = max(construction_size(cond.p, env), floor)
    if scale == 0.0:
        return ConditionCheck(ident.name, np.inf, np.inf, 0.0, True, True,
                              "p vanishes at these values")
    coeffs, magnitude, min_mult, mult_strict = _residual(ident, env, p, ideal, scale)
    residual = max([0.0] + [abs(c) for c in coeffs.values()])
    unproved = [b.label for b in ident.blocks
                if b.kind == "fixed" and b.label in cond.labels and not fixed_ok]
    margin, bound, strict = _sigma0_margin([b for b in ident.blocks if b.is_sigma0], coeffs,
                                           residual, magnitude, mult_strict, ideal)
    strict = strict and not unproved
    finite = np.isfinite(residual) and not np.isnan(margin) and not np.isnan(min_mult)
    passed = bool(finite and min_mult >= -psd_tol and margin >= -psd_tol * scale
                  and residual <= res_tol * scale and not unproved)
    note = "" if passed else _failure_note(unproved, finite, min_mult, margin, residual, scale,
                                           psd_tol, res_tol)
    return ConditionCheck(ident.name, margin, min_mult, residual, strict and finite, passed,
                          note, bound, scale)


def _residual(ident: Identity, env, p: Polynomial, ideal, scale: float):
    """p − Σ multiplier·g (mod the ideal) at env, as (coefficients {monomial: float},
    Σ |terms| of the expansion for its rounding level, the smallest λ_min·‖g‖_max / scale
    over the multipliers of inequalities, whether each of those λ_min exceeds its own
    rounding error)."""
    reduce = ideal.reduce if ideal else (lambda q: q)
    residual_poly = p
    magnitude = _l1(p)
    min_mult, mult_strict = np.inf, True
    for b in ident.blocks:
        g = numeric_polynomial(b.g, env)
        if b.kind == "sos" and not b.is_sigma0:
            Q = np.asarray(b.value, dtype=float)
            lam = _min_eig(Q)
            min_mult = min(min_mult, lam * max(max_coefficient(g), 1e-300) / scale)
            mult_strict = mult_strict and lam >= _eig_error(Q)
        term = b.polynomial()
        magnitude += _l1(term) * _l1(g)
        residual_poly = residual_poly - reduce(term * g)
    residual_poly = reduce(residual_poly)
    coeffs = {m: c.Evaluate() for m, c in residual_poly.monomial_to_coefficient_map().items()}
    return coeffs, magnitude, min_mult, mult_strict


def _sigma0_margin(sigma0: list, coeffs: dict, residual: float, magnitude: float,
                   mult_strict: bool, ideal):
    """(σ₀'s λ_min, the bound it must exceed, strict): the identity holds exactly for a
    nearby PSD σ₀ when λ_min(σ₀) ≥ N·residual + its eigenvalue error and σ₀'s basis products
    cover every residual monomial above the rounding noise. Without σ₀ it holds exactly only
    with a zero residual."""
    margin, bound, strict = np.inf, 0.0, False
    if sigma0:
        Q0 = block_diag(*[np.asarray(b.value, dtype=float) for b in sigma0])
        basis0 = [m for b in sigma0 for m in b.basis]
        margin = _min_eig(Q0)
        bound = len(basis0) * residual + _eig_error(Q0)
        noise = ROUNDING * UNIT_ROUNDOFF * magnitude
        strict = bool(mult_strict and margin >= bound and _covered(
            [m for m, c in coeffs.items() if abs(c) > noise], basis0, ideal))
    elif mult_strict and residual == 0.0:
        strict = True
    return margin, bound, strict


def _failure_note(unproved: list, finite: bool, min_mult: float, margin: float,
                  residual: float, scale: float, psd_tol: float, res_tol: float) -> str:
    """Why a check failed, one clause per failed test."""
    parts = [f"the fixed multiplier of {lab} is not proved SOS" for lab in unproved]
    if not finite:
        parts.append("a multiplier holds a value that is not a finite number")
    if min_mult < -psd_tol:
        parts.append(f"a multiplier Gram matrix has λ_min = {min_mult:.3g} of the "
                     "identity's scale")
    if margin < -psd_tol * scale:
        parts.append(f"σ₀'s Gram matrix has λ_min = {margin:.3g} "
                     f"({margin / scale:.3g} of the identity's scale)")
    if residual > res_tol * scale:
        parts.append(f"identity residual {residual:.3g} ({residual / scale:.3g} of the "
                     "identity's scale)")
    return "; ".join(parts)


def scale_floor(V: Polynomial | None, env=None, scale=()) -> float:
    """‖V‖_max at the decision values env, in the compiled frame x = d·x̂ of `scale`
    ((variable id, d), ...): the floor of every identity's scale. The conditions are linear
    in V, and a p that nearly cancels (V̇ ≈ 0 in flight for an energy-like V) is judged
    against the size of V, not against its own rounding."""
    if V is None:
        return 0.0
    return max_coefficient(numeric_polynomial(V, env or {}), dict(scale))


def check_record(rec, env, psd_tol=PSD_TOL, res_tol=RES_TOL) -> ConditionCheck:
    """Recompute one compiled certificate identity at the values in env."""
    return check_identity(identity(rec, env), env, psd_tol, res_tol)


def problem_psd_min(program, env) -> float:
    """Smallest λ_min / ‖M‖_max over the problem's own PSD matrices (G_I, G_O)."""
    psd_min = np.inf
    for M in program.problem.psd:
        Q = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(np.asarray(M, dtype=object))
        top = np.max(np.abs(Q)) if Q.size else 0.0
        psd_min = min(psd_min, _min_eig(Q) / top if top > 0 else 0.0)
    return psd_min


def check_solution(solution, psd_tol=PSD_TOL, res_tol=RES_TOL, do_project=True,
                   fixed_ok: bool = False) -> ProgramCheck:
    """Project `solution` onto the equalities and check every certificate in the state's
    own units (`in_own_units`, as the trust gate does; `fixed_ok`: see `check_identity`)."""
    program = solution.program
    if not solution.has_values:
        return ProgramCheck((), -np.inf, False, False)
    idents, env = identities(solution, do_project)
    idents = [in_own_units(i, program.options.scale) for i in idents]
    floor = scale_floor(program.problem.V, env)
    checks = tuple(check_identity(i, env, psd_tol, res_tol, fixed_ok, floor) for i in idents)
    psd_min = problem_psd_min(program, env)
    passed = all(c.passed for c in checks) and psd_min >= -psd_tol
    return ProgramCheck(checks, psd_min, do_project, passed)
