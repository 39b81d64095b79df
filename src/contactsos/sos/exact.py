"""Exact rational certificates: round, project exactly, test PSD exactly.

Peyrl & Parrilo, "Computing sum of squares decompositions with rational coefficients",
Theoretical Computer Science 409(2), 2008: round the numeric Gram matrices to rationals, move
them onto the affine space of the coefficient-matching equations in exact arithmetic, and
test the result for positive semidefiniteness exactly (LDLᵀ in `fractions.Fraction`). A
success is a proof that does not depend on any floating-point computation: every identity
p − Σσ_k g_k − Στ_l h_l − σ₀ ≡ 0 (mod the circle ideal) is re-expanded in ℚ and vanishes, and
every Gram matrix has exact nonnegative pivots.

What is proved is the program as compiled: p, g_k, h_l are the presolved conditions with their
coefficients read as the exact binary rationals of their floats (the model's data, e.g. g =
9.81, is itself such a float); where p holds decision variables (a searched V) its affine
coefficients are evaluated exactly at the rational V. A tight condition (margin 0 by
nature, e.g. V̇ ≡ 0 in flight for an energy-like V) has an exact certificate only if the
compile did not round: model coefficients of few binary digits and power-of-two state
scales (`analysis.region.power_of_two`; docs/exact_rimless_wheel.md).

Shared unknowns. A searched V is shared by every condition, and an interior-point V is
infeasible for some conditions at the 1e-9 level (e.g. the continuous condition of an
energy-like V on the rimless wheel). V's coefficients are therefore unknowns of one joint
exact system with every record's Gram and τ entries.

Faces. A degenerate program has no strictly feasible point: Gram matrices of the solution are
singular (σ₀ ≡ 0 where p is a combination of the g_k, monomials whose square cannot appear),
and rounding makes them indefinite. Each block is restricted to a coordinate face (Permenter
& Parrilo, "Partial facial reduction", Math. Program. 171, 2018, in its simplest a posteriori
form): basis monomials whose diagonal entry is ≈ 0 are dropped. Round 1 reads the faces from
the numeric solution. When rounding fails, the program is re-solved on the whole bases for
the largest common margin (`_resolve`): a margin > MARGIN is a strictly feasible point, which
rounds; a margin ≈ 0 marks the records that bind it, which move to their sparsest
certificate (trace heuristic, the others kept strictly feasible) and drop the monomials that
vanish there — a forced coordinate kernel, or a sparser face that still holds a certificate
(an impact p = c₁g₁ + c₂g₂ with constant multipliers). A forced kernel along a combination of
monomials is reported, not guessed: an approximate face makes the exact system inconsistent.

Mirror ties. A multiplier the compiler tied to the mirror image of another (`sos.program`)
gets its own Gram block from `sos.check.untie` before it gets here, so it is proved SOS like
the others. A fixed multiplier of an inequality that is no mirror image (the
bilinear alternation's) is not proved SOS here, and its record is not counted as proved.

Projection. The rounded point is projected onto the affine space in two steps: the
least-norm (orthogonal, as in Peyrl & Parrilo) correction computed in floating point and
rounded to the 2^-BITS grid, then an exact correction of the remaining residual: a Gram entry
that occurs in one coefficient equation only (σ₀'s entries b_i b_j of a standard monomial)
takes its equation's residual by Peyrl & Parrilo's closed form, the other equations are
solved by sparse exact elimination (Markowitz order; τ and Gram entries before V)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from pydrake.symbolic import DecomposeAffineExpression, Polynomial

from ..poly import CircleIdeal, as_expression
from .check import identities, least_norm_correction
from .trivial import Case

__all__ = ["ExactBlock", "ExactRecord", "ExactReport", "exact_certificate", "exact_identities",
           "verify_exact", "ldl_pivots"]

DIAG_TOL = 1e-7      # a Gram diagonal ≤ DIAG_TOL·max(1, max diag) is on the face's kernel
BITS = 48            # rounding grid 2^-BITS for the free unknowns
MARGIN = 1e-7        # a re-centred margin above this is strictly feasible (≫ solver accuracy)
INFEASIBLE = 1e-5    # a re-centred margin below −INFEASIBLE: no PSD point on these faces
SHRINK = 1e-7        # at the sparsest point, a diagonal ≤ SHRINK·scale is 0
BINDING = 10         # a record whose margin is this close to the common one binds it (`_binding`)
RECENTRE_OPTIONS = {name: {"tol_feas": 1e-12, "tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12,
                           "max_iter": 400} for name in ("clarabel", "clarabel-drake")}
SHARED_WEIGHT = 1e4  # in the least-norm correction, V's coefficients cost this much more
SHARED_BOX = 1e-2    # re-centring moves a shared value v by ≤ SHARED_BOX·max(|v|,
SHARED_FLOOR = 0.1   # SHARED_FLOOR·max |v|) (`_box`: scaling V scales the box; on a binding
                     # margin it may end on the box's edge), the exact correction by as
                     # much again


@dataclass(frozen=True)
class ExactBlock:
    """One multiplier in exact arithmetic: kind "sos" (value: the Gram matrix over `basis`,
    rows of Fractions) or "free" (value: τ's coefficients)."""
    label: str
    kind: str
    basis: tuple                  # Monomials
    value: tuple


@dataclass(frozen=True)
class ExactRecord:
    """One condition's exact certificate (or why there is none)."""
    name: str
    passed: bool
    min_pivot: Fraction | None    # smallest positive LDLᵀ pivot over the record's blocks
    faces: tuple                  # ((label, N, rank), ...) per Gram block
    denominator_bits: int         # largest denominator (bits) of the record's exact values
    seconds: float                # building its rows and the exact checks
    note: str = ""
    blocks: tuple = ()            # tuple[ExactBlock] when computed

    def as_dict(self) -> dict:
        return {"name": self.name, "passed": self.passed,
                "min_pivot": None if self.min_pivot is None else float(self.min_pivot),
                "faces": [list(f) for f in self.faces],
                "denominator_bits": self.denominator_bits, "seconds": self.seconds,
                "note": self.note}


@dataclass(frozen=True)
class ExactReport:
    """Exact certificate of a whole program. `shared`: the exact values of the shared decision
    variables ((name, Fraction), ...); `shared_change`: max |exact − numeric| over them."""
    records: tuple
    passed: bool
    seconds: float
    rows: int
    unknowns: int
    shared: tuple = ()
    shared_change: float = 0.0
    note: str = ""

    def record(self, name: str) -> ExactRecord:
        for r in self.records:
            if r.name == name:
                return r
        raise KeyError(f"no record {name!r}; records are {[r.name for r in self.records]}")

    def failed(self) -> list:
        return [r for r in self.records if not r.passed]

    def as_dict(self) -> dict:
        return {"passed": self.passed, "seconds": self.seconds, "rows": self.rows,
                "unknowns": self.unknowns, "shared_change": self.shared_change,
                "note": self.note, "records": [r.as_dict() for r in self.records]}


class InconsistentSystem(Exception):
    """The exact coefficient-matching system has no solution on the chosen faces."""

    def __init__(self, row):
        super().__init__(row)
        self.row = row


# ------------------------------------------------------------------ exact polynomials
# A polynomial is {exponent tuple: {key: Fraction}}: key None is the constant part, an int
# key a column of the exact system (the coefficient is affine in the unknowns).

class _Ring:
    """Exact polynomials in one condition's indeterminates, reduced modulo its circle ideal
    (w² → 2w − s², the rule of `poly.CircleIdeal`)."""

    def __init__(self, variables, pairs):
        self.index = {v.get_id(): i for i, v in enumerate(variables)}
        self.n = len(variables)
        self.pairs = [(self.index[s.get_id()], self.index[w.get_id()]) for s, w in pairs]
        self._cache = {}

    def exponent(self, mono) -> tuple:
        e = [0] * self.n
        for v, k in mono.get_powers().items():
            e[self.index[v.get_id()]] = int(k)
        return tuple(e)

    def normal_form(self, e: tuple) -> list:
        """[(exponent, Fraction)] of the monomial e modulo the ideal."""
        hit = self._cache.get(e)
        if hit is None:
            terms = [(e, Fraction(1))]
            for si, wi in self.pairs:
                out = []
                for t, c in terms:
                    k = t[wi]
                    if k <= 1:
                        out.append((t, c))
                        continue
                    a, b = CircleIdeal.power_coefficients(k)
                    for w_exp, part in ((0, a), (1, b)):
                        for s_exp, coeff in part:
                            t2 = list(t)
                            t2[wi] = w_exp
                            t2[si] += s_exp
                            out.append((tuple(t2), c * Fraction(coeff)))
                terms = out
            hit = self._cache[e] = terms
        return hit

    def times(self, a: dict, b: dict) -> dict:
        """a·b reduced; b must be numeric (constant keys only)."""
        out = {}
        for ea, ca in a.items():
            for eb, cb in b.items():
                f = cb.get(None, 0)
                if not f:
                    continue
                e = tuple(x + y for x, y in zip(ea, eb))
                for en, cn in self.normal_form(e):
                    _axpy(out.setdefault(en, {}), ca, f * cn)
        return {e: lin for e, lin in out.items() if lin}

    def polynomial(self, p, columns) -> dict:
        """A pydrake Polynomial, coefficients affine in shared decision variables, exactly;
        columns: the shared-variable registry (`_Shared`)."""
        out = {}
        for mono, coeff in p.monomial_to_coefficient_map().items():
            lin = columns.affine(coeff)
            for en, cn in self.normal_form(self.exponent(mono)):
                _axpy(out.setdefault(en, {}), lin, cn)
        return {e: lin for e, lin in out.items() if lin}


def _axpy(acc: dict, lin: dict, f: Fraction):
    """acc += f·lin (sparse linear forms)."""
    if f == 0:
        return
    for k, v in lin.items():
        s = acc.get(k, 0) + f * v
        if s:
            acc[k] = s
        else:
            acc.pop(k, None)


def _numeric(p: dict) -> dict:
    if any(k is not None for lin in p.values() for k in lin):
        raise ValueError("an SOS multiplier's constraint holds decision variables; only a "
                         "fixed multiplier may multiply such a constraint")
    return p


def _monomial_poly(e: tuple) -> dict:
    return {e: {None: Fraction(1)}}


class _Shared:
    """Columns of the shared decision variables (their coefficients read exactly)."""

    def __init__(self, env):
        self.env = env
        self.col = {}          # variable id → column
        self.vars = {}         # column → Variable

    def affine(self, e) -> dict:
        vs = list(e.GetVariables())
        if not vs:
            return {None: Fraction(e.Evaluate())}
        index = {v.get_id(): i for i, v in enumerate(vs)}
        coeffs, const = DecomposeAffineExpression(e, index)
        lin = {None: Fraction(float(const))} if const else {}
        for v, c in zip(vs, coeffs):
            if c:
                lin[self.column(v)] = Fraction(float(c))
        return lin

    def column(self, v) -> int:
        vid = v.get_id()
        if vid not in self.col:
            self.col[vid] = len(self.col)
            self.vars[self.col[vid]] = v
        return self.col[vid]


# ------------------------------------------------------------------ faces
def _rational(x: float, bits: int = BITS) -> Fraction:
    return Fraction(round(float(x) * 2 ** bits), 2 ** bits)


def face(Q: np.ndarray, floor: float) -> list:
    """The coordinate face of Q: an exact N×r selection W (rows of Fractions) of the basis
    monomials with Q_ii > floor. A monomial whose diagonal entry must vanish (its square
    cannot appear in the identity) takes its whole row and column with it (Q ⪰ 0)."""
    keep = [i for i in range(len(Q)) if Q[i, i] > floor]
    return [[Fraction(int(i == j)) for j in keep] for i in range(len(Q))]


def _full_faces(idents) -> dict:
    """Every Gram block on its whole basis (W = I)."""
    return {(k, jb): [[Fraction(int(i == j)) for j in range(len(b.basis))]
                      for i in range(len(b.basis))]
            for k, ident in enumerate(idents) if not ident.trivial
            for jb, b in enumerate(ident.blocks) if b.kind == "sos"}


def _initial_face(Q: np.ndarray):
    """The coordinate face read from a solver's Gram matrix (floor DIAG_TOL·max diag)."""
    return face(Q, DIAG_TOL * max(1.0, float(np.max(np.diag(Q)))))


def _refine(W, Q: np.ndarray, floor: float):
    """W·W' with W' the face of the block's coordinates S ≈ W⁺ Q W⁺ᵀ at `floor`."""
    S = _start(W, Q)
    if not len(S):
        return W
    Wsub = face(S, floor)
    r = len(Wsub[0]) if Wsub else 0
    return [[sum((row[a] * Wsub[a][c] for a in range(len(row)) if row[a] and Wsub[a][c]),
                 Fraction(0)) for c in range(r)] for row in W]


def _start(W, Q: np.ndarray) -> np.ndarray:
    """S with W S Wᵀ the least-squares fit of Q."""
    r = len(W[0]) if W else 0
    if r == 0:
        return np.zeros((0, 0))
    pinv = np.linalg.pinv(np.array([[float(v) for v in row] for row in W]))
    return pinv @ Q @ pinv.T


def ldl_pivots(Q) -> list | None:
    """Exact LDLᵀ pivots of a symmetric rational matrix (list of rows); None when Q is not
    PSD. A zero pivot is allowed when its whole remaining column is zero."""
    A = [list(map(Fraction, row)) for row in Q]
    n = len(A)
    pivots = []
    for k in range(n):
        d = A[k][k]
        pivots.append(d)
        if d < 0:
            return None
        if d == 0:
            if any(A[i][k] != 0 for i in range(k + 1, n)):
                return None
            continue
        for i in range(k + 1, n):
            f = A[i][k] / d
            if f:
                row_i, row_k = A[i], A[k]
                for j in range(k + 1, n):
                    row_i[j] -= f * row_k[j]
    return pivots


# ------------------------------------------------------------------ the joint system
@dataclass
class _BlockCols:
    ident: int
    label: str
    kind: str                 # "sos" | "free"
    basis: tuple              # exponent tuples
    cols: dict                # (i, j) → column (sos, i ≤ j in face coordinates) or j → col
    W: list = None            # face basis (sos)
    g: dict = None
    index: int = 0            # position in the identity's blocks


class _System:
    def __init__(self, shared: _Shared):
        self.shared = shared
        self.rows = {}        # (identity index, exponent) → {key: Fraction}
        self.start = []       # float start value per non-shared column (offset by n_shared)
        self.weight = []      # its weight in the Frobenius norm (2 for an off-diagonal entry)
        self.blocks = []

    def new_col(self, start: float, weight: int = 1) -> int:
        self.start.append(start)
        self.weight.append(weight)
        return -len(self.start)           # non-shared columns are negative until finalised

    def add(self, ident: int, poly: dict, sign: int):
        for e, lin in poly.items():
            _axpy(self.rows.setdefault((ident, e), {}), lin, Fraction(sign))


def _identity_rows(system: _System, k: int, ident, ring: _Ring, shared: _Shared, faces: dict):
    """Rows of identity k; faces: {(k, block index): W} (read from the values otherwise)."""
    cond = ident.condition
    system.add(k, ring.polynomial(cond.p, shared), +1)
    for jb, b in enumerate(ident.blocks):
        g = ring.polynomial(b.g, shared)
        if b.kind == "fixed":
            system.add(k, ring.times(g, _numeric(ring.polynomial(b.value, shared))), -1)
            continue
        g = _numeric(g)
        basis = tuple(ring.exponent(m) for m in b.basis)
        if b.kind == "free":
            cols = {j: system.new_col(float(v)) for j, v in enumerate(b.value)}
            for j, e in enumerate(basis):
                col = {cols[j]: Fraction(1)}
                system.add(k, ring.times({e: col}, g), -1)
            system.blocks.append(_BlockCols(k, b.label, "free", basis, cols, g=g, index=jb))
            continue
        Q = np.asarray(b.value, dtype=float)
        W = faces.get((k, jb)) or _initial_face(Q)
        S0 = _start(W, Q)
        r = len(W[0]) if W else 0
        face_basis = [{} for _ in range(r)]        # c_a = Σ_i W_ia b_i
        for i, e in enumerate(basis):
            for a in range(r):
                if W[i][a]:
                    face_basis[a][e] = {None: W[i][a]}
        cols = {}
        for a in range(r):
            for c in range(a, r):
                col = system.new_col(float(S0[a, c]), 1 if a == c else 2)
                cols[(a, c)] = col
                prod = ring.times(face_basis[a], face_basis[c])
                lifted = {e: {col: lin[None] * (1 if a == c else 2)} for e, lin in prod.items()}
                system.add(k, ring.times(lifted, g), -1)
        system.blocks.append(_BlockCols(k, b.label, "sos", basis, cols, W, g, jb))


def _eliminate(rows: list, rhs: list, priority) -> dict:
    """Sparse exact elimination: a correction d with Σ rows[r][c]·d[c] = rhs[r] for every r,
    nonzero only on pivot columns. Raises InconsistentSystem(r) when row r cannot hold."""
    rows = [dict(r) for r in rows]
    rhs = list(rhs)
    where = {}
    for r, row in enumerate(rows):
        for c in row:
            where.setdefault(c, set()).add(r)
    active = set(range(len(rows)))
    order = []
    while active:
        r = min(active, key=lambda i: len(rows[i]))
        active.discard(r)
        row = rows[r]
        if not row:
            if rhs[r] != 0:
                raise InconsistentSystem(r)
            continue
        big = max(abs(v) for v in row.values())
        c = min((c for c, v in row.items() if abs(v) * 8 >= big),
                key=lambda c: (priority(c), len(where[c])))
        for c2 in row:
            where[c2].discard(r)
        pv = row[c]
        for r2 in list(where[c]):
            row2 = rows[r2]
            f = row2[c] / pv
            for c2, v in row.items():
                s = row2.get(c2, 0) - f * v
                if s:
                    if c2 not in row2:
                        where[c2].add(r2)
                    row2[c2] = s
                else:
                    row2.pop(c2, None)
                    where[c2].discard(r2)
            rhs[r2] -= f * rhs[r]
        order.append((r, c))
    d = {}
    for r, c in reversed(order):
        row = rows[r]
        s = rhs[r] - sum(v * d.get(c2, 0) for c2, v in row.items() if c2 != c)
        d[c] = s / row[c]
    return d


def _correct(rows: list, rhs: list, built) -> dict:
    """An exact d with rows·d = rhs. A *slack* unknown (a Gram or τ entry that occurs in one
    row only, e.g. σ₀'s entries whose product is a standard monomial) takes its row's residual
    the least-norm way, d_c = r·a_c/w_c / Σ a²/w (Peyrl & Parrilo's closed-form projection,
    small denominators); the rows without one are solved first by `_eliminate`."""
    count = {}
    for row in rows:
        for c in row:
            count[c] = count.get(c, 0) + 1
    n_sh = built.n_shared
    slack = {c for c, k in count.items() if k == 1 and c >= n_sh}
    covered = [any(c in slack for c in row) for row in rows]
    hard = [r for r, cov in enumerate(covered) if not cov]
    try:
        d = _eliminate([rows[r] for r in hard], [rhs[r] for r in hard],
                       lambda c: 1 if c < n_sh else 0)
    except InconsistentSystem as exc:
        raise InconsistentSystem(hard[exc.row]) from None
    weight = built.system.weight
    for r, row in enumerate(rows):
        if not covered[r]:
            continue
        rest = rhs[r] - sum(v * d.get(c, 0) for c, v in row.items() if c not in slack)
        free = [(c, v, weight[c - n_sh]) for c, v in row.items() if c in slack]
        lam = rest / sum(v * v / w for _, v, w in free)
        for c, v, w in free:
            d[c] = lam * v / w
    return d


def _final(c, n_shared: int):
    """Final index of a column: shared ones first, then the others (negative while built);
    None (the constant key) stays None."""
    return c if c is None or c >= 0 else n_shared - c - 1


@dataclass
class _Built:
    """The joint exact system for one choice of faces."""
    idents: tuple
    shared: _Shared
    system: _System
    rings: dict
    keys: list                # row → (identity index, exponent) or None (problem equality)
    rows: list                # {final column: Fraction}; key None: the constant
    n_shared: int
    start: np.ndarray
    seconds: dict             # identity index → seconds to build its rows

    def col(self, c: int) -> int:
        return _final(c, self.n_shared)

    def matrix(self):
        ijv = [(i, c, float(v)) for i, row in enumerate(self.rows) for c, v in row.items()
               if c is not None]
        i, j, v = (list(t) for t in zip(*ijv)) if ijv else ([], [], [])
        A = sp.csc_matrix((v, (i, j)), shape=(len(self.rows), len(self.start)))
        return A, -np.array([float(row.get(None, 0)) for row in self.rows])


def _build(idents, env, problem, faces=None, pinned=()) -> _Built:
    shared = _Shared(env)
    system = _System(shared)
    eq_rows = []
    if problem is not None:     # the problem's own unknowns are shared columns too
        eq_rows = [shared.affine(as_expression(h)) for h in problem.equalities]
        for M in problem.psd:
            for e in np.asarray(M, dtype=object).ravel():
                shared.affine(as_expression(e))
        for var, _, _ in problem.bounds:
            shared.column(var)
    for var, value in pinned:   # a shared value held at an exact rational: var − value = 0
        eq_rows.append({shared.column(var): Fraction(1), None: -Fraction(value)})
    rings, seconds = {}, {}
    for k, ident in enumerate(idents):
        if ident.trivial:
            continue
        t = time.perf_counter()
        cond = ident.condition
        rings[k] = _Ring(cond.indeterminates, cond.ideal.pairs if cond.ideal else ())
        _identity_rows(system, k, ident, rings[k], shared, faces or {})
        seconds[k] = time.perf_counter() - t
    n_sh = len(shared.col)
    keys = list(system.rows) + [None] * len(eq_rows)
    rows = [{_final(c, n_sh): v for c, v in lin.items()}
            for lin in list(system.rows.values()) + eq_rows]
    start = np.array([env[shared.vars[c].get_id()] for c in range(n_sh)] + system.start)
    return _Built(tuple(idents), shared, system, rings, keys, rows, n_sh, start, seconds)


def _attempt(built: _Built, x: np.ndarray, bits: int, anchor: dict):
    """Round x after a float (weighted) least-norm correction, then correct exactly; V may
    not leave the trust box around its numeric values `anchor`."""
    A, b = built.matrix()
    if len(built.rows):     # V's coefficients weighted SHARED_WEIGHT: Gram entries move first
        D = np.ones(len(x))
        D[:built.n_shared] = SHARED_WEIGHT
        x = x + least_norm_correction(A @ sp.diags(1 / D), b - A @ x) / D
    u = [_rational(v, bits) for v in x]
    lhs = [{c: v for c, v in row.items() if c is not None} for row in built.rows]
    residual = [-row.get(None, 0) - sum(v * u[c] for c, v in lhs_row.items())
                for row, lhs_row in zip(built.rows, lhs)]
    try:
        d = _correct(lhs, residual, built)
    except InconsistentSystem as exc:
        key = built.keys[exc.row]
        where = (f"{built.idents[key[0]].name!r}, monomial exponent {key[1]}" if key
                 else "the problem's own equalities")
        return None, (f"the exact coefficient-matching system is inconsistent on the chosen "
                      f"faces ({where}): a face was guessed too small or the numeric "
                      f"certificate is not near an exact one")
    for c, v in d.items():
        u[c] += v
    box = _box(built, anchor)
    for c in range(built.n_shared):
        var = built.shared.vars[c]
        v0 = anchor[var.get_id()]
        if abs(float(u[c]) - v0) > 2 * box[c]:   # see SHARED_BOX
            return None, (f"the exact correction moves {var.get_name()} from {v0:.6g} to "
                          f"{float(u[c]):.6g}, beyond the trust box: on these faces the exact "
                          "equations admit no V near the numeric one (faces too small, or "
                          "tight conditions whose float coefficients agree only up to "
                          "rounding)")
    return u, ""


def _box(built: _Built, anchor: dict) -> np.ndarray:
    """The trust box's half-width per shared value: SHARED_BOX·max(|value|, SHARED_FLOOR·the
    largest |value|) — relative to the value itself, so small coefficients stay small, and to
    the shared values' scale, so that scaling V scales the box."""
    values = np.array([abs(anchor[built.shared.vars[c].get_id()])
                       for c in range(built.n_shared)])
    top = float(values.max()) if len(values) else 0.0
    return SHARED_BOX * np.maximum(values, SHARED_FLOOR * top if top > 0 else 1.0)


def _resolve(built: _Built, solver: str, anchor: dict, floors: dict | None = None):
    """Re-solve the system on its faces in floats, the shared values (V) within SHARED_BOX of
    their values in `anchor` ({id: value}).

    floors None: the largest common margin t, every face block S ⪰ t·I (t ≤ 1); returns
    (x, t). Else the sparsest point by the trace heuristic (Fazel, Hindi & Boyd, ACC 2001):
    minimise Σ trace S over the blocks of the records not in `floors` ({record: floor}),
    every block of a record in `floors` kept ⪰ floor·I; returns (x, None). (None, why)
    when the solver fails."""
    from pydrake.solvers import MathematicalProgram
    from .solvers import Status, run_solver
    prog = MathematicalProgram()
    n = len(built.start)
    u = prog.NewContinuousVariables(n, "u")
    t = prog.NewContinuousVariables(1, "t")[0] if floors is None else None
    A, b = built.matrix()
    prog.AddLinearEqualityConstraint(A, b, u)
    trace = 0.0
    for blk in built.system.blocks:
        if blk.kind != "sos" or not blk.cols:
            continue
        r = len(blk.W[0])
        S = np.empty((r, r), dtype=object)
        for (a, c), col in blk.cols.items():
            S[a, c] = S[c, a] = 1.0 * u[built.col(col)]
        if floors is not None and blk.ident not in floors:
            trace = trace + sum(S[a, a] for a in range(r))
        shift = t if floors is None else floors.get(blk.ident, 0.0)
        for a in range(r):
            S[a, a] = S[a, a] - shift
        if r == 1:
            prog.AddLinearConstraint(S[0, 0] >= 0)
        else:
            prog.AddPositiveSemidefiniteConstraint(S)
    box = _box(built, anchor)
    for c in range(built.n_shared):
        v = anchor[built.shared.vars[c].get_id()]
        prog.AddBoundingBoxConstraint(v - box[c], v + box[c], u[c])
    if floors is None:
        prog.AddBoundingBoxConstraint(-np.inf, 1.0, t)
        prog.AddLinearCost(-t)
    else:
        prog.AddLinearCost(trace)
    status, raw, x, _, _ = run_solver(prog, solver, RECENTRE_OPTIONS.get(solver))
    if status not in (Status.SOLVED, Status.INACCURATE):   # only a start: the check is exact
        what = "re-centring" if floors is None else "sparsest-certificate"
        return None, f"the {what} SDP on the faces ended {status.value} ({raw})"
    return x[:n], (float(x[n]) if floors is None else None)


def _lift(built: _Built, x: np.ndarray):
    """Identities and shared values at a float point x of the system (Q = W S Wᵀ)."""
    import dataclasses
    env = dict(built.shared.env)
    env.update({built.shared.vars[c].get_id(): float(x[c]) for c in range(built.n_shared)})
    blocks = {k: iter([b for b in built.system.blocks if b.ident == k]) for k in built.rings}
    idents = []
    for k, ident in enumerate(built.idents):
        if ident.trivial:
            idents.append(ident)
            continue
        new = []
        for b in ident.blocks:
            if b.kind == "fixed":
                new.append(b)
                continue
            blk = next(blocks[k])
            if blk.kind == "free":
                value = np.array([x[built.col(blk.cols[j])] for j in range(len(blk.basis))])
            else:
                value = _lifted(blk, _block_matrix(built, blk, x))
            new.append(dataclasses.replace(b, value=value))
        idents.append(dataclasses.replace(ident, blocks=tuple(new)))
    return tuple(idents), env


def exact_identities(idents, env, problem=None, bits: int = BITS, solver: str = "clarabel",
                     rounds: int = 6, pinned=()) -> ExactReport:
    """Exact certificate of `idents` (sos.check.Identity) whose conditions may hold shared
    decision variables (start values env, {id: value}); problem: the SOSProblem whose own
    equalities, PSD matrices and bounds the shared values must also satisfy; pinned:
    ((Variable, Fraction), ...), shared values held exactly at the given rationals (a
    certificate file's exact V: the proof is then about that V and no other).

    Round 1 rounds the given certificate on faces read from it. When that fails, the program
    is re-solved on the whole bases for the largest common margin t (`_resolve`): t > MARGIN
    gives a strictly feasible point, which is rounded (last round); t ≥ −INFEASIBLE: the
    records that bind t move to their sparsest faces (`_binding`, `_sparsified`) and the next
    round re-centres there; t < −INFEASIBLE: no certificate on these faces near the numeric
    one."""
    t0 = time.perf_counter()
    built = _build(idents, env, problem, pinned=pinned)
    if built.n_shared == 0 and sum(not i.trivial for i in idents) > 1:
        # nothing shared (V fixed): the identities are independent, one failure stays local
        return _independent(idents, env, problem, bits, solver, rounds, t0)
    u, note = _attempt(built, built.start, bits, env)
    records, passed, why = _outcome(built, u, note, problem)
    notes = [] if passed else [f"round 1: {why}"]
    if not passed:              # faces read from a degenerate solution are unreliable
        built = _build(idents, env, problem, _full_faces(idents), pinned)
    for rnd in range(2, rounds + 1):
        if passed:
            break
        stop, t, built, u_next, note = _recentre(built, rnd, problem, solver, bits, env, pinned)
        if stop is not None:
            notes.append(stop)
            break
        u = u_next
        records, passed, why = _outcome(built, u, note, problem)
        repeated = notes[-1].endswith(why)
        notes.append(f"round {rnd} (re-centred, margin {t:.3g}): " +
                     ("passed" if passed else why))
        if t > MARGIN or (repeated and not passed):
            break
    return _report(built, u, records, passed, notes, env, t0)


def _independent(idents, env, problem, bits: int, solver: str, rounds: int,
                 t0: float) -> ExactReport:
    """Each identity searched on its own (nothing shared), the reports joined: one failure
    stays local."""
    parts = [exact_identities((i,), env, problem, bits, solver, rounds) for i in idents]
    return ExactReport(tuple(r for part in parts for r in part.records),
                       all(part.passed for part in parts), time.perf_counter() - t0,
                       sum(part.rows for part in parts), sum(part.unknowns for part in parts),
                       note="; ".join(f"{part.records[0].name}: {part.note}"
                                      for part in parts if part.note))


def _recentre(built: _Built, rnd: int, problem, solver: str, bits: int, anchor: dict,
              pinned):
    """Round `rnd` after a failed rounding: re-solve on the faces of `built` for the largest
    common margin t, and round a strictly feasible point, or first move the binding records
    to their sparsest faces (t ≈ 0). Returns (stop, t, built, u, note): stop the note that
    ends the search (None to go on), else the system rounded in, its exact values u (or
    None) and _attempt's note."""
    x, t = _resolve(built, solver, anchor)
    if x is None:
        return t, None, built, None, ""
    if t > MARGIN:          # a strictly feasible point of these faces: round it
        return (None, t, built, *_attempt(built, x, bits, anchor))
    if t < -INFEASIBLE:
        return (f"round {rnd}: no PSD point on these faces with V within the trust "
                f"box (largest common margin {t:.3g}): a face is too small or the "
                "numeric certificate is not near an exact one"), t, built, None, ""
    # t ≈ 0: the binding records move to their sparsest faces
    floors = _binding(built, x, t)
    y, why = _resolve(built, solver, anchor, floors)
    if y is None:
        return why, t, built, None, ""
    faces, oblique = _sparsified(built, y, floors)
    if faces is None:
        return (f"round {rnd}: margin {t:.3g} ≈ 0 and no basis monomial left to drop: "
                f"{len(oblique)} Gram block(s) have a forced kernel along a combination "
                f"of monomials ({'; '.join(oblique[:4])}{'…' if len(oblique) > 4 else ''}),"
                " whose exact face this implementation does not find"), t, built, None, ""
    idents, env = _lift(built, y)
    built = _build(idents, env, problem, faces, pinned)
    return (None, t, built, *_attempt(built, built.start, bits, anchor))


def _report(built: _Built, u, records, passed: bool, notes: list, anchor: dict,
            t0: float) -> ExactReport:
    """The search's report: the exact shared values and how far they moved from `anchor`."""
    n_sh = built.n_shared
    shared_vals = tuple((built.shared.vars[c].get_name(), u[c]) for c in range(n_sh)) if u \
        else ()
    change = max([0.0] + [abs(float(u[c]) - anchor[built.shared.vars[c].get_id()])
                          for c in range(n_sh)]) if u else 0.0
    return ExactReport(tuple(records), passed, time.perf_counter() - t0, len(built.rows),
                       len(built.start), shared_vals, change,
                       "; ".join(notes))


def _binding(built: _Built, x: np.ndarray, t: float) -> dict:
    """At the re-centred point x (common margin t ≈ 0): {record: floor} for the records that
    do not bind t, floor half their smallest Gram eigenvalue. A record binds when that
    eigenvalue is within BINDING·max(|t|, MARGIN/BINDING) of t: its program has no strictly
    feasible point near the numeric one (a forced kernel)."""
    low = {}
    for blk in built.system.blocks:
        if blk.kind == "sos" and blk.cols:
            lam = float(np.linalg.eigvalsh(_block_matrix(built, blk, x))[0])
            low[blk.ident] = min(low.get(blk.ident, np.inf), lam)
    near = BINDING * max(abs(t), MARGIN / BINDING)
    return {k: lam / 2 for k, lam in low.items() if lam > t + near}


def _sparsified(built: _Built, y: np.ndarray, floors: dict):
    """Faces of the sparsest point y (`_resolve` with floors): each block of a binding record
    drops the basis monomials whose diagonal entry is ≤ SHRINK·max(1, λ_max) there (a forced
    kernel that is a coordinate face, e.g. σ ≡ 0, is one such set; so is any sparser face
    holding a certificate, e.g. constant multipliers). Returns (faces or None when nothing
    shrinks, the binding blocks still singular at y: a kernel along a combination of
    monomials)."""
    faces, changed, oblique = {}, False, []
    for blk in built.system.blocks:
        if blk.kind != "sos":
            continue
        S = _block_matrix(built, blk, y)
        W = blk.W
        if len(S) and blk.ident not in floors:
            floor = SHRINK * max(1.0, float(np.linalg.eigvalsh(S)[-1]))
            W = _refine(blk.W, _lifted(blk, S), floor)
            r = len(W[0]) if W else 0
            changed |= r < len(S)
            if r and np.linalg.eigvalsh(_start(W, _lifted(blk, S)))[0] <= floor:
                oblique.append(f"{built.idents[blk.ident].name}: {blk.label}")
        faces[(blk.ident, blk.index)] = W
    return (faces if changed else None), oblique


def _block_matrix(built: _Built, blk, x) -> np.ndarray:
    r = len(blk.W[0]) if blk.W else 0
    S = np.zeros((r, r))
    for (a, c), col in blk.cols.items():
        S[a, c] = S[c, a] = x[built.col(col)]
    return S


def _lifted(blk, S: np.ndarray) -> np.ndarray:
    """W S Wᵀ in floats."""
    W = np.array([[float(v) for v in row] for row in blk.W]).reshape(len(blk.W), len(S))
    return W @ S @ W.T


def _outcome(built: _Built, u, note, problem):
    """(records, passed, why) of one rounding."""
    records = _records(built, u, note)
    extra = _problem_checks(problem, built.shared, u) if u is not None and problem else []
    passed = u is not None and all(r.passed for r in records) and not extra
    bad = [r for r in records if not r.passed]
    why = note or "; ".join(
        ([f"{len(bad)} condition(s) fail ({', '.join(r.name for r in bad)}), e.g. "
          f"{bad[0].name}: {bad[0].note}"] if bad else []) + extra)
    return records, passed, why


def _records(built: _Built, u, note) -> list:
    out = []
    for k, ident in enumerate(built.idents):
        if ident.trivial:
            out.append(ExactRecord(ident.name, True, None, (), 0, 0.0, str(ident.trivial)))
        elif u is None:
            out.append(ExactRecord(ident.name, False, None, (), 0, built.seconds[k], note))
        else:
            out.append(_verify(k, ident, built, u))
    return out


def _verify(k, ident, built: _Built, u) -> ExactRecord:
    """Re-expand identity k with the exact values (full Gram matrices Q = W S Wᵀ over the
    original bases) and test every Gram matrix by exact LDLᵀ."""
    t = time.perf_counter()
    ring, shared, fix = built.rings[k], built.shared, built.col
    value = {c: u[c] for c in range(built.n_shared)}
    total = ring.polynomial(ident.condition.p, shared)
    residual = _evaluate(total, value)
    faces, pivots, bits, bad, blocks = [], [], 0, [], []
    for blk in (b for b in built.system.blocks if b.ident == k):
        monomials = ident.blocks[blk.index].basis
        if blk.kind == "free":
            coeffs = {j: u[fix(c)] for j, c in blk.cols.items()}
            bits = max([bits] + [v.denominator.bit_length() for v in coeffs.values()])
            for j, e in enumerate(blk.basis):
                _sub(residual, ring.times(_monomial_poly(e), blk.g), coeffs[j])
            blocks.append(ExactBlock(blk.label, "free", monomials,
                                     tuple(coeffs[j] for j in range(len(blk.basis)))))
            continue
        r = len(blk.W[0]) if blk.W else 0
        S = [[Fraction(0)] * r for _ in range(r)]
        for (a, c), col in blk.cols.items():
            S[a][c] = S[c][a] = u[fix(col)]
        N = len(blk.basis)
        WS = [[sum(blk.W[i][a] * S[a][c] for a in range(r) if blk.W[i][a]) for c in range(r)]
              for i in range(N)]
        Q = [[sum(WS[i][c] * blk.W[j][c] for c in range(r) if blk.W[j][c]) for j in range(N)]
             for i in range(N)]
        bits = max([bits] + [v.denominator.bit_length() for row in Q for v in row])
        for i in range(N):
            for j in range(i, N):
                if Q[i][j]:
                    prod = ring.times(_monomial_poly(tuple(x + y for x, y in zip(
                        blk.basis[i], blk.basis[j]))), blk.g)
                    _sub(residual, prod, Q[i][j] * (1 if i == j else 2))
        piv = ldl_pivots(Q)
        faces.append((blk.label, N, r))
        blocks.append(ExactBlock(blk.label, "sos", monomials, tuple(map(tuple, Q))))
        if piv is None:
            bad.append(f"{blk.label}: the exact Gram matrix is not PSD (face rank {r} of {N})")
        else:
            pivots += [p for p in piv if p > 0]
    for b in ident.blocks:
        if b.kind == "fixed":
            if b.label not in ident.condition.eq_labels:
                bad.append(f"the fixed multiplier of {b.label} is not proved SOS here")
            fixed = _evaluate(ring.times(ring.polynomial(b.g, shared),
                                         _numeric(ring.polynomial(b.value, shared))), value)
            for e, c in fixed.items():
                residual[e] = residual.get(e, 0) - c
    nonzero = [e for e, c in residual.items() if c != 0]
    if nonzero:
        bad.append(f"the exact identity has {len(nonzero)} nonzero coefficients "
                   f"(e.g. at exponent {nonzero[0]})")
    return ExactRecord(ident.name, not bad, min(pivots) if pivots else None, tuple(faces),
                       bits, built.seconds[k] + time.perf_counter() - t, "; ".join(bad),
                       tuple(blocks))


def _evaluate(poly: dict, value: dict) -> dict:
    """A polynomial with affine coefficients at exact shared values: {exponent: Fraction}."""
    out = {}
    for e, lin in poly.items():
        s = sum((v * (value[c] if c is not None else 1) for c, v in lin.items()), Fraction(0))
        if s:
            out[e] = s
    return out


def _sub(residual: dict, numeric_poly: dict, f: Fraction):
    for e, lin in numeric_poly.items():
        residual[e] = residual.get(e, 0) - f * lin[None]


def _problem_checks(problem, shared, u) -> list:
    """The problem's own PSD matrices and bounds at the exact shared values."""
    value = lambda e: sum((v * (u[c] if c is not None else 1)
                           for c, v in shared.affine(e).items()), Fraction(0))
    out = []
    for M in problem.psd:
        M = np.asarray(M, dtype=object)
        Q = [[value(as_expression(M[i, j])) for j in range(M.shape[1])] for i in range(M.shape[0])]
        if ldl_pivots(Q) is None:
            out.append("a PSD matrix of the problem is not PSD at the exact values")
    for var, lo, hi in problem.bounds:
        x = value(as_expression(var))
        if x < Fraction(lo) or x > Fraction(hi):
            out.append(f"{var.get_name()} = {float(x)} is outside its bounds [{lo}, {hi}]")
    return out


def verify_exact(idents, pinned, certificate: dict) -> ExactReport:
    """Check a recorded exact certificate, with no rounding and no solver: every identity's
    p — its shared Variables at the exact values `pinned` ((Variable, Fraction), ...) —
    minus Σ (its ExactBlocks × their constraints) must vanish in ℚ (mod the circle ideal),
    and every Gram matrix must pass exact LDLᵀ. certificate: {condition name: (ExactBlock,
    ...)}, each block's constraint found in the identity's condition by its label (σ₀: 1).
    A trivial identity with p ≡ 0 (`trivial.Case.ZERO`) must stay ≡ 0 at these values."""
    t0 = time.perf_counter()
    shared = _Shared({})
    value = {shared.column(var): Fraction(v) for var, v in pinned}
    records = [_verify_recorded(ident, shared, value, certificate.get(ident.name))
               for ident in idents]
    return ExactReport(tuple(records), all(r.passed for r in records),
                       time.perf_counter() - t0, 0, 0,
                       tuple((var.get_name(), Fraction(v)) for var, v in pinned))


def _verify_recorded(ident, shared: _Shared, value: dict, blocks) -> ExactRecord:
    t = time.perf_counter()
    if ident.trivial and ident.trivial.case is not Case.ZERO:
        return ExactRecord(ident.name, True, None, (), 0, 0.0, str(ident.trivial))
    cond = ident.condition
    ring = _Ring(cond.indeterminates, cond.ideal.pairs if cond.ideal else ())
    p = ring.polynomial(cond.p, shared)
    if any(k not in value for lin in p.values() for k in lin if k is not None):
        return ExactRecord(ident.name, False, None, (), 0, 0.0,
                           "p holds decision variables the exact V does not fix")
    polys = _evaluate(p, value)
    targets = {"σ₀": Polynomial(1.0), **dict(zip(cond.labels, cond.inequalities))}
    eq_targets = dict(zip(cond.eq_labels, cond.equalities))
    residual, bad, pivots, faces, bits = dict(polys), [], [], [], 0
    for b in blocks or ():
        g_poly = (targets if b.kind == "sos" else eq_targets).get(b.label)
        if g_poly is None or b.kind not in ("sos", "free"):
            bad.append(f"a recorded block {b.label!r} ({b.kind}) multiplies no constraint")
            continue
        g = _numeric(ring.polynomial(g_poly, shared))
        basis = [ring.exponent(m) for m in b.basis]
        if b.kind == "free":
            for e, c in zip(basis, b.value):
                _sub(residual, ring.times(_monomial_poly(e), g), Fraction(c))
            continue
        Q = [[Fraction(v) for v in row] for row in b.value]
        bits = max([bits] + [v.denominator.bit_length() for row in Q for v in row])
        for i in range(len(basis)):
            for j in range(i, len(basis)):
                if Q[i][j]:
                    prod = ring.times(_monomial_poly(tuple(x + y for x, y in zip(
                        basis[i], basis[j]))), g)
                    _sub(residual, prod, Q[i][j] * (1 if i == j else 2))
        piv = ldl_pivots(Q)
        faces.append((b.label, len(basis), len(basis)))
        if piv is None or any(Q[i][j] != Q[j][i] for i in range(len(Q)) for j in range(i)):
            bad.append(f"{b.label}: the recorded Gram matrix is not symmetric PSD")
        else:
            pivots += [p for p in piv if p > 0]
    nonzero = [e for e, c in residual.items() if c != 0]
    if nonzero:
        bad.append(f"the exact identity has {len(nonzero)} nonzero coefficients "
                   f"(e.g. at exponent {nonzero[0]})")
    return ExactRecord(ident.name, not bad, min(pivots) if pivots else None, tuple(faces),
                       bits, time.perf_counter() - t, "; ".join(bad), tuple(blocks or ()))


def exact_certificate(solved, bits: int = BITS) -> ExactReport:
    """Exact certificate of a solved program: `solved` is a sos Solution, or anything with a
    `.solution` (an analysis Result)."""
    solution = getattr(solved, "solution", solved)
    if solution is None or not solution.has_values:
        raise ValueError("exact_certificate needs a solved program with values; this result "
                         "has none (the solver failed)")
    idents, env = identities(solution)
    return exact_identities(idents, env, solution.program.problem, bits)
