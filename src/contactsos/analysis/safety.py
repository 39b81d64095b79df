"""Safety verification, program (34), by bisection on the inner scale ρ.

  (9) and (19)–(25) on A (∩ G_O);  V ≥ 1 on A ∩ {g_O = 1} when G_O is given;
  V ≤ 1 on A ∩ {inner ≤ ρ};        V ≥ 1 on A (∩ G_O) ∩ X_u,j for every unsafe set j.

V need not be positive definite (§IV-C): the rests may form a set (a tail that sticks
anywhere on the wall). The certified set C, the component of Ω₁ ∩ A containing the rest, is
positively invariant and misses every X_u,j: no trajectory from G_I ∩ A reaches one.

Unsafe sets are basic semialgebraic, X_u = {u_k ≥ 0}, given as expressions in q, v (sin/cos
of angles allowed) or Polynomials in the analysis state x. A rational u_k = n_k/d_k is given
as the pair (n_k, d_k) or as an expression n/d; it is cleared by its denominator, whose
positivity is checked on sampled configurations and velocities (ModelError otherwise). A set
given as a `model.Cover` is proved through its pieces (X_u ⊆ ∪ pieces, so V ≥ 1 on each
implies V ≥ 1 on X_u): the glider's foot-force set by half-planes of degree 4 instead of
‖N‖² − L²D² of degree 7.

Two reformulations keep the perching glider (§V-C) tractable and its programs feasible;
both prove the same conditions (docs/benchmarks.md has the measurements):
- H⁻¹ lifted (`lyapunov_conditions(lift=z)`): when H depends on q, H⁻¹f becomes
  indeterminates z with H z = f, instead of clearing det H (§V-C). An energy-degree V then
  gives conditions of degree 4 instead of 6, which halves the glider's largest Gram block.
- growth weight (`unsafe_conditions`): V ≥ 1 on X_u is proved as (1 + ‖y‖²)^k (V − 1) ≥ 0
  when some u_k has a higher degree than V in the non-angle coordinates y (velocities,
  translations). Without it no certificate exists: at points of X_u, σ₀ = V − 1 − Σσ_k u_k
  − … ≥ 0 with σ_k ≥ 0 cannot hold as |y| → ∞ when σ_k u_k outgrows V (the glider's foot
  force grows like ‖v‖⁴ on X_u and an energy-degree V like ‖v‖², so σ_k ≡ 0 would be
  forced and V − 1 ≥ 0 would have to hold on all of A)."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.symbolic import ExpressionKind, Polynomial
from scipy.optimize import minimize

from ..conditions import UNSAFE_PREFIX, Claim, lifted_variables, unsafe_conditions
from ..errors import ModelError
from ..model import ContactSystem, Cover
from ..poly import as_expression, compile_polynomial, evaluate
from ..sos import CompileOptions, SOSProblem
from ..defaults import N_SAMPLES
from .common import (candidate, check_arguments, claim_problem, fixed_polynomial, guard_size,
                     problem_mirror)
from .bisection import bisect_rho
from .regional import scaled_options, scaled_widths
from .result import Result
from .shapes import default_shapes, lifted_scale, sampling_widths, shape_polynomial

__all__ = ["verify_safety", "safety_program", "unsafe_polynomials", "proved_polynomials",
           "first_contact", "unsafe_conditions"]


def _numerator(system: ContactSystem, item, what: str):
    """A polynomial u with {item ≥ 0} = {u ≥ 0}: item itself, or a rational's numerator.
    Items (and a pair's parts) are expressions in q, v or Polynomials in x."""
    if isinstance(item, tuple) and len(item) == 2:
        num, den = item
    elif isinstance(item, Polynomial):
        return fixed_polynomial(system, item, what, shift=False)
    else:
        e = as_expression(item)
        if e.get_kind() == ExpressionKind.Div:
            num, den = e.Unapply()[1]
        else:
            return system.poly.convert(e, what)
    D = fixed_polynomial(system, den, f"denominator of {what}", shift=False)
    _check_positive(system, D, what)
    return fixed_polynomial(system, num, f"numerator of {what}", shift=False)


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


def _named_sets(unsafe):
    named = list(unsafe.items() if isinstance(unsafe, dict) else [("X_u", unsafe)])
    if not named:
        raise ModelError("verify_safety needs at least one unsafe set")
    return named


def _set_polynomials(system: ContactSystem, name: str, items) -> list:
    items = items if isinstance(items, list) else [items]
    if not items:
        raise ModelError(f"unsafe set {name!r} has no defining inequality")
    return [_numerator(system, it, f"unsafe set {name!r}[{k}]") for k, it in enumerate(items)]


def _polynomial_sets(system: ContactSystem, unsafe, pieces: bool = True):
    """(exact, proved): {name: [u_k]} of the sets as given, and of what (34) proves — every
    `Cover` by its pieces, named "name [k/K]"; a plain set is converted once for both."""
    exact, proved = {}, {}
    for name, items in _named_sets(unsafe):
        if not isinstance(items, Cover):
            exact[name] = proved[name] = _set_polynomials(system, name, items)
            continue
        exact[name] = _set_polynomials(system, name, list(items.exact))
        K = len(items.pieces)
        for k, piece in enumerate(items.pieces if pieces else ()):
            proved[f"{name} [{k}/{K}]"] = _set_polynomials(system, f"{name} [{k}/{K}]",
                                                           list(piece))
    return exact, proved


def unsafe_polynomials(system: ContactSystem, unsafe) -> dict:
    """{name: [u_k as Polynomials in x]} from {name: item, [items] or Cover} or one set's
    [items]; an item is an expression in q, v, a Polynomial in x, or a (numerator,
    denominator) pair. A `Cover` gives its exact set (for bounds and plots;
    `proved_polynomials` gives what is proved)."""
    return _polynomial_sets(system, unsafe, pieces=False)[0]


def proved_polynomials(system: ContactSystem, unsafe) -> dict:
    """As `unsafe_polynomials`, with every `Cover` replaced by its pieces, named
    "name [k/K]": the sets on which (34) proves V ≥ 1."""
    return _polynomial_sets(system, unsafe)[1]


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


def _sampled_margins(verdict, sets) -> dict:
    """{set: least sampled value of its proved V − 1} from the certificate's sampled checks
    (a Cover's pieces pooled under its name): the set whose margin is smallest is the one
    the certificate comes closest to — for the glider the foot force, though G_I meets the
    nose set first."""
    out = {}
    for check in verdict.samples:
        name = check.name.removeprefix(UNSAFE_PREFIX)
        if name == check.name or not check.samples:
            continue
        base = name.rsplit(" [", 1)[0] if name not in sets else name
        out[base] = min(out.get(base, np.inf), float(check.worst))
    return out


def verify_safety(system: ContactSystem, unsafe, *, inner=None, outer=None, degree: int = 4,
                  method: str = "bisection", quadratic_in_v: bool = False,
                  lift: bool | None = None, solver: str = "clarabel", max_iters: int = 10,
                  tol: float = 0.01, rho_max: float | None = None, friction: str = "edges",
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, progress=None) -> Result:
    """Program (34): the largest {inner < ρ} ∩ A from which no trajectory reaches an unsafe
    set, for a V of `degree`. `unsafe`: {name: [u_k, ...]} with X_u = {u_k ≥ 0} (see the
    module docstring for rational u_k). outer=None means G_O = ℝⁿ (the paper's choice for
    the glider); with a G_O, V ≥ 1 on X_u is proved on A ∩ G_O only (`unsafe_condition`) —
    how the glider's general quartic gets past the energy (outer = E/0.1 J).
    The bisection starts at the first-contact bound min{inner : A ∩ X_u} (reported per set
    in stats["first_contact"], the tightest set named in stats["tightest"]; the set the
    certificate comes closest to, by sampled margins of V − 1, in stats["binding"]). With an
    energy E, stats["energy_level"] is the largest level E* whose sublevel set meets no
    unsafe set (per set: stats["energy_levels"]) and stats["energy_rho"] the largest ρ with
    {inner < ρ} ∩ A ⊆ {E < E*}: what V = E/E* verifies (§V-C: a V of the energy's degree
    recovers it).

    quadratic_in_v: search V = V₀(q) + vᵀP(q)v only, the energy's structure (degree 3 is the
    glider's energy degree). Odd velocity terms, which conditions holding for all v force
    to (nearly) vanish, are left out: same SDP blocks, better conditioned
    (docs/benchmarks.md).
    lift: pose (9), (19)–(25) with H⁻¹ lifted (`lyapunov_conditions(lift=...)`; default:
    when H depends on q), z scaled by its size at the rest. Without G_O, translations and
    velocities are scaled by the half-widths of G_I at the bound (CompileOptions.scale) and
    sampled in twice that box, angles over the full turn."""
    check_arguments(degree=degree, n_samples=n_samples, max_iters=max_iters, tol=tol)
    if method != "bisection":
        raise ModelError(f"verify_safety supports method='bisection', got {method!r}")
    if rho_max is not None and not (np.isfinite(rho_max) and rho_max > 0):
        raise ModelError(f"rho_max = {rho_max}: the first ρ to try must be a number > 0")
    sets, proved = _polynomial_sets(system, unsafe)    # exact: bounds, energy; proved: (34)
    shape, g_O = _safety_shapes(system, inner, outer)
    bounds = {name: first_contact(system, shape, us) for name, us in sets.items()}
    tightest = min(bounds, key=bounds.get)
    hi = rho_max if rho_max is not None else bounds[tightest]
    if not np.isfinite(hi):
        raise ModelError("no admissible unsafe state was found to bound ρ; pass rho_max")
    if lift is None:
        lift = any(h.TotalDegree() > 0 for h in system.poly.H.ravel())
    options, widths = _safety_frame(system, shape, g_O, hi, options, lift)
    guard_size(system, degree, options, lift, progress)
    mirror = problem_mirror(system, options, shape, g_O,
                            *[u for us in proved.values() for u in us])
    V, decision = candidate(system, degree, mirror=mirror,
                            keep=(lambda dv, d: dv in (0, 2)) if quadratic_in_v else None)
    unsafe = tuple((name, tuple(us)) for name, us in proved.items())
    found = bisect_rho(lambda rho: safety_program(
        system, V, decision, shape, rho, unsafe, g_O=g_O, friction=friction, lift=lift,
        mirror=mirror), hi, solver, options, solver_options, n_samples, widths, max_iters, tol,
        progress)
    margins = _sampled_margins(found.best[1], sets) if found.best else {}
    return found.result("safety", system, shape, g_O, first_contact=bounds,
                        tightest=tightest, unsafe_margins=margins,
                        binding=min(margins, key=margins.get) if margins else None,
                        friction=friction, lift=lift, quadratic_in_v=quadratic_in_v,
                        **_energy_bounds(system, shape, sets))


def safety_program(system: ContactSystem, V, decision, shape, rho, unsafe, *, g_O=None,
                   friction: str = "edges", lift: bool = False, mirror=None) -> SOSProblem:
    """Program (34) at a fixed inner scale: the SOSProblem for trial ρ. unsafe: ((name,
    (u_k, ...)), ...), the proved sets (`proved_polynomials`) as Polynomials in x."""
    claim = Claim("safety", V, g_O=g_O, g_I=(1.0 / rho) * shape, inner="sublevel",
                  friction=friction, lift=bool(lift), unsafe=tuple(unsafe))
    return claim_problem(system, claim, decision, mirror=mirror)


def _safety_shapes(system: ContactSystem, inner, outer):
    """The inner shape and G_O (None: ℝⁿ, unless the system declares an outer shape)."""
    if inner is None:
        inner = default_shapes(system, need=("inner",)).inner
    shape = shape_polynomial(system, inner, "inner")
    g_O = None
    if outer is None and "outer" in (system.shapes or {}):
        outer = system.shapes["outer"]
    if outer is not None:
        g_O = shape_polynomial(system, outer, "outer")
    return shape, g_O


def _energy_bounds(system: ContactSystem, shape, sets) -> dict:
    """With an energy E: the largest level E* whose sublevel set meets no unsafe set (per
    set too) and the largest ρ with {shape < ρ} ∩ A ⊆ {E < E*}; {} without one."""
    if system.poly.energy is None:
        return {}
    E = system.poly.energy
    levels = {name: first_contact(system, E, us) for name, us in sets.items()}
    level = min(levels.values())
    if not np.isfinite(level):
        return {}
    return {"energy_level": level, "energy_levels": levels,
            "energy_rho": first_contact(system, shape, [E - level])}


def _safety_frame(system: ContactSystem, shape, g_O, hi, options, lift):
    """Compile options and sampling half-widths in the frame of G_O, or without one of
    G_I at the bound hi (sampled in twice its box, angles over the full turn); with the
    lifted z scaled by their size at the rest."""
    frame = g_O if g_O is not None else (1.0 / hi) * shape
    widths = sampling_widths(system, frame)
    options = scaled_options(system, options, frame)
    if g_O is None:
        angles = {x.get_id() for pair in system.poly.ideal.pairs for x in pair}
        widths = {vid: 2 * w for vid, w in widths.items() if vid not in angles}
    widths = scaled_widths(options, widths)
    if lift:    # eliminating z through a row of H z = f with a constant entry raises degrees
        z = lifted_variables(system)
        options = dataclasses.replace(options, eliminate=False, scale=options.scale + tuple(
            (x.get_id(), lifted_scale(system)) for x in z))
    return options, widths
