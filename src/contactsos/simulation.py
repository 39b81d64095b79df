"""Simulation of a `ContactSystem`: a rigid-contact time stepper and Routh's impact law (§II).

Time stepping (`simulate`, `simulate_many`) uses the Stewart–Trinkle velocity-level LCP. Per
step of length h, with W = H⁻¹ and the free velocity v* = v + h W (B u − C), over the contacts
that the motion closes (φ_i + h J_i v* ≤ 0, enlarged until no other contact would close):

    v⁺ = v* + W Σ_i (J_iᵀ Λ_N,i + D_i β_i),        q⁺ = q + h v⁺,
    0 ≤ Λ_N,i ⊥ J_i v⁺ + φ_i / h ≥ 0     non-penetration; an impact is inelastic,
    0 ≤ β_i   ⊥ D_iᵀ v⁺ + e γ_i  ≥ 0     friction along the cone edges D_i (maximal dissipation),
    0 ≤ γ_i   ⊥ μ_i Λ_N,i − eᵀ β_i ≥ 0   the Coulomb cone; γ_i is the slip speed.

Λ are impulses (force × h), the discrete form of eq. (5) and the friction law of §II-B.
D_i = J_f,iᵀ [1, −1] for a planar contact (the exact cone), none for a frictionless one.
A 3D contact (Contact.dim == 2) gets an inscribed pyramid of N = `CONE_EDGES` = 8 edges
J_f,iᵀ [cos θ_k; sin θ_k], θ_k = θ₀ + 2πk/N, turned each step so that its first edge opposes
the contact's slip J_f,i v⁺: the LCP is solved from the slip of v*, and again from the slip
of the result while that moved (≤ `ALIGN_ITERATIONS` solves; one for a point mass). A
sliding contact so gets the exact Coulomb force −μ Λ_N ŝ (maximal dissipation over the exact
disk), keeping its slip direction; a sticking one the pyramid, with an edge against the
slip of v* (for a point mass exactly the needed direction, so it sticks up to μ; in general
at least cos(π/8) ≈ 0.92 of μ Λ_N is available). The LCP matrix is copositive-
plus, so Lemke's algorithm (`lemke`, lexicographic ratio test against cycling on the
degenerate sticking/resting LCPs) finds a solution. Each step first tries the support of the
trajectory's previous solution for the same closed contacts (one linear solve, accepted when
it satisfies the LCP), so Lemke runs only when a contact mode changes. A contact penetrating
by −φ is pushed out within one step (φ/h); the examples' gaps are convex along the motion,
so their linearised non-penetration errs on the side of separation and injects no energy.

The stepper is vectorised over a batch of trajectories (`simulate_many`): states grouped by
their closed contacts and guessed supports share one batched assembly and linear solve.

Why this and not Anitescu's convex relaxation (a QP with (J_i + μ_i d_kᵀ) v⁺ ≥ −φ_i/h per
cone edge, whose dual LCP `lemke` also solves): the relaxation gives a sliding contact the
normal velocity μ·slip, so it lifts off, while the LCP keeps it on the ground (the comparison
of both steppers: docs/benchmarks.md). A sliding foot that hovers would change the contact
mode the stability analysis is about, so the exact complementarity wins. (Drake's discrete
SAP solver is such a convex relaxation: landing while sliding, it hops; docs/simulation.md.)

`routh_impact` resolves one impact by Routh's method (eqs. 6–8), independent of the stepper.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from enum import Enum
from collections.abc import Callable

import numpy as np
from pydrake.symbolic import ExpressionKind

from .errors import ModelError
from .model import ContactSystem
from .poly import as_expression, is_constant

__all__ = ["CONE_EDGES", "ALIGN_ITERATIONS", "StopReason", "Trajectory", "ImpactPath",
           "simulate", "simulate_many", "compiled", "CompiledModel", "routh_impact", "lemke",
           "compile_function"]

CONE_EDGES = 8
"""Edges of the inscribed polyhedral friction cone of a 3D contact (Contact.dim == 2)."""
ALIGN_ITERATIONS = 4
"""Most LCP solves per step that turn the 3D cones to the slip (module docstring)."""

# --------------------------------------------------------------- expression compiler
_K = ExpressionKind
_CALLS = {_K.Sin: "sin", _K.Cos: "cos", _K.Tan: "tan", _K.Asin: "arcsin", _K.Acos: "arccos",
          _K.Atan: "arctan", _K.Atan2: "arctan2", _K.Sinh: "sinh", _K.Cosh: "cosh",
          _K.Tanh: "tanh", _K.Exp: "exp", _K.Log: "log", _K.Sqrt: "sqrt", _K.Abs: "abs",
          _K.Ceil: "ceil", _K.Floor: "floor", _K.Min: "minimum", _K.Max: "maximum",
          _K.Pow: "power"}
_NAMESPACE = {name: getattr(np, name) for name in _CALLS.values()}


class _Emitter:
    """Straight-line Python source for a DAG of Expressions, one local per distinct node."""

    def __init__(self, names: dict[int, str], what: str):
        self.names, self.what = names, what
        self.lines: list[str] = []
        self.memo: dict[str, str] = {}

    def __call__(self, e) -> str:
        if isinstance(e, float):
            return f"({e!r})"
        kind = e.get_kind()
        if kind == _K.Constant:
            return f"({e.Evaluate()!r})"
        _, args = e.Unapply()
        if kind == _K.Var:
            name = self.names.get(args[0].get_id())
            if name is None:
                raise ModelError(f"{self.what} depends on {args[0]}, which is neither in q "
                                 "nor in v: substitute parameters by numbers.")
            return name
        if kind in (_K.Add, _K.Mul):     # args: a constant (dropped if 0 or 1), then terms
            unit = 0.0 if kind == _K.Add else 1.0
            terms = [self(a) for a in args if not (isinstance(a, float) and a == unit)]
            code = (" + " if kind == _K.Add else " * ").join(terms)
        elif kind == _K.Div:
            code = f"{self(args[0])} / {self(args[1])}"
        elif kind == _K.Pow and args[1].get_kind() == _K.Constant \
                and float(args[1].Evaluate()).is_integer():
            code = f"{self(args[0])} ** {int(args[1].Evaluate())}"
        elif kind in _CALLS:
            code = f"{_CALLS[kind]}({', '.join(self(a) for a in args)})"
        else:
            raise ModelError(f"{self.what}: cannot compile the term '{e}' ({kind.name}); "
                             "use arithmetic and elementary functions only.")
        if code not in self.memo:      # the code names its operands: a structural key
            self.memo[code] = f"t{len(self.lines)}"
            self.lines.append(f"    {self.memo[code]} = {code}")
        return self.memo[code]


def _compile(system: ContactSystem, exprs, what: str) -> Callable:
    """Expressions in (q, v) → f(Q, V) -> (len(exprs), B) array for B states (rows of Q,
    V), as generated numpy code (non-finite values where a function is undefined)."""
    names = {x.get_id(): f"q{i}" for i, x in enumerate(system.q)}
    names |= {x.get_id(): f"v{i}" for i, x in enumerate(system.v)}
    emit = _Emitter(names, what)
    outs = [emit(as_expression(e)) for e in exprs]
    qs = ", ".join(f"q{i}" for i in range(system.n))
    vs = ", ".join(f"v{i}" for i in range(system.n))
    src = "\n".join(["def f(Q, V, out):", f"    {qs}, = Q.T", f"    {vs}, = V.T",
                     *emit.lines, *(f"    out[{i}] = {o}" for i, o in enumerate(outs))])
    namespace = dict(_NAMESPACE)
    exec(compile(src, f"<contactsos {what}>", "exec"), namespace)
    f, count = namespace["f"], len(outs)

    def call(Q, V):
        out = np.empty((count, Q.shape[0]))
        with np.errstate(all="ignore"):
            f(Q, V, out)
        return out

    return call


def compile_function(system: ContactSystem, exprs) -> Callable:
    """Compile an array of Expressions in the system's q, v into f(q, v) -> ndarray of the
    same shape; q, v may be 2-D (one state per row: a leading axis in the result) and v
    defaults to zero."""
    arr = np.asarray(exprs, dtype=object)
    f, shape = _compile(system, arr.ravel(), "expression"), arr.shape   # no symbols kept

    def call(q, v=None):
        q = np.asarray(q, dtype=float)
        v = np.zeros_like(q) if v is None else np.asarray(v, dtype=float)
        out = f(np.atleast_2d(q), np.atleast_2d(v)).T.reshape(-1, *shape)
        return out if q.ndim == 2 else out[0]

    return call


class CompiledModel:
    """A ContactSystem compiled once: H, C, B at states (q, v) and φ, J, J_f at q, as arrays
    with a leading batch axis. Generated numpy code and numbers only, so it pickles:
    `simulate_many` runs it on Dask workers that never see the symbolic model."""

    def __init__(self, system: ContactSystem):
        self.name, self.contact_names = system.name, tuple(system.contact_names)
        self.n, self.m, self.k = system.n, len(system.contacts), len(system.u)
        self.dims = [c.dim for c in system.contacts]
        self.mu = np.array([c.mu for c in system.contacts], dtype=float)
        self.frictional = [d > 0 and mu > 0 for d, mu in zip(self.dims, self.mu)]
        self._dyn = _compile(system, [*system.H.ravel(), *system.C, *system.B.ravel()],
                             "the dynamics H, C, B")
        jf = [e for Jf in system.J_f for e in Jf.ravel()]
        self._geo = _compile(system, [*(c.phi for c in system.contacts),
                                      *(e for J in system.J for e in J), *jf],
                             "the contacts φ, J, J_f")
        self.W = None           # H⁻¹ once when H does not depend on q
        if all(is_constant(h) for h in system.H.ravel()):
            zero = np.zeros((1, self.n))
            self.W = np.linalg.inv(self.dynamics(zero, zero)[0][0])

    def dynamics(self, Q, V):
        n, k, b = self.n, self.k, Q.shape[0]
        a = self._dyn(Q, V)
        return (a[:n * n].T.reshape(b, n, n), a[n * n:n * n + n].T,
                a[n * n + n:].T.reshape(b, n, k))

    def contacts(self, Q, V):
        n, m, b = self.n, self.m, Q.shape[0]
        a = self._geo(Q, V)
        Jf, start = [], m + m * n
        for d in self.dims:
            Jf.append(a[start:start + d * n].T.reshape(b, d, n))
            start += d * n
        return a[:m].T, a[m:m + m * n].T.reshape(b, m, n), Jf

    def inverse_inertia(self, H):
        """W = H⁻¹ per state, and a mask of the states whose H is singular or non-finite."""
        if self.W is not None:
            return np.broadcast_to(self.W, H.shape), np.zeros(len(H), dtype=bool)
        bad = ~np.isfinite(H).all(axis=(1, 2))
        H = np.where(bad[:, None, None], np.eye(self.n), H)
        try:
            return np.linalg.inv(H), bad
        except np.linalg.LinAlgError:     # some H singular: invert state by state
            W = np.empty_like(H)
            for r, Hr in enumerate(H):
                try:
                    W[r] = np.linalg.inv(Hr)
                except np.linalg.LinAlgError:
                    W[r], bad[r] = np.eye(self.n), True
            return W, bad

    def state(self, q, v):
        """H, φ, J, J_f at one state (no batch axis)."""
        Q, V = q[None, :], v[None, :]
        phi, J, Jf = self.contacts(Q, V)
        return self.dynamics(Q, V)[0][0], phi[0], J[0], [x[0] for x in Jf]


_MODELS: "weakref.WeakKeyDictionary[ContactSystem, CompiledModel]" = \
    weakref.WeakKeyDictionary()


def compiled(system: ContactSystem | CompiledModel) -> CompiledModel:
    """The system's CompiledModel, built once per system (a CompiledModel is its own)."""
    if isinstance(system, CompiledModel):
        return system
    if not isinstance(system, ContactSystem):
        raise ModelError(f"expected a ContactSystem, got {type(system).__name__}")
    if system not in _MODELS:
        _MODELS[system] = CompiledModel(system)
    return _MODELS[system]


