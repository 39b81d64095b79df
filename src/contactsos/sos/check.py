"""Independent check of a solved SOS program: do not trust the solver's word.

1. Projection (the post-processing of the paper's Appendix C): the solution is moved to the
   nearest point that satisfies every coefficient-matching equality (least-norm correction).
2. Each certificate identity p − Σ σ_k g_k − Σ τ_l h_l − σ₀ ≡ 0 (mod I) is recomputed from the
   polynomials themselves (not from the compiled constraint matrix); its largest coefficient
   is the *residual*.
3. Every Gram matrix's smallest eigenvalue is the *margin*.

A condition passes when every multiplier Gram matrix and every problem PSD matrix has
λ_min ≥ −psd_tol·max(1, ‖Q‖_max) and the residual is ≤ res_tol·max(1, ‖p‖_max).
It is *strict* (Löfberg, "Pre- and post-processing sum-of-squares programs in practice",
IEEE TAC 54(5), 2009, §IV) when the multipliers are PSD and λ_min(Q₀) ≥ N₀·residual with every
residual monomial a product of two basis monomials: then the residual r = mᵀEm with
‖E‖₂ ≤ N₀‖r‖_∞, so Q₀ + E ⪰ 0 is an exact Gram matrix of p − Σσg − Στh (up to the rounding of
this float computation). Exact rational certificates are a separate, stronger step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import lsqr
from pydrake.symbolic import Expression, Polynomial

from ..poly import as_expression

__all__ = ["ConditionCheck", "ProgramCheck", "check_solution", "project", "numeric_polynomial",
           "gram_polynomial"]

PSD_TOL = 1e-7
RES_TOL = 1e-7


@dataclass(frozen=True)
class ConditionCheck:
    name: str
    margin: float               # λ_min of σ₀'s Gram matrix (inf when σ₀ is absent)
    multiplier_min_eig: float   # smallest λ_min over the multipliers' Gram matrices
    residual: float             # max |coefficient| of the recomputed identity
    strict: bool
    passed: bool
    note: str = ""

    def as_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class ProgramCheck:
    conditions: tuple
    psd_min_eig: float          # over the problem's own PSD matrices (G_I, G_O)
    projected: bool
    passed: bool

    def failed(self) -> list:
        return [c for c in self.conditions if not c.passed]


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


def project(prog, x: np.ndarray) -> np.ndarray:
    """Least-norm correction of x onto {A x = b} of prog's linear equalities."""
    A, b = _equality_system(prog)
    if A.shape[0] == 0:
        return x.copy()
    r = b - A @ x
    d = lsqr(A, r, atol=1e-15, btol=1e-15, iter_lim=20 * A.shape[1])[0]
    return x + d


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


def _min_eig(Q) -> float:
    Q = np.asarray(Q, dtype=float)
    return float(np.linalg.eigvalsh((Q + Q.T) / 2)[0]) if Q.size else np.inf


def _covered(mono_set, basis, ideal) -> bool:
    products = {str(a * b) for a in basis for b in basis
                if not ideal or ideal.is_standard(a * b)}
    return all(str(m) in products for m in mono_set)


def check_record(rec, env, psd_tol=PSD_TOL, res_tol=RES_TOL) -> ConditionCheck:
    """Recompute one certificate identity at the (projected) values in env."""
    if rec.trivial:
        return ConditionCheck(rec.name, np.inf, np.inf, 0.0, True, True, rec.trivial)
    cond = rec.condition
    ideal = cond.ideal if cond.ideal else None
    reduce = ideal.reduce if ideal else (lambda p: p)
    p = numeric_polynomial(cond.p, env)
    scale = max([1.0] + [abs(c.Evaluate()) for c in p.monomial_to_coefficient_map().values()])
    identity = p
    min_mult = np.inf
    for m in rec.multipliers:
        g = numeric_polynomial(m.g, env)
        if m.fixed is not None:
            identity = identity - numeric_polynomial(m.fixed, env) * g
        elif m.free:
            coeffs = [env[c.get_id()] for c in m.gram]
            tau = Polynomial({b: as_expression(c) for b, c in zip(m.basis, coeffs)})
            identity = identity - reduce(tau * g)
        else:
            Q = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(m.gram)
            min_mult = min(min_mult, _min_eig(Q) / max(1.0, np.max(np.abs(Q))))
            identity = identity - reduce(gram_polynomial(m.basis, Q) * g)
    margin = np.inf
    Q0 = None
    if rec.sigma0 is not None:
        Q0 = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(rec.sigma0.gram)
        margin = _min_eig(Q0)
        identity = identity - reduce(gram_polynomial(rec.sigma0.basis, Q0))
    identity = reduce(identity)
    coeffs = {m: c.Evaluate() for m, c in identity.monomial_to_coefficient_map().items()}
    residual = max([0.0] + [abs(c) for c in coeffs.values()])
    q0_scale = max(1.0, np.max(np.abs(Q0))) if Q0 is not None else 1.0
    passed = (min_mult >= -psd_tol and margin >= -psd_tol * q0_scale
              and residual <= res_tol * scale)
    strict = bool(min_mult >= 0 and rec.sigma0 is not None
                  and margin >= len(rec.sigma0.basis) * residual
                  and _covered([m for m, c in coeffs.items() if c != 0], rec.sigma0.basis,
                               ideal))
    if rec.sigma0 is None and min_mult >= 0 and residual == 0.0:
        strict = True
    note = ""
    if not passed:
        parts = []
        if min_mult < -psd_tol:
            parts.append(f"a multiplier Gram matrix has λ_min = {min_mult:.3g}")
        if margin < -psd_tol * q0_scale:
            parts.append(f"σ₀'s Gram matrix has λ_min = {margin:.3g}")
        if residual > res_tol * scale:
            parts.append(f"identity residual {residual:.3g}")
        note = "; ".join(parts)
    return ConditionCheck(rec.name, margin, min_mult, residual, strict, passed, note)


def check_solution(solution, psd_tol=PSD_TOL, res_tol=RES_TOL, do_project=True
                   ) -> ProgramCheck:
    """Project `solution` onto the equalities and check every certificate."""
    program = solution.program
    prog = program.prog
    if not solution.has_values:
        return ProgramCheck((), -np.inf, False, False)
    x = solution.projected() if do_project else solution.x
    env = {v.get_id(): val for v, val in zip(prog.decision_variables(), x)}
    checks = tuple(check_record(rec, env, psd_tol, res_tol) for rec in program.records)
    psd_min = np.inf
    for M in program.problem.psd:
        Q = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(np.asarray(M, dtype=object))
        psd_min = min(psd_min, _min_eig(Q) / max(1.0, np.max(np.abs(Q))))
    passed = all(c.passed for c in checks) and psd_min >= -psd_tol
    return ProgramCheck(checks, psd_min, do_project, passed)
