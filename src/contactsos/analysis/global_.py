"""Global verification, program (30): every sublevel set of V on A is positively invariant."""

from __future__ import annotations

import math

from ..conditions import Claim
from ..errors import ModelError
from ..model import ContactSystem
from ..poly import max_coefficient
from ..sos import CompileOptions, SOSProblem, Status
from ..defaults import N_SAMPLES
from .common import (candidate, check_arguments, claim_problem, fixed_polynomial, guard_size,
                     numeric_claim, problem_mirror, solve_certified)
from .result import Result

__all__ = ["verify_global", "global_claim"]


def _certificates(conds, certificates) -> dict:
    names = [c.name for c in conds]
    unknown = sorted(set(certificates or {}) - set(names))
    if unknown:
        raise ModelError(f"certificates name no condition {unknown}; the conditions are "
                         f"{names}")
    return dict(certificates or {})


def global_claim(system: ContactSystem, V, *, degree: int = 2, eps: float = 1e-3,
                 friction: str = "edges", mirror=None):
    """(claim, decision variables, bounds) of program (30) for a given V (an expression in
    q, v, a Polynomial in x, or "energy") or a searched V of `degree`. eps is relative to V's
    scale: a given V gets the margin eps·S, S ≥ its largest coefficient the next power of
    two (exact); a searched V has every coefficient in [−1, 1] (the claim is invariant to
    V's scale, so this costs nothing) and the margin eps."""
    if V is not None:
        P = fixed_polynomial(system, V)
        size = max_coefficient(P)
        margin = eps * (2.0 ** math.ceil(math.log2(size)) if size > 0 else 1.0)
        return Claim("global", P, eps=margin, friction=friction), [], []
    P, decision = candidate(system, degree, mirror=mirror)
    return (Claim("global", P, eps=eps, friction=friction), decision,
            [(c, -1.0, 1.0) for c in decision])


def verify_global(system: ContactSystem, V=None, *, degree: int = 2,
                  solver: str = "clarabel", eps: float = 1e-3, friction: str = "edges",
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, certificates: dict | None = None,
                  progress=None) -> Result:
    """Program (30): check a given V (an expression in q, v, or "energy"), or search a V of
    `degree` with V(0) = 0 and V ≥ α(‖x‖), α(r) = ε r²/(1 + r²), on A; the continuous
    condition (9) on A; and (19) on every D_i (Theorem 4).

    eps: the positivity margin, relative to V's scale (`global_claim`).
    certificates: {condition name: Putinar(degree=d)} overrides the automatic degree balance
    of that condition's identity (the multipliers grow to fill degree d), e.g. when the
    smallest degree is infeasible.

    With a given V the conditions are independent, so a failure is diagnosed by solving each
    alone: `result.failing` names the conditions that have no certificate.
    progress: called with one line per solve, as in the other analyses."""
    check_arguments(degree=degree, eps=eps, n_samples=n_samples)
    fixed = () if V is None else (fixed_polynomial(system, V),)
    guard_size(system, fixed[0].TotalDegree() if fixed else degree, options,
               progress=progress)
    mirror = problem_mirror(system, options, *fixed)
    claim, decision, bounds = global_claim(system, V, degree=degree, eps=eps,
                                           friction=friction, mirror=mirror)
    problem = claim_problem(system, claim, decision, bounds=bounds, mirror=mirror)
    problem.certificates = _certificates(problem.conditions, certificates)
    say = progress or (lambda *_: None)
    solution, verdict, stats = solve_certified(problem, solver, options, solver_options,
                                               n_samples)
    say(f"program (30), {len(problem.conditions)} conditions: "
        f"{'verified' if verdict.verified else 'not verified'} ({solution.status.value}, "
        f"{stats['solve_seconds_total']:.2f} s)")
    stats = dict(stats, eps=claim.eps, friction=friction)
    if V is not None and solution.status is not Status.SOLVED:
        failing = []
        say("diagnosing: each condition alone")
        for cond in problem.conditions:
            sol_i, ver_i, _ = solve_certified(
                SOSProblem([cond], [], problem.certificates, V=claim.V), solver, options,
                solver_options, n_samples=1000)
            if not ver_i.verified:
                failing.append(cond.name)
        stats = dict(stats, failing=failing)
        reason = (f"not verified: no certificate for {', '.join(failing)}" if failing else
                  verdict.reason)
        return Result("global", system, False, solution.status, reason, claim.V, stats,
                      None, solution, claim=claim)
    found = claim if V is not None else numeric_claim(solution)
    Vnum = None if found is None else found.V
    if V is None and solution.status is not Status.SOLVED:
        reason = (f"not verified: no V of degree {degree} satisfies (30) jointly "
                  f"({solution.status.value}: {solution.raw_status})")
        return Result("global", system, False, solution.status, reason, Vnum, stats,
                      verdict, solution, claim=found)
    return Result("global", system, verdict.verified, solution.status, verdict.reason, Vnum,
                  stats, verdict, solution, claim=found)
