"""Simulation of a `ContactSystem`: a rigid-contact time stepper and Routh's impact law (§II).

Time stepping (`simulate`) uses the Stewart–Trinkle velocity-level LCP. Per step of length h,
with W = H⁻¹ and the free velocity v* = v + h W (B u − C), over the contacts that the motion
closes (φ_i + h J_i v* ≤ 0, enlarged until no other contact would close):

    v⁺ = v* + W Σ_i (J_iᵀ Λ_N,i + D_i β_i),        q⁺ = q + h v⁺,
    0 ≤ Λ_N,i ⊥ J_i v⁺ + φ_i / h ≥ 0     non-penetration; an impact is inelastic,
    0 ≤ β_i   ⊥ D_iᵀ v⁺ + e γ_i  ≥ 0     friction along the cone edges D_i (maximal dissipation),
    0 ≤ γ_i   ⊥ μ_i Λ_N,i − eᵀ β_i ≥ 0   the Coulomb cone; γ_i is the slip speed.

Λ are impulses (force × h), the discrete form of eq. (5) and the friction law of §II-B.
D_i = J_f,iᵀ [1, −1] for a planar contact (exact cone), J_f,iᵀ [cos θ_k; sin θ_k], θ_k = 2πk/N
with N = `CONE_EDGES` = 8 for a 3D contact (an inscribed pyramid: exact along the edges, down
to cos(π/8) ≈ 0.92 of μ Λ_N between them), none for a frictionless one. The LCP matrix is
copositive-plus, so Lemke's algorithm (`lemke`, lexicographic ratio test against cycling on
the degenerate sticking/resting LCPs) finds a solution. A contact penetrating by −φ is pushed
out within one step (φ/h); the examples' gaps are convex along the motion, so their linearised
non-penetration errs on the side of separation and injects no energy.

Why this and not Anitescu's convex relaxation (a QP with (J_i + μ_i d_kᵀ) v⁺ ≥ −φ_i/h per
cone edge, whose dual LCP `lemke` also solves), measured with both steppers at h = 1 ms:
the bean bag (μ = 0.5) sliding at 2 m/s on the ground stops at 0.408 s in both (v₀/(μ g) =
0.4077 s), but the relaxation lifts it off to z = 0.033 m (its normal velocity becomes
μ·slip) while the LCP keeps z < 1e-18; on the rimless wheel both run ≈ 8400–8700 steps/s
(≈ 3 Lemke pivots per step). A sliding foot that hovers would change the contact mode the
stability analysis is about, so the exact complementarity wins at no cost in speed.

`routh_impact` resolves one impact by Routh's method (eqs. 6–8), independent of the stepper.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from enum import Enum
from typing import Callable

import numpy as np
from pydrake.symbolic import ExpressionKind

from .errors import ModelError
from .model import ContactSystem
from .poly import as_expression

__all__ = ["CONE_EDGES", "Status", "Trajectory", "ImpactPath", "simulate", "routh_impact",
           "lemke", "compile_function"]

CONE_EDGES = 8
"""Edges of the inscribed polyhedral friction cone of a 3D contact (Contact.dim == 2)."""

# --------------------------------------------------------------- expression compiler
_K = ExpressionKind
_CALLS = {_K.Sin: "sin", _K.Cos: "cos", _K.Tan: "tan", _K.Asin: "asin", _K.Acos: "acos",
          _K.Atan: "atan", _K.Atan2: "atan2", _K.Sinh: "sinh", _K.Cosh: "cosh",
          _K.Tanh: "tanh", _K.Exp: "exp", _K.Log: "log", _K.Sqrt: "sqrt", _K.Abs: "abs",
          _K.Ceil: "ceil", _K.Floor: "floor", _K.Min: "min", _K.Max: "max", _K.Pow: "pow"}
_NAMESPACE = {name: getattr(math, name) for name in _CALLS.values()
              if name not in ("abs", "min", "max")} | {"inf": math.inf, "nan": math.nan}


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


def _compile(system: ContactSystem, exprs, what: str) -> Callable[[list, list], list]:
    """Expressions in (q, v) → f(q_list, v_list) -> list of floats, as generated Python."""
    names = {x.get_id(): f"q{i}" for i, x in enumerate(system.q)}
    names |= {x.get_id(): f"v{i}" for i, x in enumerate(system.v)}
    emit = _Emitter(names, what)
    outs = [emit(as_expression(e)) for e in exprs]
    qs = ", ".join(f"q{i}" for i in range(system.n))
    vs = ", ".join(f"v{i}" for i in range(system.n))
    src = "\n".join([f"def f(q, v):", f"    {qs}, = q", f"    {vs}, = v", *emit.lines,
                     f"    return [{', '.join(outs)}]"])
    namespace = dict(_NAMESPACE)
    exec(compile(src, f"<contactsos {what}>", "exec"), namespace)
    return namespace["f"]


def compile_function(system: ContactSystem, exprs) -> Callable:
    """Compile an array of Expressions in the system's q, v into f(q, v) -> ndarray of the
    same shape; q, v may be 2-D (one state per row) and v defaults to zero."""
    arr = np.asarray(exprs, dtype=object)
    f = _compile(system, arr.ravel(), "expression")

    def call(q, v=None):
        q = np.asarray(q, dtype=float)
        v = np.zeros_like(q) if v is None else np.asarray(v, dtype=float)
        if q.ndim == 2:
            return np.array([np.reshape(f(a.tolist(), b.tolist()), arr.shape)
                             for a, b in zip(q, v)])
        return np.reshape(f(q.tolist(), v.tolist()), arr.shape)

    return call


class _Model:
    """A ContactSystem compiled once: H, C, B at (q, v) and φ, J, J_f at q as arrays."""

    def __init__(self, system: ContactSystem):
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

    def dynamics(self, q, v):
        n, k = self.n, self.k
        a = np.array(self._dyn(q.tolist(), v.tolist()))
        return a[:n * n].reshape(n, n), a[n * n:n * n + n], a[n * n + n:].reshape(n, k)

    def contacts(self, q, v):
        n, m = self.n, self.m
        a = np.array(self._geo(q.tolist(), v.tolist()))
        Jf, start = [], m + m * n
        for d in self.dims:
            Jf.append(a[start:start + d * n].reshape(d, n))
            start += d * n
        return a[:m], a[m:m + m * n].reshape(m, n), Jf


_MODELS: "weakref.WeakKeyDictionary[ContactSystem, _Model]" = weakref.WeakKeyDictionary()


def _model(system: ContactSystem) -> _Model:
    if not isinstance(system, ContactSystem):
        raise ModelError(f"expected a ContactSystem, got {type(system).__name__}")
    if system not in _MODELS:
        _MODELS[system] = _Model(system)
    return _MODELS[system]


# ------------------------------------------------------------------------ LCP solver
def lemke(M, q, max_pivots: int | None = None) -> np.ndarray | None:
    """Solve the LCP w = M z + q ≥ 0, z ≥ 0, zᵀw = 0 by Lemke's algorithm (covering vector
    e = 1, lexicographic ratio test). Returns z, or None on ray termination, when
    `max_pivots` (default 50·(len(q) + 1)) is exceeded or when round-off left w < 0."""
    M, q = np.asarray(M, dtype=float), np.asarray(q, dtype=float)
    n = q.size
    if np.all(q >= 0):
        return np.zeros(n)
    # rows: basic variables; columns: w (0..n−1), z (n..2n−1), z₀ (2n), right-hand side.
    T = np.hstack([np.eye(n), -M, -np.ones((n, 1)), q[:, None]])
    basis = np.arange(n)
    tol = 1e-12 * max(1.0, np.abs(M).max())
    row, entering = int(np.argmin(q)), 2 * n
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
            residual = 1e-9 * (1.0 + np.abs(q).max() + np.abs(M).max() * z.max())
            return z if np.min(M @ z + q) >= -residual else None
        entering = leaving + n if leaving < n else leaving - n
        row = _ratio_test(T, entering, basis, n, tol)
        if row is None:
            return None
    return None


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


# --------------------------------------------------------------------- time stepping
class Status(Enum):
    """Why a simulation stopped."""
    HORIZON = "horizon"            # reached the final time T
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
    status: Status
    message: str


class _StepFailed(Exception):
    """Internal: one time step could not be taken (reported as Status.STEP_FAILED)."""


def _cone_edges(dim: int, edges: int) -> np.ndarray:
    """Directions (dim × e) spanning the tangent plane: ±1 planar, an inscribed e-gon in 3D."""
    if dim == 1:
        return np.array([[1.0, -1.0]])
    angles = 2 * np.pi * np.arange(edges) / edges
    return np.vstack([np.cos(angles), np.sin(angles)])[:dim]


class _Stepper:
    """One Stewart–Trinkle step (module docstring) for a compiled model."""

    def __init__(self, model: _Model, dt: float, cone_edges: int):
        self.model, self.dt = model, dt
        self.edges = [_cone_edges(d, cone_edges) if fr else None
                      for d, fr in zip(model.dims, model.frictional)]

    def __call__(self, q, v, u):
        model, dt = self.model, self.dt
        H, C, B = model.dynamics(q, v)
        tau = -C if u is None else B @ u - C
        phi, J, Jf = model.contacts(q, v)
        vstar = v + dt * np.linalg.solve(H, tau)
        closed = list(np.flatnonzero(phi + dt * (J @ vstar) <= 0))
        impulses = np.zeros((model.m, 3))
        v_next = vstar
        while closed:
            v_next, impulses = self._solve(H, vstar, phi, J, Jf, closed)
            opened = [i for i in np.flatnonzero(phi + dt * (J @ v_next) < 0)
                      if i not in closed]
            if not opened:
                break
            closed += opened
        return q + dt * v_next, v_next, impulses

    def _solve(self, H, vstar, phi, J, Jf, closed):
        """The step's LCP over the closed contacts; returns v⁺ and the impulses."""
        fr = [i for i in closed if self.model.frictional[i]]
        D = [Jf[i].T @ self.edges[i] for i in fr]
        G = np.column_stack([J[closed].T, *D])
        WG = np.linalg.solve(H, G)
        a, p, f = len(closed), G.shape[1], len(fr)
        M = np.zeros((p + f, p + f))
        M[:p, :p] = G.T @ WG
        start = a
        for j, (i, Di) in enumerate(zip(fr, D)):
            e = Di.shape[1]
            M[start:start + e, p + j] = 1.0
            M[p + j, start:start + e] = -1.0
            M[p + j, closed.index(i)] = self.model.mu[i]
            start += e
        qv = np.concatenate([G.T @ vstar, np.zeros(f)])
        qv[:a] += phi[closed] / self.dt
        z = lemke(M, qv)
        if z is None:
            raise _StepFailed(f"Lemke's algorithm found no solution of the contact LCP "
                              f"(closed contacts {closed}); try a smaller dt.")
        impulses = np.zeros((self.model.m, 3))
        impulses[closed, 0] = z[:a]
        start = a
        for i, Di in zip(fr, D):
            e = Di.shape[1]
            tangential = self.edges[i] @ z[start:start + e]
            impulses[i, 1:1 + tangential.size] = tangential
            start += e
        return vstar + WG @ z[:p], impulses


