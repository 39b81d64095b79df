"""What the robot is: a rigid-body system with unilateral contacts (paper §II).

    H(q) v̇ + C(q, v) = B u + Σ_i J_iᵀ λ_N,i + J_f,iᵀ λ_T,i,      φ_i(q) ≥ 0,          (5)

with complementarity contact, Routh's inelastic impact law and Coulomb friction.

`ContactSystem` holds the model as the user wrote it (pydrake expressions in q, v with sin/cos
of rotational coordinates). `ContactSystem.poly` is the polynomial form used by the analysis
(§III-E): the state x holds, for every coordinate that is not ignored, the shifted translation
q − q₀ or, for an angle, s = sin(θ − θ₀) and w = 1 − cos(θ − θ₀); then all velocities. The
rest state is the origin, and s² + w² − 2w = 0 is kept as an exact quotient-ring reduction.
"""

from __future__ import annotations

import hashlib
import math
import numbers
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.symbolic import (
    Expression,
    ExpressionKind,
    Jacobian,
    Polynomial,
    SinCos,
    Substitute,
    Variable,
)
from scipy.optimize import linprog

from .errors import ModelError
from .poly import CircleIdeal, as_expression, evaluate, to_polynomial

__all__ = ["Contact", "ContactSystem", "PolynomialModel", "from_lagrangian", "Cover"]


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _has_nonfinite(e: Expression) -> bool:
    """True when a numeric constant of `e` is ±inf or NaN (Drake keeps inf · z as is)."""
    stack = [e]
    while stack:
        x = stack.pop()
        if isinstance(x, numbers.Real):
            if not math.isfinite(x):
                return True
        elif isinstance(x, Expression):
            kind = x.get_kind()
            if kind == ExpressionKind.Constant:
                if not math.isfinite(x.Evaluate()):
                    return True
            elif kind == ExpressionKind.NaN:
                return True
            elif kind != ExpressionKind.Var:
                stack.extend(x.Unapply()[1])
    return False


def _finite_expression(e, what) -> Expression:
    """`e` (an Expression, Variable or real number) as an Expression whose numeric
    coefficients are all finite; ModelError saying which entry is wrong otherwise."""
    if isinstance(e, (Expression, Variable)):
        out = as_expression(e)
        if _has_nonfinite(out):
            raise ModelError(f"{what} = {out} holds a coefficient that is inf or NaN: every "
                             "number in the model must be finite (check the parameters it "
                             "was built from)")
        return out
    if isinstance(e, Polynomial):
        return _finite_expression(e.ToExpression(), what)
    if not _is_real(e):
        raise ModelError(f"{what} is {e!r} ({type(e).__name__}): give a pydrake expression "
                         "in q, v or a real number")
    if not math.isfinite(float(e)):
        raise ModelError(f"{what} is {e!r}: every number in the model must be finite (check "
                         "the parameters it was built from)")
    return as_expression(e)


def _expr_vector(x, what, n=None) -> tuple[Expression, ...]:
    arr = np.atleast_1d(np.asarray(x, dtype=object)).ravel()
    if n is not None and arr.size != n:
        raise ModelError(f"{what} must have {n} entries, got {arr.size}")
    return tuple(_finite_expression(e, f"{what}[{i}]") for i, e in enumerate(arr))


def _expr_matrix(x, rows, cols, what) -> np.ndarray:
    arr = np.asarray(x, dtype=object)
    if arr.ndim == 1 and rows == 1:
        arr = arr.reshape(1, -1)
    if arr.shape != (rows, cols):
        raise ModelError(f"{what} must be {rows}×{cols}, got shape {arr.shape}")
    out = np.empty(arr.shape, dtype=object)
    for idx in np.ndindex(arr.shape):
        out[idx] = _finite_expression(arr[idx], f"{what}{list(idx)}")
    return out


def _check_distinct(q, v, u) -> None:
    """Each Variable plays one role: a coordinate, a velocity or an input, once."""
    seen = {}
    for what, group in (("q", q), ("v", v), ("u", u)):
        for i, var in enumerate(group):
            role = f"{what}[{i}]"
            if var.get_id() in seen:
                raise ModelError(
                    f"the Variable {var.get_name()} is both {seen[var.get_id()]} and {role}: "
                    "every coordinate, velocity and input needs a Variable of its own (the "
                    f"velocity of q[i] is a separate Variable, e.g. Variable('"
                    f"{var.get_name()}d'))")
            seen[var.get_id()] = role


