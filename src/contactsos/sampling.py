"""Sampled check of a condition: evaluate p on many points of its semialgebraic set.

Independent of any SOS certificate: a condition that is proved must also hold at samples.
Angle pairs (s, w) are sampled through θ (s = sin θ, w = 1 − cos θ), so samples lie on the
circle exactly; equalities eliminated by the presolve hold exactly; other equalities are
imposed by rejection (|h| ≤ 1e-9) and a condition with none left is reported "not sampled"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .poly import compile_polynomial, evaluate

__all__ = ["SampleCheck", "sample_condition"]


@dataclass(frozen=True)
class SampleCheck:
    name: str
    samples: int              # admissible points evaluated
    worst: float              # smallest p seen (≥ −tol when passed)
    worst_point: tuple        # where (analysis coordinates of the condition)
    passed: bool
    note: str = ""

    def as_dict(self) -> dict:
        return {"name": self.name, "samples": self.samples, "worst": float(self.worst),
                "worst_point": [float(v) for v in self.worst_point], "passed": self.passed,
                "note": self.note}


def _draw(variables, pairs, half_widths, n, rng):
    cols = {}
    pair_of = {}
    for s, w in pairs:
        pair_of[s.get_id()] = (s, w)
        pair_of[w.get_id()] = (s, w)
    for var in variables:
        vid = var.get_id()
        if vid in cols:
            continue
        if vid in pair_of:
            s, w = pair_of[vid]
            r = min(half_widths.get(s.get_id(), np.pi), np.pi)
            th = rng.uniform(-r, r, n)
            cols[s.get_id()] = np.sin(th)
            cols[w.get_id()] = 1 - np.cos(th)
        else:
            r = half_widths.get(vid, 1.0)
            cols[vid] = rng.uniform(-r, r, n)
    return np.column_stack([cols[v.get_id()] for v in variables])


def _solve_auxiliary(X, cols, hs, iters=20):
    """Gauss–Newton (least-norm steps) on the equalities over the columns `cols`, sample by
    sample (vectorised, converged rows frozen), from the random start in X: puts samples on
    the equalities."""
    eps = 1e-7
    active = np.arange(X.shape[0])
    for _ in range(iters):
        Xa = X[active]
        r = np.column_stack([f(Xa) for f in hs])                  # n × m
        moving = np.max(np.abs(r), axis=1) > 1e-13
        active, Xa, r = active[moving], Xa[moving], r[moving]
        if not len(active):
            break
        J = np.empty((len(active), r.shape[1], len(cols)))
        for a, c in enumerate(cols):
            Xp = Xa.copy()
            Xp[:, c] += eps
            J[:, :, a] = (np.column_stack([f(Xp) for f in hs]) - r) / eps
        m, k = r.shape[1], len(cols)
        reg = 1e-12 * np.eye(min(m, k))
        if m <= k:       # underdetermined: δ = −Jᵀ (J Jᵀ)⁻¹ r
            y = np.linalg.solve(np.einsum("nma,nba->nmb", J, J) + reg, r[..., None])[..., 0]
            step = -np.einsum("nma,nm->na", J, y)
        else:            # overdetermined: δ = −(JᵀJ)⁻¹ Jᵀ r
            step = -np.linalg.solve(np.einsum("nma,nmb->nab", J, J) + reg,
                                    np.einsum("nma,nm->na", J, r)[..., None])[..., 0]
        X[np.ix_(active, cols)] += step
    return X


def sample_condition(name, p, inequalities, equalities, variables, pairs, n=100_000,
                     half_widths=None, tol=1e-7, seed=0, batches=60,
                     auxiliary=()) -> SampleCheck:
    """Check p ≥ −tol·max(1, max|p|) on ≥ n admissible samples (rejection from a box).

    p, inequalities, equalities: numeric Polynomials in `variables`;
    half_widths: {variable id: half-width of the sampling box} (default 1; θ ≤ π);
    auxiliary: variables (λ_T of (26)–(29)) solved for from the equalities at each sampled
    state instead of drawn: a sliding contact's λ_T = −μ J_f v/‖J_f v‖ is found this way
    (sticking states, J_f v = 0, have measure zero and are not sampled). Without them, the
    non-angle coordinates are moved onto the equalities (∂G_O = {g_O = 1}) from each draw;
    samples that do not reach them (|h| > 1e-9) are rejected."""
    rng = np.random.default_rng(seed)
    half_widths = half_widths or {}
    variables = list(variables)
    aux = [i for i, v in enumerate(variables)
           if v.get_id() in {a.get_id() for a in auxiliary}]
    if equalities and not aux:       # e.g. g_O = 1: move the non-angle coordinates onto it
        angle_ids = {v.get_id() for pair in pairs for v in pair}
        used = {v.get_id() for h in equalities for m in h.monomial_to_coefficient_map()
                for v in m.GetVariables()}
        aux = [i for i, v in enumerate(variables)
               if v.get_id() not in angle_ids and v.get_id() in used]
    hfuns = [compile_polynomial(h, variables) for h in equalities] if aux else []
    kept, worst, worst_pt, scale = 0, np.inf, (), 1.0
    for batch in range(batches):
        X = _draw(variables, pairs, half_widths, n, rng)
        if aux:
            X = _solve_auxiliary(X, aux, hfuns)
        mask = np.ones(n, dtype=bool)
        for g in inequalities:
            mask &= evaluate(g, variables, X) >= 0
        for h in equalities:
            mask &= np.abs(evaluate(h, variables, X)) <= 1e-9
        if not mask.any():
            if kept == 0 and batch >= 2:
                break            # three empty batches: the set is thin for this sampler
            continue
        X = X[mask]
        vals = evaluate(p, variables, X)
        kept += len(vals)
        scale = max(scale, float(np.max(np.abs(vals))))
        i = int(np.argmin(vals))
        if vals[i] < worst:
            worst, worst_pt = float(vals[i]), tuple(X[i])
        if kept >= n:
            break
    if kept == 0:
        return SampleCheck(name, 0, np.nan, (), True,
                           "not sampled: no admissible sample (the set is thin or empty)")
    passed = worst >= -tol * scale
    note = "" if passed else f"p = {worst:.4g} < 0 at a sampled admissible point"
    return SampleCheck(name, kept, worst, worst_pt, passed, note)
