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
  multiplier" that ITERATIONB then fixes, which makes that condition linear in V and G_I
  (a σ_Ω of the containment form, found after the γ step, cannot follow a quartic V across
  a larger G_O: docs/benchmarks.md).
Each step's solution is feasible for the next (γ = 1 with the previous G_O multipliers;
γV and G_I with σ_I), so Trace G_I cannot grow except by solver tolerance. Nothing pushes
ITERATIONA's G_O outwards but the solver: its interior-point solution lies inside the set
of feasible G_O at the optimal γ, not on its inner boundary G_I, and that is what lets G_O
and then G_I grow from one iteration to the next.

Iterates are treated as in `alternation.py` (the loop and acceptance are `bilinear.py`'s):
each step is regularised, projected and checked independently, and an "AlmostSolved" iterate
whose certificate passes the check is continued from. The loop stops (Algorithm 1, line 9)
when an iteration improves Trace G_I by less than `eps` (relative), when a step is not
accepted, or after `max_iters`. What is reported comes from a final program with u, G_I, G_O
numeric and V and every multiplier free, SOLVED and checked (`certify_controller`). Every
completed iteration is written to the `checkpoint` file (JSON), from which a later call
resumes; Ctrl-C certifies the best iterate so far."""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
from pydrake.symbolic import Variable

from ..conditions import Claim, ConditionName, Role, inner_condition, quadratic_form
from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions, Putinar, SOSProblem, Status
from .bilinear import (FINAL_TRIES, Iterate, Step, accept, alternate, certify_latest,
                       fixed_outer_multipliers, improve_trace, initialize, inner_within,
                       matrix_value, outer_multiplier_table, shape_matrix, weighted_trace)
from ..defaults import N_SAMPLES
from .checkpoint import CHECKPOINT_SCHEMA, load_checkpoint, save_checkpoint
from .common import (candidate, check_arguments, claim_problem, fixed_polynomial, guard_size,
                     multiplier_polynomials, numeric, numeric_claim, solve_certified)
from .controllers import (STRUCTURES, control_mirror, controller_candidate,
                          controller_function, controller_polynomials, in_basis,
                          input_parities, structure_filters)
from .regional import outer_conditions, region_setup
from .history import DesignIteration, FinalStep, SolveStep
from .result import Result
from .shapes import containment_limit, quadratic_matrix

__all__ = ["design_controller", "certify_controller", "closed_loop_problem",
           "controller_candidate", "controller_function", "controller_polynomials",
           "input_parities", "load_checkpoint", "CHECKPOINT_SCHEMA", "STRUCTURES"]

INNER, INNER_LABEL = ConditionName.INNER, Role.INNER     # G_I ∩ A ⊆ Ω₁, G_I's constraint
GAMMA_SETTLED = 1e-3        # |γ − 1| below which ITERATIONA skips max γ (`_Design.iteration`)


def closed_loop_problem(system: ContactSystem, u: list, V, g_I, g_O, *, V_degree: int = 4,
                        eps: float = 1e-3, friction: str = "edges",
                        options: CompileOptions | None = None, structure: str = "general"):
    """(33) with (35) for the closed loop u (Polynomials in x) on the shapes g_I, g_O, every
    multiplier free; V None: a V of V_degree and `structure` is searched. Returns the
    SOSProblem, its compile options, the sampling half-widths, V and g_I, g_O as
    Polynomials."""
    shape, g_On, options, widths, mirror = region_setup(system, g_I, g_O, options)
    keep_V, _, options = structure_filters(system, structure, options)
    if V is None:
        mirror, _ = control_mirror(system, mirror, u)
        V, decision = candidate(system, V_degree, mirror=mirror, keep=keep_V)
    else:
        V, decision = fixed_polynomial(system, V, "V", shift=False), []
        mirror, _ = control_mirror(system, mirror, u, V)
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


def _outer_around(G_I, name, n, signs):
    """A searched G_O ⪰ 0 with G_I − G_O = E ⪰ 0, so {g_I ≤ 1} ⊆ {g_O ≤ 1} (E's entries tied
    to G_I − G_O by equalities). Returns G_O, the PSD blocks, the Variables, the equalities."""
    GO, GO_blocks, GO_vars = shape_matrix(name, n, signs)
    E, E_blocks, E_vars = shape_matrix(name + "_gap", n, signs)
    ties = [E[i, j] - (G_I[i, j] - GO[i, j]) for i in range(n) for j in range(i, n)
            if isinstance(E[i, j], Variable)]
    return GO, GO_blocks + E_blocks, GO_vars + E_vars, ties


def _shifted(cond, gamma, V, ideal):
    """A condition p = V − r ≥ 0 (positivity, V ≥ 1 on ∂G_O) restated for γV: p + (γ − 1)V."""
    return dataclasses.replace(cond, p=ideal.reduce(cond.p + (V * gamma - V)))


def design_controller(system: ContactSystem, u_degree: int = 3, V_degree: int = 4, *,
                      inner=None, outer=None, controller=None, tol: float = 0.01,
                      max_iters: int = 50, solver: str = "clarabel", progress=None,
                      checkpoint=None, init_scale: float = 0.25,
                      eps: float = 1e-3, friction: str = "edges",
                      options: CompileOptions | None = None, solver_options: dict | None = None,
                      n_samples: int = N_SAMPLES, iterate_samples: int = N_SAMPLES // 10,
                      structure: str = "general") -> Result:
    """Algorithm 1 (module docstring): a feedback u(x) of degree `u_degree` (u(0) = 0) and a
    V of degree `V_degree` certifying the closed loop on G_I ∩ G_O ∩ A.

    inner, outer: shapes of G_I (scaled to {inner ≤ init_scale·ρ_max}, ρ_max the largest
        inside G_O) and G_O (default: the system's); quadratic forms in the analysis state.
    controller: the initial, locally stabilising controller (expressions in q, v or
        Polynomials in x; None: u = 0), fixed in INITIALIZE.
    tol: Algorithm 1's termination ε, on the relative decrease of Trace G_I per iteration
        (as `verify_region`'s tol).
    eps: the positivity margin of V, as in every analysis.
    checkpoint: a JSON file written after every iteration; when it exists, the design
        resumes from it (same model and settings, else CertificateError).
    n_samples, iterate_samples: sampled points per condition behind the reported
        certificate, resp. behind an intermediate iterate (its Gram check is the same).
    structure: "general" searches every monomial of V and u. "mechanical" searches
        V = V₀(q) + r(q)ᵀv + vᵀPv (P constant, V₀ of V_degree, r one less) and
        u = u₀(q) + K(q)v, and holds every multiplier's velocity degree to its condition's
        (`CompileOptions.graded`). When H is constant and C has no velocity terms (the
        balancing robot), V̇ along (35) then has velocity degree 2, so σ₀ needs a basis of
        velocity degree ≤ 1, a much smaller largest Gram block (docs/benchmarks.md).
        A restriction: the energy has this form, a general quartic V need not. It governs
        INITIALIZE and the iterations; the final certificate searches a general V (a
        superset, so the final program keeps an interior where the restricted one may
        have none).
    Returns Result(kind="control") with `controller` (Polynomials in system.poly.x), V,
    g_I, g_O; `history` holds every step, `stats["iterations"]` the iterations run."""
    check_arguments(u_degree=u_degree, V_degree=V_degree, n_samples=n_samples,
                    iterate_samples=iterate_samples)
    check_arguments(eps=eps)
    guard_size(system, V_degree, options, progress=progress)
    if not (tol >= 0 and 0 < init_scale <= 1 and max_iters >= 0):
        raise ModelError("need tol ≥ 0, 0 < init_scale ≤ 1 and max_iters ≥ 0")
    design = _Design(system, u_degree, V_degree, inner, outer, controller, eps,
                     friction, options, structure, solver, solver_options, iterate_samples,
                     progress)
    final_kw = dict(V_degree=V_degree, solver=solver, eps=eps, friction=friction,
                    options=design.final_options, solver_options=solver_options,
                    n_samples=n_samples)
    return design.run(tol, max_iters, checkpoint, init_scale, final_kw)


class _Design:
    """One run of Algorithm 1: the fixed data, the searched V and u, and the history."""

    def __init__(self, system, u_degree, V_degree, inner, outer, initial, eps, friction,
                 options, structure, solver, solver_options, samples, progress):
        self.t_start = time.perf_counter()
        self.system, self.eps, self.friction, self.structure = system, eps, friction, structure
        self.solver, self.solver_options, self.samples = solver, solver_options, samples
        self.shape, self.g_O0, self.final_options, self.widths, mirror = region_setup(
            system, inner, outer, options)
        keep_V, keep_u, self.options = structure_filters(system, structure, self.final_options)
        self.u0 = tuple(controller_polynomials(system, initial))
        G_O0, S = quadratic_matrix(system, self.g_O0), quadratic_matrix(system, self.shape)
        if G_O0 is None or S is None or np.min(np.linalg.eigvalsh(G_O0)) <= 0:
            raise ModelError("control design searches quadratic shapes: `inner` and `outer` "
                             "must be quadratic forms in the analysis state, `outer` positive "
                             "definite")
        self.G_O0, self.weights = G_O0, np.sqrt(np.diag(np.linalg.inv(G_O0)))
        self.mirror, parities = control_mirror(system, mirror, self.u0)
        self.signs = [-1 if self.mirror and xi.get_id() in self.mirror.flip else 1
                      for xi in system.poly.x]
        self.U, self.u_dec = controller_candidate(system, u_degree, parities, self.mirror,
                                                  keep=keep_u)
        for j, (P, C) in enumerate(zip(self.u0, self.U)):
            if not in_basis(P, C):
                raise ModelError(
                    f"initial controller[{j}] has terms outside the searched {structure} "
                    f"controllers of degree ≤ {u_degree}: raise u_degree"
                    + ("" if structure == "general" else " or use structure='general'"))
        self.V, self.v_dec = candidate(system, V_degree, mirror=self.mirror, keep=keep_V)
        self.settings = {"u_degree": u_degree, "V_degree": V_degree, "positivity_eps": eps,
                         "friction": friction, "mirror": self.mirror is not None,
                         "weights": self.weights.tolist(), "structure": structure}
        self.say = progress or (lambda *_: None)
        self.history: list = []
        self.gamma, self.t_iteration = 0.0, self.t_start

    def solve(self, problem, step, it):
        sol, verdict, stats = solve_certified(problem, self.solver, self.options,
                                              self.solver_options, self.samples,
                                              self.widths, iterate=True)
        self.history.append(SolveStep(
            step, sol.status.value, verdict.verified, stats["solve_seconds_total"],
            stats["largest_block"], iteration=it, build_seconds=stats["build_seconds"],
            psd_blocks=len(stats["psd_blocks"]), variables=stats["decision_variables"]))
        return sol, verdict, self.history[-1]

    def run(self, tol, max_iters, checkpoint, init_scale, final_kw) -> Result:
        """INITIALIZE (or resume), the iterations, then the final certificate."""
        resumed = checkpoint is not None and os.path.exists(checkpoint)
        try:
            best = self.resume(checkpoint) if resumed else self.start(init_scale, checkpoint)
        except KeyboardInterrupt:
            self.say("interrupted: certifying the best iterate so far")
            return self.not_started(Status.INTERRUPTED,
                                    "not verified: interrupted before INITIALIZE found a V")
        if isinstance(best, Result):
            return best
        trail, stop, interrupted = alternate(
            best, self.iteration, best.iteration + 1, max_iters, tol, self.say,
            done=lambda it, state, gain: self.done(it, state, gain, checkpoint))
        self.say(f"control design stopped: {stop}")
        iterations = [h for h in self.history if isinstance(h, DesignIteration)]
        stats = {"iterations": len(iterations), "resumed": resumed, "stopped": stop,
                 "iterate_structure": self.structure,      # the final V is general
                 "termination_tol": tol, "initial_trace_GI": best.initial_cost,
                 "gammas": [h.gamma for h in iterations],
                 "iteration_seconds": [h.seconds for h in iterations]}
        final = self.final(trail, stats, stop, final_kw)
        return dataclasses.replace(
            final, status=Status.INTERRUPTED if interrupted else final.status,
            history=tuple(self.history),
            stats=dict(final.stats, total_seconds=time.perf_counter() - self.t_start))

    def not_started(self, status, reason, verdict=None, solution=None) -> Result:
        return Result("control", self.system, False, status, reason, None,
                      {"total_seconds": time.perf_counter() - self.t_start}, verdict, solution,
                      g_O=self.g_O0 if solution is not None else None,
                      history=tuple(self.history), controller=self.u0)

    def resume(self, checkpoint) -> Iterate:
        best, history = load_checkpoint(checkpoint, self.system, self.settings)
        self.history[:] = history
        self.say(f"resumed from {checkpoint} after iteration {best.iteration} "
                 f"(Trace G_I = {best.cost:.6g})")
        return best

    def start(self, init_scale, checkpoint):
        """INITIALIZE: u, G_O and G_I = {shape ≤ ρ₀} fixed; (33) with V ≤ 1 on A ∩ G_I, no
        cost (ρ₀ halved up to three times when infeasible): the first iterate, or the
        not-verified Result."""
        system, shape, g_O0 = self.system, self.shape, self.g_O0
        sol, verdict, entry, rho0 = initialize(
            system, self.V, self.v_dec, shape, g_O0,
            init_scale * containment_limit(system, shape, g_O0),
            lambda problem: self.solve(problem, "initialize", 0), self.say, self.eps,
            self.friction, self.mirror, controller=self.u0)
        if not verdict.verified:
            return self.not_started(
                sol.status, "not verified: INITIALIZE found no V for the initial controller, "
                f"even for a small G_I ({verdict.reason})", verdict, sol)
        G_I = quadratic_matrix(system, shape) / rho0
        cost = float(weighted_trace(G_I, self.weights))
        entry.trace_GI = cost
        best = Iterate(numeric(sol, self.V), G_I, self.G_O0, cost, "initialize", cost,
                       u=self.u0, outer=outer_multiplier_table(sol))
        if checkpoint is not None:
            save_checkpoint(checkpoint, system, self.settings, best, self.history)
        return best

    def iteration(self, it, best: Iterate) -> Step:
        """ITERATIONA then ITERATIONB. Once an earlier γ was within GAMMA_SETTLED of 1, A
        solves its feasibility form at once (any γ, u, G_O; the history names the step
        "A (feasibility)"): max γ then sits on a degenerate face, and B rescales V anyway."""
        self.t_iteration = time.perf_counter()
        settled = any(abs(h.gamma - 1) < GAMMA_SETTLED for h in self.history
                      if isinstance(h, DesignIteration))
        after_a, why = self.a_step(it, best, settled)
        if after_a is None:
            return Step((), f"ITERATIONA {it} not accepted ({why})")
        after_b, entry = self.b_step(it, after_a)
        if after_b is None:
            return Step((after_a,), f"ITERATIONB {it} not accepted ({entry.why})")
        return Step((after_a, after_b))

    def a_step(self, it, best: Iterate, settled: bool):
        """ITERATIONA: (33) for γV on a searched G_O ⊇ G_I, G_I ∩ A ⊆ Ω₁ as γV ≤ 1 on
        A ∩ G_I; max γ. (the iterate after it or None, why not)."""
        x, n, Vb, G_I = list(self.system.poly.x), len(self.signs), best.V, best.G_I
        gamma = Variable("gamma")
        GO, GO_blocks, GO_vars, ties = _outer_around(G_I, "GO", n, self.signs)
        conds = [_shifted(c, gamma, Vb, self.system.poly.ideal)
                 if c.kind in ("positivity", "boundary") else c
                 for c in outer_conditions(self.system, Vb, quadratic_form(GO, x), self.eps,
                                           self.friction, controller=self.U)]
        conds.append(inner_condition(self.system, Vb * gamma, quadratic_form(G_I, x)))
        problem = SOSProblem(conds, [gamma] + self.u_dec + GO_vars,
                             fixed_outer_multipliers(conds, best.outer), GO_blocks, ties,
                             cost=-gamma, mirror=self.mirror, V=Vb)
        verdict = None
        if not settled:
            sol, verdict, entry = self.solve(problem, "A", it)
        if verdict is None or not verdict.verified:   # max γ degenerate: any feasible point
            sol, verdict, entry = self.solve(dataclasses.replace(problem, cost=None),
                                             "A (feasibility)", it)
        gam = (float(matrix_value(np.array([gamma], dtype=object), sol)[0])
               if verdict.verified else 0.0)
        entry.gamma = self.gamma = gam
        self.say(f"iteration {it} A-step: " + (f"γ = {gam:.6g}" if verdict.verified else
                                                f"not accepted: {verdict.reason}")
                 + f" ({sol.status.value}, {entry.solve_seconds:.2f} s)")
        if not verdict.verified or gam <= 0:
            return None, verdict.reason if not verdict.verified else f"γ = {gam}"
        return best.moved(V=Vb * gam, u=tuple(numeric(sol, P) for P in self.U),
                          G_O=matrix_value(GO, sol), step=f"A {it}", solution=sol,
                          verdict=verdict), ""

    def b_step(self, it, after_a: Iterate):
        """ITERATIONB: u, G_O and the multiplier σ of g_I ≤ 1 fixed → V, G_I = G_O + D and
        the G_O multipliers; cost Trace G_I."""
        sigma = multiplier_polynomials(after_a.solution, INNER)[INNER_LABEL]
        x, n = list(self.system.poly.x), len(self.signs)
        g_O = quadratic_form(after_a.G_O, x)
        GI, GI_blocks, GI_vars = inner_within(after_a.G_O, "DI", n, self.signs)
        conds = outer_conditions(self.system, self.V, g_O, self.eps, self.friction,
                                 controller=list(after_a.u))
        conds.append(inner_condition(self.system, self.V, quadratic_form(GI, x)))
        problem = SOSProblem(conds, self.v_dec + GI_vars,
                             {INNER: Putinar(fixed=((INNER_LABEL, sigma),))}, GI_blocks,
                             mirror=self.mirror, V=self.V)
        sol, verdict, entry = improve_trace(lambda p, step: self.solve(p, step, it), problem,
                                            GI, self.weights, after_a.cost, "B")
        if not accept(verdict, sol, GI, self.weights, after_a.cost, entry, self.say,
                      f"iteration {it} B"):
            return None, entry
        return after_a.moved(V=numeric(sol, self.V), G_I=matrix_value(GI, sol),
                             cost=entry.trace_GI, outer=outer_multiplier_table(sol),
                             step=f"B {it}", solution=sol, verdict=verdict), entry

    def done(self, it, best: Iterate, gain, checkpoint) -> None:
        """Record a completed iteration, write the checkpoint, report progress."""
        seconds = time.perf_counter() - self.t_iteration
        self.history.append(DesignIteration(it, self.gamma, best.cost, gain, seconds))
        if checkpoint is not None:
            save_checkpoint(checkpoint, self.system, self.settings, best.moved(iteration=it),
                            self.history)
        self.say(f"iteration {it}: γ = {self.gamma:.5g}, Trace G_I = {best.cost:.6g} "
                 f"({-100 * gain:+.2f} %), {seconds:.1f} s")

    def final(self, trail, stats, stop, final_kw) -> Result:
        """`certify_controller` on the latest iterate's u, G_I and G_O, V searched afresh:
        the iterate's V is where ITERATIONB's cost pushed V ≤ 1 on G_I to zero margin, and
        with it fixed the program has no strictly feasible point. When that program is not
        SOLVED and checked, on the accepted iterates before it, at most FINAL_TRIES."""
        return certify_latest(trail, lambda state: self.certify(state, stats, stop, final_kw),
                              lambda r: r.verified, FINAL_TRIES)[1]

    def certify(self, state: Iterate, stats, stop, final_kw) -> Result:
        x = list(self.system.poly.x)
        final = certify_controller(
            self.system, list(state.u), None, quadratic_form(state.G_I, x),
            quadratic_form(state.G_O, x), **final_kw,
            stats=dict(stats, trace_GI=state.cost, volume_proxy=-state.cost,
                       certified_iterate=state.step, G_I=state.G_I.tolist(),
                       G_O=state.G_O.tolist()),
            reason=f"Algorithm 1 ({stop}); Trace G_I = {state.cost:.5g} from "
                   f"{state.initial_cost:.5g} ({state.step})")
        self.say(f"final certificate of {state.step}: "
                 f"{'verified' if final.verified else 'not verified'} "
                 f"({final.status.value}, {final.stats['solve_seconds_total']:.2f} s)")
        self.history.append(FinalStep("final", final.status.value, final.verified,
                                      final.stats["solve_seconds_total"], state.cost,
                                      final.stats.get("attempts", []), iterate=state.step))
        return final