def _coordinates(items, what, q) -> tuple:
    """`angles`, `ignore` or `mirror`: Variables among q."""
    out = tuple(items)
    ids = {x.get_id() for x in q}
    for var in out:
        if not isinstance(var, Variable) or var.get_id() not in ids:
            raise ModelError(f"{var!r} in {what}= is not one of q = {list(q)}: give "
                             f"the system's own coordinate Variables ({IDENTITY}).")
    return out


IDENTITY = "Variables are matched by identity, not by name"
IDENTITY_HINT = f"{IDENTITY}: build the model from its own q and v"
V_HINT = f"{IDENTITY}: build V from this system's q and v (system.q, system.v)"


def _foreign(e: Expression, allowed: dict, what: str, may_use: str,
             hint: str = IDENTITY_HINT) -> None:
    """ModelError naming the variables of `e` whose ids are not keys of `allowed`."""
    bad = [x for x in e.GetVariables() if x.get_id() not in allowed]
    if not bad:
        return
    names = {x.get_name() for x in allowed.values()}
    twins = sorted({x.get_name() for x in bad if x.get_name() in names})
    twin = ("" if not twins else
            f" ({', '.join(twins)}: the name of one of the system's variables, but another "
            "Variable, e.g. from another instance of the example)" if len(twins) == 1 else
            f" ({', '.join(twins)}: names of the system's variables, but other Variables, "
            "e.g. from another instance of the example)")
    raise ModelError(f"{what} depends on {sorted(x.get_name() for x in bad)}, which "
                     f"{'is' if len(bad) == 1 else 'are'} not among {may_use}{twin}. "
                     f"{hint}.")


@dataclass(frozen=True)
class Cover:
    """An unsafe set X_u = {u ≥ 0 for every item of `exact`} given with an outer cover
    X_u ⊆ ∪_k {u ≥ 0 for every item of pieces[k]} by sets that are cheaper to prove:
    safety (34) proves V ≥ 1 on every piece, which implies it on X_u; bounds, energy levels
    and plots use `exact`. Items as for any unsafe set: expressions in q, v, Polynomials in
    the analysis state x, or (numerator, denominator) pairs of either."""
    exact: tuple
    pieces: tuple

    def __post_init__(self):
        if not self.exact or not self.pieces or not all(self.pieces):
            raise ModelError("a Cover needs the exact set's items and at least one piece, "
                             "each with at least one item")


@dataclass(frozen=True, eq=False)
class Contact:
    """One potential contact point i (paper §II-B).

    phi:     gap function φ_i(q) ≥ 0 (0 = touching).
    tangent: tangential coordinate of the contact point, one expression (planar) or two (3D);
             J_f,i = ∂tangent/∂q. May be omitted when mu = 0 (joint limits).
    mu:      Coulomb friction coefficient, μ ≥ 0.
    J, J_f:  explicit Jacobians (1×n and k×n) instead of differentiating phi / tangent.
    """
    phi: Expression
    tangent: object = None
    mu: float = 0.0
    name: str | None = None
    J: object = None
    J_f: object = None

    def __post_init__(self):
        if not _is_real(self.mu) or not math.isfinite(float(self.mu)) or self.mu < 0:
            raise ModelError(f"contact {self.name!r}: friction coefficient μ = {self.mu!r} "
                             "must be a finite real number ≥ 0 (use μ = 0 for "
                             "frictionless).")
        if self.mu > 0 and self.tangent is None and self.J_f is None:
            raise ModelError(f"contact {self.name!r} has μ = {self.mu} > 0 but no tangent: "
                             "give `tangent=` (the contact point's tangential coordinate) "
                             "or `J_f=`.")

    @property
    def dim(self) -> int:
        """Number of tangent directions: 0 (frictionless), 1 (planar) or 2 (3D)."""
        if self.mu == 0 and self.tangent is None and self.J_f is None:
            return 0
        src = self.tangent if self.tangent is not None else self.J_f
        arr = np.asarray(src, dtype=object)
        if self.tangent is not None:
            return arr.size
        return 1 if arr.ndim == 1 else arr.shape[0]