def simulate(system: ContactSystem, q0, v0, T: float, dt: float = 1e-3,
             controller: Callable | None = None, stop_region: Callable | None = None, *,
             cone_edges: int = CONE_EDGES, chatter_window: int | None = 100) -> Trajectory:
    """Simulate from (q0, v0) (dicts keyed by the system's Variables, or arrays) for
    round(T/dt) steps of the Stewart–Trinkle stepper (module docstring).

    controller:     u = controller(q, v), entering as B(q) u (eq. 5 with inputs).
    stop_region:    stop with LEFT_REGION at the first sample where stop_region(q, v) is False.
    chatter_window: stop with CHATTER when the active contact set changed at ≥ half of the
                    last `chatter_window` steps (None: never).
    Raises ModelError for bad input (wrong sizes, a penetrating q0, dt ≤ 0, a controller
    without inputs or returning the wrong size). Measured: ≈ 7000 steps/s on the
    rimless wheel (3 s rocking to rest, dt = 1 ms)."""
    model = _model(system)
    q, v = system.as_state(q0, v0)
    steps = _check_horizon(T, dt)
    if controller is not None and model.k == 0:
        raise ModelError(f"{system.name} has no inputs u (B is n×0): a controller cannot act.")
    if cone_edges < 3:
        raise ModelError(f"cone_edges = {cone_edges}: a polyhedral cone needs ≥ 3 edges.")
    phi = model.contacts(q, v)[0]
    if np.any(phi < -1e-9):
        bad = ", ".join(f"φ({name}) = {p:.3g}" for name, p in zip(system.contact_names, phi)
                        if p < -1e-9)
        raise ModelError(f"the initial configuration penetrates ({bad}); start with φ ≥ 0.")
    step = _Stepper(model, dt, cone_edges)
    Q, V = np.empty((steps + 1, model.n)), np.empty((steps + 1, model.n))
    impulses = np.zeros((steps, model.m, 3))
    active = np.zeros((steps, model.m), dtype=bool)
    Q[0], V[0] = q, v
    status, message, k = Status.HORIZON, f"reached T = {steps * dt:g} s", 0
    if stop_region is not None and not stop_region(q.copy(), v.copy()):
        status, message = Status.LEFT_REGION, "the initial state is outside stop_region"
        steps = 0
    for k in range(1, steps + 1):
        u = _control(controller, q, v, model.k)
        try:
            q, v, impulses[k - 1] = step(q, v, u)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise _StepFailed("the state became non-finite")
        except (_StepFailed, np.linalg.LinAlgError, ArithmeticError) as err:
            status, message = Status.STEP_FAILED, f"step {k} (t = {k * dt:g} s): {err}"
            k -= 1
            break
        Q[k], V[k] = q, v
        normal = impulses[k - 1, :, 0]
        active[k - 1] = normal > max(1e-14, 1e-9 * normal.max(initial=0.0))
        stop = _stop_reason(active[:k], k * dt, q, v, stop_region, chatter_window)
        if stop:
            status, message = stop
            break
    return Trajectory(t=dt * np.arange(k + 1), q=Q[:k + 1], v=V[:k + 1],
                      impulses=impulses[:k], active=active[:k],
                      contact_names=system.contact_names, status=status, message=message)


