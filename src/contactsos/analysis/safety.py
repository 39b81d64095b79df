"""Safety verification, program (34), by bisection on the inner scale ρ.

  (9) and (19)–(25) on A (∩ G_O);  V ≥ 1 on A ∩ {g_O = 1} when G_O is given;
  V ≤ 1 on A ∩ {inner ≤ ρ};        V ≥ 1 on A ∩ X_u,j for every unsafe set j.

V need not be positive definite (§IV-C): the rests may form a set (a tail that sticks
anywhere on the wall). The certified set C, the component of Ω₁ ∩ A containing the rest, is
positively invariant and misses every X_u,j: no trajectory from G_I ∩ A reaches one.

Unsafe sets are basic semialgebraic, X_u = {u_k ≥ 0}, given as expressions in q, v (sin/cos
of angles allowed). A rational u_k = n_k/d_k is given as the pair (n_k, d_k) or as an
expression n/d; it is cleared by its denominator, whose positivity is checked on sampled
configurations and velocities (ModelError otherwise)."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind
from scipy.optimize import minimize

from ..conditions import boundary_condition, inner_condition, lyapunov_conditions, unsafe_condition
from ..errors import ModelError
from ..model import ContactSystem
from ..poly import as_expression, compile_polynomial, evaluate
from ..sos import CompileOptions, SOSProblem
from .certify import N_SAMPLES
from .common import candidate, problem_mirror
from .region import _scaled, _scaled_widths, bisect_rho, default_shapes
from .result import Result
from .shapes import sampling_widths, shape_polynomial

__all__ = ["verify_safety", "unsafe_polynomials", "first_contact"]


def _numerator(system: ContactSystem, item, what: str):
    """A polynomial u with {item ≥ 0} = {u ≥ 0}: item itself, or a rational's numerator."""
    if isinstance(item, tuple) and len(item) == 2:
        num, den = item
    else:
        e = as_expression(item)
        if e.get_kind() == ExpressionKind.Div:
            num, den = e.Unapply()[1]
        else:
            return system.poly.convert(e, what)
    D = system.poly.convert(den, f"denominator of {what}")
    _check_positive(system, D, what)
    return system.poly.convert(num, f"numerator of {what}")


def _check_positive(system, D, what, n=20_000, seed=0):
    """The denominator must be > 0 wherever it is cleared: checked on samples of q (every
    angle over a full turn, translations ±2 about the rest) and v (±10)."""
    rng = np.random.default_rng(seed)
    Q = system.q0 + rng.uniform(-np.pi, np.pi, (n, system.n))
    V = rng.uniform(-10, 10, (n, system.n))
    d = evaluate(D, system.poly.x, system.poly.states(Q, V))
    if not np.min(d) > 0:
        raise ModelError(f"the denominator of {what} is not positive on sampled states (min "
                         f"{np.min(d):.3g}): clear it by a denominator known to be > 0 "
                         "(e.g. det H or its square) or give the set as a polynomial")


def unsafe_polynomials(system: ContactSystem, unsafe) -> dict:
    """{name: [u_k as Polynomials in x]} from {name: item or [items]} or one set's [items];
    an item is an expression or a (numerator, denominator) pair."""
    named = unsafe.items() if isinstance(unsafe, dict) else [("X_u", unsafe)]
    out = {}
    for name, items in named:
        items = items if isinstance(items, list) else [items]
        out[name] = [_numerator(system, it, f"unsafe set {name!r}[{k}]")
                     for k, it in enumerate(items)]
        if not out[name]:
            raise ModelError(f"unsafe set {name!r} has no defining inequality")
    if not out:
        raise ModelError("verify_safety needs at least one unsafe set")
    return out


