"""Global verification, program (30): every sublevel set of V on A is positively invariant."""

from __future__ import annotations

from ..conditions import lyapunov_conditions
from ..model import ContactSystem
from ..sos import CompileOptions, SOSProblem, Status
from .certify import N_SAMPLES
from .common import candidate, fixed_polynomial, numeric, problem_mirror, solve_certified
from .result import Result

__all__ = ["verify_global"]


def _certificates(conds, certificates) -> dict:
    names = [c.name for c in conds]
    unknown = sorted(set(certificates or {}) - set(names))
    if unknown:
        raise ValueError(f"certificates name no condition {unknown}; the conditions are "
                         f"{names}")
    return dict(certificates or {})


def verify_global(system: ContactSystem, V=None, *, degree: int = 2,
                  solver: str = "clarabel", eps: float = 1e-3, friction: str = "edges",
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, certificates: dict | None = None) -> Result:
    """Program (30): check a given V (an expression in q, v, or "energy"), or search a V of
    `degree` with V(0) = 0 and V ≥ α(‖x‖), α(r) = ε r²/(1 + r²), on A; the continuous
    condition (9) on A; and (19) on every D_i (Theorem 4).

    certificates: {condition name: Putinar(degree=d)} overrides the automatic degree balance
    of that condition's identity (the multipliers grow to fill degree d), e.g. when the
    smallest degree is infeasible.

    With a given V the conditions are independent, so a failure is diagnosed by solving each
    alone: `result.failing` names the conditions that have no certificate."""
    if V is not None:
        P = fixed_polynomial(system, V)
        decision = []
        mirror = problem_mirror(system, options, P)
    else:
        mirror = problem_mirror(system, options)
        P, decision = candidate(system, degree, mirror=mirror)
    conds = lyapunov_conditions(system, P, eps=eps, positivity="global", friction=friction)
    problem = SOSProblem(conds, decision, _certificates(conds, certificates), mirror=mirror)
    solution, verdict, stats = solve_certified(problem, solver, options, solver_options,
                                               n_samples)
    stats = dict(stats, eps=eps, friction=friction)
    if V is not None and solution.status is not Status.SOLVED:
        failing = []
        for cond in conds:
            sol_i, ver_i, _ = solve_certified(SOSProblem([cond], [], problem.certificates), solver, options,
                                              solver_options, n_samples=1000)
            if not ver_i.verified:
                failing.append(cond.name)
        stats = dict(stats, failing=failing)
        reason = (f"not verified: no certificate for {', '.join(failing)}" if failing else
                  verdict.reason)
        return Result("global", system, False, solution.status, reason, P, stats, None,
                      solution)
    Vnum = P if V is not None else (numeric(solution, P) if solution.has_values else None)
    if V is None and solution.status is not Status.SOLVED:
        reason = (f"not verified: no V of degree {degree} satisfies (30) jointly "
                  f"({solution.status.value}: {solution.raw_status})")
        return Result("global", system, False, solution.status, reason, Vnum, stats,
                      verdict, solution)
    return Result("global", system, verdict.verified, solution.status, verdict.reason, Vnum,
                  stats, verdict, solution)
