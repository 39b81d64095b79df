"""Program (33) by bilinear alternation (Appendix C): V, G_I and G_O searched together.

(33) is bilinear: σ·(1 − g_O) and τ·(g_O − 1) pair G_O with its S-procedure multipliers,
and σ_Ω·(V − 1) pairs V with the multiplier of  g_I ≥ 1 on A ∖ Ω₁. Each half-step fixes one
side and is a convex program (cost Trace G_I, the paper's volume proxy −Trace G_I):

  INITIALIZE  G_O and a small G_I fixed: the conditions on G_O with V ≤ 1 on A ∩ G_I
              (Algorithm 1's modification of (33)) → V and the G_O multipliers.
  G-step      V and the G_O multipliers fixed → G_O, G_I and σ_Ω (G_O is kept in the
              first iteration, before a V-step has given multipliers for every condition).
  V-step      G_O and σ_Ω fixed → V, G_I and the G_O multipliers.

Containment is imposed on A ∩ G_O ∖ Ω₁, so the certified inner set is G_I ∩ G_O ∩ A.

The previous half-step's solution is feasible for the next, so Trace G_I cannot increase
except by solver tolerance; each solve is regularised and projected (Appendix C; see
`common.solve_certified`). A half-step counts when its certificate passes the independent
check — an "AlmostSolved" iterate may, since only the final program below is reported —
and Trace G_I did not grow; otherwise the alternation ends at the best iterate. The
certificate reported comes from a final program with V, G_I, G_O numeric and every
multiplier free, SOLVED and checked independently: nothing certified rests on multipliers
carried across half-steps.

Trace G_I is measured in the frame where the initial G_O is the unit ball (each coordinate
divided by G_O's half-width), so no unit dominates the cost."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.symbolic import Polynomial, Variable

from ..conditions import inner_condition, inner_containment_condition, quadratic_form
from ..certificate import polynomial_from_json, polynomial_to_json
from ..errors import ModelError
from ..model import ContactSystem
from ..poly import as_expression
from ..sos import CompileOptions, Putinar, SOSProblem, Status
from .certify import N_SAMPLES, numeric_solution_env
from .common import (candidate, check_arguments, claim_problem, guard_size,
                     multiplier_polynomials, numeric, solve_certified)
from .region import outer_conditions, region_claim, region_setup
from .result import Result
from .shapes import containment_limit, quadratic_matrix

__all__ = ["alternate_region", "fixed_outer_multipliers", "outer_multiplier_table"]

OUTER = "g_O ≤ 1"          # labels of the G_O constraints in the conditions
BOUNDARY = "g_O = 1"
OMEGA = "V ≥ 1"
CONTAINMENT = "g_I ≥ 1 outside Ω₁"
TARGETS = (0.8, 0.95)      # sufficient-decrease fallbacks of a half-step (`improve_trace`)
FINAL_TRIES = 3            # accepted iterates tried, best first, for the final certificate
POLISH_STEPS = 6           # bisection steps on the best iterate's G_I when none certifies


def _shape_matrix(name, n, mirror_signs):
    """A symmetric matrix of new Variables, zero where the mirror forbids (x_i x_j odd);
    returned with its PSD blocks (one per parity class) and its Variables."""
    groups = [[i for i in range(n) if mirror_signs[i] == s] for s in (1, -1)]
    groups = [g for g in groups if g]
    G = np.zeros((n, n), dtype=object)
    blocks, variables = [], []
    for group in groups:
        B = np.empty((len(group), len(group)), dtype=object)
        for a, i in enumerate(group):
            for b, j in enumerate(group[a:], start=a):
                var = Variable(f"{name}_{i}_{j}")
                variables.append(var)
                B[a, b] = B[b, a] = var
                G[i, j] = G[j, i] = var
        blocks.append(B)
    return G, blocks, variables


def _weighted_trace(G, weights):
    return sum(weights[i] ** 2 * G[i, i] for i in range(len(weights)))


def _value(M, solution):
    """A matrix of affine expressions in decision variables at the projected solution."""
    env = numeric_solution_env(solution)

    def one(e):
        e = as_expression(e)
        return e.Evaluate({v: env[v.get_id()] for v in e.GetVariables()})
    return np.vectorize(one, otypes=[float])(M)


def _inner_within(GO, name, n, signs):
    """G_I = G_O + D with D ⪰ 0: then {g_I ≤ 1} ⊆ {g_O ≤ 1}, so Trace G_I measures the
    inner set G_I ∩ A itself (containment is proved on G_O)."""
    D, blocks, variables = _shape_matrix(name, n, signs)
    with np.errstate(invalid="ignore"):   # object arrays of Expressions: no float flags
        return GO + D, blocks, variables


def _still(mirror, *polys):
    """The mirror while the fixed polynomials stay invariant under it, else None."""
    return mirror if mirror and all(mirror.invariant(p) for p in polys) else None


def alternate_region(system: ContactSystem, degree: int = 4, *, inner=None, outer=None,
                     solver: str = "clarabel", max_iters: int = 10, tol: float = 0.01,
                     init_scale: float = 0.25, search_outer: bool = True, eps: float = 1e-3,
                     friction: str = "edges", initial: Result | None = None,
                     options: CompileOptions | None = None, solver_options: dict | None = None,
                     n_samples: int = N_SAMPLES, progress=None) -> Result:
    """Alternate on (33) from G_O = `outer` and G_I = {inner ≤ init_scale·ρ_max} (small, as
    the paper starts, so as not to bias toward energy), until Trace G_I improves by less
    than `tol` (relative) over an iteration or after `max_iters` iterations (G + V steps).
    initial: a verified region result (e.g. a quadratic V's) to start from instead of
    INITIALIZE; its (V, G_I, G_O) stays feasible for the first steps, so the alternation
    can only improve on it — how a quartic V is made to beat a quadratic one.
    `result.history` holds every half-step: cost, status, seconds."""
    check_arguments(degree=degree, eps=eps, n_samples=n_samples, max_iters=max_iters, tol=tol)
    guard_size(system, degree, options)
    run = _Alternation(system, degree, inner, outer, solver, eps, friction, options,
                       solver_options, n_samples, progress)
    best = run.initialize(init_scale) if initial is None else run.start_from(initial)
    if isinstance(best, Result):
        return best
    return run.iterate(best, max_iters, tol, search_outer)


def improve_trace(solve, problem, GI, weights, best_cost, step):
    """min Trace G_I; when that optimum is too degenerate to solve and check, a sufficient
    decrease instead (Trace G_I ≤ f·best for f in TARGETS, a feasibility problem with an
    interior) — each still a monotone step. solve(problem, step) → (solution, verdict, …)."""
    trace = _weighted_trace(GI, weights)
    out = solve(dataclasses.replace(problem, cost=trace), step)
    for f in TARGETS:
        if out[1].verified:
            break
        slack = Variable("trace_slack")
        out = solve(dataclasses.replace(
            problem, decision_variables=problem.decision_variables + [slack],
            equalities=list(problem.equalities) + [trace + slack - f * best_cost],
            bounds=list(problem.bounds) + [(slack, 0.0, np.inf)]),
            f"{step} (Trace G_I ≤ {f:g}·best)")
    return out


def initialize(system, V, v_dec, shape, g_O, rho0, solve_one, say, eps, friction, mirror,
               controller=None):
    """INITIALIZE (Algorithm 1): u, G_O and G_I = {shape ≤ ρ₀} fixed, (33) with V ≤ 1 on
    A ∩ G_I and no cost; ρ₀ halved up to three times while infeasible. solve_one(problem)
    → (solution, verdict, history entry). Returns those of the last attempt and its ρ₀."""
    for attempt in range(4):
        if attempt:
            rho0 *= 0.5
        conds = outer_conditions(system, V, g_O, eps, friction, controller=controller)
        conds.append(inner_condition(system, V, (1.0 / rho0) * shape))
        sol, verdict, entry = solve_one(SOSProblem(conds, v_dec, mirror=mirror, V=V))
        entry["rho0"] = rho0
        say(f"initialize: G_I = {{inner ≤ {rho0:.4g}}}: "
            f"{'feasible' if verdict.verified else 'failed'} "
            f"({sol.status.value}, {entry['solve_seconds']:.2f} s)")
        if verdict.verified:
            break
    return sol, verdict, entry, rho0


class _Alternation:
    """One run of the alternation: the problem's fixed data and its history."""

    def __init__(self, system, degree, inner, outer, solver, eps, friction, options,
                 solver_options, n_samples, progress):
        self.shape, self.g_O0, self.options, self.widths, mirror = region_setup(
            system, inner, outer, options)
        self.system, self.solver, self.eps, self.friction = system, solver, eps, friction
        self.solver_options, self.n_samples, self.mirror = solver_options, n_samples, mirror
        self.x = list(system.poly.x)
        self.G_O0 = quadratic_matrix(system, self.g_O0)
        if self.G_O0 is None or np.min(np.linalg.eigvalsh(self.G_O0)) <= 0:
            raise ModelError("the alternation searches quadratic shapes: `outer` must be a "
                             "positive definite quadratic form in the analysis state")
        self.weights = np.sqrt(np.diag(np.linalg.inv(self.G_O0)))
        self.signs = [-1 if mirror and x_i.get_id() in mirror.flip else 1 for x_i in self.x]
        self.V, self.v_dec = candidate(system, degree, mirror=mirror)
        self.say = progress or (lambda *_: None)
        self.history, self.t_start = [], time.perf_counter()
        self.initial = None          # (result, its iterate) when started from initial=

    def solve(self, problem, step):
        sol, verdict, stats = solve_certified(problem, self.solver, self.options,
                                              self.solver_options, self.n_samples,
                                              self.widths, iterate=True)
        entry = {"step": step, "status": sol.status.value, "checked": verdict.verified,
                 "solve_seconds": stats["solve_seconds_total"],
                 "largest_block": stats["largest_block"]}
        self.history.append(entry)
        return sol, verdict, entry

    def initialize(self, init_scale):
        """INITIALIZE: G_O and G_I = {inner ≤ ρ₀} fixed, V ≤ 1 on A ∩ G_I; ρ₀ halved up to
        three times. The starting iterate, or a not-verified Result."""
        system = self.system
        sol, verdict, entry, rho0 = initialize(
            system, self.V, self.v_dec, self.shape, self.g_O0,
            init_scale * containment_limit(system, self.shape, self.g_O0),
            lambda problem: self.solve(problem, "initialize"),
            self.say, self.eps, self.friction, self.mirror)
        if not verdict.verified:
            return Result("region", system, False, sol.status,
                          f"not verified: no V found even for a small G_I ({verdict.reason})",
                          None, {"total_seconds": time.perf_counter() - self.t_start},
                          verdict, sol, g_O=self.g_O0, history=tuple(self.history))
        G_I0 = quadratic_matrix(system, self.shape)
        if G_I0 is None:
            raise ModelError("the alternation searches quadratic shapes: `inner` must be a "
                             "quadratic form in the analysis state")
        G_I0 = G_I0 / rho0
        cost = float(_weighted_trace(G_I0, self.weights))
        entry["trace_GI"] = cost
        return {"V": numeric(sol, self.V), "G_I": G_I0, "G_O": self.G_O0, "cost": cost,
                "sol": sol, "verdict": verdict, "step": "initialize", "initial_cost": cost}

    def start_from(self, r: Result):
        """The starting iterate at a verified region result: its V and shapes."""
        system = self.system
        if r.kind != "region" or not r.verified or r.g_I is None or r.g_O is None:
            raise ModelError("initial= must be a verified region result (verify_region) "
                             f"with inner and outer shapes; got {r!r}")
        if r.system.name != system.name:
            raise ModelError(f"initial= certifies {r.system.name}, not {system.name}")
        G_I, G_O = quadratic_matrix(system, r.g_I), quadratic_matrix(system, r.g_O)
        if G_I is None or G_O is None:
            raise ModelError("initial=: its shapes are not quadratic forms in the state")
        cost = float(_weighted_trace(G_I, self.weights))
        self.say(f"start from the given result: Trace G_I = {cost:.6g}")
        start = {"V": r.V, "G_I": G_I, "G_O": G_O, "cost": cost, "sol": r.solution,
                 "verdict": r.verdict, "step": "initial", "initial_cost": cost}
        self.initial = (r, dict(start))
        return start

    def iterate(self, best, max_iters, tol, search_outer) -> Result:
        """G- and V-steps from `best` until the gain is below tol; then the final certificate."""
        system, x, n, signs = self.system, self.x, len(self.x), self.signs
        trail = [dict(best)]         # every accepted iterate, for the final certificate
        # G_O multipliers for the first G-step: a given result's certificate of (33)
        last_v_sol = best["sol"] if _certifies_containment(best["sol"]) else None
        status, stop = Status.UNKNOWN, ""
        iteration_start_cost = best["cost"]
        try:
            for it in range(1, max_iters + 1):
                # G-step: V fixed; G_O searched with its multipliers fixed (once a V-step's
                # certificate provides them for every condition), else kept
                Vn = best["V"]
                searched = search_outer and last_v_sol is not None
                if searched:
                    GO, GO_blocks, GO_vars = _shape_matrix("GO", n, signs)
                    g_O = quadratic_form(GO, x)
                    conds = outer_conditions(system, Vn, g_O, self.eps, self.friction)
                else:   # V fixed: the conditions on G_O hold already; G_I and σ_Ω move
                    GO, GO_blocks, GO_vars, conds = best["G_O"], [], [], []
                    g_O = quadratic_form(GO, x)
                GI, GI_blocks, GI_vars = _inner_within(GO, "DI", n, signs)
                conds.append(inner_containment_condition(system, Vn, quadratic_form(GI, x),
                                                         g_O))
                certs = (fixed_outer_multipliers(conds, outer_multiplier_table(last_v_sol))
                         if GO_vars else {})
                problem = SOSProblem(conds, GO_vars + GI_vars, certs, GO_blocks + GI_blocks,
                                     mirror=_still(self.mirror, Vn), V=Vn)
                sol, verdict, entry = improve_trace(self.solve, problem, GI, self.weights,
                                                    best["cost"], f"G {it}")
                if not _accept(verdict, sol, GI, self.weights, best, entry, self.say, it, "G"):
                    stop = f"G-step {it} not accepted ({entry.get('why')})"
                    break
                best.update(G_I=_value(GI, sol), G_O=_value(GO, sol) if GO_vars else GO,
                            cost=entry["trace_GI"], sol=sol, verdict=verdict, step=f"G {it}")
                trail.append(dict(best))
                sigma_omega = multiplier_polynomials(sol, CONTAINMENT)[OMEGA]

                # V-step: G_O and σ_Ω fixed
                g_On = quadratic_form(best["G_O"], x)
                GI, GI_blocks, GI_vars = _inner_within(best["G_O"], "DI", n, signs)
                conds = outer_conditions(system, self.V, g_On, self.eps, self.friction)
                conds.append(inner_containment_condition(system, self.V,
                                                         quadratic_form(GI, x), g_On))
                certs = {CONTAINMENT: Putinar(fixed=((OMEGA, sigma_omega),))}
                problem = SOSProblem(conds, self.v_dec + GI_vars, certs, GI_blocks,
                                     mirror=_still(self.mirror, g_On), V=self.V)
                sol, verdict, entry = improve_trace(self.solve, problem, GI, self.weights,
                                                    best["cost"], f"V {it}")
                if not _accept(verdict, sol, GI, self.weights, best, entry, self.say, it, "V"):
                    stop = f"V-step {it} not accepted ({entry.get('why')})"
                    break
                best.update(V=numeric(sol, self.V), G_I=_value(GI, sol),
                            cost=entry["trace_GI"], sol=sol, verdict=verdict, step=f"V {it}")
                trail.append(dict(best))
                last_v_sol = sol
                gain = ((iteration_start_cost - best["cost"])
                        / max(abs(iteration_start_cost), 1e-12))
                iteration_start_cost = best["cost"]
                if gain < tol and (searched or not search_outer):
                    stop = f"relative improvement {gain:.3g} < tol = {tol}"
                    break
            else:
                stop = f"max_iters = {max_iters} reached"
        except KeyboardInterrupt:
            status, stop = Status.INTERRUPTED, "interrupted"
            self.say("interrupted: certifying the best iterate so far")
        self.say(f"alternation stopped: {stop}")
        return self.final(trail, best, stop, status)

    def final(self, trail, best, stop, status) -> Result:
        """Certify the best (V, G_I, G_O) with every multiplier free; when that program is
        not SOLVED and checked (the iterate was accepted at ITERATE_TOL), walk back through
        the accepted iterates, at most FINAL_TRIES of them, then `polish`."""
        for it in list(reversed(trail))[:FINAL_TRIES]:
            found = self.certify(it)
            if found[1].verified:
                return self.certified(it, *found, best, stop, status)
        return self.polish(best, stop, status)

    def certify(self, it):
        """The final program of iterate `it`: its V, G_I, G_O fixed, every multiplier free."""
        x = self.x
        g_O, g_I = quadratic_form(it["G_O"], x), quadratic_form(it["G_I"], x)
        claim = region_claim(it["V"], g_O, g_I, self.eps, self.friction, inner="containment")
        sol, verdict, stats = solve_certified(
            claim_problem(self.system, claim, mirror=_still(self.mirror, it["V"], g_O, g_I)),
            self.solver, self.options, self.solver_options, self.n_samples, self.widths)
        self.say(f"final certificate of {it['step']} (Trace G_I = {it['cost']:.5g}): "
                 f"{'verified' if verdict.verified else 'not verified'} "
                 f"({sol.status.value}, {stats['solve_seconds_total']:.2f} s)")
        self.history.append({"step": f"final ({it['step']})", "status": sol.status.value,
                             "verified": verdict.verified,
                             "solve_seconds": stats["solve_seconds_total"],
                             "trace_GI": it["cost"], "attempts": stats["attempts"]})
        return sol, verdict, stats

    def certified(self, it, sol, verdict, stats, best, stop, status) -> Result:
        """The Result of iterate `it`'s final program."""
        history = self.history
        stats = dict(stats, total_seconds=time.perf_counter() - self.t_start,
                     iterations=sum(1 for h in history if str(h["step"]).startswith("V ")),
                     trace_GI=it["cost"], volume_proxy=-it["cost"], stopped=stop,
                     certified_iterate=it["step"], G_I=it["G_I"].tolist(),
                     G_O=it["G_O"].tolist(), eps=self.eps, friction=self.friction)
        reason = (f"verified: alternation ({stop}); Trace G_I = {it['cost']:.5g} from "
                  f"{best['initial_cost']:.5g} (iterate {it['step']})" if verdict.verified
                  else f"{verdict.reason} (alternation: {stop})")
        claim = sol.program.problem.claim
        return Result("region", self.system, verdict.verified,
                      status if status is Status.INTERRUPTED else sol.status, reason, it["V"],
                      stats, verdict, sol, g_I=claim.g_I, g_O=claim.g_O,
                      history=tuple(history), claim=claim)

    def polish(self, best, stop, status) -> Result:
        """No accepted iterate is strictly certifiable: keep the best iterate's shapes and
        bisect on the scale of G_I with V searched afresh (program (33) with V ≤ 1 on G_I,
        the better-conditioned form of §IV-B) — a certificate for {g_I ≤ ρ} ∩ A, ρ ≤ 1;
        or the `initial=` result when that one is larger (`keep_initial`)."""
        from .region import verify_region
        self.say("final certificates not verified: bisecting on the scale of the best "
                 "iterate's G_I")
        degree = max(m.total_degree() for m in best["V"].monomial_to_coefficient_map())
        r = verify_region(self.system, degree, inner=best["G_I"], outer=best["G_O"],
                          solver=self.solver, rho_max=1.0, max_iters=POLISH_STEPS, tol=0.02,
                          eps=self.eps, friction=self.friction, options=self.options,
                          solver_options=self.solver_options, n_samples=self.n_samples,
                          progress=self.say)
        trace = best["cost"] / r.rho if r.verified else None
        if self.initial is not None and (trace is None or trace >= best["initial_cost"]):
            kept = self.keep_initial(best, stop, status, trace)
            if kept.verified or not r.verified:
                return kept
        stats = dict(r.stats, total_seconds=time.perf_counter() - self.t_start, stopped=stop,
                     trace_GI=trace, volume_proxy=-trace if trace else None,
                     certified_iterate=f"{best['step']} scaled by ρ", eps=self.eps,
                     friction=self.friction)
        reason = (f"verified: alternation ({stop}), then bisection on its G_I: "
                  f"ρ = {r.rho:.4g}, Trace G_I = {trace:.5g}" if r.verified else
                  f"{r.reason} (alternation: {stop}; bisection on its shapes failed too)")
        return dataclasses.replace(r, reason=reason, stats=stats,
                                   history=tuple(self.history) + r.history)

    def keep_initial(self, best, stop, status, trace) -> Result:
        """The given verified result, when nothing the alternation certified improves on
        it: `initial=` can only be improved on, never made worse. A result read from a
        certificate file carries no solved program; its (V, G_I, G_O) is certified anew."""
        r, first = self.initial
        found = f"the rescaled best iterate reaches Trace G_I = {trace:.5g}" if trace else \
            "the rescaled best iterate did not verify"
        self.say(f"{found}: keeping the initial certificate (Trace G_I = "
                 f"{best['initial_cost']:.5g})")
        if r.solution is None or not r.solution.has_values:
            return self.certified(first, *self.certify(first), best, stop, status)
        stats = dict(r.stats, total_seconds=time.perf_counter() - self.t_start, stopped=stop,
                     trace_GI=best["initial_cost"], volume_proxy=-best["initial_cost"],
                     certified_iterate="initial")
        reason = (f"verified: the initial certificate, Trace G_I = {best['initial_cost']:.5g} "
                  f"(alternation: {stop}; no iterate was strictly certifiable and {found})")
        return dataclasses.replace(r, reason=reason, stats=stats,
                                   history=r.history + tuple(self.history))


def _certifies_containment(sol) -> bool:
    """Whether `sol` solved (33) in the alternation's form (containment on A ∩ G_O)."""
    return sol is not None and any(r.name == CONTAINMENT for r in sol.program.records)


def outer_multiplier_table(solution) -> dict:
    """{condition name: {label: multiplier as JSON terms}} of the G_O constraints ("g_O ≤ 1",
    "g_O = 1") in a solved program — keyed by variable name, so it survives a checkpoint and
    fits the fresh λ_T variables of a rebuilt condition."""
    table = {}
    for rec in solution.program.records:
        if rec.trivial:
            continue
        mults = multiplier_polynomials(solution, rec.name)
        kept = {lab: polynomial_to_json(mults[lab]) for lab in (OUTER, BOUNDARY) if lab in mults}
        if kept:
            table[rec.name] = kept
    return table


def fixed_outer_multipliers(conds, table: dict) -> dict:
    """Certificates holding each condition's G_O multipliers at the values in `table`
    (`outer_multiplier_table`), for a program that searches G_O. A condition without one
    there (trivial before, or an empty multiplier basis) gets the zero multiplier — SOS, and
    it keeps the program linear in G_O."""
    certs = {}
    for cond in conds:
        labels = [lab for lab in (OUTER, BOUNDARY)
                  if lab in cond.labels or lab in cond.eq_labels]
        if labels:
            have = table.get(cond.name, {})
            certs[cond.name] = Putinar(fixed=tuple(
                (lab, polynomial_from_json(have[lab], cond.indeterminates) if lab in have
                 else Polynomial()) for lab in labels))
    return certs


def _accept(verdict, sol, GI, weights, best, entry, say, it, step) -> bool:
    """A half-step counts when SOLVED, checked, and Trace G_I did not grow."""
    if verdict.verified:
        entry["trace_GI"] = float(_weighted_trace(_value(GI, sol), weights))
        if entry["trace_GI"] > best["cost"] * (1 + 1e-6) + 1e-9:
            entry["why"] = (f"Trace G_I rose from {best['cost']:.6g} to "
                            f"{entry['trace_GI']:.6g}: solver tolerance")
    else:
        entry["why"] = verdict.reason
    entry["accepted"] = "why" not in entry
    say(f"iteration {it} {step}-step: "
        + (f"Trace G_I = {entry['trace_GI']:.6g}" if entry["accepted"] else
           f"not accepted: {entry['why']}")
        + f" ({sol.status.value}, {entry['solve_seconds']:.2f} s)")
    return entry["accepted"]
