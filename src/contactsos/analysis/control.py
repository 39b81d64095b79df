"""Control design (§IV-D): a polynomial feedback u(x) and a regional certificate for the
closed loop, by Algorithm 1's alternation on program (33) with the controlled dynamics (35).

(35) pairs V with u; (33) pairs G_O with its S-procedure multipliers, and its inclusion
G_I ∩ A ⊆ Ω₁ pairs V or G_I with theirs. Every step below is one convex program:

  INITIALIZE  u, G_O, G_I fixed: (33) with V ≤ 1 on A ∩ G_I for the inclusion, no cost
              → V and the G_O multipliers.
  ITERATIONA  V ← γV; G_I and the G_O multipliers fixed; maximise γ over γ, u and G_O
              (G_O ⪰ 0, G_I − G_O ⪰ 0, i.e. G_I ⊆ G_O) → u, G_O and σ_I.
  ITERATIONB  u, G_O and σ_I fixed → V, G_I = G_O + D (D ⪰ 0) and the G_O multipliers;
              cost Trace G_I.

The bilinear products of ITERATIONA are removed exactly, without bisection on γ:
- γ·u: (35) for γV is γ > 0 times (35) for V, so it is imposed for V: u enters linearly and
  γ not at all; so are the impact conditions (19)–(25), which do not involve u.
- positivity γV − ε‖x‖² ≥ 0 and γV ≥ 1 on A ∩ ∂G_O are linear in γ for the fixed V (and
  in G_O, its multipliers being fixed).
- γ·σ_Ω: (33) writes the inclusion as g_I ≥ 1 on A ∖ Ω₁, whose multiplier σ_Ω of V ≥ 1
  would multiply γ. The same inclusion, stated as γV ≤ 1 on A ∩ G_I (the form INITIALIZE
  uses), is linear in γ for the fixed G_I; its multiplier σ_I of g_I ≤ 1 is the "Ω₁
  multiplier" that ITERATIONB then fixes, which makes that condition linear in V and G_I.
  (Measured on the wall pendulum: with the containment form instead, σ_Ω of a quartic V,
  found by a second program after the γ step, became infeasible as soon as ITERATIONA had
  moved G_O — a constant σ_Ω cannot follow a quartic V across a larger G_O.)
Each step's solution is feasible for the next (γ = 1 with the previous G_O multipliers;
γV and G_I with σ_I), so Trace G_I cannot grow except by solver tolerance. Nothing pushes
ITERATIONA's G_O outwards but the solver: its interior-point solution lies inside the set
of feasible G_O at the optimal γ, not on its inner boundary G_I, and that is what lets G_O
and then G_I grow from one iteration to the next.

Iterates are treated as in `alternation.py`: each step is regularised, projected and checked
independently, and an "AlmostSolved" iterate whose certificate passes the check is continued
from. The loop stops (Algorithm 1, line 9) when an iteration improves Trace G_I by less than
`eps` (relative), when a step is not accepted, or after `max_iters`. What is reported comes
from a final program with u, G_I, G_O numeric and V and every multiplier free, SOLVED and
checked (`certify_controller`). Every completed iteration is written to the `checkpoint`
file (JSON), from which a later call resumes; Ctrl-C certifies the best iterate so far."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from typing import Callable

import numpy as np
from pydrake.symbolic import (Expression, MonomialBasis, Polynomial, Variable, Variables, cos,
                              sin)

from ..certificate import polynomial_from_json, polynomial_to_json, write_atomic
from ..conditions import Claim, inner_condition, quadratic_form
from ..errors import CertificateError, ModelError
from ..model import ContactSystem
from ..sos import CompileOptions, Putinar, SOSProblem, Status
from ..sos.symmetry import Mirror, equal
from .alternation import (FINAL_TRIES, _accept, _inner_within, _shape_matrix, _value,
                          _weighted_trace, fixed_outer_multipliers, improve_trace, initialize,
                          outer_multiplier_table)
from .certify import N_SAMPLES
from .common import (candidate, check_arguments, claim_problem, fixed_polynomial, guard_size,
                     kept_monomials, multiplier_polynomials, numeric, numeric_claim,
                     solve_certified)
from .region import outer_conditions, region_setup
from .result import Result
from .shapes import containment_limit, quadratic_matrix

__all__ = ["design_controller", "certify_controller", "closed_loop_problem",
           "controller_candidate", "controller_function", "controller_polynomials",
           "input_parities",
           "load_checkpoint", "CHECKPOINT_SCHEMA"]

CHECKPOINT_SCHEMA = "contactsos-control-checkpoint/1"
INNER, INNER_LABEL = "V ≤ 1 on G_I", "g_I ≤ 1"     # G_I ∩ A ⊆ Ω₁ and its constraint's label
GAMMA_SETTLED = 1e-3        # |γ − 1| below which ITERATIONA skips max γ (`_iteration`)
# structure → (V's monomials, u's monomials) kept, by (velocity degree, total degree)
STRUCTURES = {
    "general": (lambda dv, d: True, lambda dv, d: True),
    # V = V₀(q) + r(q)ᵀv + vᵀPv, P constant; u = u₀(q) + K(q)v
    "mechanical": (lambda dv, d: dv <= 1 or (dv == 2 and d == 2), lambda dv, d: dv <= 1),
}


def _structure(system: ContactSystem, structure: str, options: CompileOptions):
    """(V's filter, u's filter, options) for a `structure` (design_controller's docstring):
    "mechanical" also holds every multiplier's velocity degree to its condition's."""
    if structure not in STRUCTURES:
        raise ModelError(f"structure={structure!r}: choose one of {sorted(STRUCTURES)}")
    keep_V, keep_u = STRUCTURES[structure]
    velocities = tuple(v.get_id() for v in system.poly.velocities)
    if structure != "general" and velocities not in options.graded:
        options = dataclasses.replace(options, graded=options.graded + (velocities,))
    return keep_V, keep_u, options


# ----------------------------------------------------------------------- controllers
def controller_polynomials(system: ContactSystem, controller) -> list[Polynomial]:
    """A controller (expressions in q, v with sin/cos of the angles, or Polynomials in x;
    None: u = 0) as Polynomials in the analysis state x. It must have one entry per input
    and vanish at the rest, so that the rest stays an equilibrium of the closed loop."""
    pm = system.poly
    k = pm.B.shape[1]
    if k == 0:
        raise ModelError(f"{system.name} has no inputs (B is n×0): there is nothing to "
                         "control; give ContactSystem B= and u=")
    if controller is None:
        return [Polynomial() for _ in range(k)]
    entries = list(controller)
    if len(entries) != k:
        raise ModelError(f"the controller has {len(entries)} entries; {system.name} has {k} "
                         "inputs")
    ids = {x.get_id() for x in pm.x}
    out = []
    for j, e in enumerate(entries):
        if isinstance(e, Polynomial) and all(v.get_id() in ids for v in e.indeterminates()):
            P = pm.ideal.reduce(e)
        else:
            P = pm.convert(e, f"controller[{j}]")
        at_rest = float(P.EvaluatePartial({x: 0.0 for x in pm.x}).ToExpression().Evaluate())
        if abs(at_rest) > 1e-9:
            raise ModelError(f"controller[{j}] is {at_rest:.4g} at the rest, not 0: the rest "
                             "would not be an equilibrium of the closed loop")
        out.append(P)
    return out


def input_parities(system: ContactSystem, mirror: Mirror | None) -> list[int] | None:
    """How each input transforms under the mirror T (u_k∘T = ±u_k) for Bu to transform as a
    generalized force, or None when B gives an input no consistent parity."""
    if mirror is None:
        return None
    pm = system.poly
    vel_sign = [-1 if v.get_id() in mirror.flip else 1 for v in pm.velocities]
    out = []
    for k in range(pm.B.shape[1]):
        signs = set()
        for j in range(system.n):
            b = pm.B[j, k]
            if equal(b, Polynomial()):
                continue
            for s in (1, -1):
                if equal(mirror.apply(b), s * b):
                    signs.add(s * vel_sign[j])
                    break
            else:
                return None
        if len(signs) > 1:
            return None
        out.append(signs.pop() if signs else 1)
    return out


def controller_candidate(system: ContactSystem, degree: int, parities=None,
                         mirror: Mirror | None = None, name: str = "u", keep=None
                         ) -> tuple[list[Polynomial], list]:
    """u_k(x) with unknown coefficients over the standard monomials of degree 1..`degree`
    (u(0) = 0), restricted to parity parities[k] under the mirror when given and to the
    monomials `kept_monomials` keeps."""
    if degree < 1:
        raise ModelError(f"a feedback law needs degree ≥ 1, got {degree}")
    pm = system.poly
    monos = kept_monomials(system, [m for m in MonomialBasis(Variables(list(pm.x)), degree)
                                    if m.total_degree() > 0 and pm.ideal.is_standard(m)],
                           keep)
    u, variables = [], []
    for k in range(pm.B.shape[1]):
        mk = [m for m in monos if parities is None or mirror.sign(m) == parities[k]]
        coeffs = [Variable(f"{name}{k}_{j}") for j in range(len(mk))]
        variables += coeffs
        u.append(Polynomial({m: Expression(c) for m, c in zip(mk, coeffs)}))
    return u, variables


def controller_function(system: ContactSystem, controller) -> Callable:
    """u(q, v) -> array of inputs, for `simulate(..., controller=)`: the Polynomials in x
    rewritten in the system's q, v (x̃ = q − q₀, s = sin(q − q₀), w = 1 − cos(q − q₀)) and
    compiled to numpy (`simulate.compile_function`)."""
    from ..simulate import compile_function
    pm = system.poly
    back = {}
    for c in pm.coords:
        d = system.q[c.index] - system.q0[c.index]
        if c.kind == "translation":
            back[c.vars[0]] = d
        elif c.kind == "angle":
            back[c.vars[0]], back[c.vars[1]] = sin(d), 1 - cos(d)
    exprs = [P.ToExpression().Substitute(back)
             for P in controller_polynomials(system, controller)]
    return compile_function(system, exprs)


def _in_basis(P: Polynomial, U: Polynomial) -> bool:
    """Every monomial of the numeric P is one that the candidate U can hold."""
    allowed = set(U.monomial_to_coefficient_map())
    return all(m in allowed or abs(c.Evaluate()) <= 1e-12
               for m, c in P.monomial_to_coefficient_map().items())


# ------------------------------------------------------------------------ conditions
def _control_mirror(system, mirror, controller, *fixed):
    """The mirror while the fixed polynomials are invariant and each u_k has the parity its
    input needs (`input_parities`); with those parities. (None, None) otherwise."""
    parities = input_parities(system, mirror)
    if parities is None or not all(mirror.invariant(P) for P in fixed):
        return None, None
    if not all(equal(mirror.apply(P), s * P) for P, s in zip(controller, parities)):
        return None, None
    return mirror, parities


# ------------------------------------------------------------------------- final step
def closed_loop_problem(system: ContactSystem, u: list, V, g_I, g_O, *, V_degree: int = 4,
                        eps: float = 1e-3, friction: str = "edges",
                        options: CompileOptions | None = None, structure: str = "general"):
    """(33) with (35) for the closed loop u (Polynomials in x) on the shapes g_I, g_O, every
    multiplier free; V None: a V of V_degree and `structure` is searched. Returns the
    SOSProblem, its compile options, the sampling half-widths, V and g_I, g_O as
    Polynomials."""
    shape, g_On, options, widths, mirror = region_setup(system, g_I, g_O, options)
    keep_V, _, options = _structure(system, structure, options)
    if V is None:
        mirror, _ = _control_mirror(system, mirror, u)
        V, decision = candidate(system, V_degree, mirror=mirror, keep=keep_V)
    else:
        V, decision = fixed_polynomial(system, V, "V", shift=False), []
        mirror, _ = _control_mirror(system, mirror, u, V)
    claim = Claim("control", V, g_O=g_On, g_I=shape, inner="sublevel", controller=tuple(u),
                  eps=eps, friction=friction)
    return (claim_problem(system, claim, decision, mirror=mirror), options, widths, V, shape,
            g_On)


def certify_controller(system: ContactSystem, controller, V, g_I, g_O, *,
                       V_degree: int = 4, solver: str = "clarabel", eps: float = 1e-3,
                       friction: str = "edges", options: CompileOptions | None = None,
                       solver_options=None, n_samples: int = N_SAMPLES, history=(),
                       stats=None, reason: str = "", structure: str = "general") -> Result:
    """The closed-loop certificate (33) with (35) for a given u, G_I, G_O and V — every
    multiplier free — solved and checked independently; V None: a V of V_degree is searched
    too (INITIALIZE's program on these shapes), of the given `structure`
    (`design_controller`; "mechanical" also caps every multiplier's velocity degree, with
    a given V too). Verified means the closed loop u keeps the component of Ω₁ ∩ A at
    the rest invariant, with G_I ∩ G_O ∩ A inside it."""
    check_arguments(V_degree=V_degree, eps=eps, n_samples=n_samples)
    t0 = time.perf_counter()
    u = controller_polynomials(system, controller)
    problem, options, widths, V, shape, g_On = closed_loop_problem(
        system, u, V, g_I, g_O, V_degree=V_degree, eps=eps, friction=friction,
        options=options, structure=structure)
    sol, verdict, st = solve_certified(problem, solver, options, solver_options, n_samples,
                                       widths)
    if problem.decision_variables:
        V = numeric(sol, V) if sol.has_values else None
    st = dict(st, **(stats or {}), eps=eps, certify_seconds=time.perf_counter() - t0)
    if verdict.verified:
        why = f"verified: {reason}" if reason else verdict.reason
    else:
        why = f"{verdict.reason} ({reason})" if reason else verdict.reason
    return Result("control", system, verdict.verified, sol.status, why, V, st, verdict, sol,
                  g_I=shape, g_O=g_On, history=tuple(history), controller=tuple(u),
                  claim=numeric_claim(sol))


# ----------------------------------------------------------------------- Algorithm 1
def _outer_around(G_I, name, n, signs):
    """A searched G_O ⪰ 0 with G_I − G_O = E ⪰ 0, so {g_I ≤ 1} ⊆ {g_O ≤ 1} (E's entries tied
    to G_I − G_O by equalities). Returns G_O, the PSD blocks, the Variables, the equalities."""
    GO, GO_blocks, GO_vars = _shape_matrix(name, n, signs)
    E, E_blocks, E_vars = _shape_matrix(name + "_gap", n, signs)
    ties = [E[i, j] - (G_I[i, j] - GO[i, j]) for i in range(n) for j in range(i, n)
            if isinstance(E[i, j], Variable)]
    return GO, GO_blocks + E_blocks, GO_vars + E_vars, ties


def _shifted(cond, gamma, V, ideal):
    """A condition p = V − r ≥ 0 (positivity, V ≥ 1 on ∂G_O) restated for γV: p + (γ − 1)V."""
    return dataclasses.replace(cond, p=ideal.reduce(cond.p + (V * gamma - V)))


def design_controller(system: ContactSystem, u_degree: int = 3, V_degree: int = 4, *,
                      inner=None, outer=None, initial=None, eps: float = 0.01,
                      max_iters: int = 50, solver: str = "clarabel", progress=None,
                      checkpoint=None, init_scale: float = 0.25,
                      positivity_eps: float = 1e-3, friction: str = "edges",
                      options: CompileOptions | None = None, solver_options: dict | None = None,
                      n_samples: int = N_SAMPLES, iterate_samples: int = N_SAMPLES // 10,
                      structure: str = "general") -> Result:
    """Algorithm 1 (module docstring): a feedback u(x) of degree `u_degree` (u(0) = 0) and a
    V of degree `V_degree` certifying the closed loop on G_I ∩ G_O ∩ A.

    inner, outer: shapes of G_I (scaled to {inner ≤ init_scale·ρ_max}, ρ_max the largest
        inside G_O) and G_O (default: the system's); quadratic forms in the analysis state.
    initial: the initial, locally stabilising controller (expressions in q, v or
        Polynomials in x; None: u = 0), fixed in INITIALIZE.
    eps: Algorithm 1's termination ε on the relative decrease of Trace G_I per iteration.
    checkpoint: a JSON file written after every iteration; when it exists, the design
        resumes from it (same model and settings, else CertificateError).
    n_samples, iterate_samples: sampled points per condition behind the reported
        certificate, resp. behind an intermediate iterate (its Gram check is the same).
    structure: "general" searches every monomial of V and u. "mechanical" searches
        V = V₀(q) + r(q)ᵀv + vᵀPv (P constant, V₀ of V_degree, r one less) and
        u = u₀(q) + K(q)v, and holds every multiplier's velocity degree to its condition's
        (`CompileOptions.graded`). When H is constant and C has no velocity terms (the
        balancing robot), V̇ along (35) then has velocity degree 2, so σ₀ needs a basis of
        velocity degree ≤ 1: the robot's largest Gram block 100 → 61 (docs/benchmarks.md).
        A restriction: the energy has this form, a general quartic V need not. It governs
        INITIALIZE and the iterations; the final certificate searches a general V (a
        superset: the robot's mechanical final program had no interior, NumericalError,
        where the general one on the same u, G_I, G_O is SOLVED).
    Returns Result(kind="control") with `controller` (Polynomials in system.poly.x), V,
    g_I, g_O; `history` holds every step, `stats["iterations"]` the iterations run."""
    check_arguments(u_degree=u_degree, V_degree=V_degree, n_samples=n_samples,
                    iterate_samples=iterate_samples)
    check_arguments(eps=positivity_eps)
    guard_size(system, V_degree, options)
    if not (eps >= 0 and 0 < init_scale <= 1 and max_iters >= 0):
        raise ModelError("need eps ≥ 0, 0 < init_scale ≤ 1 and max_iters ≥ 0")
    t_start = time.perf_counter()
    shape, g_O0, options, widths, mirror = region_setup(system, inner, outer, options)
    keep_V, keep_u, iterate_options = _structure(system, structure, options)
    x = list(system.poly.x)
    u0 = controller_polynomials(system, initial)
    G_O0, S = quadratic_matrix(system, g_O0), quadratic_matrix(system, shape)
    if G_O0 is None or S is None or np.min(np.linalg.eigvalsh(G_O0)) <= 0:
        raise ModelError("control design searches quadratic shapes: `inner` and `outer` must "
                         "be quadratic forms in the analysis state, `outer` positive definite")
    weights = np.sqrt(np.diag(np.linalg.inv(G_O0)))
    mirror, parities = _control_mirror(system, mirror, u0)
    signs = [-1 if mirror and xi.get_id() in mirror.flip else 1 for xi in x]
    U, u_dec = controller_candidate(system, u_degree, parities, mirror, keep=keep_u)
    for j, (P, C) in enumerate(zip(u0, U)):
        if not _in_basis(P, C):
            raise ModelError(f"initial controller[{j}] has terms outside the searched "
                             f"{structure} controllers of degree ≤ {u_degree}: raise u_degree"
                             + ("" if structure == "general" else " or use structure='general'"))
    V, v_dec = candidate(system, V_degree, mirror=mirror, keep=keep_V)
    settings = {"u_degree": u_degree, "V_degree": V_degree, "positivity_eps": positivity_eps,
                "friction": friction, "mirror": mirror is not None,
                "weights": weights.tolist(), "structure": structure}
    say = progress or (lambda *_: None)
    history: list = []

    def solve(problem, step, it):
        sol, verdict, stats = solve_certified(problem, solver, iterate_options, solver_options,
                                              iterate_samples, widths, iterate=True)
        entry = {"iteration": it, "step": step, "status": sol.status.value,
                 "checked": verdict.verified, "solve_seconds": stats["solve_seconds_total"],
                 "build_seconds": stats["build_seconds"],
                 "largest_block": stats["largest_block"],
                 "psd_blocks": len(stats["psd_blocks"]),
                 "variables": stats["decision_variables"]}
        history.append(entry)
        return sol, verdict, entry

    resumed = checkpoint is not None and os.path.exists(checkpoint)
    best, trail, status, stop = None, [], Status.UNKNOWN, ""
    try:
        if resumed:
            best = load_checkpoint(checkpoint, system, settings)
            history[:] = best["history"]
            best["history"] = history
            say(f"resumed from {checkpoint} after iteration {best['iteration']} "
                f"(Trace G_I = {best['cost']:.6g})")
        else:
            best = _initialize(system, V, v_dec, u0, shape, g_O0, weights, init_scale,
                               positivity_eps, friction, mirror, solve, say)
            if "failed" in best:
                return Result("control", system, False, best["solution"].status,
                              best["failed"], None,
                              {"total_seconds": time.perf_counter() - t_start},
                              best["verdict"], best["solution"], g_O=g_O0,
                              history=tuple(history), controller=tuple(u0))
            best["history"] = history
            if checkpoint is not None:
                _save_checkpoint(checkpoint, system, settings, best)
        trail = [dict(best)]           # every accepted complete iterate, for the final step
        for it in range(best["iteration"] + 1, max_iters + 1):
            t_it, start_cost = time.perf_counter(), best["cost"]
            gammas = [h["gamma"] for h in history if h["step"] == "iteration"]
            settled = any(abs(g - 1) < GAMMA_SETTLED for g in gammas)   # stays settled
            step = _iteration(system, it, best, V, v_dec, U, u_dec, weights, signs, mirror,
                              positivity_eps, friction, solve, say, settled)
            for state in step["states"]:
                best.update(state)
                trail.append(dict(best))
            if step["stop"]:
                stop = step["stop"]
                break
            gain = (start_cost - best["cost"]) / max(abs(start_cost), 1e-12)
            seconds = time.perf_counter() - t_it
            history.append({"iteration": it, "step": "iteration", "gamma": step["gamma"],
                            "trace_GI": best["cost"], "gain": gain, "seconds": seconds})
            best["iteration"] = it
            if checkpoint is not None:
                _save_checkpoint(checkpoint, system, settings, best)
            say(f"iteration {it}: γ = {step['gamma']:.5g}, Trace G_I = {best['cost']:.6g} "
                f"({-100 * gain:+.2f} %), {seconds:.1f} s")
            if gain < eps:
                stop = f"relative improvement {gain:.3g} < eps = {eps}"
                break
        else:
            stop = f"max_iters = {max_iters} reached"
    except KeyboardInterrupt:
        status, stop = Status.INTERRUPTED, "interrupted"
        say("interrupted: certifying the best iterate so far")
        if best is None or "failed" in best:
            return Result("control", system, False, Status.INTERRUPTED,
                          "not verified: interrupted before INITIALIZE found a V", None,
                          {"total_seconds": time.perf_counter() - t_start},
                          history=tuple(history), controller=tuple(u0))
    say(f"control design stopped: {stop}")
    iterations = [h for h in history if h["step"] == "iteration"]
    stats = {"iterations": len(iterations), "resumed": resumed, "stopped": stop,
             "iterate_structure": structure,      # the final V is general
             "termination_eps": eps,
             "initial_trace_GI": best["initial_cost"], "gammas": [h["gamma"] for h in iterations],
             "iteration_seconds": [h["seconds"] for h in iterations]}
    solve_kw = dict(V_degree=V_degree, solver=solver, eps=positivity_eps, friction=friction,
                    options=options, solver_options=solver_options, n_samples=n_samples)
    final = _final(system, trail or [best], stats, stop, solve_kw, say, history)
    return dataclasses.replace(
        final, status=Status.INTERRUPTED if status is Status.INTERRUPTED else final.status,
        history=tuple(history),
        stats=dict(final.stats, total_seconds=time.perf_counter() - t_start))


def _final(system, trail, stats, stop, solve_kw, say, history) -> Result:
    """`certify_controller` on the best iterate's u, G_I and G_O, V searched afresh: the
    iterate's V is where ITERATIONB's cost pushed V ≤ 1 on G_I to zero margin, and with it
    fixed the program has no strictly feasible point (the balancing robot's ended
    AlmostSolved, at 2 % inside G_I too). When that program is not SOLVED and checked, on
    the accepted iterates before it, at most FINAL_TRIES of them."""
    x = list(system.poly.x)
    for state in list(reversed(trail))[:FINAL_TRIES]:
        label = state["step"]
        final = certify_controller(
            system, state["u"], None, quadratic_form(state["G_I"], x),
            quadratic_form(state["G_O"], x), **solve_kw,
            stats=dict(stats, trace_GI=state["cost"], volume_proxy=-state["cost"],
                       certified_iterate=label, G_I=state["G_I"].tolist(),
                       G_O=state["G_O"].tolist()),
            reason=f"Algorithm 1 ({stop}); Trace G_I = {state['cost']:.5g} from "
                   f"{state['initial_cost']:.5g} ({label})")
        say(f"final certificate of {label}: "
            f"{'verified' if final.verified else 'not verified'} "
            f"({final.status.value}, {final.stats['solve_seconds_total']:.2f} s)")
        history.append({"step": "final", "iterate": label, "status": final.status.value,
                        "verified": final.verified, "trace_GI": state["cost"],
                        "solve_seconds": final.stats["solve_seconds_total"],
                        "attempts": final.stats.get("attempts", [])})
        if final.verified:
            break
    return final


def _initialize(system, V, v_dec, u0, shape, g_O0, weights, init_scale, eps, friction,
                mirror, solve, say) -> dict:
    """INITIALIZE: u, G_O and G_I = {shape ≤ ρ₀} fixed; (33) with V ≤ 1 on A ∩ G_I, no cost
    (ρ₀ halved up to three times when infeasible). The state the iterations start from."""
    sol, verdict, entry, rho0 = initialize(
        system, V, v_dec, shape, g_O0, init_scale * containment_limit(system, shape, g_O0),
        lambda problem: solve(problem, "initialize", 0), say, eps, friction, mirror,
        controller=u0)
    if not verdict.verified:
        return {"failed": "not verified: INITIALIZE found no V for the initial controller, "
                          f"even for a small G_I ({verdict.reason})",
                "solution": sol, "verdict": verdict}
    G_I = quadratic_matrix(system, shape) / rho0
    cost = float(_weighted_trace(G_I, weights))
    entry["trace_GI"] = cost
    return {"iteration": 0, "step": "initialize", "V": numeric(sol, V), "u": list(u0),
            "G_I": G_I, "G_O": quadratic_matrix(system, g_O0), "outer": outer_multiplier_table(sol),
            "cost": cost, "initial_cost": cost}


def _iteration(system, it, best, V, v_dec, U, u_dec, weights, signs, mirror, eps, friction,
               solve, say, settled=False) -> dict:
    """ITERATIONA then ITERATIONB. Returns the accepted iterates ("states", updates of the
    state), the γ found, and why to stop ("" to go on). settled: an earlier γ was within
    GAMMA_SETTLED of 1, so A solves its feasibility form at once (any γ, u, G_O; the
    history names the step "A (feasibility)"): max γ then sits on a degenerate face (the
    robot's ended NumericalError after 88 s) and B rescales V anyway."""
    x = list(system.poly.x)
    n = len(x)
    Vb, G_I = best["V"], best["G_I"]

    # A: (33) for γV on a searched G_O ⊇ G_I, G_I ∩ A ⊆ Ω₁ as γV ≤ 1 on A ∩ G_I; max γ
    gamma = Variable("gamma")
    GO, GO_blocks, GO_vars, ties = _outer_around(G_I, "GO", n, signs)
    conds = [_shifted(c, gamma, Vb, system.poly.ideal) if c.kind in ("positivity", "boundary")
             else c for c in outer_conditions(system, Vb, quadratic_form(GO, x), eps,
                                              friction, controller=U)]
    conds.append(inner_condition(system, Vb * gamma, quadratic_form(G_I, x)))
    problem = SOSProblem(conds, [gamma] + u_dec + GO_vars,
                         fixed_outer_multipliers(conds, best["outer"]), GO_blocks, ties,
                         cost=-gamma, mirror=mirror, V=Vb)
    verdict = None
    if not settled:
        sol, verdict, entry = solve(problem, "A", it)
    if verdict is None or not verdict.verified:   # max γ degenerate: any feasible γ, u, G_O
        sol, verdict, entry = solve(dataclasses.replace(problem, cost=None),
                                    "A (feasibility)", it)
    gam = float(_value(np.array([gamma], dtype=object), sol)[0]) if verdict.verified else 0.0
    entry["gamma"] = gam
    say(f"iteration {it} A-step: " + (f"γ = {gam:.6g}" if verdict.verified else
                                       f"not accepted: {verdict.reason}")
        + f" ({sol.status.value}, {entry['solve_seconds']:.2f} s)")
    if not verdict.verified or gam <= 0:
        why = verdict.reason if not verdict.verified else f"γ = {gam}"
        return {"states": [], "gamma": gam, "stop": f"ITERATIONA {it} not accepted ({why})"}
    sigma = multiplier_polynomials(sol, INNER)[INNER_LABEL]
    G_O = _value(GO, sol)
    g_O = quadratic_form(G_O, x)
    after_a = {"V": Vb * gam, "u": [numeric(sol, P) for P in U], "G_O": G_O, "step": f"A {it}"}

    # B: u, G_O and the multiplier σ of g_I ≤ 1 fixed → V, G_I = G_O + D, G_O multipliers
    GI, GI_blocks, GI_vars = _inner_within(G_O, "DI", n, signs)
    conds = outer_conditions(system, V, g_O, eps, friction, controller=after_a["u"])
    conds.append(inner_condition(system, V, quadratic_form(GI, x)))
    problem = SOSProblem(conds, v_dec + GI_vars,
                         {INNER: Putinar(fixed=((INNER_LABEL, sigma),))}, GI_blocks,
                         mirror=mirror, V=V)
    sol, verdict, entry = improve_trace(lambda p, step: solve(p, step, it), problem, GI,
                                        weights, best["cost"], "B")
    if not _accept(verdict, sol, GI, weights, best, entry, say, it, "B"):
        return {"states": [after_a], "gamma": gam,
                "stop": f"ITERATIONB {it} not accepted ({entry.get('why')})"}
    after_b = {"V": numeric(sol, V), "G_I": _value(GI, sol), "cost": entry["trace_GI"],
               "outer": outer_multiplier_table(sol), "step": f"B {it}"}
    return {"states": [after_a, after_b], "gamma": gam, "stop": ""}


# ------------------------------------------------------------------------ checkpoints
def _digest(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True, ensure_ascii=False,
                                     separators=(",", ":")).encode()).hexdigest()


def _save_checkpoint(path, system, settings, state) -> None:
    """Write the state after a completed iteration, atomically (temporary file renamed)."""
    body = {"schema": CHECKPOINT_SCHEMA,
            "system": {"name": system.name, "fingerprint": system.fingerprint,
                       "state": [x.get_name() for x in system.poly.x]},
            "settings": settings,
            "iteration": state["iteration"], "cost": state["cost"],
            "initial_cost": state["initial_cost"],
            "V": polynomial_to_json(state["V"]),
            "controller": [polynomial_to_json(P) for P in state["u"]],
            "G_I": state["G_I"].tolist(), "G_O": state["G_O"].tolist(),
            "outer_multipliers": state["outer"],
            "history": state["history"]}
    body["sha256"] = _digest(body)
    write_atomic(path, json.dumps(body, ensure_ascii=False))


def load_checkpoint(path, system: ContactSystem, settings: dict) -> dict:
    """The state saved by `design_controller(..., checkpoint=path)`; CertificateError for a
    corrupted or edited file, another schema, another model, or other design settings."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CertificateError(f"checkpoint {path} is corrupted or truncated ({exc}); delete "
                               "it to start the design afresh") from None
    if not isinstance(data, dict) or data.get("schema") != CHECKPOINT_SCHEMA:
        raise CertificateError(f"{path} is not a control-design checkpoint (schema "
                               f"{CHECKPOINT_SCHEMA!r})")
    if data.get("sha256") != _digest({k: v for k, v in data.items() if k != "sha256"}):
        raise CertificateError(f"checkpoint {path} does not match its checksum: corrupted "
                               "or edited; delete it to start afresh")
    if data["system"]["fingerprint"] != system.fingerprint:
        raise CertificateError(f"checkpoint {path} is for model {data['system']['name']!r} "
                               f"(hash {data['system']['fingerprint']}), not {system.name!r} "
                               f"(hash {system.fingerprint})")
    saved = {"structure": "general", **data["settings"]}   # files from before `structure`
    if saved != settings:
        diff = sorted(k for k in set(settings) | set(saved)
                      if settings.get(k) != saved.get(k))
        raise CertificateError(f"checkpoint {path} was written with other design settings "
                               f"({', '.join(diff)}); use the same ones to resume or delete it")
    x = system.poly.x
    return {"iteration": data["iteration"], "step": f"checkpoint (iteration {data['iteration']})",
            "cost": data["cost"],
            "initial_cost": data["initial_cost"],
            "V": polynomial_from_json(data["V"], x),
            "u": [polynomial_from_json(t, x) for t in data["controller"]],
            "G_I": np.array(data["G_I"], dtype=float), "G_O": np.array(data["G_O"], dtype=float),
            "outer": data["outer_multipliers"],
            "history": list(data["history"])}
