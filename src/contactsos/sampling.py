"""Sampled check of a condition: evaluate p on many points of its semialgebraic set.

Independent of any SOS certificate: a condition that is proved must also hold at samples.
Angle pairs (s, w) are sampled through θ (s = sin θ, w = 1 − cos θ), so samples lie on the
circle exactly; equalities eliminated by the presolve hold exactly; other equalities are
imposed by rejection (|h| ≤ 1e-9) and a condition with none left is reported "not sampled"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pydrake.symbolic import Monomial, Polynomial

from .poly import compile_polynomial, quadratic_form_matrix

__all__ = ["SampleCheck", "sample_condition", "box_widths", "inner_box"]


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


def box_widths(G, variables, pairs) -> dict:
    """Half-widths of the box around {xᵀGx ≤ 1} ({variable id: width}; for an angle pair
    (s, w) the bound on θ, under the s key); {} unless G ≻ 0."""
    if len(G) == 0 or np.min(np.linalg.eigvalsh(G)) <= 0:
        return {}
    widths = np.sqrt(np.diag(np.linalg.inv(G)))
    out = {x.get_id(): float(w) for x, w in zip(variables, widths)}
    for s, w in pairs:
        if s.get_id() in out and w.get_id() in out:
            bs, bw = out[s.get_id()], out[w.get_id()]
            out[s.get_id()] = min(np.arcsin(min(1.0, bs)) if bs < 1 else np.pi,
                                  np.arccos(max(-1.0, 1 - bw)) if bw < 2 else np.pi)
    return out


def inner_box(inequality, variables, pairs, half_widths) -> dict:
    """`half_widths` narrowed to the box of {q ≤ 1} when `inequality` is 1 − q with q a
    quadratic form (G_I's constraint): a small inner set is sampled inside its own box,
    not by rejection from the outer one."""
    q = Polynomial(1.0) - inequality
    ids = {u.get_id() for m in q.monomial_to_coefficient_map() for u in m.GetVariables()}
    for s, w in pairs:                      # an angle's pair enters whole
        if s.get_id() in ids or w.get_id() in ids:
            ids |= {s.get_id(), w.get_id()}
    used = [v for v in variables if v.get_id() in ids]
    G = quadratic_form_matrix(q, used, pairs)
    box = box_widths(G, used, pairs) if G is not None else {}
    out = dict(half_widths)
    for vid, w in box.items():
        out[vid] = min(w, out.get(vid, np.inf))
    return out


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


@dataclass(frozen=True)
class _Slice:
    """{g ≥ 0} for fixed angles as an ellipsoid in the columns `cols`: g = c(a) + l(a)ᵀy −
    yᵀPy with P ≻ 0 constant (compiled c, l over all columns; L the Cholesky factor of P)."""
    cols: list
    P: np.ndarray
    L: np.ndarray
    c: object
    l: list

    @classmethod
    def of(cls, g: Polynomial, variables, angle_ids):
        """The slice form of g, or None when g is not one (another degree, a quadratic
        part that depends on the angles or is not negative definite)."""
        index = {v.get_id(): i for i, v in enumerate(variables)}
        ys = sorted({index[v.get_id()] for v in g.indeterminates()
                     if v.get_id() not in angle_ids})
        if not ys:
            return None
        at = {i: k for k, i in enumerate(ys)}
        P, c, l = np.zeros((len(ys), len(ys))), Polynomial(), [Polynomial() for _ in ys]
        for m, coeff in g.monomial_to_coefficient_map().items():
            powers = {index[v.get_id()]: k for v, k in m.get_powers().items()}
            inside = [(i, k) for i, k in powers.items() if i in at]
            rest = Polynomial({m: coeff}) if not inside else Polynomial(
                {_monomial_without(m, variables, at): coeff})
            degree = sum(k for _, k in inside)
            if degree == 0:
                c += rest
            elif degree == 1:
                l[at[inside[0][0]]] += rest
            elif degree == 2 and len(powers) == len(inside):
                a, b = (inside[0][0],) * 2 if len(inside) == 1 else (inside[0][0], inside[1][0])
                value = -float(coeff.Evaluate()) / (1 if a == b else 2)
                P[at[a], at[b]] = P[at[b], at[a]] = value
            else:
                return None
        if np.min(np.linalg.eigvalsh(P)) <= 0:
            return None
        return cls(ys, P, np.linalg.cholesky(P), compile_polynomial(c, variables),
                   [compile_polynomial(li, variables) for li in l])

    def fill(self, X, rng):
        """X with the slice columns drawn uniformly in each row's ellipsoid (rows whose
        slice is empty dropped)."""
        lin = np.column_stack([f(X) for f in self.l])
        centre = 0.5 * np.linalg.solve(self.P, lin.T).T
        R2 = self.c(X) + 0.5 * np.sum(lin * centre, axis=1)
        keep = R2 > 0
        X, centre, R = X[keep].copy(), centre[keep], np.sqrt(R2[keep])
        k = len(self.cols)
        u = rng.normal(size=(len(X), k))
        u *= (rng.uniform(size=len(X)) ** (1 / k) / np.linalg.norm(u, axis=1))[:, None]
        X[:, self.cols] = centre + R[:, None] * np.linalg.solve(self.L.T, u.T).T
        return X

    def chord(self, X, col: int, bounds, rng):
        """X with column `col` (one of the slice's) redrawn uniformly on its chord of the
        ellipsoid, cut by the inequalities a·x_col + b ≥ 0 in `bounds` ((compiled g, a),
        a constant: the three feet of a stool above the ground) — so a set those cut thin
        is still sampled; rows with an empty cut are dropped."""
        k = self.cols.index(col)
        Y = X[:, self.cols].copy()
        Y[:, k] = 0.0
        X0 = X.copy()
        X0[:, col] = 0.0
        lin = np.column_stack([f(X0) for f in self.l])
        g0 = self.c(X0) + np.sum(lin * Y, axis=1) - np.einsum("ni,ij,nj->n", Y, self.P, Y)
        beta, ptt = lin[:, k] - 2 * Y @ self.P[k], self.P[k, k]
        root = np.sqrt(np.maximum(beta**2 + 4 * ptt * g0, 0.0))
        lo, hi = (beta - root) / (2 * ptt), (beta + root) / (2 * ptt)
        for f, a in bounds:
            cut = -f(X0) / a
            lo, hi = (np.maximum(lo, cut), hi) if a > 0 else (lo, np.minimum(hi, cut))
        keep = lo < hi
        X = X[keep].copy()
        X[:, col] = rng.uniform(lo[keep], hi[keep])
        return X


def _monomial_without(m, variables, at) -> Monomial:
    """m with the powers of the columns in `at` removed."""
    drop = {variables[i].get_id() for i in at}
    return Monomial({v: k for v, k in m.get_powers().items() if v.get_id() not in drop})


def _jacobian(equalities, variables, cols, pairs) -> list:
    """Compiled ∂h/∂u for every unknown u of `_solve_auxiliary` (a column, then the angle θ
    of a pair (s, w), through ds/dθ = cos θ = 1 − w, dw/dθ = sin θ = s), per equality h."""
    out = [[compile_polynomial(h.Differentiate(variables[c]), variables) for h in equalities]
           for c in cols]
    for s, w in pairs:
        vs, vw = variables[s], variables[w]
        out.append([compile_polynomial(h.Differentiate(vs) * Polynomial(1 - vw)
                                       + h.Differentiate(vw) * Polynomial(vs), variables)
                    for h in equalities])
    return out


def _turn(Xa, s, w, delta):
    """Rotate the angle of pair (s, w) by delta, in place (θ = atan2(s, 1 − w))."""
    th = np.arctan2(Xa[:, s], 1 - Xa[:, w]) + delta
    Xa[:, s], Xa[:, w] = np.sin(th), 1 - np.cos(th)


def _solve_auxiliary(X, cols, hs, jac, pairs=(), iters=20):
    """Gauss–Newton (least-norm steps, the Jacobian `jac` of `_jacobian`) on the equalities
    `hs` over the columns `cols` and the angles θ of the column pairs `pairs`
    ((s, w) = (sin θ, 1 − cos θ), so samples stay on the circle), sample by sample
    (vectorised, converged rows frozen), from the random start in X: puts samples on the
    equalities."""
    X = X.copy()
    active = np.arange(X.shape[0])
    for _ in range(iters):
        Xa = X[active]
        r = np.column_stack([f(Xa) for f in hs])                  # n × m
        moving = np.max(np.abs(r), axis=1) > 1e-13
        active, Xa, r = active[moving], Xa[moving], r[moving]
        if not len(active):
            break
        J = np.stack([np.column_stack([d(Xa) for d in row]) for row in jac], axis=2)
        m, k = r.shape[1], J.shape[2]
        reg = 1e-12 * np.eye(min(m, k))
        if m <= k:       # underdetermined: δ = −Jᵀ (J Jᵀ)⁻¹ r
            y = np.linalg.solve(np.einsum("nma,nba->nmb", J, J) + reg, r[..., None])[..., 0]
            step = -np.einsum("nma,nm->na", J, y)
        else:            # overdetermined: δ = −(JᵀJ)⁻¹ Jᵀ r
            step = -np.linalg.solve(np.einsum("nma,nmb->nab", J, J) + reg,
                                    np.einsum("nma,nm->na", J, r)[..., None])[..., 0]
        Xa[:, cols] += step[:, :len(cols)]
        for j, (s, w) in enumerate(pairs):
            _turn(Xa, s, w, step[:, len(cols) + j])
        X[active] = Xa
    return X


def sample_condition(name, p, inequalities, equalities, variables, pairs, n=100_000,
                     half_widths=None, tol=1e-7, seed=0, batches=20,
                     auxiliary=(), floor: float = 0.0) -> SampleCheck:
    """Check p ≥ −tol·max(max|p|, floor) on ≥ n admissible samples (drawn from a box,
    inside an ellipsoid slice and on a cut chord where the inequalities give them, then
    kept by rejection: `_admissible_draws`; not uniform in the set, a check's coverage), or
    on those found among batches·n draws when the set is thin (`trust` draws more):
    relative to the sampled values' own size, or to `floor` (the size of V, as for the
    identity, `sos.check.scale_floor`), so that scaling p does not change the verdict.

    p, inequalities, equalities: numeric Polynomials in `variables`;
    half_widths: {variable id: half-width of the sampling box} (default 1; θ ≤ π);
    auxiliary: variables (λ_T of (26)–(29), or the slip pair u of the edge form, turned
    along its circle) solved for from the equalities at each sampled state instead of
    drawn: a sliding contact's λ_T = −μ J_f v/‖J_f v‖ is found this way (sticking states,
    J_f v = 0, have measure zero and are not sampled). Without them, the
    non-angle coordinates are moved onto the equalities (∂G_O = {g_O = 1}) from each draw;
    samples that do not reach them (|h| > 1e-9) are rejected."""
    variables = list(variables)
    draw = _admissible_draws(variables, pairs, inequalities, equalities, auxiliary,
                             half_widths or {}, n, np.random.default_rng(seed))
    pfun = compile_polynomial(p, variables)
    kept, worst, worst_pt, scale = _lowest(draw, pfun, n, batches, float(floor))
    if kept == 0:
        return SampleCheck(name, 0, np.nan, (), True,
                           "not sampled: no admissible sample (the set is thin or empty)")
    passed = worst >= -tol * scale
    note = "" if passed else f"p = {worst:.4g} < 0 at a sampled admissible point"
    return SampleCheck(name, kept, worst, worst_pt, passed, note)


def _admissible_draws(variables, pairs, inequalities, equalities, auxiliary, half_widths, n,
                      rng):
    """draw() -> one batch of n draws from the box (`_draw`), moved onto the equalities
    (`_moved_onto_equalities`, `_solve_auxiliary`) and kept where every inequality holds
    and every equality to 1e-9 (rows over `variables`). An inequality in none of the moved
    columns is tested before the move, which cannot change it: the same samples are kept,
    without solving for those that fail it; only such inequalities give the ellipsoid
    slice and the cut chord, drawn before the move (one in a moved column would be judged
    at the values the move then changes, leaving part of the set undrawn)."""
    aux, moved_pairs = _moved_onto_equalities(variables, pairs, equalities, auxiliary)
    moved = {variables[i].get_id() for i in aux} | {
        variables[i].get_id() for pair in moved_pairs for i in pair}
    still = [not (moved & {v.get_id() for v in g.indeterminates()}) for g in inequalities]
    gfuns = [compile_polynomial(g, variables) for g in inequalities]
    efuns = [compile_polynomial(h, variables) for h in equalities]
    hfuns = efuns if aux or moved_pairs else []
    jac = _jacobian(equalities, variables, aux, moved_pairs) if hfuns else []
    before = [g for g, fixed in zip(gfuns, still) if fixed or not hfuns]
    after = [g for g, fixed in zip(gfuns, still) if hfuns and not fixed]
    unmoved = [g for g, fixed in zip(inequalities, still) if fixed]   # slices, cuts: drawn
    slice_ = _smallest_slice(unmoved, variables, pairs)                # before the move
    col, bounds = _cut_column(unmoved, variables, slice_)

    def draw():
        X = _draw(variables, pairs, half_widths, n, rng)
        if slice_ is not None:
            X = slice_.fill(X, rng)
        if bounds:
            X = slice_.chord(X, col, bounds, rng)
        for g in before:         # each test on the samples that passed the ones before
            X = X[g(X) >= 0]
        if hfuns:
            X = _solve_auxiliary(X, aux, hfuns, jac, moved_pairs)
        for g in after:
            X = X[g(X) >= 0]
        for h in efuns:
            X = X[np.abs(h(X)) <= 1e-9]
        return X
    return draw


def _smallest_slice(inequalities, variables, pairs):
    """The inequality whose slice for fixed angles is the smallest ellipsoid (largest
    det P; G_I's before G_O's), as a `_Slice`, or None: its columns are then drawn inside
    it rather than from the box — in ten dimensions an ellipsoid fills 2 % of its box."""
    angle_ids = {v.get_id() for pair in pairs for v in pair}
    found = [f for g in inequalities
             if (f := _Slice.of(g, variables, angle_ids)) is not None]
    if not found:
        return None
    return max(found, key=lambda f: (len(f.cols), np.linalg.slogdet(f.P)[1]))


def _cut_column(inequalities, variables, slice_):
    """(the slice column that most inequalities are affine in with a constant coefficient,
    [(compiled g, coefficient), ...]), or (None, []) without a slice or such a column."""
    if slice_ is None:
        return None, []
    best, found = None, []
    for col in slice_.cols:
        x = variables[col]
        cuts = []
        for g in inequalities:
            terms = [(m, c) for m, c in g.monomial_to_coefficient_map().items()
                     if x.get_id() in {v.get_id() for v in m.GetVariables()}]
            if len(terms) == 1 and terms[0][0].total_degree() == 1:
                cuts.append((compile_polynomial(g, variables), float(terms[0][1].Evaluate())))
        if len(cuts) > len(found):
            best, found = col, cuts
    return best, found


def _moved_onto_equalities(variables, pairs, equalities, auxiliary):
    """What `sample_condition` moves onto the equalities from each draw: the columns of the
    auxiliary variables (without any, of the non-angle coordinates the equalities use), and
    the column pairs (s, w) of the auxiliary angle pairs and of the angles of an equality
    that none of those columns enter (e.g. a gap φ(θ) = 0 in angles only)."""
    angle_ids = {v.get_id() for pair in pairs for v in pair}
    aux_ids = {a.get_id() for a in auxiliary}
    aux = [i for i, v in enumerate(variables)          # an auxiliary pair turns (below)
           if v.get_id() in aux_ids and v.get_id() not in angle_ids]
    uses = [{v.get_id() for m in h.monomial_to_coefficient_map() for v in m.GetVariables()}
            for h in equalities]
    used = set().union(*uses)
    if equalities and not auxiliary:   # e.g. g_O = 1: move the non-angle coordinates onto it
        aux = [i for i, v in enumerate(variables)
               if v.get_id() not in angle_ids and v.get_id() in used]
    # an equality in none of those (e.g. a gap φ(θ) = 0 in angles only) moves its angles
    moving = {variables[i].get_id() for i in aux}
    stuck = set().union(*[u for u in uses if not u & (moving | aux_ids)]) | aux_ids
    index = {v.get_id(): i for i, v in enumerate(variables)}
    moved_pairs = [(index[s.get_id()], index[w.get_id()]) for s, w in pairs
                   if {s.get_id(), w.get_id()} & stuck
                   and s.get_id() in index and w.get_id() in index]
    return aux, moved_pairs


def _lowest(draw, pfun, n, batches, scale):
    """The least p over batches of admissible samples draw(), until ≥ n are kept or after
    `batches` batches (or three empty ones with none kept: the set is thin for this
    sampler). Returns (samples kept, least p, its point, max(scale, max |p|))."""
    kept, worst, worst_pt = 0, np.inf, ()
    for batch in range(batches):
        X = draw()
        if not len(X):
            if kept == 0 and batch >= 2:
                break            # three empty batches: the set is thin for this sampler
            continue
        vals = pfun(X)
        kept += len(vals)
        scale = max(scale, float(np.max(np.abs(vals))))
        i = int(np.argmin(vals))
        if vals[i] < worst:
            worst, worst_pt = float(vals[i]), tuple(X[i])
        if kept >= n:
            break
    return kept, worst, worst_pt, scale