def first_contact(system: ContactSystem, shape, sets, starts: int = 2000, seed: int = 0) -> float:
    """min shape(x) over A ∩ {u_k ≥ 0 ∀k} — the ρ at which {shape < ρ} first meets the set
    (an upper bound on any verifiable ρ). Sampled starts refined by SLSQP in (q, v)."""
    pm = system.poly
    rng = np.random.default_rng(seed)
    keep = [i for i, c in enumerate(pm.coords) if c.kind != "ignored"]
    n = system.n

    def x_of(z):
        q = system.q0.copy()
        q[keep] += z[:len(keep)]
        return pm.state(q, z[len(keep):])[None, :]

    def val(P):
        f = compile_polynomial(P, pm.x)
        return lambda z: float(f(x_of(z))[0])

    cons = [{"type": "ineq", "fun": val(u)} for u in sets]
    cons += [{"type": "ineq", "fun": val(phi)} for phi in pm.phi]
    Z = np.column_stack([rng.uniform(-np.pi, np.pi, (starts, len(keep))),
                         rng.uniform(-6, 6, (starts, n))])
    X = np.array([x_of(z)[0] for z in Z])
    ok = np.ones(starts, bool)
    for P in list(sets) + list(pm.phi):
        ok &= evaluate(P, pm.x, X) >= 0
    if not ok.any():
        return np.inf
    vals = evaluate(shape, pm.x, X)
    best = np.inf
    for z in Z[ok][np.argsort(vals[ok])[:20]]:
        res = minimize(val(shape), z, constraints=cons, method="SLSQP",
                       options={"maxiter": 200, "ftol": 1e-12})
        if res.success and all(c["fun"](res.x) >= -1e-9 for c in cons):
            best = min(best, res.fun)
    return float(best)


def verify_safety(system: ContactSystem, unsafe, *, inner=None, outer=None, degree: int = 4,
                  method: str = "bisection", solver: str = "clarabel", max_iters: int = 10,
                  tol: float = 0.01, rho_max: float | None = None, friction: str = "edges",
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, progress=None) -> Result:
    """Program (34): the largest {inner < ρ} ∩ A from which no trajectory reaches an unsafe
    set, for a V of `degree`. `unsafe`: {name: [u_k, ...]} with X_u = {u_k ≥ 0} (see the
    module docstring for rational u_k). outer=None means G_O = ℝⁿ (the glider's choice).
    The bisection starts at the first-contact bound min{inner : A ∩ X_u} (reported per set
    in stats["first_contact"], the tightest set named in stats["tightest"])."""
    if method != "bisection":
        raise ValueError(f"verify_safety supports method='bisection', got {method!r}")
    sets = unsafe_polynomials(system, unsafe)
    d_inner, d_outer = default_shapes(system)
    shape = shape_polynomial(system, d_inner if inner is None else inner, "inner")
    g_O = None
    if outer is not None or "outer" in (system.shapes or {}):
        g_O = shape_polynomial(system, d_outer if outer is None else outer, "outer")
    widths = sampling_widths(system, g_O)
    options = _scaled(system, options, widths)
    widths = _scaled_widths(options, widths)
    bounds = {name: first_contact(system, shape, us) for name, us in sets.items()}
    tightest = min(bounds, key=bounds.get)
    hi = rho_max if rho_max is not None else bounds[tightest]
    if not np.isfinite(hi):
        raise ModelError("no admissible unsafe state was found to bound ρ; pass rho_max")
    mirror = problem_mirror(system, options, shape, g_O, *[u for us in sets.values() for u in us])
    V, decision = candidate(system, degree, mirror=mirror)

    def problem_at(rho):
        conds = lyapunov_conditions(system, V, region=g_O, positivity=None, friction=friction)
        if g_O is not None:
            conds.append(boundary_condition(system, V, g_O))
        conds.append(inner_condition(system, V, (1.0 / rho) * shape))
        conds += [unsafe_condition(system, V, us, name) for name, us in sets.items()]
        return SOSProblem(conds, decision, mirror=mirror)

    found = bisect_rho(problem_at, hi, solver, options, solver_options, n_samples, widths,
                       max_iters, tol, progress)
    return found.result("safety", system, V, shape, g_O, first_contact=bounds,
                        tightest=tightest, friction=friction)