# ------------------------------------------------------------------------ LCP solver
def lemke(M, q, max_pivots: int | None = None, cover=None) -> np.ndarray | None:
    """Solve the LCP w = M z + q ≥ 0, z ≥ 0, zᵀw = 0 by Lemke's algorithm (covering vector
    `cover` > 0, default e = 1; lexicographic ratio test). Returns z, or None on ray
    termination, when `max_pivots` (default 50·(len(q) + 1)) is exceeded or when round-off
    left w < 0."""
    M, q = np.asarray(M, dtype=float), np.asarray(q, dtype=float)
    n = q.size
    if np.all(q >= 0):
        return np.zeros(n)
    if not (np.isfinite(M).all() and np.isfinite(q).all()):
        return None
    d = np.ones(n) if cover is None else np.asarray(cover, dtype=float)
    # rows: basic variables; columns: w (0..n−1), z (n..2n−1), z₀ (2n), right-hand side.
    T = np.hstack([np.eye(n), -M, -d[:, None], q[:, None]])
    basis = np.arange(n)
    tol = 1e-12 * max(1.0, np.abs(M).max())
    row, entering = int(np.argmin(q / d)), 2 * n
    for _ in range(max_pivots or 50 * (n + 1)):
        T[row] /= T[row, entering]
        col = T[:, entering].copy()
        col[row] = 0.0
        T -= np.outer(col, T[row])
        leaving, basis[row] = basis[row], entering
        if leaving == 2 * n:
            z = np.zeros(n)
            zrows = (basis >= n) & (basis < 2 * n)
            z[basis[zrows] - n] = np.maximum(T[zrows, -1], 0.0)
            return z if _solves(M[None], q[None], z[None])[0] else None
        entering = leaving + n if leaving < n else leaving - n
        row = _ratio_test(T, entering, basis, n, tol)
        if row is None:
            return None
    return None