class ContactSystem:
    """A rigid-body system with contacts, eq. (5).

    q, v:        generalized coordinates and velocities (lists of pydrake Variables, v = q̇).
    H, C:        inertia matrix (n×n) and Coriolis + gravity vector (n), expressions in q, v.
    contacts:    list of `Contact`.
    B, u:        optional input matrix (n×k) and input Variables (control design).
    angles:      rotational coordinates: sin/cos of them become s, c with s² + c² = 1.
    ignore:      cyclic coordinates dropped from the analysis state (x of a rolling wheel);
                 the dynamics and contacts must not depend on them.
    equilibrium: rest configuration q₀ (v = 0), dict {Variable: value} or array over q;
                 checked to be an equilibrium (see `check_equilibrium`).
    energy:      optional total energy expression (a natural Lyapunov candidate).
    parameters:  named physical parameters, recorded in certificates.
    shapes:      default {"inner": ..., "outer": ...} shapes for regional analysis (§IV-B),
                 expressions in q, v whose 1-sublevel sets are G_I (up to ρ) and G_O.
    mirror:      coordinates whose sign flips (with their velocities) under a reflection
                 that maps the system to itself, e.g. (x, θ) of the rimless wheel (its feet
                 swap). The analysis then searches mirror-invariant certificates and proves
                 each mirrored pair of contact conditions once; the pairing is verified
                 exactly, so a wrong declaration costs speed, never soundness.
    """

    def __init__(self, q, v, H, C, contacts, *, B=None, u=None, angles=(), ignore=(),
                 equilibrium=None, energy=None, name="system", parameters=None,
                 shapes=None, mirror=()):
        self._set_variables(q, v, u)
        in_q = {x.get_id(): x for x in self.q}
        in_qv = {**in_q, **{x.get_id(): x for x in self.v}}
        self._set_dynamics(H, C, B, in_qv)
        self._set_contacts(contacts, in_q)
        self.angles = _coordinates(angles, "angles", self.q)
        self.ignore = _coordinates(ignore, "ignore", self.q)
        self.energy = (_finite_expression(energy, "energy") if energy is not None else None)
        if self.energy is not None:
            _foreign(self.energy, in_qv, "energy", "the system's q and v")
        self.name = name
        self.parameters = dict(parameters or {})
        self._set_shapes(shapes, in_qv)
        self._set_rest(equilibrium, mirror)
        self._set_jacobians(in_q)
        self.check_equilibrium()

    # ------------------------------------------------------------ construction
    def _set_variables(self, q, v, u) -> None:
        """q, v, u as tuples of distinct pydrake Variables, with n = len(q) = len(v) > 0:
        every later check matches Variables by identity against these."""
        self.q = tuple(q)
        self.v = tuple(v)
        n = len(self.q)
        if n == 0 or len(self.v) != n:
            raise ModelError(f"q and v must have the same positive length; got {len(self.q)} "
                             f"and {len(self.v)}")
        self.u = tuple(u) if u is not None else ()
        for what, group in (("q", self.q), ("v", self.v), ("u", self.u)):
            for var in group:
                if not isinstance(var, Variable):
                    raise ModelError(f"{what} must hold pydrake Variables; got {var!r}")
        _check_distinct(self.q, self.v, self.u)
        self.n = n

    def _set_dynamics(self, H, C, B, in_qv) -> None:
        """H (n×n), C (n) and B (n×len(u), empty without inputs) as finite expressions in
        the system's own q and v only (the inputs enter through B u, not through H, C, B)."""
        n = self.n
        self.H = _expr_matrix(H, n, n, "H")
        self.C = np.array(_expr_vector(C, "C", n), dtype=object)
        if B is None:
            if self.u:
                raise ModelError("inputs u were given without B; pass B (n×len(u))")
            self.B = np.zeros((n, 0), dtype=object)
        else:
            self.B = _expr_matrix(B, n, len(self.u), "B")
        for what, arr in (("H", self.H), ("C", self.C), ("B", self.B)):
            for idx in np.ndindex(arr.shape):
                _foreign(arr[idx], in_qv, f"{what}{list(idx)}", "the system's q and v")

    def _set_contacts(self, contacts, in_q) -> None:
        """The contacts with distinct names (conditions and reports are keyed by them) and
        gaps φ that are finite expressions in q alone."""
        self.contacts = tuple(contacts)
        for i, c in enumerate(self.contacts):
            if not isinstance(c, Contact):
                raise ModelError(f"contacts[{i}] is {type(c).__name__}, expected Contact")
        names = [c.name or f"contact{i}" for i, c in enumerate(self.contacts)]
        if len(set(names)) != len(names):
            raise ModelError(f"contact names must be distinct: {names}")
        self.contact_names = tuple(names)
        for c, cname in zip(self.contacts, names):
            _foreign(_finite_expression(c.phi, f"φ of {cname}"), in_q, f"φ of {cname}",
                     "the system's q (a gap is a function of the configuration)")

    def _set_shapes(self, shapes, in_qv) -> None:
        """The default shapes; one given as an expression in q, v is checked now, so that a
        foreign or non-finite shape fails at construction (Polynomials in x and Gram
        matrices are checked where the analysis converts them, `shapes.shape_polynomial`)."""
        self.shapes = dict(shapes or {})
        for key, shape in self.shapes.items():
            if isinstance(shape, (Expression, Variable)) or _is_real(shape):
                _foreign(_finite_expression(shape, f"shape {key!r}"), in_qv,
                         f"shape {key!r}", "the system's q and v")

    def _set_rest(self, equilibrium, mirror) -> None:
        """q₀ (default 0) as finite numbers, and the mirror coordinates, each 0 at q₀: the
        reflection q → −q has to map the rest to itself."""
        self.q0 = self._as_q_array(equilibrium if equilibrium is not None
                                   else np.zeros(self.n))
        if not np.all(np.isfinite(self.q0)):
            raise ModelError(f"the equilibrium {self.q0.tolist()} must be finite numbers")
        self.mirror = _coordinates(mirror, "mirror", self.q)
        qids = [x.get_id() for x in self.q]
        for var in self.mirror:
            if self.q0[qids.index(var.get_id())] != 0.0:
                raise ModelError(f"mirror coordinate {var} is "
                                 f"{self.q0[qids.index(var.get_id())]} at the equilibrium; a "
                                 "reflection q → −q must fix the rest (shift the coordinate)")

    def _set_jacobians(self, in_q) -> None:
        """J and J_f of every contact (`_jacobians`), which must depend on q alone: an
        explicit J, J_f or a tangent may name velocities or another system's Variables."""
        self.J, self.J_f = self._jacobians()
        for J, Jf, cname in zip(self.J, self.J_f, self.contact_names):
            for e in J:
                _foreign(e, in_q, f"J of {cname}", "the system's q")
            for e in Jf.ravel():
                _foreign(e, in_q, f"J_f (tangent) of {cname}", "the system's q")

    # ------------------------------------------------------------------ inputs
    def _as_q_array(self, q) -> np.ndarray:
        if isinstance(q, dict):
            if not all(isinstance(k, Variable) for k in q):
                raise ModelError(f"a configuration dict is keyed by the system's Variables "
                                 f"(q = {list(self.q)}); got keys {list(q)}")
            ids = {k.get_id(): val for k, val in q.items()}
            missing = [x for x in self.q if x.get_id() not in ids]
            if missing:
                raise ModelError(f"configuration misses values for {missing} "
                                 f"({IDENTITY})")
            try:
                return np.array([float(ids[x.get_id()]) for x in self.q])
            except (TypeError, ValueError):
                raise ModelError(f"a configuration needs real numbers; got {q}") from None
        try:
            arr = np.asarray(q, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ModelError(f"a configuration needs {self.n} real numbers (q = "
                             f"{list(self.q)}), got {q!r}") from None
        if arr.size != self.n:
            raise ModelError(f"a configuration needs {self.n} values (q = {list(self.q)}), "
                             f"got {arr.size}")
        return arr

    def as_state(self, q, v=None) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) arrays from dicts keyed by Variables or arrays; v defaults to zero."""
        if isinstance(q, dict) and v is None:
            both = {k.get_id(): val for k, val in q.items()}
            qa = self._as_q_array({x: both[x.get_id()] for x in self.q})
            va = np.array([float(both.get(x.get_id(), 0.0)) for x in self.v])
            return qa, va
        qa = self._as_q_array(q)
        if v is None:
            return qa, np.zeros(self.n)
        if isinstance(v, dict):
            ids = {k.get_id(): val for k, val in v.items()}
            return qa, np.array([float(ids.get(x.get_id(), 0.0)) for x in self.v])
        va = np.asarray(v, dtype=float).ravel()
        if va.size != self.n:
            raise ModelError(f"v needs {self.n} values, got {va.size}")
        return qa, va

    def _jacobians(self):
        J, Jf = [], []
        for c, name in zip(self.contacts, self.contact_names):
            if c.J is not None:
                J.append(_expr_matrix(c.J, 1, self.n, f"J of {name}")[0])
            else:
                J.append(Jacobian([as_expression(c.phi)], self.q)[0])
            k = c.dim
            if k == 0:
                Jf.append(np.zeros((0, self.n), dtype=object))
            elif c.J_f is not None:
                Jf.append(_expr_matrix(c.J_f, k, self.n, f"J_f of {name}"))
            else:
                Jf.append(Jacobian(list(_expr_vector(c.tangent, f"tangent of {name}")),
                                   self.q))
        return tuple(J), tuple(Jf)

    # ------------------------------------------------------------- evaluation
    def _env(self, q, v=None):
        env = {x: float(val) for x, val in zip(self.q, q)}
        if v is not None:
            env.update({x: float(val) for x, val in zip(self.v, v)})
        return env

    def _eval(self, arr, env):
        with np.errstate(invalid="ignore"):   # object arrays of Expressions: no float flags
            return np.vectorize(lambda e: as_expression(e).Evaluate(env), otypes=[float])(arr)

    def gaps(self, q) -> np.ndarray:
        """φ_i(q) for every contact."""
        env = self._env(self._as_q_array(q))
        return np.array([as_expression(c.phi).Evaluate(env) for c in self.contacts])

    def check_equilibrium(self, tol: float = 1e-7):
        """Raise ModelError unless (q₀, 0) is an equilibrium: φ(q₀) ≥ 0 and contact forces
        with λ_N ≥ 0, |λ_T| ≤ μ λ_N (zero at open contacts) balance C(q₀, 0) − B u with
        u = 0. A linear program (3D cones by an inscribed 16-gon: feasible ⇒ equilibrium)."""
        q0 = self.q0
        phi = self.gaps(q0)
        bad = [(n, p) for n, p in zip(self.contact_names, phi) if p < -tol]
        if bad:
            raise ModelError("the equilibrium penetrates: " + ", ".join(
                f"φ({n}) = {p:.3g} < 0" for n, p in bad))
        env = self._env(q0, np.zeros(self.n))
        Cq = self._eval(self.C, env)
        cols, bounds, A_ub = [], [], []
        for i, c in enumerate(self.contacts):
            if phi[i] > tol:
                continue
            Ji = self._eval(self.J[i], env)
            Jfi = self._eval(self.J_f[i], env) if c.dim else np.zeros((0, self.n))
            base = len(cols)
            cols.append(Ji)
            bounds.append((0, None))
            for row in Jfi:
                cols.append(row)
                bounds.append((None, None))
            if c.dim == 1:
                for sign in (1, -1):  # ±λ_T − μ λ_N ≤ 0
                    A_ub.append((base, {base: -c.mu, base + 1: sign}))
            elif c.dim == 2:
                for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
                    A_ub.append((base, {base: -c.mu * np.cos(np.pi / 16),
                                        base + 1: np.cos(ang), base + 2: np.sin(ang)}))
        if not cols:
            if np.max(np.abs(Cq)) > tol:
                raise ModelError(
                    f"(q₀, 0) is not an equilibrium: no contact is closed at q₀ (φ = "
                    f"{np.round(phi, 6).tolist()}) and C(q₀, 0) = {np.round(Cq, 6).tolist()} "
                    "≠ 0. Choose a rest configuration where the body is supported.")
            return
        A_eq = np.array(cols).T
        A = np.zeros((len(A_ub), len(cols)))
        for r, (_, entries) in enumerate(A_ub):
            for j, val in entries.items():
                A[r, j] = val
        res = linprog(np.zeros(len(cols)), A_ub=A if len(A_ub) else None,
                      b_ub=np.zeros(len(A_ub)) if len(A_ub) else None,
                      A_eq=A_eq, b_eq=Cq, bounds=bounds, method="highs")
        if res.status != 0:
            raise ModelError(
                "(q₀, 0) is not an equilibrium: no contact forces with λ_N ≥ 0 inside the "
                f"friction cones balance C(q₀, 0) = {np.round(Cq, 6).tolist()} (closed "
                f"contacts: {[n for n, p in zip(self.contact_names, phi) if p <= tol]}). "
                "A rest that needs tensile (pulling) contact force or more friction than μ "
                "is not an equilibrium.")

    @cached_property
    def fingerprint(self) -> str:
        """A hash of the model (dynamics, contacts, equilibrium) for certificate files."""
        parts = [self.name, str(self.q), str(self.v), str(self.H.tolist()),
                 str(self.C.tolist()), str(self.B.tolist()), str(self.angles),
                 str(self.ignore), np.array2string(self.q0, precision=12), str(self.mirror)]
        for c, J, Jf in zip(self.contacts, self.J, self.J_f):
            parts += [str(c.phi), str(J.tolist()), str(Jf.tolist()), repr(c.mu)]
        return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]

    @cached_property
    def poly(self) -> "PolynomialModel":
        return PolynomialModel(self)

    def __repr__(self):
        return (f"ContactSystem({self.name!r}, n={self.n}, contacts={list(self.contact_names)}, "
                f"angles={list(self.angles)}, ignore={list(self.ignore)})")


@dataclass(frozen=True)
class PositionCoord:
    """How one configuration coordinate enters the polynomial state."""
    q: Variable
    index: int
    kind: str            # "translation", "angle" or "ignored"
    vars: tuple = ()     # (x̃,) or (s, w)


@dataclass(frozen=True, eq=False)
class StateMap:
    """(q, v) rows → the analysis state x (translations shifted by q₀, sin and 1 − cos of
    angles, ignored coordinates dropped, then v). Plain numbers only, so it pickles: the
    simulation workers (`simcheck`) evaluate certificates with it."""
    q0: np.ndarray
    coords: tuple               # (index, kind) per configuration coordinate

    def __call__(self, Q, V) -> np.ndarray:
        Q, V = np.atleast_2d(Q), np.atleast_2d(V)
        cols = []
        for index, kind in self.coords:
            d = Q[:, index] - self.q0[index]
            if kind == "translation":
                cols.append(d)
            elif kind == "angle":
                cols += [np.sin(d), 1 - np.cos(d)]
        return np.column_stack(cols + [V])


class PolynomialModel:
    """The polynomial form of a ContactSystem used by `conditions` (§III-E).

    x = positions (translations shifted by q₀; s, w of angles; ignored ones dropped) + v.
    Every map below is a `Polynomial` in x, reduced modulo the circle ideal. H⁻¹ enters
    as adj(H)/det(H) when H depends on q (det H > 0), or as the numeric inverse."""

    def __init__(self, system: ContactSystem):
        self.system = system
        coords, positions, pairs = [], [], []
        sub_shift, sub_sincos, angle_of = {}, {}, {}
        ignored_ids = {x.get_id() for x in system.ignore}
        angle_ids = {x.get_id() for x in system.angles}
        for i, qi in enumerate(system.q):
            if qi.get_id() in ignored_ids:
                coords.append(PositionCoord(qi, i, "ignored"))
            elif qi.get_id() in angle_ids:
                s, w = Variable(f"s_{qi.get_name()}"), Variable(f"w_{qi.get_name()}")
                t = Variable(f"d_{qi.get_name()}")
                angle_of[t.get_id()] = qi
                sub_shift[qi] = t + system.q0[i]
                sub_sincos[t] = (s, w)
                coords.append(PositionCoord(qi, i, "angle", (s, w)))
                positions += [s, w]
                pairs.append((s, w))
            else:
                xt = Variable(f"{qi.get_name()}~")
                sub_shift[qi] = xt + system.q0[i]
                coords.append(PositionCoord(qi, i, "translation", (xt,)))
                positions.append(xt)
        self.coords = tuple(coords)
        self.state_map = StateMap(np.array(system.q0, dtype=float),
                                  tuple((c.index, c.kind) for c in coords))
        self.positions = tuple(positions)
        self.velocities = system.v
        self.x = self.positions + self.velocities
        self.ideal = CircleIdeal(pairs)
        self._sub_shift = sub_shift
        self._angle_of = angle_of
        self._c_vars = {t.get_id(): (t, Variable("c"), sw) for t, sw in sub_sincos.items()}
        self._ignored = [c.q for c in coords if c.kind == "ignored"]

        name = system.name
        self.H = self._matrix(system.H, "H")
        self.C = self._vector(system.C, "C")
        self.B = self._matrix(system.B, "B") if system.u else np.zeros((system.n, 0), object)
        self.phi = tuple(self.convert(c.phi, f"φ of {n}")
                         for c, n in zip(system.contacts, system.contact_names))
        self.J = tuple(self._vector(J, f"J of {n}")
                       for J, n in zip(system.J, system.contact_names))
        self.J_f = tuple(self._matrix(Jf, f"J_f of {n}") if Jf.size else
                         np.zeros((0, system.n), dtype=object)
                         for Jf, n in zip(system.J_f, system.contact_names))
        self.energy = None
        if system.energy is not None:   # shifted so that the rest has zero energy
            E = self.convert(system.energy, "energy")
            self.energy = E - Polynomial(E.EvaluatePartial({x: 0.0 for x in self.x})
                                         .ToExpression())
        self.qdot = self._qdot()
        self._invert_H(name)
        # the slip direction of a 3D contact, u = (1 − w, s) on the unit circle: λ_T = μu
        # in (19) for friction="edges" (`conditions`); one pair serves every contact
        self.slip = ((Variable("s_slip"), Variable("w_slip"))
                     if any(c.dim == 2 for c in system.contacts) else None)
        self.mirror = self._mirror_signs()

    # ---------------------------------------------------------------- convert
    def convert(self, expr, what: str = "expression", inputs: bool = False) -> Polynomial:
        """An expression in the system's q, v (sin/cos of angles allowed; the inputs u too
        with `inputs`) → Polynomial in x (and u). ModelError for a variable that is not the
        system's (matched by identity: the same name from another instance is another
        variable), for an angle that enters other than through sin/cos, and for a term that
        is not polynomial after the substitution."""
        system = self.system
        if isinstance(expr, Polynomial):
            expr = expr.ToExpression()
        if not isinstance(expr, (Expression, Variable)) and not _is_real(expr):
            raise ModelError(f"{what} is {expr!r} ({type(expr).__name__}): give a pydrake "
                             "expression in the system's q and v")
        e = _finite_expression(expr, what)
        allowed = {x.get_id(): x for x in system.q + system.v + (system.u if inputs else ())}
        _foreign(e, allowed, what, "the system's q, v" + (" and u" if inputs else ""),
                 V_HINT)
        for var in e.GetVariables():
            if any(var.get_id() == x.get_id() for x in self._ignored):
                raise ModelError(f"{what} depends on the ignored coordinate {var}: only "
                                 "cyclic coordinates that nothing depends on may be ignored.")
        if self._sub_shift:
            e = e.Substitute(self._sub_shift)
        for t, c, (s, w) in self._c_vars.values():
            e = Substitute(e, {t: SinCos(s, c)})
            e = e.Substitute({c: 1 - w})
        left = {x.get_id() for x in e.GetVariables()}
        for t, _, _ in self._c_vars.values():
            if t.get_id() in left:
                th = self._angle_of[t.get_id()]
                raise ModelError(
                    f"{what} depends on the declared angle {th} other than through sin/cos "
                    f"(e.g. linearly, as a joint limit {th}_max − {th}): angles become s = "
                    f"sin, c = cos, so {th} itself has no polynomial form. Write it with "
                    f"sin/cos (e.g. sin({th}_max) − sin({th}), which has the same sign for "
                    f"|{th}|, |{th}_max| < π/2), or do not declare {th} in angles=.")
        indeterminates = self.x + (system.u if inputs else ())
        return _prune(self.ideal.reduce(to_polynomial(e, indeterminates, what)))

    def _vector(self, arr, what) -> np.ndarray:
        return np.array([self.convert(e, f"{what}[{i}]") for i, e in enumerate(arr)],
                        dtype=object)

    def _matrix(self, arr, what) -> np.ndarray:
        arr = np.asarray(arr, dtype=object)
        out = np.empty(arr.shape, dtype=object)
        for idx in np.ndindex(arr.shape):
            out[idx] = self.convert(arr[idx], f"{what}{list(idx)}")
        return out

    def _qdot(self) -> dict:
        """Time derivative of each position state variable, as a Polynomial."""
        out = {}
        for c in self.coords:
            vj = Polynomial(self.system.v[c.index])
            if c.kind == "translation":
                out[c.vars[0].get_id()] = vj
            elif c.kind == "angle":
                s, w = c.vars
                out[s.get_id()] = (1 - Polynomial(w)) * vj      # d/dt sin = cos θ̇
                out[w.get_id()] = Polynomial(s) * vj            # d/dt (1 − cos) = sin θ̇
        return out

    def _mirror_signs(self) -> dict:
        """{id: −1} for the state variables that flip under the declared reflection: x̃ and
        its velocity for a translation, s (not w) and the velocity for an angle; and the
        slip pair's s, as a reflection that swaps or fixes 3D feet (the stool's y → −y)
        flips their second tangent direction. Images are verified polynomial by polynomial
        (`sos.symmetry`), so a convention that does not match costs speed, not soundness."""
        flip = {q.get_id() for q in self.system.mirror}
        out = {}
        if flip and self.slip:
            out[self.slip[0].get_id()] = -1
        for c in self.coords:
            if c.q.get_id() in flip and c.kind != "ignored":
                out[c.vars[0].get_id()] = -1
            if c.q.get_id() in flip:
                out[self.system.v[c.index].get_id()] = -1
        return out

    def _invert_H(self, name):
        n = self.system.n
        constant = all(h.TotalDegree() == 0 for h in self.H.ravel())
        if constant:
            Hn = np.array([[h.ToExpression().Evaluate() for h in row] for row in self.H])
            if not np.allclose(Hn, Hn.T) or np.min(np.linalg.eigvalsh((Hn + Hn.T) / 2)) <= 0:
                raise ModelError(f"H of {name} must be symmetric positive definite; "
                                 f"eigenvalues {np.linalg.eigvalsh((Hn + Hn.T) / 2)}")
            inv = np.linalg.inv(Hn)
            self.Hadj = np.array([[Polynomial(float(inv[i, j])) for j in range(n)]
                                      for i in range(n)], dtype=object)
            self.detH = Polynomial(1.0)
        else:
            self.Hadj, self.detH = _adjugate(self.H, self.ideal)
            # det H > 0 must hold on the configurations analysed; checked on samples.
            self._check_det_positive(name)

    def _check_det_positive(self, name, samples=2000, seed=0):
        rng = np.random.default_rng(seed)
        sys = self.system
        qs = sys.q0 + rng.uniform(-np.pi, np.pi, size=(samples, sys.n))
        pts = np.array([self.state(q, np.zeros(sys.n)) for q in qs])
        d = evaluate(self.detH, self.x, pts)
        if np.min(d) <= 0:
            raise ModelError(f"det H of {name} is not positive on sampled configurations "
                             f"(min {np.min(d):.3g}); H must be positive definite.")

    def Hinv_times(self, vec) -> np.ndarray:
        """adj(H)·vec (or H⁻¹·vec for constant H): multiply by 1/det H to get H⁻¹·vec."""
        n = self.system.n
        return np.array([sum((self.Hadj[i, j] * vec[j] for j in range(n)),
                             Polynomial(0.0)) for i in range(n)], dtype=object)

    # ------------------------------------------------------------------ states
    def state(self, q, v) -> np.ndarray:
        """System coordinates (q, v) as arrays → the analysis state x."""
        return self.state_map(np.asarray(q, dtype=float), np.asarray(v, dtype=float))[0]

    def states(self, Q, V) -> np.ndarray:
        """Vectorised `state` over rows of Q and V."""
        return self.state_map(Q, V)

    @property
    def index(self) -> dict:
        """Variable id → column of x."""
        return {x.get_id(): i for i, x in enumerate(self.x)}


PRUNE = 1e-13


def _prune(p: Polynomial) -> Polynomial:
    """Drop the rounding residue of symbolic float arithmetic (e.g. sin² + cos² − 1 left as
    1e-21 after reduction): coefficients below PRUNE × the largest. Such terms would raise
    the polynomial's degree and every Gram basis built on it."""
    items = [(m, c.Evaluate()) for m, c in p.monomial_to_coefficient_map().items()]
    top = max([abs(c) for _, c in items] + [0.0])
    return Polynomial({m: Expression(c) for m, c in items if abs(c) > PRUNE * top})


