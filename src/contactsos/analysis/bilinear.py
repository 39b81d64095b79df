"""The bilinear alternation shared by regional verification (Appendix C, `alternation.py`)
and Algorithm 1 (`control.py`): searched quadratic shapes, the Trace G_I cost, iterates,
the acceptance of a half-step, the G_O multipliers carried between half-steps, and the loop
that runs iterations until the gain is small, keeping the best iterate on Ctrl-C.

Each half-step fixes one side of a bilinear product and is a convex program; its solution
is feasible for the next, so Trace G_I cannot grow except by solver tolerance. A half-step
counts when its certificate passes the independent check and Trace G_I did not grow."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np
from pydrake.symbolic import Polynomial, Variable

from ..certificate import polynomial_from_json, polynomial_to_json
from ..conditions import Role, inner_condition
from ..poly import as_expression
from ..sos import Putinar, SOSProblem
from .certify import numeric_solution_env
from .common import multiplier_polynomials
from .regional import outer_conditions

__all__ = ["Iterate", "Step", "alternate", "certify_latest", "shape_matrix",
           "weighted_trace", "matrix_value", "inner_within", "still", "improve_trace",
           "initialize", "accept", "outer_multiplier_table", "fixed_outer_multipliers",
           "OUTER", "BOUNDARY", "TARGETS", "FINAL_TRIES"]

OUTER, BOUNDARY = Role.OUTER, Role.BOUNDARY     # the G_O constraints' roles
TARGETS = (0.8, 0.95)      # sufficient-decrease fallbacks of a half-step (`improve_trace`)
FINAL_TRIES = 3            # accepted iterates tried, latest first, for the final certificate


@dataclass(frozen=True, eq=False)
class Iterate:
    """One accepted state of an alternation: V, the shape matrices, the cost Trace G_I (and
    the starting one), the step that produced it; for Algorithm 1 also the controller u,
    the G_O multipliers (`outer_multiplier_table`) and the iteration number."""
    V: Polynomial
    G_I: np.ndarray
    G_O: np.ndarray
    cost: float
    step: str
    initial_cost: float
    solution: object = None
    verdict: object = None
    u: tuple = ()
    outer: dict = field(default_factory=dict)
    iteration: int = 0

    def moved(self, **changes) -> "Iterate":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Step:
    """What one iteration did: the iterates it accepted, in order; why to stop ("" to go
    on); whether a gain below tol may end the run after it."""
    states: tuple
    stop: str = ""
    may_stop: bool = True


def alternate(best: Iterate, iteration: Callable, first: int, max_iters: int, tol: float,
              say, done: Callable | None = None):
    """Run iteration(it, best) → Step for it = first..max_iters until a Step says stop, the
    relative gain in cost of an iteration is below tol (when the Step may stop), or the
    range ends; done(it, best, gain) after every completed iteration. Ctrl-C ends the run
    with what was accepted. Returns (trail of accepted iterates, why it stopped,
    interrupted)."""
    trail = [best]
    try:
        for it in range(first, max_iters + 1):
            start = best.cost
            step = iteration(it, best)
            trail += step.states
            best = trail[-1]
            if step.stop:
                return trail, step.stop, False
            gain = (start - best.cost) / max(abs(start), 1e-12)
            if done is not None:
                done(it, best, gain)
            if gain < tol and step.may_stop:
                return trail, f"relative improvement {gain:.3g} < tol = {tol}", False
        return trail, f"max_iters = {max_iters} reached", False
    except KeyboardInterrupt:
        say("interrupted: certifying the best iterate so far")
        return trail, "interrupted", True


def certify_latest(trail, certify: Callable, verified: Callable, tries: int):
    """certify(iterate) on the accepted iterates, latest first, at most `tries` of them:
    (iterate, outcome) of the first whose outcome is verified, else of the last tried
    (None when none was)."""
    found = None
    for state in list(reversed(trail))[:tries]:
        found = state, certify(state)
        if verified(found[1]):
            break
    return found


def shape_matrix(name, n, mirror_signs):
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


def weighted_trace(G, weights):
    """Σ w_i² G_ii: Trace G_I in the frame where the initial G_O is the unit ball."""
    return sum(weights[i] ** 2 * G[i, i] for i in range(len(weights)))


def matrix_value(M, solution):
    """A matrix of affine expressions in decision variables at the projected solution."""
    env = numeric_solution_env(solution)

    def one(e):
        e = as_expression(e)
        return e.Evaluate({v: env[v.get_id()] for v in e.GetVariables()})
    return np.vectorize(one, otypes=[float])(M)


def inner_within(GO, name, n, signs):
    """G_I = G_O + D with D ⪰ 0: then {g_I ≤ 1} ⊆ {g_O ≤ 1}, so Trace G_I measures the
    inner set G_I ∩ A itself (containment is proved on G_O)."""
    D, blocks, variables = shape_matrix(name, n, signs)
    with np.errstate(invalid="ignore"):   # object arrays of Expressions: no float flags
        return GO + D, blocks, variables


def still(mirror, *polys):
    """The mirror while the fixed polynomials stay invariant under it, else None."""
    return mirror if mirror and all(mirror.invariant(p) for p in polys) else None


def improve_trace(solve, problem, GI, weights, best_cost, step):
    """min Trace G_I; when that optimum is too degenerate to solve and check, a sufficient
    decrease instead (Trace G_I ≤ f·best for f in TARGETS, a feasibility problem with an
    interior) — each still a monotone step. solve(problem, step) → (solution, verdict, …)."""
    trace = weighted_trace(GI, weights)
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
    → (solution, verdict, `SolveStep`). Returns those of the last attempt and its ρ₀."""
    for attempt in range(4):
        if attempt:
            rho0 *= 0.5
        conds = outer_conditions(system, V, g_O, eps, friction, controller=controller)
        conds.append(inner_condition(system, V, (1.0 / rho0) * shape))
        sol, verdict, entry = solve_one(SOSProblem(conds, v_dec, mirror=mirror, V=V))
        entry.rho0 = rho0
        say(f"initialize: G_I = {{inner ≤ {rho0:.4g}}}: "
            f"{'feasible' if verdict.verified else 'failed'} "
            f"({sol.status.value}, {entry.solve_seconds:.2f} s)")
        if verdict.verified:
            break
    return sol, verdict, entry, rho0


def accept(verdict, sol, GI, weights, best_cost, entry, say, label) -> bool:
    """A half-step counts when SOLVED, checked, and Trace G_I did not grow; its `SolveStep`
    records the trace and why not. label: "iteration k X" for the progress line."""
    if verdict.verified:
        entry.trace_GI = float(weighted_trace(matrix_value(GI, sol), weights))
        if entry.trace_GI > best_cost * (1 + 1e-6) + 1e-9:
            entry.why = (f"Trace G_I rose from {best_cost:.6g} to {entry.trace_GI:.6g}: "
                         "solver tolerance")
    else:
        entry.why = verdict.reason
    entry.accepted = entry.why is None
    say(f"{label}-step: "
        + (f"Trace G_I = {entry.trace_GI:.6g}" if entry.accepted else
           f"not accepted: {entry.why}")
        + f" ({sol.status.value}, {entry.solve_seconds:.2f} s)")
    return entry.accepted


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