def _solves(M, q, z) -> np.ndarray:
    """Per batch row: z (≥ 0, given) leaves w = M z + q ≥ 0 up to round-off."""
    scale = np.abs(M).max(axis=(1, 2)) * z.max(axis=1, initial=0.0)
    residual = 1e-9 * (1.0 + np.abs(q).max(axis=1) + scale)
    return (np.einsum("bij,bj->bi", M, z) + q).min(axis=1) >= -residual


def _ratio_test(T, c, basis, n, tol) -> int | None:
    """Leaving row for entering column c: minimum ratio, ties broken by z₀ leaving first,
    then lexicographically over the rows of B⁻¹ (columns 0..n−1)."""
    rows = np.flatnonzero(T[:, c] > tol)
    if rows.size == 0:
        return None
    ratios = T[rows, -1] / T[rows, c]
    rows = rows[ratios <= ratios.min() + 1e-12 * (1.0 + abs(ratios.min()))]
    if rows.size > 1 and np.any(basis[rows] == 2 * n):
        return int(rows[basis[rows] == 2 * n][0])
    for j in range(n):
        if rows.size == 1:
            break
        vals = T[rows, j] / T[rows, c]
        rows = rows[vals <= vals.min() + 1e-12 * (1.0 + abs(vals.min()))]
    return int(rows[0])


def _groups(mask: np.ndarray):
    """Rows of a boolean matrix grouped by pattern: yields (pattern, row indices)."""
    if len(mask) == 1:
        yield mask[0], np.zeros(1, dtype=int)
        return
    if mask.shape[1] <= 62:                       # a pattern as the bits of an integer
        keys = mask.astype(np.int64) @ (np.int64(1) << np.arange(mask.shape[1]))
    else:
        keys = np.unique(mask, axis=0, return_inverse=True)[1].ravel()
    _, first, inverse, counts = np.unique(keys, return_index=True, return_inverse=True,
                                          return_counts=True)
    rows = np.split(np.argsort(inverse, kind="stable"), np.cumsum(counts)[:-1])
    for f, members in zip(first, rows):
        yield mask[f], members


RETRIES = 8    # random covering vectors tried on an LCP that Lemke with e = 1 did not solve