def _adjugate(H, ideal):
    """adj(H) and det(H) as reduced Polynomials (small n: cofactor expansion)."""
    n = H.shape[0]

    def det(M):
        if M.shape[0] == 1:
            return M[0, 0]
        total = Polynomial(0.0)
        for j in range(M.shape[0]):
            minor = np.delete(np.delete(M, 0, axis=0), j, axis=1)
            term = M[0, j] * det(minor)
            total = total + term if j % 2 == 0 else total - term
        return total

    D = ideal.reduce(det(H))
    adj = np.empty((n, n), dtype=object)
    for i in range(n):
        for j in range(n):
            minor = np.delete(np.delete(H, j, axis=0), i, axis=1)
            cof = det(minor) if n > 1 else Polynomial(1.0)
            adj[i, j] = ideal.reduce(cof if (i + j) % 2 == 0 else -1 * cof)
    return adj, D


def from_lagrangian(q, v, kinetic, potential, contacts, **kwargs) -> ContactSystem:
    """Build H and C from kinetic energy T = ½ vᵀH(q)v and potential U(q):
    H = ∂²T/∂v², C = (∂(Hv)/∂q) v − ∂T/∂q + ∂U/∂q. The total energy T + U is recorded."""
    q, v = list(q), list(v)
    T, U = as_expression(kinetic), as_expression(potential)
    dT = Jacobian([T], v)[0]
    H = Jacobian(dT, v)
    with np.errstate(invalid="ignore"):   # object arrays of Expressions: no float flags
        Hv = H @ np.array(v, dtype=object)
        C = (Jacobian(Hv, q) @ np.array(v, dtype=object) - Jacobian([T], q)[0]
             + Jacobian([U], q)[0])
    return ContactSystem(q, v, H, C, contacts, energy=T + U, **kwargs)
