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
The loop, the acceptance of a half-step and the carried multipliers are `bilinear.py`'s;
an "AlmostSolved" iterate whose certificate passes the check may be continued from, since
only the final program is reported: V, G_I, G_O numeric and every multiplier free, SOLVED
and checked independently — nothing certified rests on multipliers carried across
half-steps. Trace G_I is weighted to the frame where the initial G_O is the unit ball
(each coordinate divided by G_O's half-width), so no unit dominates the cost."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..conditions import ConditionName, Role, inner_containment_condition, quadratic_form
from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions, Putinar, SOSProblem, Status
from .bilinear import (FINAL_TRIES, Iterate, Step, accept, alternate, certify_latest,
                       fixed_outer_multipliers, improve_trace, initialize, inner_within,
                       matrix_value, outer_multiplier_table, shape_matrix, still,
                       weighted_trace)
from ..defaults import N_SAMPLES
from .common import (candidate, check_arguments, claim_problem, guard_size,
                     multiplier_polynomials, numeric, solve_certified)
from .regional import (bisect_region, outer_conditions, region_claim, region_setup,
                       shapes_note)
from .history import FinalStep, SolveStep
from .result import Result
from .shapes import containment_limit, quadratic_matrix

__all__ = ["alternate_region"]

OMEGA, CONTAINMENT = Role.OMEGA, ConditionName.CONTAINMENT
POLISH_STEPS = 6           # bisection steps on the best iterate's G_I when none certifies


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


def _certifies_containment(sol) -> bool:
    """Whether `sol` solved (33) in the alternation's form (containment on A ∩ G_O)."""
    return sol is not None and any(r.name == CONTAINMENT for r in sol.program.records)


class _Alternation:
    """One run of the alternation: the problem's fixed data and its history."""

    def __init__(self, system, degree, inner, outer, solver, eps, friction, options,
                 solver_options, n_samples, progress):
        self.shape, self.g_O0, self.options, self.widths, mirror = region_setup(
            system, inner, outer, options)
        self.shapes_note = shapes_note(system, inner, outer)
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
        self.last_v_sol = None       # the latest solution that holds every G_O multiplier
        self.search_outer = True

    def solve(self, problem, step):
        sol, verdict, stats = solve_certified(problem, self.solver, self.options,
                                              self.solver_options, self.n_samples,
                                              self.widths, iterate=True)
        entry = SolveStep(step, sol.status.value, verdict.verified,
                          stats["solve_seconds_total"], stats["largest_block"])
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
        cost = float(weighted_trace(G_I0, self.weights))
        entry.trace_GI = cost
        return Iterate(numeric(sol, self.V), G_I0, self.G_O0, cost, "initialize", cost,
                       sol, verdict)

    def start_from(self, r: Result) -> Iterate:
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
        cost = float(weighted_trace(G_I, self.weights))
        self.say(f"start from the given result: Trace G_I = {cost:.6g}")
        start = Iterate(r.V, G_I, G_O, cost, "initial", cost, r.solution, r.verdict)
        self.initial = (r, start)
        return start

    def iterate(self, best: Iterate, max_iters, tol, search_outer) -> Result:
        """G- and V-steps from `best` until the gain is below tol; then the final certificate.
        The first G-step searches G_O only when `best` holds multipliers for every condition
        (a given result's certificate of (33) in this form)."""
        self.search_outer = search_outer
        self.last_v_sol = best.solution if _certifies_containment(best.solution) else None
        trail, stop, interrupted = alternate(best, self.iteration, 1, max_iters, tol, self.say)
        self.say(f"alternation stopped: {stop}")
        return self.final(trail, stop, Status.INTERRUPTED if interrupted else Status.UNKNOWN)

    def iteration(self, it, best: Iterate) -> Step:
        searched = self.search_outer and self.last_v_sol is not None
        after_g, entry = self.g_step(it, best, searched)
        if after_g is None:
            return Step((), f"G-step {it} not accepted ({entry.why})")
        after_v, entry = self.v_step(it, after_g)
        if after_v is None:
            return Step((after_g,), f"V-step {it} not accepted ({entry.why})")
        self.last_v_sol = after_v.solution
        return Step((after_g, after_v), may_stop=searched or not self.search_outer)

    def g_step(self, it, best: Iterate, searched: bool):
        """V fixed; G_O searched with its multipliers fixed at the last V-step's, or kept
        (then the conditions on G_O hold already); G_I and σ_Ω move."""
        x, n, Vn = self.x, len(self.x), best.V
        if searched:
            GO, GO_blocks, GO_vars = shape_matrix("GO", n, self.signs)
            g_O = quadratic_form(GO, x)
            conds = outer_conditions(self.system, Vn, g_O, self.eps, self.friction)
        else:
            GO, GO_blocks, GO_vars, conds = best.G_O, [], [], []
            g_O = quadratic_form(GO, x)
        GI, GI_blocks, GI_vars = inner_within(GO, "DI", n, self.signs)
        conds.append(inner_containment_condition(self.system, Vn, quadratic_form(GI, x), g_O))
        certs = (fixed_outer_multipliers(conds, outer_multiplier_table(self.last_v_sol))
                 if GO_vars else {})
        problem = SOSProblem(conds, GO_vars + GI_vars, certs, GO_blocks + GI_blocks,
                             mirror=still(self.mirror, Vn), V=Vn)
        return self._step(problem, GI, best, "G", it, lambda sol: dict(
            G_O=matrix_value(GO, sol) if GO_vars else GO))

    def v_step(self, it, best: Iterate):
        """G_O and σ_Ω (from the G-step) fixed → V, G_I and the G_O multipliers."""
        x, n = self.x, len(self.x)
        sigma_omega = multiplier_polynomials(best.solution, CONTAINMENT)[OMEGA]
        g_O = quadratic_form(best.G_O, x)
        GI, GI_blocks, GI_vars = inner_within(best.G_O, "DI", n, self.signs)
        conds = outer_conditions(self.system, self.V, g_O, self.eps, self.friction)
        conds.append(inner_containment_condition(self.system, self.V, quadratic_form(GI, x),
                                                 g_O))
        certs = {CONTAINMENT: Putinar(fixed=((OMEGA, sigma_omega),))}
        problem = SOSProblem(conds, self.v_dec + GI_vars, certs, GI_blocks,
                             mirror=still(self.mirror, g_O), V=self.V)
        return self._step(problem, GI, best, "V", it,
                          lambda sol: dict(V=numeric(sol, self.V)))

    def _step(self, problem, GI, best: Iterate, kind: str, it: int, found):
        """The `kind` ("G" or "V") half-step of iteration `it`: improve Trace G_I in
        `problem`; (the accepted iterate or None, its history record)."""
        step = f"{kind} {it}"
        sol, verdict, entry = improve_trace(self.solve, problem, GI, self.weights, best.cost,
                                            step)
        if not accept(verdict, sol, GI, self.weights, best.cost, entry, self.say,
                      f"iteration {it} {kind}"):
            return None, entry
        return best.moved(G_I=matrix_value(GI, sol), cost=entry.trace_GI, solution=sol,
                          verdict=verdict, step=step, **found(sol)), entry

    def final(self, trail, stop, status) -> Result:
        """Certify the latest (V, G_I, G_O) with every multiplier free; when that program is
        not SOLVED and checked (the iterate was accepted at ITERATE_TOL), walk back through
        the accepted iterates, at most FINAL_TRIES of them, then `polish`."""
        found = certify_latest(trail, self.certify, lambda out: out[1].verified, FINAL_TRIES)
        if found is not None and found[1][1].verified:
            return self.certified(found[0], *found[1], stop, status)
        return self.polish(trail[-1], stop, status)

    def certify(self, it: Iterate):
        """The final program of iterate `it`: its V, G_I, G_O fixed, every multiplier free."""
        x = self.x
        g_O, g_I = quadratic_form(it.G_O, x), quadratic_form(it.G_I, x)
        claim = region_claim(it.V, g_O, g_I, self.eps, self.friction, inner="containment")
        sol, verdict, stats = solve_certified(
            claim_problem(self.system, claim, mirror=still(self.mirror, it.V, g_O, g_I)),
            self.solver, self.options, self.solver_options, self.n_samples, self.widths)
        self.say(f"final certificate of {it.step} (Trace G_I = {it.cost:.5g}): "
                 f"{'verified' if verdict.verified else 'not verified'} "
                 f"({sol.status.value}, {stats['solve_seconds_total']:.2f} s)")
        self.history.append(FinalStep(f"final ({it.step})", sol.status.value,
                                      verdict.verified, stats["solve_seconds_total"], it.cost,
                                      stats["attempts"]))
        return sol, verdict, stats

    def certified(self, it: Iterate, sol, verdict, stats, stop, status) -> Result:
        """The Result of iterate `it`'s final program."""
        history = self.history
        stats = dict(stats, total_seconds=time.perf_counter() - self.t_start,
                     iterations=sum(1 for h in history if str(h.step).startswith("V ")),
                     trace_GI=it.cost, volume_proxy=-it.cost, stopped=stop,
                     certified_iterate=it.step, G_I=it.G_I.tolist(),
                     G_O=it.G_O.tolist(), eps=self.eps, friction=self.friction,
                     shapes=self.shapes_note)
        reason = (f"verified: alternation ({stop}); Trace G_I = {it.cost:.5g} from "
                  f"{it.initial_cost:.5g} (iterate {it.step})" if verdict.verified
                  else f"{verdict.reason} (alternation: {stop})")
        claim = sol.program.problem.claim
        return Result("region", self.system, verdict.verified,
                      status if status is Status.INTERRUPTED else sol.status, reason, it.V,
                      stats, verdict, sol, g_I=claim.g_I, g_O=claim.g_O,
                      history=tuple(history), claim=claim)

    def polish(self, best: Iterate, stop, status) -> Result:
        """No accepted iterate is strictly certifiable: keep the best iterate's shapes and
        bisect on the scale of G_I with V searched afresh (program (33) with V ≤ 1 on G_I,
        the better-conditioned form of §IV-B) — a certificate for {g_I ≤ ρ} ∩ A, ρ ≤ 1;
        or the `initial=` result when that one is larger (`keep_initial`)."""
        self.say("final certificates not verified: bisecting on the scale of the best "
                 "iterate's G_I")
        degree = max(m.total_degree() for m in best.V.monomial_to_coefficient_map())
        r = bisect_region(self.system, degree, inner=best.G_I, outer=best.G_O,
                          solver=self.solver, rho_max=1.0, max_iters=POLISH_STEPS, tol=0.02,
                          eps=self.eps, friction=self.friction, options=self.options,
                          solver_options=self.solver_options, n_samples=self.n_samples,
                          progress=self.say)
        trace = best.cost / r.rho if r.verified else None
        if self.initial is not None and (trace is None or trace >= best.initial_cost):
            kept = self.keep_initial(best, stop, status, trace)
            if kept.verified or not r.verified:
                return kept
        stats = dict(r.stats, total_seconds=time.perf_counter() - self.t_start, stopped=stop,
                     trace_GI=trace, volume_proxy=-trace if trace else None,
                     certified_iterate=f"{best.step} scaled by ρ", eps=self.eps,
                     friction=self.friction)
        reason = (f"verified: alternation ({stop}), then bisection on its G_I: "
                  f"ρ = {r.rho:.4g}, Trace G_I = {trace:.5g}" if r.verified else
                  f"{r.reason} (alternation: {stop}; bisection on its shapes failed too)")
        return dataclasses.replace(r, reason=reason, stats=stats,
                                   history=tuple(self.history) + r.history)

    def keep_initial(self, best: Iterate, stop, status, trace) -> Result:
        """The given verified result, when nothing the alternation certified improves on
        it: `initial=` can only be improved on, never made worse. A result read from a
        certificate file carries no solved program; its (V, G_I, G_O) is certified anew."""
        r, first = self.initial
        found = f"the rescaled best iterate reaches Trace G_I = {trace:.5g}" if trace else \
            "the rescaled best iterate did not verify"
        self.say(f"{found}: keeping the initial certificate (Trace G_I = "
                 f"{best.initial_cost:.5g})")
        if r.solution is None or not r.solution.has_values:
            return self.certified(first, *self.certify(first), stop, status)
        stats = dict(r.stats, total_seconds=time.perf_counter() - self.t_start, stopped=stop,
                     trace_GI=best.initial_cost, volume_proxy=-best.initial_cost,
                     certified_iterate="initial")
        reason = (f"verified: the initial certificate, Trace G_I = {best.initial_cost:.5g} "
                  f"(alternation: {stop}; no iterate was strictly certifiable and {found})")
        return dataclasses.replace(r, reason=reason, stats=stats,
                                   history=r.history + tuple(self.history))