def _check_horizon(T, dt) -> int:
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(T) and T >= 0):
        raise ModelError(f"need a finite T ≥ 0 and dt > 0; got T = {T}, dt = {dt}")
    return int(round(T / dt))


def _control(controller, q, v, k):
    if controller is None:
        return None
    u = np.atleast_1d(np.asarray(controller(q.copy(), v.copy()), dtype=float)).ravel()
    if u.size != k:
        raise ModelError(f"the controller returned {u.size} inputs; the system has {k}.")
    return u


def _stop_reason(active, t, q, v, stop_region, window) -> tuple[Status, str] | None:
    """LEFT_REGION or CHATTER after the latest step (active: the steps so far), or None."""
    if stop_region is not None and not stop_region(q.copy(), v.copy()):
        return Status.LEFT_REGION, f"left stop_region at t = {t:g} s"
    if window and len(active) > window:
        recent = active[-window - 1:]
        switches = int(np.any(recent[1:] != recent[:-1], axis=1).sum())
        if 2 * switches >= window:
            return Status.CHATTER, (f"the active contact set switched at {switches} of the "
                                    f"last {window} steps (t = {t:g} s); reduce dt or check "
                                    "the controller")
    return None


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
    model = _model(system)
    qa, v = system.as_state(q, v_minus)
    if not (tol > 0 and substeps >= 1 and max_segments >= 1):
        raise ModelError(f"need tol > 0, substeps ≥ 1 and max_segments ≥ 1; got {tol}, "
                         f"{substeps}, {max_segments}")
    H = model.dynamics(qa, v)[0]
    phi, J, Jf = model.contacts(qa, v)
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
        self.edges = [_cone_edges(J.shape[0], CONE_EDGES) for J in Jt]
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