def _batch_lcp(M, q, guess):
    """Solve the LCPs (M[b], q[b]) of one structure. Each row first tries its guessed
    support S (z_S = −M_SS⁻¹ q_S, z = 0 elsewhere, taken when z_S ≥ 0 and w ≥ 0: zᵀw = 0
    holds by construction), rows sharing S in one batched solve; the others run `lemke`.
    Returns z (NaN rows: unsolved) and the supports, the guesses for the next step."""
    z = np.full(q.shape, np.nan)
    done = np.zeros(len(q), dtype=bool)
    for S, rows in _groups(guess):
        cand = np.zeros((len(rows), q.shape[1]))
        if S.any():
            try:
                cand[:, S] = np.linalg.solve(M[rows][:, S][:, :, S],
                                             -q[rows][:, S, None])[:, :, 0]
            except np.linalg.LinAlgError:
                continue
        good = (cand >= 0).all(axis=1) & _solves(M[rows], q[rows], cand)
        z[rows[good]], done[rows[good]] = cand[good], True
    for r in np.flatnonzero(~done):
        zr = lemke(M[r], q[r])
        rng = np.random.default_rng(r)
        for _ in range(RETRIES if zr is None else 0):
            # a degenerate LCP (three feet closed, 24 pyramid edges) can end Lemke on a ray
            # by round-off; any covering vector d > 0 is as valid as e and takes another
            # pivoting path (the solution is checked in `lemke`)
            zr = lemke(M[r], q[r], cover=rng.uniform(0.5, 1.5, len(q[r])))
            if zr is not None:
                break
        if zr is not None:
            z[r], done[r] = zr, True
    support = np.zeros(q.shape, dtype=bool)
    support[done] = z[done] > 1e-12 * (1.0 + z[done].max(axis=1, keepdims=True))
    return z, support


# --------------------------------------------------------------------- time stepping
class StopReason(Enum):
    """Why a simulation stopped."""
    HORIZON = "horizon"            # reached the final time T
    AT_REST = "at_rest"            # v stayed within rest_tol of 0 over a step: a fixed point
    LEFT_REGION = "left_region"    # stop_region(q, v) returned False
    CHATTER = "chatter"            # the active contact set switched at half the recent steps
    STEP_FAILED = "step_failed"    # LCP unsolved, singular H or a non-finite state


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated trajectory in the system's own coordinates.

    t, q, v:   K+1 samples (rows), t[0] = 0.
    impulses:  K×m×3: per step and contact the normal impulse Λ_N and the tangential impulse
               Λ_T in J_f coordinates (zero-padded to 2 entries); force ≈ impulse / dt.
    active:    K×m: the contact carried a normal impulse during the step.
    """
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    impulses: np.ndarray
    active: np.ndarray
    contact_names: tuple[str, ...]
    status: StopReason
    message: str


def _cone_edges(dim: int, edges: int, slips: np.ndarray) -> np.ndarray:
    """Directions (b × dim × e) spanning the tangent plane per slip (rows of `slips`): ±1
    planar; in 3D an inscribed e-gon whose first edge opposes the slip (for no slip: along
    the first tangent axis)."""
    if dim == 1:
        return np.broadcast_to(np.array([[1.0, -1.0]]), (len(slips), 1, 2))
    moving = np.any(slips != 0, axis=1)
    start = np.where(moving, np.arctan2(-slips[:, 1], -slips[:, 0]), 0.0)
    angles = start[:, None] + 2 * np.pi * np.arange(edges) / edges
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _opposes(edge, slip, tol) -> np.ndarray:
    """Per row: the edge points against the slip (within 1e-12 in cosine), or no slip."""
    speed = np.linalg.norm(slip, axis=1)
    return (speed <= tol) | (np.einsum("bd,bd->b", edge, slip) <= -(1 - 1e-12) * speed)


class _Stepper:
    """One Stewart–Trinkle step (module docstring) for a batch of `size` trajectories of a
    compiled model. Remembers each trajectory's LCP support per closed-contact set as its
    next guess (a contact mode persists over most steps)."""

    def __init__(self, model: CompiledModel, dt: float, cone_edges: int, size: int):
        self.model, self.dt, self.cone_edges, self.size = model, dt, cone_edges, size
        self.support: dict[tuple, np.ndarray] = {}

    def __call__(self, q, v, u, ids):
        """Step the states (rows; `ids`: their trajectories). Returns q⁺, v⁺, the impulses
        and a mask of the rows whose step failed, with a reason per failed row."""
        model, dt = self.model, self.dt
        H, C, B = model.dynamics(q, v)
        W, failed = model.inverse_inertia(H)
        tau = -C if u is None else np.einsum("bij,bj->bi", B, u) - C
        phi, J, Jf = model.contacts(q, v)
        vstar = v + dt * np.einsum("bij,bj->bi", W, tau)
        failed |= ~(np.isfinite(vstar).all(axis=1) & np.isfinite(phi).all(axis=1))
        why = {r: "singular H, or a non-finite free velocity (H, C, B u) or gap φ"
               for r in np.flatnonzero(failed)}
        closed = (phi + dt * np.einsum("bij,bj->bi", J, vstar) <= 0) & ~failed[:, None]
        v_next, impulses = vstar.copy(), np.zeros((len(q), model.m, 3))
        todo = closed.any(axis=1)
        while todo.any():
            for pattern, rows in _groups(closed[todo]):
                rows = np.flatnonzero(todo)[rows]
                c = tuple(np.flatnonzero(pattern))
                vn, imp, ok = self._aligned(rows, c, W, vstar, phi, J, Jf, ids)
                v_next[rows], impulses[rows] = vn, imp
                for r in rows[~ok]:
                    why[r] = (f"Lemke's algorithm found no solution of the contact LCP "
                              f"(closed contacts {list(c)}); try a smaller dt")
                failed[rows[~ok]] = True
            opened = (phi + dt * np.einsum("bij,bj->bi", J, v_next) < 0) & ~closed
            opened &= ~failed[:, None]
            todo = opened.any(axis=1)
            closed |= opened
        q_next = q + dt * v_next
        bad = ~(np.isfinite(q_next).all(axis=1) & np.isfinite(v_next).all(axis=1)) & ~failed
        why.update({r: "the state became non-finite" for r in np.flatnonzero(bad)})
        return q_next, v_next, impulses, failed | bad, why

    def _aligned(self, rows, c, W, vstar, phi, J, Jf, ids):
        """The LCPs of the rows sharing the closed set c, each 3D cone turned so that an edge
        opposes the slip of v⁺: a fixed-point iteration from the slip of v*, at most
        ALIGN_ITERATIONS solves. Returns v⁺, the impulses and a mask of solved rows."""
        model = self.model
        fr = [i for i in c if model.frictional[i]]
        spatial = [i for i in fr if model.dims[i] == 2]
        slips = {i: np.einsum("bdn,bn->bd", Jf[i][rows], vstar[rows]) for i in fr}
        v_next = np.empty((len(rows), model.n))
        impulses = np.empty((len(rows), model.m, 3))
        ok = np.ones(len(rows), dtype=bool)
        tol = 1e-12 * (1.0 + np.abs(vstar[rows]).max(axis=1))
        pending = np.arange(len(rows))
        for _ in range(ALIGN_ITERATIONS):
            sel = rows[pending]
            edges = {i: _cone_edges(model.dims[i], self.cone_edges, slips[i][pending])
                     for i in fr}
            v_next[pending], impulses[pending], ok[pending] = self._solve(
                sel, c, edges, W, vstar, phi, J, Jf, ids)
            aligned = ~ok[pending]
            for i in spatial:
                s = np.einsum("bdn,bn->bd", Jf[i][sel], v_next[pending])
                aligned |= _opposes(edges[i][:, :, 0], s, tol[pending])
                slips[i][pending] = s
            pending = pending[~aligned] if spatial else pending[:0]
            if not pending.size:
                break
        return v_next, impulses, ok

    def _solve(self, rows, c, edges, W, vstar, phi, J, Jf, ids):
        """The LCPs over the closed contacts c (friction along `edges`, by contact) for the
        given rows; returns v⁺, the impulses and a mask of solved rows."""
        model, b = self.model, len(rows)
        cl = list(c)
        D = [np.einsum("bdn,bde->bne", Jf[i][rows], E) for i, E in edges.items()]
        G = np.concatenate([J[rows][:, cl, :].transpose(0, 2, 1), *D], axis=2)
        WG = W[rows] @ G
        a, p, f = len(cl), G.shape[2], len(D)
        M = np.zeros((b, p + f, p + f))
        M[:, :p, :p] = G.transpose(0, 2, 1) @ WG
        start = a
        for j, (i, Di) in enumerate(zip(edges, D)):
            e = Di.shape[2]
            M[:, start:start + e, p + j] = 1.0
            M[:, p + j, start:start + e] = -1.0
            M[:, p + j, cl.index(i)] = model.mu[i]
            start += e
        qv = np.zeros((b, p + f))
        qv[:, :p] = np.einsum("bnp,bn->bp", G, vstar[rows])
        qv[:, :a] += phi[rows][:, cl] / self.dt
        table = self.support.setdefault(c, np.zeros((self.size, p + f), dtype=bool))
        z, table[ids[rows]] = _batch_lcp(M, qv, table[ids[rows]])
        ok = ~np.isnan(z).any(axis=1)
        z[~ok] = 0.0
        impulses = np.zeros((b, model.m, 3))
        impulses[:, cl, 0] = z[:, :a]
        start = a
        for i, E in edges.items():
            e = E.shape[2]
            tangential = np.einsum("bde,be->bd", E, z[:, start:start + e])
            impulses[:, i, 1:1 + tangential.shape[1]] = tangential
            start += e
        return vstar[rows] + np.einsum("bnp,bp->bn", WG, z[:, :p]), impulses, ok


def simulate(system: ContactSystem, q0, v0, T: float, dt: float = 1e-3,
             controller: Callable | None = None, stop_region: Callable | None = None, *,
             cone_edges: int = CONE_EDGES, chatter_window: int | None = 100,
             rest_tol: float | None = None, progress: Callable | None = None) -> Trajectory:
    """Simulate from (q0, v0) (dicts keyed by the system's Variables, or arrays) for
    round(T/dt) steps of the Stewart–Trinkle stepper (module docstring).

    controller:     u = controller(q, v), entering as B(q) u (eq. 5 with inputs).
    stop_region:    stop with LEFT_REGION at the first sample where stop_region(q, v) is False.
    chatter_window: stop with CHATTER when the active contact set changed at ≥ half of the
                    last `chatter_window` steps (None: never).
    rest_tol:       stop with AT_REST once |v| ≤ rest_tol (every entry) before and after a
                    step: (q, 0) ↦ (q, 0) is then a fixed point of the time-invariant step
                    map (up to rest_tol), which the rest of the horizon would repeat.
    progress:       called as progress(step, steps) about every 5 % of the steps.
    Raises ModelError for bad input (wrong sizes, a penetrating q0, dt ≤ 0, a controller
    without inputs or returning the wrong size). Speed: benchmarks/simulate_bench.py."""
    q, v = system.as_state(q0, v0)
    return simulate_many(system, q[None], v[None], T, dt, controller, stop_region,
                         cone_edges=cone_edges, chatter_window=chatter_window,
                         rest_tol=rest_tol, progress=progress)[0]


def simulate_many(system: ContactSystem | CompiledModel, Q0, V0, T: float, dt: float = 1e-3,
                  controller: Callable | None = None, stop_region: Callable | None = None, *,
                  cone_edges: int = CONE_EDGES, chatter_window: int | None = 100,
                  rest_tol: float | None = None, progress: Callable | None = None
                  ) -> list[Trajectory]:
    """`simulate` for a batch: initial states are the rows of Q0, V0 (arrays over q, v),
    stepped together by the vectorised stepper; one Trajectory per row, each with its own
    status. `controller` and `stop_region` are called per trajectory. Memory grows as
    rows × steps. `system` may be its `compiled` form (what a Dask worker receives)."""
    model = compiled(system)
    Q0, V0 = _batch_states(model, Q0, V0)
    steps = _check_horizon(T, dt)
    if controller is not None and model.k == 0:
        raise ModelError(f"{model.name} has no inputs u (B is n×0): a controller cannot act.")
    if cone_edges < 3:
        raise ModelError(f"cone_edges = {cone_edges}: a polyhedral cone needs ≥ 3 edges.")
    if rest_tol is not None and not (np.isfinite(rest_tol) and rest_tol >= 0):
        raise ModelError(f"rest_tol must be a finite number ≥ 0 or None; got {rest_tol}")
    phi = model.contacts(Q0, V0)[0]
    if np.any(phi < -1e-9):
        r = int(np.flatnonzero((phi < -1e-9).any(axis=1))[0])
        bad = ", ".join(f"φ({name}) = {p:.3g}" for name, p in zip(model.contact_names, phi[r])
                        if p < -1e-9)
        where = f" (initial state {r})" if len(Q0) > 1 else ""
        raise ModelError(f"the initial configuration penetrates{where} ({bad}); start with "
                         "φ ≥ 0.")
    run = _Run(model, Q0, V0, steps, dt, cone_edges)
    run.check(0, np.arange(len(Q0)), stop_region, None, None)
    every = max(1, steps // 20)
    for k in range(1, steps + 1):
        ids = np.flatnonzero(run.alive)
        if not ids.size:
            break
        run.step(k, ids, controller)
        run.check(k, np.flatnonzero(run.alive), stop_region, chatter_window, rest_tol)
        if progress is not None and (k % every == 0 or k == steps):
            progress(k, steps)
    return run.trajectories(model.contact_names)


def _batch_states(model, Q0, V0):
    Q0 = np.atleast_2d(np.asarray(Q0, dtype=float))
    V0 = np.zeros_like(Q0) if V0 is None else np.atleast_2d(np.asarray(V0, dtype=float))
    if Q0.ndim != 2 or Q0.shape[1] != model.n or V0.shape != Q0.shape:
        raise ModelError(f"initial states must be rows of {model.n} positions and "
                         f"{model.n} velocities; got shapes {Q0.shape} and {V0.shape}")
    return Q0, V0


class _Run:
    """The trajectories of one `simulate_many` call as they are stepped."""

    def __init__(self, model, Q0, V0, steps, dt, cone_edges):
        b, n, m = len(Q0), model.n, model.m
        self.model, self.dt, self.steps = model, dt, steps
        self.stepper = _Stepper(model, dt, cone_edges, b)
        self.Q, self.V = np.empty((b, steps + 1, n)), np.empty((b, steps + 1, n))
        self.Q[:, 0], self.V[:, 0] = Q0, V0
        self.impulses = np.zeros((b, steps, m, 3))
        self.active = np.zeros((b, steps, m), dtype=bool)
        self.switches = np.zeros((b, steps + 1), dtype=int)   # cumulative active-set changes
        self.length = np.full(b, steps)
        self.alive = np.ones(b, dtype=bool)
        self.status = [StopReason.HORIZON] * b
        self.message = [f"reached T = {steps * dt:g} s"] * b

    def _stop(self, r, k, status, message):
        self.alive[r], self.length[r] = False, k
        self.status[r], self.message[r] = status, message

    def step(self, k, ids, controller):
        q, v = self.Q[ids, k - 1], self.V[ids, k - 1]
        u = None if controller is None else np.array(
            [_control(controller, qr, vr, self.model.k) for qr, vr in zip(q, v)])
        q, v, imp, failed, why = self.stepper(q, v, u, ids)
        for j in np.flatnonzero(failed):
            self._stop(ids[j], k - 1, StopReason.STEP_FAILED,
                       f"step {k} (t = {k * self.dt:g} s): {why[j]}")
        ok = ids[~failed]
        self.Q[ok, k], self.V[ok, k] = q[~failed], v[~failed]
        self.impulses[ok, k - 1] = imp[~failed]
        normal = imp[~failed, :, 0]
        self.active[ok, k - 1] = normal > np.maximum(
            1e-14, 1e-9 * normal.max(axis=1, initial=0.0))[:, None]
        changed = (self.active[ok, k - 1] != self.active[ok, k - 2]).any(axis=1) if k > 1 \
            else np.zeros(len(ok), dtype=bool)
        self.switches[ok, k] = self.switches[ok, k - 1] + changed

    def check(self, k, ids, stop_region, window, rest_tol):
        """Stop the trajectories `ids` that left stop_region, came to rest or chatter at
        sample k."""
        t = k * self.dt
        for r in ids:
            if stop_region is not None and not stop_region(self.Q[r, k].copy(),
                                                           self.V[r, k].copy()):
                self._stop(r, k, StopReason.LEFT_REGION, f"left stop_region at t = {t:g} s"
                           if k else "the initial state is outside stop_region")
        ids = ids[self.alive[ids]]
        if k and rest_tol is not None:
            rest = (np.abs(self.V[ids, k]).max(axis=1) <= rest_tol) & \
                (np.abs(self.V[ids, k - 1]).max(axis=1) <= rest_tol)
            for r in ids[rest]:
                self._stop(r, k, StopReason.AT_REST,
                           f"at rest at t = {t:g} s (|v| ≤ {rest_tol:g})")
            ids = ids[~rest]
        if window and k > window:
            switches = self.switches[ids, k] - self.switches[ids, k - window]
            for r, s in zip(ids, switches):
                if 2 * s >= window:
                    self._stop(r, k, StopReason.CHATTER, (
                        f"the active contact set switched at {s} of the last {window} steps "
                        f"(t = {t:g} s); reduce dt or check the controller"))

    def trajectories(self, names) -> list[Trajectory]:
        out = []
        for r, k in enumerate(self.length):
            out.append(Trajectory(t=self.dt * np.arange(k + 1), q=self.Q[r, :k + 1].copy(),
                                  v=self.V[r, :k + 1].copy(),
                                  impulses=self.impulses[r, :k].copy(),
                                  active=self.active[r, :k].copy(), contact_names=names,
                                  status=self.status[r], message=self.message[r]))
        return out


def _check_horizon(T, dt) -> int:
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(T) and T >= 0):
        raise ModelError(f"need a finite T ≥ 0 and dt > 0; got T = {T}, dt = {dt}")
    return int(round(T / dt))


def _control(controller, q, v, k):
    u = np.atleast_1d(np.asarray(controller(q.copy(), v.copy()), dtype=float)).ravel()
    if u.size != k:
        raise ModelError(f"the controller returned {u.size} inputs; the system has {k}.")
    return u


# ---------------------------------------------------------------- Routh's impact law
@dataclass(frozen=True, eq=False)
class ImpactPath:
    """Routh's impulse path (§II-C), piecewise linear in the impulses between vertices.

    contacts:   names of the participating contacts (the second axis of `impulses`).
    velocities: (K+1)×n, the velocity v̄ at the vertices, from v⁻ to v⁺.
    impulses:   (K+1)×k×3, the cumulative [Λ_N, Λ_T] per contact at the vertices (Λ_T in
                J_f coordinates, zero-padded to 2 entries).
    v_plus:     the post-impact velocity v⁺ = velocities[-1]."""
    contacts: tuple[str, ...]
    velocities: np.ndarray
    impulses: np.ndarray
    v_plus: np.ndarray


def routh_impact(system: ContactSystem, q, v_minus, contacts=None, weights=None, *,
                 gap_tol: float = 1e-9, tol: float = 1e-10, substeps: int = 100,
                 max_segments: int = 10_000) -> ImpactPath:
    """Resolve an impact at configuration q by Routh's method (eqs. 6–8).

    The path parameter is the total normal impulse s = Σ Λ_N,i. Approaching contacts
    (J_i v̄ < 0) take normal impulse at rates Λ'_N,i ∝ `weights` (a convex combination,
    eq. 8; default equal). A contact whose normal velocity reached 0 takes only what keeps
    it there (0 ≤ Λ'_N,i ⊥ J_i v̄' ≥ 0), so later impulses elsewhere cannot push it in.
    Friction (§II-C, step 2): a sliding contact takes Λ'_T = −μ Λ'_N ŝ, ŝ its slip direction;
    once its slip vanishes it sticks if the sticking rate lies in the cone, else it slides on
    the other edge (these rates solve a small LCP by `lemke`; a 3D cone is the inscribed
    `CONE_EDGES`-gon there). The path ends when no contact approaches; for one frictionless
    contact it is eqs. (6)–(7). A 3D contact's slip direction turns along the path: it is
    frozen over sub-segments of 1/`substeps` of the frictionless impulse.

    contacts: names or indices of the impacting contacts; default those with |φ_i| ≤ gap_tol
              and J_i v⁻ < 0.   weights: positive, one per contact (array or dict by name).
    tol:      relative velocity tolerance for "zero" normal and slip velocities.
    Raises ModelError for bad input, and for an impact without consistent rates or that
    does not end within `max_segments` segments (Painlevé-like configurations)."""
    model = compiled(system)
    qa, v = system.as_state(q, v_minus)
    if not (tol > 0 and substeps >= 1 and max_segments >= 1):
        raise ModelError(f"need tol > 0, substeps ≥ 1 and max_segments ≥ 1; got {tol}, "
                         f"{substeps}, {max_segments}")
    H, phi, J, Jf = model.state(qa, v)
    idx = _impact_contacts(system, contacts, phi, J @ v, gap_tol)
    w = _impact_weights(system, weights, idx)
    path = _Routh(np.linalg.inv(H), J[idx], [Jf[i] for i in idx], model.mu[idx],
                  [model.frictional[i] for i in idx], w, v, tol, substeps)
    velocities, impulses = path.run(max_segments)
    return ImpactPath(contacts=tuple(system.contact_names[i] for i in idx),
                      velocities=velocities, impulses=impulses, v_plus=velocities[-1].copy())


def _impact_contacts(system, contacts, phi, Jv, gap_tol) -> list[int]:
    names = system.contact_names
    if contacts is None:
        return [i for i in range(len(names)) if abs(phi[i]) <= gap_tol and Jv[i] < 0]
    idx = []
    for c in contacts:
        if isinstance(c, str) and c in names:
            idx.append(names.index(c))
        elif isinstance(c, (int, np.integer)) and not isinstance(c, bool) \
                and 0 <= c < len(names):
            idx.append(int(c))
        else:
            raise ModelError(f"unknown contact {c!r}; the contacts are {list(names)} "
                             f"(names or indices 0..{len(names) - 1})")
    if len(set(idx)) != len(idx):
        raise ModelError(f"contacts {list(contacts)} name a contact twice")
    return idx


def _impact_weights(system, weights, idx) -> np.ndarray:
    if weights is None:
        return np.ones(len(idx))
    if isinstance(weights, dict):
        names = [system.contact_names[i] for i in idx]
        unknown = set(weights) - set(names)
        if unknown:
            raise ModelError(f"weights for contacts {sorted(unknown)} not in the impact "
                             f"{names}")
        weights = [weights.get(name, 1.0) for name in names]
    w = np.asarray(weights, dtype=float).ravel()
    if w.size != len(idx) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ModelError(f"weights must be {len(idx)} finite positive numbers; got {weights}")
    return w


class _Routh:
    """Routh's path over k contacts: rows Jn (k×n), tangent rows Jt[i] (d_i×n)."""

    def __init__(self, W, Jn, Jt, mu, frictional, w, v, tol, substeps):
        self.W, self.Jn, self.Jt, self.mu, self.fr, self.w = W, Jn, Jt, mu, frictional, w
        self.v = v.copy()
        self.k = len(w)
        self.edges = [_cone_edges(J.shape[0], CONE_EDGES, np.zeros((1, J.shape[0])))[0]
                      for J in Jt]
        scale = np.abs(np.concatenate([Jn @ v, *(Jt[i] @ v for i in range(self.k))]))
        self.vtol = tol * (1.0 + scale.max(initial=0.0))
        frictionless = sum(max(0.0, -Jn[i] @ v) / (Jn[i] @ W @ Jn[i])
                           for i in range(self.k))
        spatial = any(f and Jt[i].shape[0] == 2 for i, f in enumerate(frictional))
        self.cap = frictionless / substeps if spatial and frictionless > 0 else np.inf

    def run(self, max_segments):
        k, vs = self.k, [self.v.copy()]
        imp = np.zeros((k, 3))
        imps = [imp.copy()]
        for _ in range(max_segments + 1):
            c = self.Jn @ self.v
            approach = [i for i in range(k) if c[i] < -self.vtol]
            if not approach:
                return np.array(vs), np.array(imps)
            slips = [self.Jt[i] @ self.v for i in range(k)]
            r, t, vd, sliding = self._rates(c, slips, approach)
            h = self._length(c, slips, vd, approach, sliding)
            self.v = self.v + h * vd
            imp = imp + h * np.column_stack([r, t])
            vs.append(self.v.copy())
            imps.append(imp.copy())
        raise ModelError(f"Routh's path did not end within {max_segments} segments "
                         "(an ill-posed, Painlevé-like impact?)")

    def _rates(self, c, slips, approach):
        """Impulse rates per unit total normal impulse on the next segment: r (k), t (k×2),
        v̄' and the friction direction of each sliding contact. Approaching contacts take
        r_i ∝ w_i; contacts at zero normal velocity and the tangential rates of non-slipping
        contacts solve an LCP (as in the stepper: 0 ≤ r_j ⊥ J_j v̄' ≥ 0, Coulomb cone)."""
        zero = [j for j in range(self.k) if j not in approach and abs(c[j]) <= self.vtol]
        recv = approach + zero
        sliding = {i: -slips[i] / np.linalg.norm(slips[i]) for i in recv
                   if self.fr[i] and np.linalg.norm(slips[i]) > self.vtol}
        stick = [i for i in recv if self.fr[i] and i not in sliding]
        g = {i: self.Jn[i] + self.mu[i] * (sliding[i] @ self.Jt[i]) if i in sliding
             else self.Jn[i] for i in recv}
        Wb = self.W @ sum(self.w[i] * g[i] for i in approach)
        D = [self.Jt[i].T @ self.edges[i] for i in stick]
        G = np.hstack([np.reshape([g[j] for j in zero], (-1, len(Wb))).T, *D])
        K = np.vstack([self.Jn[zero], *(Di.T for Di in D)])
        WG = self.W @ G
        p, f = G.shape[1], len(stick)
        M = np.zeros((p + f, p + f))
        M[:p, :p] = K @ WG
        qv = np.concatenate([K @ Wb, np.zeros(f)])
        start = len(zero)
        for s, (i, Di) in enumerate(zip(stick, D)):
            e = Di.shape[1]
            M[start:start + e, p + s] = 1.0
            M[p + s, start:start + e] = -1.0
            if i in zero:
                M[p + s, zero.index(i)] = self.mu[i]
            else:
                qv[p + s] = self.mu[i] * self.w[i]
            start += e
        z = lemke(M, qv)
        if z is None:
            raise ModelError("Routh's path: no impulse rates satisfy the contact and friction "
                             "laws (an ill-posed, Painlevé-like impact).")
        r = np.zeros(self.k)
        r[approach] = self.w[approach]
        r[zero] = z[:len(zero)]
        t = np.zeros((self.k, 2))
        for i, d in sliding.items():
            t[i, :d.size] = self.mu[i] * r[i] * d
        start = len(zero)
        for i, Di in zip(stick, D):
            e = Di.shape[1]
            tangential = self.edges[i] @ z[start:start + e]
            t[i, :tangential.size] = tangential
            start += e
        total = r.sum()
        return r / total, t / total, (Wb + WG @ z[:p]) / total, sliding

    def _length(self, c, slips, vd, approach, sliding):
        """Impulse to the next event: a normal velocity or a slip reaching zero."""
        cd = self.Jn @ vd
        ends = [-c[i] / cd[i] for i in range(self.k)
                if cd[i] > 0 and c[i] < -self.vtol or cd[i] < 0 and c[i] > self.vtol]
        for i, d in sliding.items():
            along = -d @ (self.Jt[i] @ vd)       # rate of the slip along its direction −d
            slip = -d @ slips[i]
            if along < 0 and slip > 0:
                ends.append(slip / -along)
        if sliding and any(d.size == 2 for d in sliding.values()):
            ends.append(self.cap)
        if not ends:
            raise ModelError("Routh's path does not end: the normal velocity of "
                             f"{approach} never reaches zero (a Painlevé-like impact).")
        return min(ends)
